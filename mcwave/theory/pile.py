"""Closed-form stresses in a 2D sandpile (wedge) for the linear closures of docs/physics.md
section 7.4.

Geometry: apex at the origin, ``z`` downward, free surfaces ``x = +-c z`` with ``c = cot(phi)``
(``phi`` the repose angle), zero stress on and outside them, weight density ``rho``. Equilibrium::

    d_z szz + d_x sxz = rho,        d_z sxz + d_x sxx = 0,

closed by OSL ``sxx = c0^2 szz + mu sign(x) sxz`` (seed eq. osl; BCC is ``mu = 0``, seed eq. bcc;
FPA is ``c0^2 = 1, mu = -2 tan(phi)``, seed eq. fpa).

Derivation (checked in tests/test_pile.py, summarised here). On ``x > 0`` write
``U = (szz, sxz)``, ``U_z + A U_x = (rho, 0)``, ``A = [[0, 1], [c0^2, mu]]``. Its eigenvalues,
the characteristic slopes ``dx/dz``, are the roots of ``l^2 - mu l - c0^2 = 0``::

    l+- = (mu +- sqrt(mu^2 + 4 c0^2)) / 2,      l+ > 0 > l-,   l+ + l- = mu,   l+ l- = -c0^2,

with right eigenvectors ``(1, l)``. The solution is self-similar (RSF scaling):
``U = rho z u(x/z)``.

* Free surface. Traction-free on ``x = c z`` means ``sxx = c sxz`` and ``sxz = c szz``; with the
  closure this gives ``K szz = 0``, ``K = c^2 - mu c - c0^2 = (c - l+)(c - l-)``, so all stresses
  vanish there as long as ``K != 0``. The surface moves outward faster than every characteristic
  exactly when ``c > l+`` (equivalently ``K > 0``, since ``c > 0 > l-``); then both families
  enter the pile from the surface and the zero data determine the solution. If ``c <= l+`` the
  outgoing ray through the apex leaves the pile and the problem is not posed: we refuse it.
* Outer wing ``l+ z < x < c z``: the backward characteristics of both families reach the free
  surface, so ``U`` is the linear field vanishing on it:
  ``szz = rho (c - mu)(c z - x)/K``, ``sxz = rho c0^2 (c z - x)/K``.
* Inner region ``0 <= x < l+ z``: the backward ``+`` ray reaches the axis. Across ``x = 0`` the
  flux ``(sxz, sxx)`` is continuous and ``sxz`` is odd, so ``sxz(0) = 0`` (then ``sxx`` continuous
  makes ``szz`` continuous). The linear fields with ``sxz(0) = 0`` form a one-parameter family,
  fixed by continuity at ``x = l+ z`` (a jump along a characteristic would be constant along it,
  while self-similarity makes it grow like ``z``, so there is none):
  ``szz = rho (c z - (mu/l+) x)/(c - l-)``, ``sxz = -rho l- x/(c - l-)``.
* Base load: ``int szz dx = rho c z^2`` (the weight of the wedge above), which also follows from
  integrating the first equilibrium equation with zero stress at the surfaces.
* Slip plane. In the wing every plane parallel to the surface carries a purely vertical traction,
  so its shear/normal ratio is exactly ``tan(phi)`` whatever ``c0, mu``. The Mohr-Coulomb yield
  function there obeys ``Y^2 - 1 proportional to ((1 - mu t) - c0^2 (1 + 2 t^2))^2 >= 0``
  (``t = tan(phi)``): the wing is at failure (``Y = 1``) exactly on the slip-plane relation
  ``c0^2 = (1 - mu t)/(1 + 2 t^2)`` and beyond failure (``Y > 1``) everywhere else.
"""

from __future__ import annotations

import math

import numpy as np

# the pile's flux limiters, by name: "none" is first-order Godunov; a name's index here is its
# code in the numba kernel (models/pile.py), and reference/pile.py holds the numpy functions
LIMITERS = ("none", "minmod", "superbee", "mc", "vanleer")

