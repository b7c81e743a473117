"""Theory the Monte Carlo runs are compared with: exact results and perturbation theory.

Pure functions of numpy and scipy. Section numbers refer to PHYSICS.md, E-numbers to its
table of exact results. Grid units throughout: x in sites (cells), depth in layers, so a
speed that mixes the two, like c0, is in cells per layer; ratios c_R/c0 are dimensionless.

Noise model of the wave equation (PHYSICS.md 1.3, 3): v(x, t) with <v^2> = vbar2 and
Dhat(q, t) = Shat(q) g(t), where Shat is a spatial spectrum normalised so that
int dq/(2 pi) Shat = vbar2 and g(0) = 1 a time correlation. Second-order (Bourret) theory:

    c_R^2 / c0^2 = 1 - int dq/(2 pi) Shat(q) K(q),   K(q) = c0 q int_0^inf g(t) sin(c0 q t) dt
    Gamma        = (c0 / 2) int dq/(2 pi) Shat(q) M(q),   M(q) = c0^2 q int_0^inf t g(t) sin(c0 q t) dt

Gamma is the diffusive broadening of each ray peak, variance 2 Gamma H after depth H. It
comes from the O(k^2) imaginary part of the Bourret dispersion relation taken on shell
(omega = c0 k); see the derivation note in `gamma_bourret`.
"""
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy import integrate, special

_QUAD = dict(epsabs=1e-13, epsrel=1e-12, limit=400)


def _out(x):
    """A 0-d result as a Python float, anything else as an ndarray."""
    x = np.asarray(x, dtype=float)
    return float(x) if x.ndim == 0 else x


def _check_vbar2(vbar2):
    v = np.asarray(vbar2, dtype=float)
    if np.any(v < 0) or np.any(v > 1):
        raise ValueError(f"vbar2 must lie in [0, 1], got {vbar2!r}")
    return v


# ---- noise


def vbar2_uniform(eps):
    """<v^2> (dimensionless) of v ~ U[-eps, eps]: eps^2 / 3."""
    return _out(np.asarray(eps, dtype=float) ** 2 / 3.0)


def mean_inverse_uniform(eps):
    """<(1+v)^-1> (dimensionless) of v ~ U[-eps, eps], 0 <= eps <= 1.

    Equals ln((1+eps)/(1-eps)) / (2 eps) = atanh(eps)/eps; 1 at eps = 0, inf at eps = 1."""
    e = np.asarray(eps, dtype=float)
    if np.any(e < 0) or np.any(e > 1):
        raise ValueError(f"eps must lie in [0, 1], got {eps!r}")
    safe = np.where(e > 0, e, 1.0)
    with np.errstate(divide="ignore"):  # atanh(1) = inf is the right limit
        return _out(np.where(e > 0, np.arctanh(safe) / safe, 1.0))


# ---- ray speed, closed forms


def a_parameter(c0, ell, tau):
    """A = pi c0 tau / ell (dimensionless); c0 in cells/layer, tau in layers, ell in sites.

    A is pi times the number of cells a ray crosses while the noise stays put."""
    return _out(math.pi * np.asarray(c0, float) * np.asarray(tau, float) / np.asarray(ell, float))


def si_ratio(A):
    """Si(A)/A (dimensionless): 1 at A = 0, ~ pi/(2A) for large A, 0 at A = inf."""
    A = np.asarray(A, dtype=float)
    safe = np.where(A > 0, A, 1.0)
    return _out(np.where(A > 0, special.sici(safe)[0] / safe, 1.0))


def arctan_ratio(A):
    """arctan(A)/A (dimensionless): 1 at A = 0, ~ pi/(2A) for large A, 0 at A = inf."""
    A = np.asarray(A, dtype=float)
    safe = np.where(A > 0, A, 1.0)
    return _out(np.where(A > 0, np.arctan(safe) / safe, 1.0))


