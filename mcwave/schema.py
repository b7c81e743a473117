"""Typed access to a parsed TOML table, with errors that name the key.

Every getter takes the table, the key and the dotted path of the table, and raises
`SceneError("path.key: ...")`. `Table` remembers which keys were read so that
`finish()` can reject the unknown ones. The value types and sub-table readers that the
scene and the models' own [model] parsers share (distributions, the noise table, the
range of grid spacings) are here too.
"""
import functools
import math
import re
from dataclasses import dataclass

import numpy as np

from .errors import SceneError, is_control, printable, shorten

_MISSING = object()
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]{1,60}")


def _describe(value):
    """A value as a message shows it: short, on one line."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return repr(value) if len(value) <= 60 and printable(value) == value else f"'{shorten(value)}'"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, int) and abs(value) >= 10**60:
        return "an integer of more than 60 digits"
    return str(value)


def _number(value):
    """A number inside a range message, as %g."""
    return _describe(value) if isinstance(value, int) and abs(value) >= 10**60 else f"{value:g}"


def _key_text(name):
    """A key as a message shows it: bare if TOML allows it bare, else quoted, escaped and cut."""
    return name if _BARE_KEY.fullmatch(name) else f'"{shorten(name)}"'


class Table:
    """A TOML table under a dotted `path`, read key by key."""

    def __init__(self, data, path):
        if not isinstance(data, dict):
            raise SceneError(f"{path}: expected a table, got {_describe(data)}")
        self.data = data
        self.path = path
        self.seen = set()

    def key(self, name):
        name = _key_text(name)
        return f"{self.path}.{name}" if self.path else name

    def has(self, name):
        return name in self.data

    def raw(self, name, default=_MISSING):
        self.seen.add(name)
        if name in self.data:
            return self.data[name]
        if default is _MISSING:
            raise SceneError(f"{self.key(name)}: missing (required)")
        return default

    def sub(self, name, default=_MISSING):
        """A sub-table; `default` (usually {}) when absent."""
        return Table(self.raw(name, default), self.key(name))

    def switch_or_table(self, name):
        """A key that is true, false or a table of options: None when absent or false, else
        the table (empty for true), which the caller reads and finishes."""
        if not self.has(name):
            return None
        value = self.raw(name)
        if isinstance(value, bool):
            return Table({}, self.key(name)) if value else None
        if not isinstance(value, dict):
            raise SceneError(f"{self.key(name)}: expected true, false or a table of options, got {_describe(value)}")
        return self.sub(name)

    def string(self, name, default=_MISSING, choices=None, multiline=False):
        """A string without control characters (no NUL, newline, escape, ...: they would end a
        path early, or rewrite the terminal a summary is printed on; a tab is allowed, and
        newlines where `multiline`)."""
        value = self.raw(name, default)
        if not isinstance(value, str):
            raise SceneError(f"{self.key(name)}: expected a string, got {_describe(value)}")
        if choices is not None and value not in choices:
            raise SceneError(f"{self.key(name)}: {_describe(value)} is not one of {', '.join(map(repr, choices))}")
        allowed = "\t\n" if multiline else "\t"
        bad = next((i for i, ch in enumerate(value) if ch not in allowed and is_control(ch)), None)
        if bad is not None:
            raise SceneError(f"{self.key(name)}: must not contain control characters, got "
                             f"'{printable(value[bad])}' at position {bad} of {_describe(value)}")
        return value

    def boolean(self, name, default=_MISSING):
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise SceneError(f"{self.key(name)}: expected true or false, got {_describe(value)}")
        return value

    def integer(self, name, default=_MISSING, lo=None, hi=None):
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise SceneError(f"{self.key(name)}: expected an integer, got {_describe(value)}")
        _check_range(self.key(name), value, lo, hi)
        return value

    def number(self, name, default=_MISSING, lo=None, hi=None, lo_open=False):
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SceneError(f"{self.key(name)}: expected a number, got {_describe(value)}")
        value = _float(value)
        if not math.isfinite(value):
            raise SceneError(f"{self.key(name)}: must be finite, got {value}")
        if lo_open and lo is not None and value <= lo:
            raise SceneError(f"{self.key(name)}: must be > {lo:g}, got {value:g}")
        _check_range(self.key(name), value, lo, hi)
        return value

    def int_list(self, name, default=_MISSING, lo=None, hi=None):
        value = self.raw(name, default)
        if not isinstance(value, list) or not value:
            raise SceneError(f"{self.key(name)}: expected a non-empty list of integers, got {_describe(value)}")
        for v in value:
            if isinstance(v, bool) or not isinstance(v, int):
                raise SceneError(f"{self.key(name)}: expected integers, got {_describe(v)}")
            _check_range(self.key(name), v, lo, hi)
        return list(value)

    def string_list(self, name, default=_MISSING, choices=()):
        """A non-empty list of distinct strings, each one of `choices`."""
        value = self.raw(name, default)
        if not isinstance(value, list) or not value:
            got = "an empty list" if value == [] else _describe(value)
            raise SceneError(f"{self.key(name)}: expected a non-empty list of strings, got {got}")
        for v in value:
            if not isinstance(v, str) or v not in choices:
                raise SceneError(f"{self.key(name)}: {_describe(v)} is not one of {', '.join(map(repr, choices))}")
        twice = next((v for k, v in enumerate(value) if v in value[:k]), None)
        if twice is not None:
            raise SceneError(f"{self.key(name)}: lists {_describe(twice)} twice")
        return list(value)

    def number_list(self, name, default=_MISSING, lo=None, hi=None):
        value = self.raw(name, default)
        if not isinstance(value, list) or not value:
            raise SceneError(f"{self.key(name)}: expected a non-empty list of numbers, got {_describe(value)}")
        out = []
        for v in value:
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise SceneError(f"{self.key(name)}: expected numbers, got {_describe(v)}")
            v = _float(v)
            if not math.isfinite(v):
                raise SceneError(f"{self.key(name)}: must be finite, got {v}")
            _check_range(self.key(name), v, lo, hi)
            out.append(v)
        return out

    def number_pair(self, name, default=_MISSING):
        value = self.raw(name, default)
        if (not isinstance(value, list) or len(value) != 2
                or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value)):
            raise SceneError(f"{self.key(name)}: expected a list of two numbers, got {_describe(value)}")
        a, b = _float(value[0]), _float(value[1])
        if not (math.isfinite(a) and math.isfinite(b)):
            raise SceneError(f"{self.key(name)}: must be finite, got [{a}, {b}]")
        if not a < b:
            raise SceneError(f"{self.key(name)}: expected [low, high] with low < high, got [{a:g}, {b:g}]")
        return a, b

    def finish(self):
        """Reject keys that were never read."""
        unknown = [k for k in self.data if k not in self.seen]
        if unknown:
            raise SceneError(f"{self.key(unknown[0])}: unknown key")


def _float(value):
    """float(value), infinite for an integer too large for a float (TOML integers are unbounded)."""
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf


def _check_range(key, value, lo, hi):
    if lo is not None and value < lo:
        raise SceneError(f"{key}: must be >= {lo:g}, got {_number(value)}")
    if hi is not None and value > hi:
        raise SceneError(f"{key}: must be <= {hi:g}, got {_number(value)}")


# ------------------------------------------------------------------ shared scene values

GRID_RANGE = (1e-6, 1e6)       # dx, c0, c: spacings and speeds, so dz and every length is normal


DIST_KINDS = ("fixed", "uniform", "bimodal", "discrete", "beta")   # of p and q+
TABLE_NODES = 16384          # quantile nodes of a beta or truncated-gaussian draw (rng.QUANTILE_LINEAR)
PROB_RTOL = 1e-9             # probabilities must sum to 1 within this
MAX_VALUES = 256             # entries of a discrete table
_TWO32 = 4294967296.0


@dataclass(frozen=True)
class Dist:
    """A scalar distribution: 'fixed' (a = b = value), 'uniform' on [a, b], 'exponential'
    with mean a, or one drawn through a quantile table (docs/physics.md section 9.5):
    'discrete' / 'bimodal' (`values` with probabilities `weights`), 'beta' (shape
    `values` = (alpha, beta) on [a, b]) and 'gaussian' (`values` = (sigma,), truncated to
    [a, b] = [-vmax, vmax]). For the tabled kinds [a, b] is the support, and `mean`,
    `variance` and `moment` are those of the distribution the kernels actually sample (the
    table's), not the nominal one (`nominal_mean`, `nominal_variance`)."""

    kind: str
    a: float
    b: float = 0.0
    values: tuple = ()
    weights: tuple = ()

    @property
    def tabled(self):
        return self.kind in ("discrete", "bimodal", "beta", "gaussian")

    @property
    def random(self):
        if self.tabled:
            return self.variance > 0.0
        return self.kind == "exponential" or (self.kind == "uniform" and self.b > self.a)

    @property
    def mean(self):
        if self.tabled:
            return self.moment(1)
        return self.a if self.kind in ("fixed", "exponential") else 0.5 * (self.a + self.b)

    @property
    def variance(self):
        if self.tabled:
            m = self.moment(1)
            return max(self.moment(2) - m * m, 0.0) if self.kind in ("beta", "gaussian") else \
                float(np.dot(self._probs, (np.asarray(self.values) - m) ** 2))
        if self.kind == "uniform":
            return (self.b - self.a) ** 2 / 12.0
        return self.a**2 if self.kind == "exponential" else 0.0

    @functools.cached_property
    def table(self):
        """(kind, cut, val) of rng.quantile: QUANTILE_STEP for discrete/bimodal (cuts at
        round(cumulative probability * 2^32)), QUANTILE_LINEAR on TABLE_NODES + 1 nodes of
        the exact quantile for beta/gaussian; (QUANTILE_NONE, [], []) otherwise."""
        from . import rng

        empty = np.zeros(0)
        if self.kind in ("discrete", "bimodal"):
            cum = np.cumsum(self.weights)[:-1] / math.fsum(self.weights)
            return rng.QUANTILE_STEP, np.round(cum * _TWO32), np.asarray(self.values, dtype=np.float64)
        if self.kind in ("beta", "gaussian"):
            return rng.QUANTILE_LINEAR, empty, _quantile_nodes(self, np.arange(TABLE_NODES + 1) / TABLE_NODES)
        return rng.QUANTILE_NONE, empty, empty

    @property
    def _probs(self):
        """The sampled probabilities of a discrete table: (c_{k+1} - c_k) 2^-32."""
        cut = self.table[1]
        return np.diff(np.concatenate([[0.0], cut, [_TWO32]])) / _TWO32

    def moment(self, k):
        """<v^k> of the sampled distribution (tabled kinds): exact for a discrete table; for
        a linear one each interval j holds 2^32 / N equally spaced points s = (i + 1/2)/M of
        v_j + s (v_{j+1} - v_j), summed in closed form."""
        if self.kind in ("discrete", "bimodal"):
            return float(np.dot(self._probs, np.asarray(self.values, dtype=np.float64) ** k))
        v = self.table[2]
        lo, d = v[:-1], np.diff(v)
        M = _TWO32 / TABLE_NODES
        s = [1.0, 0.5, 1.0 / 3.0 - 1.0 / (12.0 * M * M), 0.25 - 1.0 / (8.0 * M * M),
             0.2 - 1.0 / (6.0 * M * M) + 7.0 / (240.0 * M**4)]       # <s^i>, i = 0..4
        return float(np.mean(sum(math.comb(k, i) * lo ** (k - i) * d**i * s[i] for i in range(k + 1))))

    def inverse_moment(self):
        """<(1 + v)^-1> of the sampled distribution (tabled kinds, support above -1): exact
        for a discrete table; for a linear one the integral over each interval (the 2^32 / N
        points of an interval replaced by their continuum, a relative error ~ (N / 2^32)^2)."""
        if self.kind in ("discrete", "bimodal"):
            return float(np.dot(self._probs, 1.0 / (1.0 + np.asarray(self.values, dtype=np.float64))))
        v = 1.0 + self.table[2]
        d = np.diff(v)
        flat = np.abs(d) < 1e-300
        safe = np.where(flat, 1.0, d)
        return float(np.mean(np.where(flat, 1.0 / v[:-1], np.log1p(safe / v[:-1]) / safe)))

    @property
    def nominal_mean(self):
        if self.kind == "beta":
            al, be = self.values
            return self.a + (self.b - self.a) * al / (al + be)
        if self.kind == "gaussian":
            return 0.0
        if self.kind in ("discrete", "bimodal"):
            return math.fsum(w * v for v, w in zip(self.values, self.weights)) / math.fsum(self.weights)
        return self.mean

    @property
    def nominal_variance(self):
        if self.kind == "beta":
            al, be = self.values
            return (self.b - self.a) ** 2 * al * be / ((al + be) ** 2 * (al + be + 1.0))
        if self.kind == "gaussian":
            from scipy.special import erf

            sig, c = self.values[0], self.b / self.values[0]
            return sig * sig * (1.0 - 2.0 * c * math.exp(-0.5 * c * c) / math.sqrt(2 * math.pi) / erf(c / math.sqrt(2)))
        if self.kind in ("discrete", "bimodal"):
            m = self.nominal_mean
            return math.fsum(w * (v - m) ** 2 for v, w in zip(self.values, self.weights)) / math.fsum(self.weights)
        return self.variance

    def cdf_error(self):
        """max |F_sampled - F| of a linear table, evaluated at 8 points per interval (the
        sampled CDF equals F at the nodes, both are monotone, so it is below 1/TABLE_NODES
        in any case); 2^-33 per cumulative probability for a discrete table."""
        if self.kind in ("discrete", "bimodal"):
            return 2.0**-33
        if self.kind not in ("beta", "gaussian"):
            return 0.0
        v = self.table[2]
        s = (np.arange(1, 8) / 8.0)[None, :]
        u = (np.arange(TABLE_NODES)[:, None] + s) / TABLE_NODES
        x = v[:-1, None] + s * np.diff(v)[:, None]
        return float(np.max(np.abs(_cdf(self, x) - u)))

    @property
    def label(self):
        """The distribution as a check row or a summary names it."""
        if self.kind == "fixed":
            return f"{self.a:g}"
        if self.kind == "uniform":
            return f"U[{self.a:g}, {self.b:g}]"
        if self.kind == "exponential":
            return f"Exp(mean {self.a:g})"
        if self.kind == "beta":
            return f"Beta({self.values[0]:g}, {self.values[1]:g}) on [{self.a:g}, {self.b:g}]"
        if self.kind == "gaussian":
            return f"N(0, {self.values[0]:g}^2) on |v| < {self.b:g}"
        return "{" + ", ".join(f"{v:g}: {w:g}" for v, w in zip(self.values, self.weights)) + "}"


def _quantile_nodes(d, u):
    """The exact quantile of a beta or truncated gaussian at u in [0, 1]."""
    from scipy.special import betaincinv, ndtr, ndtri

    u = np.asarray(u, dtype=np.float64)
    if d.kind == "beta":
        return d.a + (d.b - d.a) * betaincinv(d.values[0], d.values[1], u)
    sig = d.values[0]
    tail = ndtr(-d.b / sig)                                  # mass below -vmax
    lower = np.minimum(u, 1.0 - u)                           # by symmetry, from the nearer tail
    q = sig * ndtri(tail + lower * (1.0 - 2.0 * tail))
    out = np.where(u <= 0.5, q, -q)
    out[u == 0.0], out[u == 1.0] = -d.b, d.b
    return out


def _cdf(d, x):
    from scipy.special import betainc, ndtr

    if d.kind == "beta":
        return betainc(d.values[0], d.values[1], np.clip((x - d.a) / (d.b - d.a), 0.0, 1.0))
    sig = d.values[0]
    tail = ndtr(-d.b / sig)
    return (ndtr(x / sig) - tail) / (1.0 - 2.0 * tail)


def _table_values(t, lo, hi, names):
    """values and weights of a discrete/bimodal table (weights under names[1])."""
    values = t.number_list("values", lo=lo, hi=hi)
    n = len(values)
    if names[0] == "bimodal" and n != 2:
        raise SceneError(f"{t.key('values')}: a bimodal distribution takes two values, got {n}")
    if n > MAX_VALUES:
        raise SceneError(f"{t.key('values')}: at most {MAX_VALUES} values, got {n}")
    if len(set(values)) != n:
        raise SceneError(f"{t.key('values')}: values must be distinct, got {values}")
    wkey = names[1]
    default = [1.0 / n] * n if names[0] == "bimodal" else _MISSING
    weights = t.number_list(wkey, default, lo=0.0)
    if len(weights) != n:
        raise SceneError(f"{t.key(wkey)}: expected {n} entries, one per value, got {len(weights)}")
    if min(weights) <= 2.0**-32:
        raise SceneError(f"{t.key(wkey)}: every probability must be > 2^-32 (the draws' resolution), "
                         f"got {min(weights):g}")
    total = math.fsum(weights)
    if abs(total - 1.0) > PROB_RTOL:
        raise SceneError(f"{t.key(wkey)}: must sum to 1 (within {PROB_RTOL:g}), got {total:.12g}")
    order = np.argsort(values)
    return tuple(float(values[i]) for i in order), tuple(float(weights[i]) for i in order)


def dist(t, lo, hi, kinds=("fixed", "uniform")):
    """A distribution table {dist = 'uniform', lo, hi} | {dist = 'fixed', value} |
    {dist = 'exponential', mean} | {dist = 'bimodal', values = [v0, v1], weights = [w0, w1]
    (default equal)} | {dist = 'discrete', values, probabilities} | {dist = 'beta', a, b, lo,
    hi}, with support inside [lo, hi] (kinds: those the caller allows)."""
    kind = t.string("dist", choices=kinds)
    if kind == "fixed":
        v = t.number("value", lo=lo, hi=hi)
        d = Dist("fixed", v, v)
    elif kind in ("uniform", "beta"):
        a = t.number("lo", lo=lo, hi=hi)
        b = t.number("hi", lo=lo, hi=hi)
        if b < a or (kind == "beta" and b == a):
            raise SceneError(f"{t.key('hi')}: must be {'>' if kind == 'beta' else '>='} {t.key('lo')} ({a:g}), "
                             f"got {b:g}")
        shape = ()
        if kind == "beta":
            shape = (t.number("a", lo=1e-3, hi=1e3), t.number("b", lo=1e-3, hi=1e3))
        d = Dist(kind, a, b, shape)
    elif kind in ("bimodal", "discrete"):
        values, weights = _table_values(t, lo, hi, (kind, "weights" if kind == "bimodal" else "probabilities"))
        d = Dist(kind, values[0], values[-1], values, weights)
    else:
        d = Dist("exponential", t.number("mean", lo=0.0, lo_open=True, hi=hi))
    t.finish()
    return d


NOISE_KINDS = ("uniform", "gaussian", "bimodal", "discrete")   # of the wave equation's v
NOISE_MEAN_TOL = 1e-9        # |<v>| of a tabled wave noise


def noise(n, kinds=("uniform",)):
    """The noise table {dist = "uniform" (default), amplitude = eps | dist = "gaussian", sigma,
    margin | dist = "bimodal" / "discrete", values, weights / probabilities; ell = sites,
    tau = layers | "frozen"}: (eps, v, ell, tau) with eps the largest |v| (the uniform
    half-width), v None for the uniform noise and the tabled Dist otherwise (mean 0 within
    NOISE_MEAN_TOL), tau = 0 for frozen noise. kinds: those the model allows."""
    kind = n.string("dist", "uniform", choices=kinds)
    v = None
    if kind == "uniform":
        eps = n.number("amplitude", 0.0, lo=0.0)
        if eps >= 1.0:
            raise SceneError(f"{n.key('amplitude')}: must be < 1 so that 1 + v > 0 everywhere "
                             f"(the equation loses hyperbolicity where 1 + v <= 0), got {eps:g}")
    elif kind == "gaussian":
        sigma = n.number("sigma", lo=0.0, lo_open=True, hi=1e3)
        margin = n.number("margin", lo=0.0, lo_open=True, hi=1.0)
        if margin >= 1.0:
            raise SceneError(f"{n.key('margin')}: must be < 1 (v is truncated to |v| < 1 - margin), got {margin:g}")
        eps = 1.0 - margin
        v = Dist("gaussian", -eps, eps, (sigma,))
    else:
        values, weights = _table_values(n, -1.0, 1.0, (kind, "weights" if kind == "bimodal" else "probabilities"))
        if values[0] <= -1.0:
            raise SceneError(f"{n.key('values')}: must be > -1 so that 1 + v > 0 everywhere "
                             f"(the equation loses hyperbolicity where 1 + v <= 0), got {values[0]:g}")
        eps = max(-values[0], values[-1])
        v = Dist(kind, values[0], values[-1], values, weights)
        if abs(v.nominal_mean) > NOISE_MEAN_TOL or abs(v.mean) > NOISE_MEAN_TOL:
            raise SceneError(f"{n.key('values')}: the noise must have <v> = 0 (within {NOISE_MEAN_TOL:g}; a mean "
                             f"of v rescales c0^2, put it into c0), got <v> = {v.nominal_mean:.6g}")
    ell = n.integer("ell", 1, lo=1)
    tau_raw = n.raw("tau", 1)
    if tau_raw == "frozen":
        tau = 0
    elif isinstance(tau_raw, int) and not isinstance(tau_raw, bool) and tau_raw >= 1:
        tau = tau_raw
    else:
        raise SceneError(f"{n.key('tau')}: expected a positive integer (layers) or \"frozen\", "
                         f"got {shorten(repr(tau_raw))}")
    n.finish()
    return eps, v, ell, tau
