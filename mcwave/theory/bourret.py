"""The general second-order (Bourret) formulas by quadrature: spatial spectra, time
correlations, and c_R and Gamma for any of their products (see mcwave.theory)."""
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy import integrate

from ._util import _QUAD, _check_vbar2, _out

# ---- spectra and time correlations


@dataclass(frozen=True)
class _Form:
    """An even function of q, for q > 0. `density(q)` is it everywhere; for q >= q_split it is
    also sum f(q) trig(w q) over `terms` (f, 'cos' or 'sin', w), each f smooth and not
    oscillating, so that quad's Fourier weights can do the oscillatory tails. `scale` is the
    smallest q on which it varies (1/(c0 tau) for a kernel), where quadrature starts cutting."""
    density: Callable
    terms: tuple
    q_split: float
    scale: float = 0.0


@dataclass(frozen=True)
class Spectrum:
    """Spatial noise spectrum Shat(q) (sites), zero for |q| > qmax; int dq/2pi Shat = vbar2."""
    name: str
    vbar2: float
    ell: float
    qmax: float
    form: _Form

    def __call__(self, q):
        """Shat at wavenumbers q (radians per site)."""
        q = np.abs(np.asarray(q, dtype=float))
        return _out(self.form.density(q) * (q <= self.qmax))


def spectrum_bandlimited(vbar2, ell):
    """Flat spectrum vbar2*ell for |q| < pi/ell (correlation vbar2 sinc(pi x/ell))."""
    h = float(_check_vbar2(vbar2)) * ell
    flat = lambda q: h + 0.0 * q  # noqa: E731  (keeps array shape)
    return Spectrum("bandlimited", float(vbar2), float(ell), math.pi / ell,
                    _Form(flat, ((flat, "cos", 0.0),), 0.0))


def spectrum_cells(vbar2, ell):
    """vbar2*ell*sinc^2(q ell/2): noise constant on cells of ell sites with a random offset,
    i.e. triangular correlation vbar2 (1 - |x|/ell)+, in the continuum (all q)."""
    v = float(_check_vbar2(vbar2))
    dens = lambda q: v * ell * np.sinc(q * ell / (2 * math.pi)) ** 2  # noqa: E731
    tail = lambda q: 2.0 * v / (ell * q * q)  # noqa: E731  sinc^2 = 2(1 - cos q ell)/(q ell)^2
    neg = lambda q: -tail(q)  # noqa: E731
    terms = ((tail, "cos", 0.0), (neg, "cos", float(ell)))
    return Spectrum("cells", v, float(ell), math.inf, _Form(dens, terms, math.pi / ell))


def spectrum_lattice_cells(vbar2, ell):
    """The same cells on the integer grid: Fejer kernel vbar2 sin^2(q ell/2)/(ell sin^2(q/2)),
    |q| < pi; the discrete-time Fourier transform of vbar2 (1 - |d|/ell)+. ell = 1 is flat."""
    v = float(_check_vbar2(vbar2))
    dens = lambda q: v * ell * (np.sinc(q * ell / (2 * math.pi)) / np.sinc(q / (2 * math.pi)))**2  # noqa: E731
    tail = lambda q: v / (2.0 * ell * np.sin(q / 2) ** 2)  # noqa: E731
    neg = lambda q: -tail(q)  # noqa: E731
    terms = ((tail, "cos", 0.0), (neg, "cos", float(ell)))
    return Spectrum("lattice_cells", v, float(ell), math.pi, _Form(dens, terms, math.pi / ell))


@dataclass(frozen=True)
class TimeCorrelation:
    """Time correlation g(t) of the noise, g(0) = 1; kind 'frozen', 'block', 'exponential', 'white'."""
    kind: str
    tau: float

    def g(self, t):
        """g at lags t (layers)."""
        t = np.abs(np.asarray(t, dtype=float))
        if self.kind == "frozen":
            return _out(np.ones_like(t))
        if self.kind == "white":
            return _out((t == 0).astype(float))
        if self.kind == "block":
            return _out(np.clip(1.0 - t / self.tau, 0.0, None))
        return _out(np.exp(-t / self.tau))


def _check_tau(tau):
    if not tau >= 0:
        raise ValueError(f"tau must be >= 0 (layers), got {tau!r}")


def time_frozen():
    """g = 1: v = v(x)."""
    return TimeCorrelation("frozen", math.inf)


def time_white():
    """tau -> 0: redrawn every instant."""
    return TimeCorrelation("white", 0.0)


def time_block(tau):
    """(1 - |t|/tau)+: redrawn every tau layers with a random phase; tau = inf frozen, 0 white."""
    _check_tau(tau)
    if math.isinf(tau) or tau == 0:
        return time_frozen() if tau else time_white()
    return TimeCorrelation("block", float(tau))