def cR_frozen(vbar2):
    """c_R/c0 for frozen noise v(x), second order: sqrt(1 - vbar2), whatever the spectrum."""
    return _out(np.sqrt(1.0 - _check_vbar2(vbar2)))


def cR_homogenised(eps):
    """c_R/c0 for frozen v(x) ~ U[-eps, eps], exact long-wavelength homogenisation.

    c_R^2 = c0^2 / <(1+v)^-1>: with phi = (1+v) s the equation reads phi_tt/(1+v) = c0^2
    phi_xx, a string of density 1/(1+v), whose long waves see the mean density. Agrees with
    cR_frozen(eps^2/3) to O(eps^2), differs by -(2/45) eps^4; tends to 0 as eps -> 1."""
    return _out(1.0 / np.sqrt(mean_inverse_uniform(eps)))


def cR_block(vbar2, c0, ell, tau):
    """c_R/c0, second order, band-limited noise on cells of ell sites redrawn every tau layers.

    sqrt(1 - vbar2 [1 - Si(A)/A]), A = pi c0 tau / ell (tau = inf: frozen, tau = 0: white).
    This is the flat spectrum |q| < pi/ell, exact on the grid only for ell = 1 (i.i.d. sites).
    For cells of ell > 1 sites use cR_cells_block or cR_bourret(spectrum_lattice_cells): a
    leapfrog check at ell = 4, tau = 4 (B = 1/2) found twice the shift this formula gives."""
    A = a_parameter(c0, ell, tau)
    return _out(np.sqrt(1.0 - _check_vbar2(vbar2) * (1.0 - si_ratio(A))))


def cR_exponential(vbar2, c0, ell, tau):
    """c_R/c0, second order, band-limited spectrum, time correlation exp(-|t|/tau).

    sqrt(1 - vbar2 [1 - arctan(A)/A]), A = pi c0 tau / ell."""
    A = a_parameter(c0, ell, tau)
    return _out(np.sqrt(1.0 - _check_vbar2(vbar2) * (1.0 - arctan_ratio(A))))


def cR_cells_block(vbar2, c0, ell, tau):
    """c_R/c0, second order, noise constant on cells of ell sites (random offset: triangular
    correlation, sinc^2 spectrum) and block time correlation (1 - |t|/tau)+ (derived).

    With B = c0 tau / ell: sqrt(1 - vbar2 B/2) for B <= 1, sqrt(1 - vbar2 [1 - 1/(2B)]) for
    B >= 1. Same large-B limit as cR_block, but linear rather than quadratic in B at small B."""
    B = np.asarray(c0, float) * np.asarray(tau, float) / np.asarray(ell, float)
    safe = np.where(B > 1, B, 1.0)
    shift = np.where(B <= 1, 0.5 * B, 1.0 - 0.5 / safe)
    return _out(np.sqrt(1.0 - _check_vbar2(vbar2) * shift))


def cR_cells_exponential(vbar2, c0, ell, tau):
    """c_R/c0, second order, cells of ell sites (sinc^2 spectrum), time correlation
    exp(-|t|/tau) (derived): sqrt(1 - vbar2 B (1 - e^{-1/B})), B = c0 tau / ell."""
    B = np.asarray(c0, float) * np.asarray(tau, float) / np.asarray(ell, float)
    safe = np.where(np.isfinite(B) & (B > 0), B, 1.0)
    shift = np.where(np.isinf(B), 1.0, np.where(B > 0, -safe * np.expm1(-1.0 / safe), 0.0))
    return _out(np.sqrt(1.0 - _check_vbar2(vbar2) * shift))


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


# ---- peak broadening, closed forms


def broadening_F(A):
    """F(A) = (2/pi)[arctan A - A/(1+A^2)] (dimensionless): 0 at A = 0, -> 1 as A -> inf.

    Exact Gamma/(c0 vbar2 ell/4) for the band-limited spectrum with exponential time correlation."""
    A = np.asarray(A, dtype=float)
    safe = np.clip(np.where(np.isfinite(A), A, 0.0), 0.0, 1e150)  # F(1e150) = 1 in doubles
    core = np.arctan(safe) - safe / (1.0 + safe * safe)
    return _out(np.where(np.isinf(A), 1.0, 2.0 / math.pi * core))