__all__ = [
    "LIMITERS",
    "characteristic_slopes",
    "characteristic_slopes_c0sq",
    "check_wedge",
    "bcc_profile",
    "osl_profile",
    "osl_sxx",
    "osl_cell_averages",
    "fpa_params",
    "slip_plane_c0sq",
    "fpa_centre",
    "fpa_peak_x",
    "base_load",
    "yield_function",
    "HOOPS",
    "GEOMETRIES",
    "hoop_stress",
    "hoop_kappa",
    "cone_exponents",
    "cone_amplitude",
    "cone_centre",
    "fpa_cone_centre",
    "fpa_cone_profile",
    "cone_base_load",
    "yield_function_3d",
]


def _finite(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def _check_phi(phi: float) -> float:
    phi = _finite("phi", phi)
    if not 0.0 < phi < 0.5 * math.pi:
        raise ValueError(f"repose angle phi must lie in (0, pi/2) radians, got {phi!r}")
    return phi


def _check_rho(rho: float) -> float:
    rho = _finite("rho", rho)
    if rho <= 0.0:
        raise ValueError(f"weight density rho must be > 0, got {rho!r}")
    return rho


def _check_z(z) -> np.ndarray:
    z = np.asarray(z, dtype=float)
    if not np.all(np.isfinite(z)) or np.any(z < 0.0):
        raise ValueError("depth z must be finite and >= 0 (z is measured downward from the apex)")
    return z


def osl_homogenised_slopes(c0sq, mu, eps):
    """``(l+, l-)`` of the homogenised closure of an x-layered medium c0^2 (1 + v), v ~ U[-eps,
    eps] frozen in depth (docs/physics.md section 7.10): sxx and sxz are continuous across the
    layers, so <szz> = (sxx - mu sxz) <1 / c0^2 (1 + v)> and the effective closure is OSL with the
    same mu and c0^2 / <(1 + v)^-1> = c0^2 eps / atanh(eps)."""
    c2 = c0sq * (eps / math.atanh(eps) if eps > 0 else 1.0)
    return characteristic_slopes_c0sq(c2, mu)


def characteristic_slopes_c0sq(c0sq, mu: float):
    """``(l+, l-)`` for ``c0^2 = c0sq``, a number (floats back) or an array (elementwise); no checks.

    The one definition of the slopes, used by ``characteristic_slopes``, the pile Model
    (models/pile.py) and the numpy twin (reference/pile.py); the numba kernel's ``_set_medium``
    spells out the same two lines. ``l+ = (mu + sqrt(mu^2 + 4 c0^2))/2``, ``l- = -c0^2/l+``
    (= ``(mu - sqrt(...))/2`` without cancellation).
    """
    lp = 0.5 * (mu + np.sqrt(mu * mu + 4.0 * c0sq))
    lm = -c0sq / lp
    if np.ndim(lp) == 0:
        return float(lp), float(lm)
    return lp, lm


def characteristic_slopes(c0: float, mu: float = 0.0) -> tuple[float, float]:
    """Characteristic slopes ``(l+, l-)`` on ``x > 0``: roots of ``l^2 - mu l - c0^2 = 0``."""
    c0 = _finite("c0", c0)
    mu = _finite("mu", mu)
    if c0 <= 0.0:
        raise ValueError(f"c0 must be > 0 (c0^2 > 0 keeps the closure hyperbolic with rays "
                         f"on both sides of the vertical), got {c0!r}")
    return characteristic_slopes_c0sq(c0 * c0, mu)


def check_wedge(c: float, c0: float, mu: float = 0.0) -> tuple[float, float, float]:
    """Validate a wedge problem; return ``(l+, l-, K)`` or raise ``ValueError``.

    Conditions: ``c > 0`` (a pile), ``c0 > 0`` (hyperbolic closure), and ``c > l+``: the
    characteristic through the apex must lie inside the pile (equivalently ``K > 0``). At
    ``c = l+`` the surface is itself a characteristic (``K = 0``) and zero traction no longer
    forces zero stress; for ``c < l+`` information would leave through the free surface.
    """
    c = _finite("c", c)
    if c <= 0.0:
        raise ValueError(f"c = cot(phi) must be > 0, got {c!r}")
    lp, lm = characteristic_slopes(c0, mu)
    if not c > lp * (1.0 + 1e-12):
        raise ValueError(
            f"the characteristic x = l+ z through the apex must lie inside the pile: need "
            f"c > l+, got c = {c!r}, l+ = {lp!r} (c0 = {c0!r}, mu = {mu!r}); "
            f"K = c^2 - mu c - c0^2 = {c * c - mu * c - c0 * c0!r}")
    K = (c - lp) * (c - lm)
    return lp, lm, K


def bcc_profile(x, z, c: float, c0: float, rho: float):
    """BCC (``sxx = c0^2 szz``) stresses ``(szz, sxz)`` at points ``x`` and depth ``z``.

    Flat top ``szz = rho z c/(c + c0)`` for ``|x| <= c0 z``, wings
    ``szz = rho c (c z - |x|)/(c^2 - c0^2)``; ``sxz`` from the same solution
    (``rho x c0/(c + c0)`` inside, ``rho sign(x) c0^2 (c z - |x|)/(c^2 - c0^2)`` in the wings).
    Zero for ``|x| >= c z``. Requires ``c > c0``.
    """
    check_wedge(c, c0, 0.0)
    rho = _check_rho(rho)
    x = np.asarray(x, dtype=float)
    z = _check_z(z)
    x, z = np.broadcast_arrays(x, z)
    ax = np.abs(x)
    sg = np.sign(x)
    flat = ax <= c0 * z
    wing = (~flat) & (ax < c * z)
    szz = np.where(flat, rho * z * c / (c + c0),
                   np.where(wing, rho * c * (c * z - ax) / (c * c - c0 * c0), 0.0))
    sxz = np.where(flat, rho * x * c0 / (c + c0),
                   np.where(wing, rho * sg * c0 * c0 * (c * z - ax) / (c * c - c0 * c0), 0.0))
    return szz, sxz


def osl_profile(x, z, c: float, c0: float, mu: float, rho: float):
    """OSL (``sxx = c0^2 szz + mu sign(x) sxz``) stresses ``(szz, sxz)`` at ``x``, depth ``z``.

    Piecewise linear in ``x``: inner region ``|x| < l+ z`` and outer wings ``l+ z < |x| < c z``
    (formulas in the module docstring); ``szz`` even, ``sxz`` odd, zero for ``|x| >= c z``.
    Raises ``ValueError`` unless ``c > 0``, ``c0 > 0``, ``c > l+`` and ``rho > 0``.
    """
    lp, lm, K = check_wedge(c, c0, mu)
    rho = _check_rho(rho)
    x = np.asarray(x, dtype=float)
    z = _check_z(z)
    x, z = np.broadcast_arrays(x, z)
    ax = np.abs(x)
    sg = np.sign(x)
    inner = ax <= lp * z
    wing = (~inner) & (ax < c * z)
    szz = np.where(inner, rho * (c * z - (mu / lp) * ax) / (c - lm),
                   np.where(wing, rho * (c - mu) * (c * z - ax) / K, 0.0))
    sxz = np.where(inner, -rho * lm * x / (c - lm),
                   np.where(wing, rho * sg * c0 * c0 * (c * z - ax) / K, 0.0))
    return szz, sxz


def osl_sxx(x, szz, sxz, c0: float, mu: float = 0.0):
    """The closure: ``sxx = c0^2 szz + mu sign(x) sxz``."""
    return c0 * c0 * np.asarray(szz) + mu * np.sign(np.asarray(x)) * np.asarray(sxz)


def osl_cell_averages(edges, z: float, c: float, c0: float, mu: float, rho: float):
    """Exact averages of the OSL ``(szz, sxz)`` over the cells ``[edges[i], edges[i+1]]``.

    The profile is linear between the breakpoints ``0, +-l+ z, +-c z``, so each cell is split
    there and integrated by the midpoint rule (exact on linear pieces). Used to compare a
    finite-volume solution without a quadrature error at the kinks.
    """
    lp, _, _ = check_wedge(c, c0, mu)
    edges = np.asarray(edges, dtype=float)
    if edges.ndim != 1 or edges.size < 2 or np.any(np.diff(edges) <= 0):
        raise ValueError("edges must be a strictly increasing 1D array of at least 2 values")
    z = float(_check_z(z))
    breaks = np.array([-c * z, -lp * z, 0.0, lp * z, c * z])
    pts = np.union1d(edges, breaks[(breaks > edges[0]) & (breaks < edges[-1])])
    mids = 0.5 * (pts[1:] + pts[:-1])
    lens = np.diff(pts)
    szz, sxz = osl_profile(mids, z, c, c0, mu, rho)
    cell = np.searchsorted(edges, mids, side="right") - 1
    width = np.diff(edges)
    a_zz = np.bincount(cell, weights=szz * lens, minlength=edges.size - 1) / width
    a_xz = np.bincount(cell, weights=sxz * lens, minlength=edges.size - 1) / width
    return a_zz, a_xz


def fpa_params(phi: float) -> tuple[float, float]:
    """FPA closure (seed eq. fpa): ``(c0^2, mu) = (1, -2 tan(phi))``."""
    phi = _check_phi(phi)
    return 1.0, -2.0 * math.tan(phi)


def slip_plane_c0sq(phi: float, mu: float = 0.0) -> float:
    """``c0^2`` making the free surface a slip plane: ``(1 - mu tan(phi))/(1 + 2 tan^2(phi))``.

    ``mu = 0`` gives the BCC relation ``1/(1 + 2 tan^2(phi))``; FPA's ``mu = -2 tan(phi)`` gives
    ``c0^2 = 1``. Raises ``ValueError`` when ``mu tan(phi) >= 1`` (no positive ``c0^2``). When it
    returns, ``c = cot(phi) > l+`` holds automatically (``K = c0^2 (1 + c^2) > 0``).
    """
    phi = _check_phi(phi)
    mu = _finite("mu", mu)
    t = math.tan(phi)
    c0sq = (1.0 - mu * t) / (1.0 + 2.0 * t * t)
    if c0sq <= 0.0:
        raise ValueError(f"no slip-plane closure: c0^2 = (1 - mu tan phi)/(1 + 2 tan^2 phi) = "
                         f"{c0sq!r} <= 0 for phi = {phi!r}, mu = {mu!r} (need mu tan phi < 1)")
    return c0sq


def fpa_centre(z, phi: float, rho: float):
    """FPA vertical stress on the axis: ``szz(0, z) = rho z (1 - sin(phi))``."""
    phi = _check_phi(phi)
    return _check_rho(rho) * _check_z(z) * (1.0 - math.sin(phi))


def fpa_peak_x(z, phi: float):
    """Position of the FPA ``szz`` maximum: ``x = l+ z = z tan(pi/4 - phi/2)``."""
    phi = _check_phi(phi)
    return _check_z(z) * math.tan(0.25 * math.pi - 0.5 * phi)


def base_load(c: float, z, rho: float):
    """Total vertical load on the base at depth ``z``: the wedge's weight ``rho c z^2``."""
    c = _finite("c", c)
    if c <= 0.0:
        raise ValueError(f"c = cot(phi) must be > 0, got {c!r}")
    return _check_rho(rho) * c * _check_z(z) ** 2


def yield_function(szz, sxz, sxx, phi: float):
    """Mohr-Coulomb yield function ``Y = sqrt((szz - sxx)^2 + 4 sxz^2)/((szz + sxx) sin phi)``.

    Compressive stresses positive; ``Y = 1`` at incipient failure, ``Y > 1`` beyond it.
    """
    phi = _check_phi(phi)
    szz, sxz, sxx = (np.asarray(a, dtype=float) for a in (szz, sxz, sxx))
    return np.sqrt((szz - sxx) ** 2 + 4.0 * sxz ** 2) / ((szz + sxx) * math.sin(phi))


# ----------------------------------------------------------------------------- cones
#
# The axisymmetric pile (docs/physics.md section 7.7): r = |x| the distance from the axis, the
# hoop stress s_hh a secondary closure. Equilibrium
#
#     d_z szz + d_r srz + srz/r = rho,     d_z srz + d_r srr + (srr - s_hh)/r = 0,
#
# with the primary closure srr = c0^2 szz + mu srz (r > 0) and either hoop closure:
#   "uniaxial": s_hh = the minor principal stress of the meridian-plane stress (szz, srz, srr), so
#               the stress tensor has two equal principal values (the seed's choice for FPA);
#   "radial":   s_hh = srr (for BCC the isotropic wave equation in 2+1 dimensions).
# RSF scaling: szz = rho z p(s), srz = rho z q(s), s = r/z; with u = p - 1 the similarity
# equations are homogeneous when the hoop closure is linear ("radial" always, "uniaxial" when
# c0^2 = 1, where s_hh = szz - srz/l+ wherever srz >= 0):
#
#     [[-s, 1], [c0^2, mu - s]] (u, q)' = [[-1, -1/s], [0, -1 - kappa/s]] (u, q),
#
# kappa = (srr - s_hh)/srz = 0 (radial) or l+ (uniaxial, c0^2 = 1). The matrix on the left is
# singular on the apex ray s = l+. Inside it the solution regular on the axis is the line
# (u, q) = A (-2 - (mu + kappa) s / c0^2, s); outside, the solution vanishing at the surface
# s = c. By Abel's identity the determinant W = det(v1, (u, q)) of the two is
#
#     W(s) = c (s/c)^-1 ((s - l+)/(c - l+))^r+ ((s - l-)/(c - l-))^r-,
#     r+- = (l+-^2 + kappa l+- + 2 c0^2) / (l+- (l+- - l-+)),   r+ + r- = 3,
#
# which vanishes on the apex ray (r+ > 1: the stress is continuous there with a continuous
# slope), and continuity there fixes A = int_{l+}^c c0^2 W(s) / (s^2 (s - l+)(s - l-)) ds.
# The centre value is szz(0) = rho z (1 - 2 A). For FPA with the uniaxial closure r+ = 2,
# r- = 1 and the integral is elementary: A = sin(phi)/2, szz(0) = rho z (1 - sin phi), the
# wedge's value.

HOOPS = ("uniaxial", "radial")        # hoop-stress closures of the cone; the first is the default
GEOMETRIES = ("wedge", "cone")


def hoop_stress(szz, sxz, sxx, hoop: str):
    """The cone's hoop stress from the meridian-plane stresses (``sxz`` the shear, any sign).

    ``uniaxial``: the minor principal stress ``(szz + sxx)/2 - sqrt(((szz - sxx)/2)^2 + sxz^2)``;
    ``radial``: ``sxx``."""
    szz, sxz, sxx = (np.asarray(a, dtype=float) for a in (szz, sxz, sxx))
    if hoop == "radial":
        return sxx.copy()
    if hoop != "uniaxial":
        raise ValueError(f"hoop must be one of {HOOPS}, got {hoop!r}")
    return 0.5 * (szz + sxx) - np.hypot(0.5 * (szz - sxx), sxz)


def hoop_kappa(c0sq: float, mu: float, hoop: str):
    """``kappa = (srr - s_hh)/srz`` of a linear hoop closure, or ``None`` where it is nonlinear
    (the uniaxial closure with ``c0^2 != 1``, whose principal axes turn across the pile)."""
    if hoop == "radial":
        return 0.0
    if hoop != "uniaxial":
        raise ValueError(f"hoop must be one of {HOOPS}, got {hoop!r}")
    if c0sq != 1.0:
        return None
    return characteristic_slopes_c0sq(1.0, mu)[0]


def cone_exponents(c0sq: float, mu: float, kappa: float):
    """``(l+, l-, r+, r-)``: the slopes and the exponents of Abel's determinant at s = l+-."""
    lp, lm = characteristic_slopes_c0sq(c0sq, mu)
    rp = (lp * lp + kappa * lp + 2.0 * c0sq) / (lp * (lp - lm))
    rm = (lm * lm + kappa * lm + 2.0 * c0sq) / (lm * (lm - lp))
    return lp, lm, rp, rm


def cone_amplitude(c: float, c0sq: float, mu: float, hoop: str = "uniaxial") -> float:
    """``A`` of the cone's inner solution (module comment above), by quadrature; ``szz(0) =
    rho z (1 - 2 A)``. Raises ``ValueError`` for an ill-posed pile or a nonlinear hoop closure."""
    from scipy.integrate import quad

    c = _finite("c", c)
    check_wedge(c, math.sqrt(_finite("c0sq", c0sq)), mu)
    kappa = hoop_kappa(c0sq, mu, hoop)
    if kappa is None:
        raise ValueError("the uniaxial hoop closure is linear only for c0^2 = 1 (fpa): no quadrature")
    lp, lm, rp, rm = cone_exponents(c0sq, mu, kappa)

    def integrand(s):
        return (c0sq * c * c / (s ** 3 * (c - lp) * (c - lm))) * ((s - lp) / (c - lp)) ** (rp - 1.0) \
            * ((s - lm) / (c - lm)) ** (rm - 1.0)

    return float(quad(integrand, lp, c, epsabs=0.0, epsrel=1e-13, limit=200)[0])


def cone_centre(c: float, c0sq: float, mu: float, hoop: str = "uniaxial", z=1.0, rho: float = 1.0):
    """``szz(0, z) = rho z (1 - 2 A)`` on the axis of a cone (linear hoop closures)."""
    return _check_rho(rho) * _check_z(z) * (1.0 - 2.0 * cone_amplitude(c, c0sq, mu, hoop))


def fpa_cone_centre(z, phi: float, rho: float):
    """FPA cone with the uniaxial hoop closure: ``szz(0, z) = rho z (1 - sin phi)`` (derived for
    mcwave: Abel's exponents are 2 and 1, the integral for A elementary, A = sin(phi)/2)."""
    return fpa_centre(z, phi, rho)


def fpa_cone_profile(x, z, phi: float, rho: float):
    """FPA cone with the uniaxial hoop closure in closed form: ``(szz, srz)`` at signed distances
    ``x`` from the axis (``srz`` odd), depth ``z`` (derived for mcwave; docs/physics.md 7.7).

    With ``t = tan(phi)``, ``c = cot(phi)``, ``l+ = tan(pi/4 - phi/2)``, ``l- = -1/l+`` and
    ``s = |x|/z``: inside the apex ray (``s <= l+``) ``szz = rho z (1 - sin phi + (sin phi / 2)
    (2 t - l+) s)``, ``srz = rho z (sin phi / 2) s``; outside it ``srz = rho z s a(s)`` and
    ``szz = rho z [1 + a(s) ((2 t - l+) s - 2) - c^2 (s - l+)^2 (s - l-) / (s^2 (c - l+)^2 (c - l-))]``
    with ``a(s) = (c - s)(2 c s - l+ (c + s)) / (2 s^2 (c - l+)^2 (c - l-))``; zero beyond the surface."""
    phi = _check_phi(phi)
    rho = _check_rho(rho)
    z = _finite("z", z)
    if z <= 0.0:
        raise ValueError(f"depth z must be > 0, got {z!r}")
    t, c = math.tan(phi), 1.0 / math.tan(phi)
    lp = math.tan(0.25 * math.pi - 0.5 * phi)
    lm = -1.0 / lp
    x = np.asarray(x, dtype=float)
    s = np.abs(x) / z
    A = 0.5 * math.sin(phi)
    with np.errstate(divide="ignore", invalid="ignore"):
        a = (c - s) * (2.0 * c * s - lp * (c + s)) / (2.0 * s * s * (c - lp) ** 2 * (c - lm))
        p_out = 1.0 + a * ((2.0 * t - lp) * s - 2.0) - c * c * (s - lp) ** 2 * (s - lm) / (
            s * s * (c - lp) ** 2 * (c - lm))
        q_out = s * a
    inner = s <= lp
    p = np.where(inner, 1.0 - 2.0 * A + A * (2.0 * t - lp) * s, np.where(s < c, p_out, 0.0))
    q = np.where(inner, A * s, np.where(s < c, q_out, 0.0))
    return rho * z * p, rho * z * np.sign(x) * q


def cone_base_load(c: float, z, rho: float):
    """Total vertical load on the base of a cone at depth ``z``: its weight ``rho pi (c z)^2 z / 3``."""
    c = _finite("c", c)
    if c <= 0.0:
        raise ValueError(f"c = cot(phi) must be > 0, got {c!r}")
    z = _check_z(z)
    return _check_rho(rho) * math.pi * c * c * z ** 3 / 3.0


def yield_function_3d(szz, sxz, sxx, shh, phi: float):
    """Mohr-Coulomb ``Y = (s1 - s3)/((s1 + s3) sin phi)`` with ``s1, s3`` the largest and the
    smallest principal stress of the meridian-plane stress and the hoop stress ``shh``; the
    wedge's ``yield_function`` when ``shh`` lies between the in-plane principal stresses (as
    both hoop closures make it)."""
    phi = _check_phi(phi)
    szz, sxz, sxx, shh = (np.asarray(a, dtype=float) for a in (szz, sxz, sxx, shh))
    mid, rad = 0.5 * (szz + sxx), np.hypot(0.5 * (szz - sxx), sxz)
    s1 = np.maximum(mid + rad, shh)
    s3 = np.minimum(mid - rad, shh)
    with np.errstate(divide="ignore", invalid="ignore"):
        return (s1 - s3) / ((s1 + s3) * math.sin(phi))