def time_exponential(tau):
    """exp(-|t|/tau); tau = inf frozen, 0 white."""
    _check_tau(tau)
    if math.isinf(tau) or tau == 0:
        return time_frozen() if tau else time_white()
    return TimeCorrelation("exponential", float(tau))


def _speed_form(tc, c0):
    """K(q) = c0 q int_0^inf g sin(c0 q t) dt, done analytically; x = c0 tau q."""
    one = lambda q: 1.0 + 0.0 * q  # noqa: E731
    if tc.kind == "frozen":  # Abel limit of the exponential: K = 1 for q != 0
        return _Form(one, ((one, "cos", 0.0),), 0.0)
    a = c0 * tc.tau
    if tc.kind == "exponential":
        f = lambda q: (a * q) ** 2 / (1.0 + (a * q) ** 2)  # noqa: E731
        return _Form(f, ((f, "cos", 0.0),), 0.0, 1.0 / a)
    dens = lambda q: 1.0 - np.sinc(a * q / math.pi)  # noqa: E731  1 - sin x / x
    terms = ((one, "cos", 0.0), (lambda q: -1.0 / (a * q), "sin", a))
    return _Form(dens, terms, math.pi / a, 1.0 / a)


def _gamma_form(tc, c0):
    """M(q) = c0^2 q int_0^inf t g sin(c0 q t) dt for block and exponential g; x = c0 tau q."""
    a = c0 * tc.tau
    if tc.kind == "exponential":
        f = lambda q: 2.0 * a * (a * q) ** 2 / (1.0 + (a * q) ** 2) ** 2  # noqa: E731
        return _Form(f, ((f, "cos", 0.0),), 0.0, 1.0 / a)
    # block: a [2 (1 - cos x)/x^2 - sin x / x], with 1 - cos x = 2 sin^2(x/2) near x = 0
    dens = lambda q: a * (np.sinc(a * q / (2 * math.pi)) ** 2 - np.sinc(a * q / math.pi))  # noqa: E731
    terms = ((lambda q: 2.0 / (a * q * q), "cos", 0.0), (lambda q: -2.0 / (a * q * q), "cos", a),
             (lambda q: -1.0 / q, "sin", a))
    return _Form(dens, terms, math.pi / a, 1.0 / a)


def bourret_speed_kernel(time_corr, c0, q):
    """K(q) = c0 q int_0^inf g(t) sin(c0 q t) dt (dimensionless), the t-integral of the c_R formula."""
    if time_corr.kind == "white":
        return _out(np.zeros_like(np.asarray(q, dtype=float)))
    return _out(_speed_form(time_corr, c0).density(np.abs(np.asarray(q, dtype=float))))


def bourret_gamma_kernel(time_corr, c0, q):
    """M(q) = c0^2 q int_0^inf t g(t) sin(c0 q t) dt (cells), block and exponential g only."""
    if time_corr.kind not in ("block", "exponential"):
        raise ValueError("M(q) is a distribution (frozen) or zero (white); use gamma_bourret")
    return _out(_gamma_form(time_corr, c0).density(np.abs(np.asarray(q, dtype=float))))


# ---- q-quadrature


def _trig_product(t1, t2):
    """f1 trig1(w1 q) * f2 trig2(w2 q) as a sum of single-trig terms (w >= 0)."""
    (f1, k1, w1), (f2, k2, w2) = t1, t2
    f = lambda q: f1(q) * f2(q)  # noqa: E731
    if k1 == k2:  # cos cos = [cos(w1-w2) + cos(w1+w2)]/2, sin sin = [cos(w1-w2) - cos(w1+w2)]/2
        parts = [(0.5, "cos", w1 - w2), (0.5 if k1 == "cos" else -0.5, "cos", w1 + w2)]
    else:  # sin(ws) cos(wc) = [sin(ws+wc) + sin(ws-wc)]/2
        ws, wc = (w1, w2) if k1 == "sin" else (w2, w1)
        parts = [(0.5, "sin", ws + wc), (0.5, "sin", ws - wc)]
    merged = {}
    for c, k, w in parts:
        if k == "sin" and w < 0:  # sin is odd in w, cos even
            c = -c
        if not (k == "sin" and w == 0):
            merged[(k, abs(w))] = merged.get((k, abs(w)), 0.0) + c
    return [((lambda q, c=c: c * f(q)), k, w) for (k, w), c in merged.items() if c != 0]


_Q_FAR = 32 * math.pi  # beyond it every f is smooth over a QAWF cycle (~2 pi) and tiny


def _cuts(lo, hi, scale):
    """[lo, hi] cut at scale * 4^k (up to 1e6 scale), so that quad resolves a kernel's
    feature at q ~ scale even when the interval is decades longer."""
    pts = [lo] + [scale * 4.0**k for k in range(11) if lo < scale * 4.0**k < min(hi, _Q_FAR)] + [hi]
    return list(zip(pts[:-1], pts[1:])) if scale > 0 else [(lo, hi)]