def broadening_F_block(A):
    """(2/pi)[Si(A) - 2(1 - cos A)/A] (derived): Gamma/(c0 vbar2 ell/4) for the band-limited
    spectrum with block time correlation (1 - |t|/tau)+; ~ A^3/(18 pi) small, -> 1 large."""
    A = np.asarray(A, dtype=float)
    safe = np.where(np.isfinite(A) & (A > 0), A, 1.0)
    core = special.sici(safe)[0] - safe * np.sinc(safe / (2 * math.pi)) ** 2
    return _out(np.where(np.isinf(A), 1.0, np.where(A > 0, 2.0 / math.pi * core, 0.0)))


def gamma_broadening(vbar2, c0, ell, A):
    """Gamma = (c0 vbar2 ell / 4) F(A) (cells^2 per layer): band-limited, exponential in time."""
    return _out(0.25 * np.asarray(c0, float) * _check_vbar2(vbar2) * np.asarray(ell, float) * broadening_F(A))


def gamma_cells_exponential(vbar2, c0, ell, tau):
    """Gamma (cells^2 per layer) for the sinc^2 cell spectrum, exponential time correlation
    (derived): (c0 vbar2 ell/4) 2B^2 [1 - (1 + 1/B) e^{-1/B}], B = c0 tau / ell."""
    B = np.asarray(c0, float) * np.asarray(tau, float) / np.asarray(ell, float)
    safe = np.where(np.isfinite(B) & (B > 0), B, 1.0)
    F = 2 * safe**2 * (-np.expm1(-1 / safe) - np.exp(-1 / safe) / safe)
    F = np.where(np.isinf(B), 1.0, np.where(B > 0, F, 0.0))
    return _out(0.25 * np.asarray(c0, float) * _check_vbar2(vbar2) * np.asarray(ell, float) * F)


def gamma_cells_block(vbar2, c0, ell, tau):
    """Gamma (cells^2 per layer) for the sinc^2 cell spectrum, block time correlation
    (derived): (c0 vbar2 ell/4) F, F = B^2/3 for B <= 1, 1 - 2/(3B) for B >= 1, B = c0 tau/ell.

    In real space M is (1/2 - |x|/a) on |x| < a = c0 tau, so Gamma = c0 int_0^a C(x)(1/2 - x/a)."""
    B = np.asarray(c0, float) * np.asarray(tau, float) / np.asarray(ell, float)
    safe = np.where(B > 1, B, 1.0)
    F = np.where(B <= 1, B * B / 3.0, 1.0 - 2.0 / (3.0 * safe))
    return _out(0.25 * np.asarray(c0, float) * _check_vbar2(vbar2) * np.asarray(ell, float) * F)


def peak_variance_growth(gamma, H):
    """Growth of each ray peak's variance (cells^2) after depth H (layers): 2 Gamma H."""
    return _out(2.0 * np.asarray(gamma, float) * np.asarray(H, float))


# ---- correlation


def side_peak_position(cR, H):
    """Separation D (cells) of the correlation side peaks, +-2 c_R H; cR in cells per layer."""
    return _out(2.0 * np.asarray(cR, float) * np.asarray(H, float))


def correlation_no_disorder(D, s2, c0, H):
    """E11 on the infinite line: delta weights of C(D) at separations D (cells): s2/2 at
    D = 0 and s2/4 at D = +-2 c0 H (coinciding weights add, e.g. at H = 0); 0 elsewhere."""
    D = np.asarray(D, dtype=float)
    side = 2.0 * c0 * H
    w = 0.5 * np.isclose(D, 0.0) + 0.25 * np.isclose(D, side) + 0.25 * np.isclose(D, -side)
    return _out(s2 * w)


# ---- q-model


