"""Typed access to a parsed TOML table, with errors that name the key.

Every getter takes the table, the key and the dotted path of the table, and raises
`SceneError("path.key: ...")`. `Table` remembers which keys were read so that
`finish()` can reject the unknown ones. The value types and sub-table readers that the
scene and the models' own [model] parsers share (distributions, the noise table, the
range of grid spacings) are here too.
"""
import math
import re
from dataclasses import dataclass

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


@dataclass(frozen=True)
class Dist:
    """A scalar distribution: 'fixed' (a = b = value), 'uniform' on [a, b], or
    'exponential' with mean a."""

    kind: str
    a: float
    b: float = 0.0

    @property
    def random(self):
        return self.kind == "exponential" or (self.kind == "uniform" and self.b > self.a)

    @property
    def mean(self):
        return self.a if self.kind in ("fixed", "exponential") else 0.5 * (self.a + self.b)

    @property
    def variance(self):
        if self.kind == "uniform":
            return (self.b - self.a) ** 2 / 12.0
        return self.a**2 if self.kind == "exponential" else 0.0


def dist(t, lo, hi, kinds=("fixed", "uniform")):
    """A distribution table {dist = 'uniform', lo, hi} | {dist = 'fixed', value} |
    {dist = 'exponential', mean}, with support inside [lo, hi]."""
    kind = t.string("dist", choices=kinds)
    if kind == "fixed":
        v = t.number("value", lo=lo, hi=hi)
        d = Dist("fixed", v, v)
    elif kind == "uniform":
        a = t.number("lo", lo=lo, hi=hi)
        b = t.number("hi", lo=lo, hi=hi)
        if b < a:
            raise SceneError(f"{t.key('hi')}: must be >= {t.key('lo')} ({a:g}), got {b:g}")
        d = Dist("uniform", a, b)
    else:
        d = Dist("exponential", t.number("mean", lo=0.0, lo_open=True, hi=hi))
    t.finish()
    return d


def noise(n):
    """The noise table {amplitude = eps, ell = sites, tau = layers | "frozen"}: (eps, ell, tau),
    tau = 0 for frozen noise."""
    eps = n.number("amplitude", 0.0, lo=0.0)
    if eps >= 1.0:
        raise SceneError(f"{n.key('amplitude')}: must be < 1 so that 1 + v > 0 everywhere "
                         f"(the equation loses hyperbolicity where 1 + v <= 0), got {eps:g}")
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
    return eps, ell, tau