def _quad_term(term, lo, hi, scale=0.0):
    """int_lo^hi f(q) trig(w q) dq, with quad's Fourier weights where w > 0."""
    if scale > 0:
        return sum(_quad_term(term, a, b) for a, b in _cuts(lo, hi, scale))
    f, kind, w = term
    if math.isinf(hi):
        mid = max(lo, _Q_FAR)
        return (_quad_term(term, lo, mid) if mid > lo else 0.0) + _quad_tail(term, mid)
    if w == 0:
        return integrate.quad(f, lo, hi, **_QUAD)[0]
    return integrate.quad(f, lo, hi, weight=kind, wvar=w, **_QUAD)[0]


def _quad_tail(term, lo):
    """int_lo^inf f(q) trig(w q) dq for f decaying like 1/q^2 or faster: QAWF with a weight,
    else u = lo/q onto [0, 1] (QAGI's own map loses all precision when lo is large)."""
    f, kind, w = term
    if w == 0:
        return integrate.quad(lambda u: f(lo / u) * lo / (u * u), 0.0, 1.0, **_QUAD)[0]
    return integrate.quad(f, lo, math.inf, weight=kind, wvar=w, epsabs=_QUAD["epsabs"], limlst=200)[0]


def _spectral_integral(spectrum, kernel):
    """int dq/(2 pi) Shat(q) kernel(q) over the whole line, for even integrands.

    Below both forms' q_split the product of densities is smooth (less than half an
    oscillation); above, the split-off terms are multiplied out and done with weights."""
    qs, qk = min(spectrum.form.q_split, spectrum.qmax), min(kernel.q_split, spectrum.qmax)
    lo, hi = sorted((qs, qk))
    prod = lambda q: spectrum.form.density(q) * kernel.density(q)  # noqa: E731
    total = _quad_term((prod, "cos", 0.0), 0.0, lo, kernel.scale) if lo > 0 else 0.0
    for a, b in ((lo, hi), (hi, spectrum.qmax)):
        if b > a:
            s_terms = spectrum.form.terms if a >= qs else ((spectrum.form.density, "cos", 0.0),)
            k_terms = kernel.terms if a >= qk else ((kernel.density, "cos", 0.0),)
            terms = [t for s in s_terms for k in k_terms for t in _trig_product(s, k)]
            total += sum(_quad_term(t, a, b, kernel.scale) for t in terms)
    return total / math.pi


# ---- ray speed and broadening, general


def _is_white(tc, c0):
    """No correlation time in grid units: c0 tau = 0 (also a ray that does not move)."""
    return tc.kind == "white" or (tc.kind != "frozen" and c0 * tc.tau == 0)


def cR_bourret(c0, spectrum, time_corr):
    """c_R/c0 (dimensionless), second order, by quadrature over q of the general formula
    c_R^2/c0^2 = 1 - c0 int dq/2pi q int_0^inf dt Shat(q) g(t) sin(c0 q t).

    The t-integral is analytic (K(q) above); c0 in cells per layer, tau in layers. Absolute
    accuracy ~1e-12 in c_R^2/c0^2 (checked against every closed form here)."""
    if _is_white(time_corr, c0):
        return 1.0
    c2 = 1.0 - _spectral_integral(spectrum, _speed_form(time_corr, c0))
    if c2 <= 0:
        raise ValueError("second-order c_R^2 <= 0: the noise is far too strong for this theory")
    return math.sqrt(c2)


def gamma_bourret(c0, spectrum, time_corr):
    """Peak broadening Gamma (cells^2 per layer), second order, by quadrature over q.

    Derived: with S ~ e^{i(kx - wt)}, the Bourret dispersion relation is w^2 = c0^2 k^2
    [1 - c0 J], J = int dq/2pi int_0^inf ds Dhat(q,s) (k+q) sin(c0 (k+q) s) e^{i w s}. On
    shell (w = c0 k), Im J = k c0 int dq/2pi q int ds s Dhat sin(c0 q s) + O(k^2), so
    Im w = -Gamma k^2 with Gamma = (c0/2) int dq/2pi Shat M. Frozen: M -> pi delta(q) and
    Gamma = c0 Shat(0)/4 (half forward, half back-scattering poles); white: 0.
    Absolute accuracy ~1e-13 c0 in Gamma, so nearly white noise gets few correct digits."""
    if _is_white(time_corr, c0):
        return 0.0
    if time_corr.kind == "frozen":
        return 0.25 * c0 * float(spectrum(0.0))
    return 0.5 * c0 * _spectral_integral(spectrum, _gamma_form(time_corr, c0))