def qmodel_P(v):
    """E1: deep-pile density of v = w/<w> for uniform q: 4 v e^{-2v} for v >= 0, else 0."""
    v = np.asarray(v, dtype=float)
    return _out(np.where(v >= 0, 4.0 * v * np.exp(-2.0 * np.clip(v, 0, None)), 0.0))


def qmodel_mean(j, w_g):
    """E2: mean weight (units of w_g) at layer j from w(., 0) = 0: j w_g."""
    return _out(np.asarray(j, float) * np.asarray(w_g, float))


def qmodel_beta(q_M):
    """E3: tail exponent log 2 / log(2 q_M) for q+ ~ U[1-q_M, q_M]; inf at 1/2, 1 at 1."""
    q = np.asarray(q_M, dtype=float)
    if np.any(q < 0.5) or np.any(q > 1):
        raise ValueError(f"q_M must lie in [1/2, 1], got {q_M!r}")
    safe = np.where(q > 0.5, q, 1.0)
    return _out(np.where(q > 0.5, math.log(2.0) / np.log(2.0 * safe), np.inf))


def qmodel_response(n, i):
    """E4: averaged response after n layers at offsets i (cells), any i.i.d. q with <q+> = 1/2:
    C(n, (n+i)/2) / 2^n where |i| <= n and n + i is even, else 0. Variance n."""
    i = np.asarray(i)
    ok = (np.abs(i) <= n) & ((n + i) % 2 == 0)
    k = np.where(ok, (n + i) // 2, 0)
    logw = special.gammaln(n + 1) - special.gammaln(k + 1) - special.gammaln(n - k + 1) - n * math.log(2.0)
    return _out(np.where(ok, np.exp(logw), 0.0))


# ---- three-leg lattice


def threeleg_c0(p_mean, tan_psi):
    """E5/E6 ray slope sqrt(1 - p) tan(psi), in units where x = i tan(psi) and a layer is 1.

    In cells per layer (what the lattice response shows) it is sqrt(1 - p): the recursion
    only involves Fx / tan(psi), so tan(psi) is the aspect ratio of a cell."""
    return _out(np.sqrt(1.0 - np.asarray(p_mean, float)) * np.asarray(tan_psi, float))


def threeleg_second_moment(p, n):
    """E5: sum_i i^2 G(i, n) = (1 - p) n^2 (cells^2) for a unit point load, any tan(psi)."""
    return _out((1.0 - np.asarray(p, float)) * np.asarray(n, float) ** 2)


def threeleg_pure_response(p, n, L, tan_psi=1.0):
    """Ft (units of the load) at layer n of the pure lattice (fixed p), periodic width L,
    unit point load at site L//2 of layer 0, no gravity; seed eqs. (wemicro1, wemicro2)."""
    left = lambda a: np.roll(a, 1)  # noqa: E731  a[i-1] at site i
    right = lambda a: np.roll(a, -1)  # noqa: E731  a[i+1] at site i
    Ft, Fx = np.zeros(L), np.zeros(L)
    Ft[L // 2] = 1.0
    for _ in range(n):
        Fx_new = 0.5 * (left(Fx) + right(Fx)) + 0.5 * (1 - p) * tan_psi * (left(Ft) - right(Ft))
        Ft = p * Ft + 0.5 * (1 - p) * (left(Ft) + right(Ft)) + (left(Fx) - right(Fx)) / (2 * tan_psi)
        Fx = Fx_new
    return Ft


# ---- wave equation


def wave_noiseless_r1(n, L):
    """E8: exact leapfrog response at Courant number 1 after n layers (units of the load),
    periodic width L, load at L//2 with zero initial shear: 1/2 at L//2 +- n (mod L)."""
    s = np.zeros(L)
    np.add.at(s, [(L // 2 + n) % L, (L // 2 - n) % L], 0.5)
    return s


# ---- validity


def localisation_depth(vbar2, ell, c0=1.0):
    """Depth (layers) ~ ell / (c0 vbar2) beyond which frozen 1D disorder localises the
    coherent peaks (PHYSICS.md 5.5); an order of magnitude, not a sharp value."""
    return _out(np.asarray(ell, float) / (np.asarray(c0, float) * _check_vbar2(vbar2)))


def second_order_valid(eps, ell, depth, c0=1.0, vbar2_max=0.05, depth_fraction=1.0):
    """Whether second-order theory applies to v ~ U[-eps, eps] on cells of ell sites at depth.

    Thresholds: vbar2 = eps^2/3 <= vbar2_max (default 0.05, eps <= 0.39, where the fourth-order
    term of the frozen c_R, (2/45) eps^4 = 0.4 vbar2^2, is <= 1e-3), and depth <=
    depth_fraction * localisation_depth (default: below ell / (c0 vbar2))."""
    v = vbar2_uniform(eps)
    if eps >= 1:
        return False
    return bool(v <= vbar2_max and (v == 0 or depth <= depth_fraction * localisation_depth(v, ell, c0)))


def in_range_cfl(r, eps):
    """PHYSICS.md 5.1-5.2: hyperbolic (eps < 1) and stable leapfrog, r^2 (1 + eps) <= 1."""
    return bool(eps < 1 and r * r * (1 + eps) <= 1)


def in_range_wraparound(L, c0, H, width=0.0, n_widths=5.0):
    """PHYSICS.md 5.4: periodic width L (cells) holds both peaks: L > 2 c0 H + n_widths * width."""
    return bool(L > 2.0 * c0 * H + n_widths * width)


# ---- the leapfrog on the grid: exact second order and the Bourret mean response (derived)
#
# The engine integrates s[n+1] = 2 s[n] - s[n-1] + r^2 D2((1 + v[n]) s[n]) (first step
# s[1] = s[0] + r^2/2 D2 u[0]), with v constant on cells [c ell, (c+1) ell) and redrawn at
# the layers n = 0, tau, 2 tau, ... (the same layers in every realisation). The formulas of
# PHYSICS.md section 3 are for the continuum in space and time with stationary noise; the
# functions below are the same second-order theory done on the grid, in discrete time, with
# the engine's redraw layers. Space is made stationary by a random cell offset: the cell
# correlation is then vbar2 (1 - |d|/ell)+ on the integers (spectrum_lattice_cells).
#
# Derivation. First order: s1[n] = r^2 sum_{m<n} w_m Q_{n-m} * (v[m] s0[m]), where Q_t is
# the response at t layers of the homogeneous leapfrog to a kick D2 delta (Q_1 = D2 delta)
# and w_0 = 1/2 (the half first step), w_m = 1 otherwise. E10 with sum_j s0[m, j] = F:
#     1 - c^2(n)/c0^2 = -<sum_i v[n,i] s[n,i]>/F
#                     = -r^2 sum_{t=1}^{n} w_{n-t} g(n, n-t) sum_d C(d) Q_t(d) + O(v^4),
# g(n, m) = 1 when v[n] and v[m] are the same draw. For frozen noise the sum over t tends
# to vbar2 exactly (sum_t sin(w t)/sin w = 1/(r^2 lambda), Abel), whatever r and ell.
# Its continuum limit, r -> 0 and ell -> inf at fixed B = r tau / ell, is cR_cells_block.
# At r -> 0 alone it becomes the continuum-time theory on the lattice, whose waves obey
# omega = 2 c0 sin(q/2); cR_bourret(spectrum_lattice_cells) uses omega = c0 q instead,
# and is off by ~5% in the shift at ell = 4 (the check's reference rows show it).


def cells_correlation(vbar2, ell):
    """C(d) = vbar2 (1 - d/ell) for d = 0 .. ell-1 (v^2 units): cells of ell sites with a
    random offset, on the integers."""
    ell = int(ell)
    if ell < 1:
        raise ValueError(f"ell must be a positive integer (sites), got {ell!r}")
    return float(_check_vbar2(vbar2)) * (1.0 - np.arange(ell) / ell)


def leapfrog_kick_response(r, t_max, d_max):
    """Q[t, d], t = 0 .. t_max, d = 0 .. d_max (dimensionless): the noiseless leapfrog at
    Courant number r, from zero, kicked at layer 1 by D2 delta (Q[1, 0] = -2, Q[1, 1] = 1);
    Q[t] = 2 Q[t-1] - Q[t-2] + r^2 D2 Q[t-1]. Even in d; computed without wrap-around."""
    if not 0 < r <= 1:
        raise ValueError(f"Courant number must lie in (0, 1], got {r!r}")
    half = t_max + d_max + 2
    L = 2 * half + 1
    prev, cur = np.zeros(L), np.zeros(L)
    cur[half - 1: half + 2] = (1.0, -2.0, 1.0)
    out = np.zeros((t_max + 1, d_max + 1))
    if t_max >= 1:
        out[1] = cur[half: half + d_max + 1]
    r2 = r * r
    for t in range(2, t_max + 1):
        lap = np.zeros(L)
        lap[1:-1] = cur[:-2] - 2.0 * cur[1:-1] + cur[2:]
        prev, cur = cur, 2.0 * cur - prev + r2 * lap
        out[t] = cur[half: half + d_max + 1]
    return out


def _tau_layers(tau):
    """The engine's tau as an int: 0 frozen (also inf), >= 1 redraw every tau layers."""
    if tau is None or (isinstance(tau, float) and math.isinf(tau)):
        return 0
    t = int(tau)
    if t != tau or t < 0:
        raise ValueError(f"tau must be 0 / inf (frozen) or a positive integer (layers), got {tau!r}")
    return t


def _same_draw(n, m, tau):
    """Whether layers n and m (arrays) use the same noise draw."""
    return np.ones(np.broadcast(n, m).shape, bool) if tau == 0 else (np.asarray(n) // tau == np.asarray(m) // tau)


def _memory_weights(n, tau):
    """w_m g(n, m) for m = n-1 .. 0, i.e. for t = n - m = 1 .. n."""
    t = np.arange(1, n + 1)
    m = n - t
    return np.where(m == 0, 0.5, 1.0) * _same_draw(n, m, tau)


def e10_shift_lattice(vbar2, r, ell, tau, n_max):
    """1 - c^2(n)/c0^2 = -<sum_i v[n,i] s[n,i]>/F (dimensionless) for n = 0 .. n_max: the
    E10 ray-speed shift layer by layer, second order, exact on the grid (derived, see the
    block comment above). tau: 0 or inf frozen, else the engine's redraw period in layers
    (tau = 1 is white: 0 exactly, E9)."""
    tau = _tau_layers(tau)
    C = cells_correlation(vbar2, ell)
    Q = leapfrog_kick_response(r, n_max, len(C) - 1)
    wd = np.where(np.arange(len(C)) == 0, 1.0, 2.0) * C   # both signs of d
    q = Q @ wd                                             # sum_d C(d) Q_t(d), t = 0 .. n_max
    out = np.zeros(n_max + 1)
    for n in range(1, n_max + 1):
        out[n] = -r * r * np.dot(_memory_weights(n, tau), q[1:n + 1])
    return out


def e10_window(shift, n0, n1):
    """Mean of a per-layer quantity over layers n0+1 .. n1: what the E10 estimator from the
    first differences of M2 at layers n0 and n1 measures."""
    if not 0 <= n0 < n1 < len(shift):
        raise ValueError(f"window ({n0}, {n1}] outside 0 .. {len(shift) - 1}")
    return float(np.mean(np.asarray(shift)[n0 + 1:n1 + 1]))


def e10_shift_stationary(vbar2, r, ell, tau, t_max=4096):
    """Long-time layer-averaged 1 - c^2/c0^2 of the grid theory: r^2 sum_{t>=1} (1 - t/tau)
    sum_d C(d) (-Q_t(d)) for block noise, vbar2 for frozen, 0 for white (tau = 1)."""
    tau = _tau_layers(tau)
    if tau == 0:
        return float(_check_vbar2(vbar2))
    C = cells_correlation(vbar2, ell)
    Q = leapfrog_kick_response(r, tau, len(C) - 1)
    q = Q @ (np.where(np.arange(len(C)) == 0, 1.0, 2.0) * C)
    t = np.arange(1, tau)
    return float(-r * r * np.dot(1.0 - t / tau, q[1:tau]))


def bourret_mean_response(r, load, depths, vbar2=0.0, ell=1, tau=0, cells="random"):
    """<s>(i, n) of the engine's leapfrog on a periodic grid, second order resummed
    (Bourret / first-order smoothing), at the layers `depths`; shape (len(depths), L).

    load: s[0] on the L sites (zero initial shear). With vbar2 = 0 this is the noiseless
    scheme itself. Derived: per wavenumber k, with lambda = 4 sin^2(k/2),
        s_k[n+1] = 2 s_k[n] - s_k[n-1] - r^2 lambda (s_k[n] + S_k[n]),
        S_k[n]   = r^2 sum_{t=1}^{n} w_{n-t} g(n, n-t) Mh_k(t) s_k[n-t],
        Mh_k(t)  = sum_d C(d) Q_t(d) e^{-ikd},
    (first step halved), the noise cells stationary (random offset), the redraw layers the
    engine's. Exact to second order in v at fixed depth, resummed like Bourret's equation.

    cells = "fixed": the engine's own cells, sites [c ell, (c+1) ell) of the array (the
    load's centre L//2 is then a cell edge when ell divides L//2). The same equation in
    real space with <v(i) v(j)> = vbar2 [i//ell == j//ell]:
        S[n](i) = r^2 sum_t w g sum_{|d|<ell} [i//ell == (i-d)//ell] Q_t(d) s[n-t](i-d).
    A load narrower than the cells feels where the cell edges are; for loads much wider
    than ell the two agree."""
    if cells == "fixed" and vbar2 > 0 and ell > 1:
        return _bourret_fixed_cells(r, load, depths, vbar2, ell, tau)
    if cells not in ("random", "fixed"):
        raise ValueError(f"cells must be 'random' or 'fixed', got {cells!r}")
    load = np.asarray(load, dtype=float)
    L = load.size
    depths = [int(d) for d in depths]
    n_max = max(depths) if depths else 0
    tau = _tau_layers(tau)
    k = 2.0 * math.pi * np.fft.rfftfreq(L)
    lam = 4.0 * np.sin(0.5 * k) ** 2
    r2 = r * r
    S = np.zeros((n_max + 1, k.size), dtype=complex)
    S[0] = np.fft.rfft(load)
    noisy = vbar2 > 0
    if noisy:
        C = cells_correlation(vbar2, ell)
        Q = leapfrog_kick_response(r, n_max, len(C) - 1)
        d = np.arange(len(C))
        wd = np.where(d == 0, 1.0, 2.0) * C
        Mh = (Q * wd) @ np.cos(np.outer(d, k))   # (t, k)
    for n in range(n_max):
        sig = 0.0
        if noisy and n > 0:
            w = _memory_weights(n, tau)
            nz = np.flatnonzero(w)
            if nz.size:
                t = nz + 1
                sig = r2 * np.einsum("t,tk,tk->k", w[nz], Mh[t], S[n - t])
        rhs = -r2 * lam * (S[n] + sig)
        S[n + 1] = S[n] + 0.5 * rhs if n == 0 else 2.0 * S[n] - S[n - 1] + rhs
    return np.stack([np.fft.irfft(S[n], n=L) for n in depths]) if depths else np.zeros((0, L))


def _bourret_fixed_cells(r, load, depths, vbar2, ell, tau):
    """bourret_mean_response with the engine's fixed cells, in real space (periodic)."""
    load = np.asarray(load, dtype=float)
    L = load.size
    depths = [int(d) for d in depths]
    n_max = max(depths) if depths else 0
    tau = _tau_layers(tau)
    r2 = r * r
    Q = leapfrog_kick_response(r, n_max, ell - 1)
    i = np.arange(L)
    ds = np.arange(-(ell - 1), ell)
    same = np.stack([(i // ell) == (((i - d) % L) // ell) for d in ds]).astype(float) * vbar2  # (d, i)
    Qd = Q[:, np.abs(ds)]                                                                     # (t, d)
    s = np.zeros((n_max + 1, L))
    s[0] = load
    for n in range(n_max):
        sig = np.zeros(L)
        if n > 0:
            w = _memory_weights(n, tau)
            nz = np.flatnonzero(w)
            if nz.size:
                t = nz + 1
                hist = s[n - t]                                    # (t, i)
                for k, d in enumerate(ds):
                    sig += same[k] * np.roll((w[nz] * Qd[t, k]) @ hist, d)
                sig *= r2
        u = s[n] + sig
        lap = np.roll(u, 1) - 2.0 * u + np.roll(u, -1)
        s[n + 1] = s[n] + 0.5 * r2 * lap if n == 0 else 2.0 * s[n] - s[n - 1] + r2 * lap
    return np.stack([s[n] for n in depths]) if depths else np.zeros((0, L))


# ---- q-model: exact second moment at finite depth (derived)


def qmodel_two_point(j_max, L, q_var=1.0 / 12.0, w_g=1.0, initial=None, mean0=0.0):
    """W_j(d) = <w(i, j) w(i+d, j)> (units of w_g^2) of the q-model under gravity on a periodic
    strip of L sites, for j = 0 .. j_max; shape (j_max + 1, L), d = 0 .. L-1. The top row
    w(., 0) has mean mean0 and two-point function `initial` (default 0: w(., 0) = 0).
    With w_g = 0 and a zero-mean i.i.d. overload of variance s2 (initial = s2 at d = 0),
    W_j is the exact mean of the correlation C(D) of the response (E12).

    Exact for i.i.d. q+ of mean 1/2 and variance q_var (uniform [0, 1]: 1/12; U[1-q_M, q_M]:
    (2 q_M - 1)^2/12). Derived: w'(i) = w_g + a_i w(i-1) + b_i w(i+1) with a_i = q+(i-1),
    b_i = 1 - q+(i+1), independent of the row they multiply; a and b of one row are
    correlated only through a common emitter, so
        W'(d) = w_g^2 + 2 w_g m + (1/2 + 2 q_var [d=0]) W(d)
                + (1/4 - q_var [d=-2]) W(d+2) + (1/4 - q_var [d=2]) W(d-2),
    m = mean0 + j w_g the mean (E2). The coefficients of every W(e) add up to 1 (conservation)."""
    if L < 5:
        raise ValueError("L must be at least 5 sites")
    W = np.zeros((j_max + 1, L))
    if initial is not None:
        W[0] = np.asarray(initial, dtype=float)
    d0 = np.zeros(L)
    d0[0] = 1.0
    dp2, dm2 = np.roll(d0, 2), np.roll(d0, -2)   # indicators of d = +2 and d = -2 (mod L)
    for j in range(j_max):
        w = W[j]
        m = mean0 + j * w_g
        W[j + 1] = (w_g * w_g + 2.0 * w_g * m + (0.5 + 2.0 * q_var * d0) * w
                    + (0.25 - q_var * dm2) * np.roll(w, -2) + (0.25 - q_var * dp2) * np.roll(w, 2))
    return W


def qmodel_v2(j, L, q_var=1.0 / 12.0):
    """<v^2> at depth j (dimensionless), v = w/<w>, from the exact two-point function; tends
    to 3/2 (E1) for uniform q as j -> inf, like j^(-1/2)."""
    j = int(j)
    if j < 1:
        raise ValueError("depth must be >= 1")
    return float(qmodel_two_point(j, L, q_var)[j, 0] / j**2)
