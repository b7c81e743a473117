"""Closed forms of second-order theory for the wave equation (docs/physics.md section 6):
noise statistics, c_R for frozen, block and exponential noise (flat band-limited and
cells spectra), the homogenised c_R, the broadening Gamma, and validity conditions."""
import math

import numpy as np
from scipy import special

from ._util import _check_vbar2, _out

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



# ---- validity


def localisation_depth(vbar2, ell, c0=1.0):
    """Depth (layers) ~ ell / (c0 vbar2) beyond which frozen 1D disorder localises the
    coherent peaks (docs/physics.md section 8.5); an order of magnitude, not a sharp value."""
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
    """Hyperbolic (eps < 1) and stable leapfrog, r^2 (1 + eps) <= 1 (docs/physics.md
    sections 8.1-8.2)."""
    return bool(eps < 1 and r * r * (1 + eps) <= 1)


def in_range_wraparound(L, c0, H, width=0.0, n_widths=5.0):
    """Periodic width L (cells) holds both peaks: L > 2 c0 H + n_widths * width
    (docs/physics.md section 8.4)."""
    return bool(L > 2.0 * c0 * H + n_widths * width)
