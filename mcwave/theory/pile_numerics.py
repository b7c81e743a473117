"""Numerical wedge solver for the OSL stress closure: a depth-marching finite-volume scheme.

The depth march itself, ``march_wedge``, is the numpy twin of the engine's kernel and lives in
mcwave/reference/pile.py (its docstring describes the scheme: free surfaces, the axis, the
f-wave split); ``solve_wedge`` calls it for the bare closure on a grid fitted to the base.

Order. ``limiter=None`` is the first-order Godunov (upwind) scheme; a limiter name gives the
wave-propagation high-resolution correction (second order where the solution is smooth). The
exact solution is continuous and piecewise linear with kinks on the axis, on the rays
``x = +-l+ z`` and at the surfaces, so the measured L1 order is about 1 for Godunov (it smears
each kink over ``~sqrt(dx z)``) and 1.4-1.75 with the MC limiter, which clips the kinks that are
local extrema (the FPA / ``mu < 0`` maximum at ``x = l+ z``); see ``convergence_study`` and
tests/test_pile.py for the measured values.

Cones (docs/physics.md section 7.7): ``solve_wedge(..., geometry="cone")`` marches the
axisymmetric pile (MUSCL-Hancock, L1 order 1.6-1.8 with MC); ``cone_similarity`` solves its
self-similar equations with scipy (the reference for the march), ``cone_profile`` and
``cone_cell_averages`` evaluate it.

Stretch: the active IFE (Mohr-Coulomb everywhere, seed eq. ife) wedge solution, which is
nonlinear, is found by shooting the similarity ODE from the axis (``ife_active_similarity``).
The passive one, with its matching planes, is in theory/pile_ife.py (docs/physics.md 7.9).
"""

from __future__ import annotations

import math

import numpy as np

from .pile import _check_phi, _check_rho, _finite, base_load, check_wedge, cone_base_load, osl_cell_averages

__all__ = ["solve_wedge", "l1_error", "convergence_study", "fit_order", "ife_sxx", "ife_active_similarity",
           "ife_active_profile", "cone_similarity", "cone_profile", "cone_cell_averages"]


def solve_wedge(c: float, c0: float, mu: float, rho: float, z: float, nx: int, *,
                cfl: float = 0.9, limiter: str | None = "mc", pad: int = 3,
                enforce_surface: bool = True, return_info: bool = False,
                geometry: str = "wedge", hoop: str = "uniaxial"):
    """March the OSL wedge problem from the apex to depth ``z``; return ``(x, szz, sxz)``.

    ``geometry="cone"`` marches the axisymmetric pile instead (``x`` then runs along a
    diameter of the base, ``|x| = r``, ``sxz`` is ``srz`` and ``hoop`` the secondary closure),
    and ``szz, sxz`` are the ``|x|``-weighted cell averages (``cone_cell_averages``).

    ``nx`` (even, >= 4) cells cover the base ``[-c z, c z]``; ``x`` are their centres and
    ``szz, sxz`` the cell averages at depth ``z``. The step is ``dz = cfl dx / max(l+, |l-|)``,
    shortened so that the last step ends at ``z``. ``limiter``: ``None`` (first-order Godunov)
    or one of ``LIMITER_FUNCTIONS`` (high resolution). ``pad`` empty cells are added on each side.
    ``return_info=True`` also returns a dict (edges, dx, dz, steps, load, surface_loss, ...).

    Raises ``ValueError`` for an ill-posed wedge (see ``theory.pile.check_wedge``), a bad grid
    (odd or too small ``nx``), ``cfl`` outside (0, 1] or an unknown limiter.
    """
    # imported here: reference/pile.py imports theory.pile, so a module-level import would make
    # mcwave.theory (which imports this module) and mcwave.reference.pile import each other
    from ..reference.pile import LIMITER_FUNCTIONS, march_wedge, wedge_edges

    lp, lm, _ = check_wedge(c, c0, mu)
    rho = _check_rho(rho)
    z = _finite("z", z)
    if z <= 0.0:
        raise ValueError(f"depth z must be > 0, got {z!r}")
    if int(nx) != nx or nx < 4 or nx % 2:
        raise ValueError(f"nx must be an even integer >= 4 (x = 0 is a cell interface), "
                         f"got {nx!r}")
    nx = int(nx)
    cfl = _finite("cfl", cfl)
    if not 0.0 < cfl <= 1.0:
        raise ValueError(f"cfl must be in (0, 1], got {cfl!r}")
    if limiter is not None and limiter not in LIMITER_FUNCTIONS:
        raise ValueError(f"unknown limiter {limiter!r}; use None or one of {sorted(LIMITER_FUNCTIONS)}")
    if int(pad) != pad or pad < 2:
        raise ValueError(f"pad must be an integer >= 2, got {pad!r}")
    pad = int(pad)

    dx = 2.0 * c * z / nx
    ntot = nx + 2 * pad
    edges = wedge_edges(ntot, dx)
    xc = 0.5 * (edges[1:] + edges[:-1])
    smax = max(lp, -lm)
    nsteps = max(1, math.ceil(z * smax / (cfl * dx)))
    dz = z / nsteps
    if geometry not in ("wedge", "cone"):
        raise ValueError(f"geometry must be 'wedge' or 'cone', got {geometry!r}")
    cone = geometry == "cone"
    P, S, loss = march_wedge(c, c0 * c0, mu, rho, dx, dz, nsteps, ntot, limiter=limiter,
                             enforce_surface=enforce_surface, z_end=z, geometry=geometry, hoop=hoop)
    P, S, surface_loss = P[:, 0], S[:, 0], float(loss[0])
    # the cone's load pi sum |x| szz dx; its march holds |x| times the stresses
    factor = math.pi if cone else 1.0
    load = factor * float(np.sum(P)) * dx
    if cone:
        P, S = P / np.abs(xc), S / np.abs(xc)

    sl_ = slice(pad, pad + nx)
    x = xc[sl_]
    szz = P[sl_].copy()
    sxz = S[sl_].copy()
    if not (np.all(np.isfinite(szz)) and np.all(np.isfinite(sxz))):
        raise FloatingPointError("solve_wedge produced non-finite stresses")
    if return_info:
        info = {
            "edges": edges[pad:pad + nx + 1].copy(), "dx": dx, "dz": dz, "steps": nsteps,
            "cfl": dz / dx * smax, "load": load,
            "exact_load": cone_base_load(c, z, rho) if cone else base_load(c, z, rho),
            "surface_loss": factor * surface_loss, "l_plus": lp, "l_minus": lm,
        }
        return x, szz, sxz, info
    return x, szz, sxz


def l1_error(c: float, c0: float, mu: float, rho: float, z: float, nx: int, **kw):
    """Relative L1 errors of ``solve_wedge`` against the exact OSL cell averages.

    Returns ``(err_szz, err_sxz)``, each ``sum |U_num - U_exact| dx / (rho c z^2)``; for
    ``geometry="cone"`` against ``cone_cell_averages`` with the cone's weight, ``pi sum |x|
    |U_num - U_exact| dx / (rho pi (c z)^2 z / 3)``.
    """
    x, szz, sxz, info = solve_wedge(c, c0, mu, rho, z, nx, return_info=True, **kw)
    if kw.get("geometry", "wedge") == "cone":
        ezz, exz = cone_cell_averages(info["edges"], z, c, c0 * c0, mu, rho, kw.get("hoop", "uniaxial"))
        w = np.abs(x) * math.pi * info["dx"] / cone_base_load(c, z, rho)
        return float(np.sum(np.abs(szz - ezz) * w)), float(np.sum(np.abs(sxz - exz) * w))
    ezz, exz = osl_cell_averages(info["edges"], z, c, c0, mu, rho)
    norm = base_load(c, z, rho)
    return (float(np.sum(np.abs(szz - ezz)) * info["dx"] / norm),
            float(np.sum(np.abs(sxz - exz)) * info["dx"] / norm))


def fit_order(h, err) -> float:
    """Least-squares slope of ``log(err)`` against ``log(h)``: the observed order."""
    h = np.log(np.asarray(h, dtype=float))
    e = np.log(np.asarray(err, dtype=float))
    return float(np.polyfit(h, e, 1)[0])


def convergence_study(c: float, c0: float, mu: float, rho: float, z: float, nxs, **kw):
    """L1 errors at several resolutions and the fitted orders.

    Returns a dict: ``nx``, ``dx``, ``err_szz``, ``err_sxz``, ``order_szz``, ``order_sxz``.
    """
    nxs = [int(n) for n in nxs]
    if len(nxs) < 2:
        raise ValueError("convergence_study needs at least two resolutions")
    errs = [l1_error(c, c0, mu, rho, z, n, **kw) for n in nxs]
    dx = [2.0 * c * z / n for n in nxs]
    ezz = [e[0] for e in errs]
    exz = [e[1] for e in errs]
    return {"nx": nxs, "dx": dx, "err_szz": ezz, "err_sxz": exz,
            "order_szz": fit_order(dx, ezz), "order_sxz": fit_order(dx, exz)}


# ----------------------------------------------------------------------------- IFE (stretch)


def ife_sxx(szz, sxz, phi: float, branch: str = "active"):
    """Mohr-Coulomb (IFE, seed eq. ife) closure: ``sxx`` from ``szz, sxz``.

    ``sxx = szz [1 + sin^2 phi -+ 2 sin phi sqrt(1 - (cot phi sxz/szz)^2)]/cos^2 phi``, the
    ``-`` sign for the active branch, ``+`` for the passive one. Needs ``|sxz| <= tan(phi) szz``.
    """
    phi = _check_phi(phi)
    if branch not in ("active", "passive"):
        raise ValueError(f"branch must be 'active' or 'passive', got {branch!r}")
    szz = np.asarray(szz, dtype=float)
    sxz = np.asarray(sxz, dtype=float)
    s, t = math.sin(phi), math.tan(phi)
    with np.errstate(divide="ignore", invalid="ignore"):
        arg = 1.0 - (sxz / (t * szz)) ** 2
    if np.any(~(arg >= -1e-12)):
        raise ValueError("IFE closure needs szz > 0 and |sxz| <= tan(phi) szz")
    root = np.sqrt(np.clip(arg, 0.0, None))
    sign = -1.0 if branch == "active" else 1.0
    return szz * (1.0 + s * s + sign * 2.0 * s * root) / math.cos(phi) ** 2


def _ife_shoot(phi: float, p0: float):
    """Integrate the active-IFE similarity ODE from the axis, ``(sigma, p, q) = (0, p0, 0)``.

    With ``szz = rho z p(sigma)``, ``sxz = rho z q(sigma)``, ``sigma = x/z`` and
    ``sxx = rho z G(p, q)`` the equilibrium equations read ``M (p', q') = (1 - p, -q)`` with
    ``M = [[-sigma, 1], [G_p, G_q - sigma]]``; ``det M = 0`` where ``sigma`` is a characteristic
    slope. Parametrising by ``tau`` (``d sigma/d tau = -det M``) makes those points turning
    points instead of blow-ups. Returns ``(kind, solution)``: kind ``'D'`` the trajectory turns
    at a characteristic (p0 too large or too small), ``'R'`` it reaches the branch point
    ``|q/p| = tan(phi)``, ``'0'`` it ran into the surface node, ``'F'`` the integrator failed.
    """
    import warnings

    from scipy.integrate import solve_ivp

    s, t = math.sin(phi), math.tan(phi)
    co2 = math.cos(phi) ** 2

    def G(p, q):
        r = q / p
        sq = math.sqrt(max(0.0, 1.0 - (r / t) ** 2))
        gq = 2.0 * s * r / (co2 * t * t * max(sq, 1e-300))
        gp = (1.0 + s * s - 2.0 * s * sq) / co2 - r * gq
        return gp, gq

    def rhs(tau, y):
        sig, p, q = float(y[0]), float(y[1]), float(y[2])
        gp, gq = G(p, q)
        det = sig * sig - gq * sig - gp
        return [-det, -((1.0 - p) * (gq - sig) + q), -(sig * q - gp * (1.0 - p))]

    def turn(tau, y):
        gp, gq = G(float(y[1]), float(y[2]))
        return y[0] * y[0] - gq * y[0] - gp

    def branch(tau, y):
        return abs(y[2] / y[1]) - t * (1.0 - 1e-6)

    def pzero(tau, y):
        return y[1] - 1e-13

    for ev in (turn, branch, pzero):
        ev.terminal = True
    turn.direction = 1.0
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        sol = solve_ivp(rhs, [0.0, 400.0], [0.0, p0, 0.0], events=(turn, branch, pzero),
                        rtol=1e-11, atol=1e-24, method="DOP853", dense_output=True)
    if sol.status == -1:
        # the step size collapsed; near the branch point G_q ~ 1/sqrt(...) is stiff
        p_end, q_end = sol.y[1, -1], sol.y[2, -1]
        if p_end > 0 and abs(q_end / p_end) > t * (1.0 - 1e-3):
            return "R", sol
        if 0 < p_end < 1e-9 * p0:
            return "0", sol  # it ran into the surface node: converged to round-off
        return "F", sol
    if sol.status == 0:
        return "0", sol
    if len(sol.t_events[0]):
        return "D", sol
    if len(sol.t_events[1]):
        return "R", sol
    return "P", sol


def _sample(sol, n=40001):
    tau = np.linspace(sol.t[0], sol.t[-1], n)
    sig, p, q = sol.sol(tau)
    keep = np.concatenate([[True], np.diff(sig) > 0])  # sigma increases along the trajectory
    return sig[keep], p[keep], q[keep]


_IFE_CACHE: dict = {}


def ife_wing(phi: float) -> dict:
    """The surface (wing) state of the IFE wedge at the slip plane, ``szz = rho a (c z - x)``,
    ``sxz = b szz``, ``sxx = c b szz``, as a dict: ``a``, ``b``, ``psi`` (its major axis,
    ``pi/4 - phi/2``), ``c``."""
    phi = _check_phi(phi)
    t = math.tan(phi)
    c = 1.0 / t
    b = t / (1.0 + 2.0 * t * t)
    return {"a": 1.0 / (c - b), "b": b, "psi": math.pi / 4.0 - phi / 2.0, "c": c}


def ife_active_similarity(phi: float, npts: int = 2001) -> dict:
    """Active IFE (Mohr-Coulomb everywhere, ``-`` branch) wedge solution at the repose angle.

    Shooting from the axis (``sxz = 0``, ``szz = rho z p0``): a downward scan of ``p0`` finds the
    bracket between trajectories that turn at a characteristic (``p0`` too large) and ones that
    reach the branch point ``|sxz| = tan(phi) szz`` (too small); bisection then pins ``p0`` to
    round-off. The separatrix runs into the surface node ``x = c z``, which for IFE is a
    characteristic (the surface is a slip line), approaching the universal slip-plane wing
    state ``szz = rho (c z - x) t (1 + 2 t^2)/(1 + t^2)``, ``sxz/szz = t/(1 + 2 t^2)``. The
    last sliver where the two bracketing trajectories disagree (``c - sigma`` ~ 1e-7) is filled
    linearly to zero stress at the surface.

    Returns a dict: ``sigma`` (``x/z`` from 0 to ``c``), ``p``, ``q`` (``szz, sxz`` over
    ``rho z``), ``p0``, ``load`` (``2 int p d sigma``, should be ``c``), ``sigma_matched``.
    Raises ``ValueError`` if no bracket is found (the bracket closes near phi = 45 deg; tested
    for phi <= 40 deg).
    """
    phi = _check_phi(phi)
    key = (round(phi, 15), int(npts))
    if key in _IFE_CACHE:
        return dict(_IFE_CACHE[key])
    c = 1.0 / math.tan(phi)
    hi = lo = None
    prev = None
    for p0 in np.arange(1.3, 0.2, -0.01):
        kind, _ = _ife_shoot(phi, float(p0))
        if kind == "R" and prev is not None and prev[0] == "D":
            lo, hi = float(p0), prev[1]
            break
        prev = (kind, float(p0))
    if lo is None:
        raise ValueError(f"no active IFE solution bracketed by shooting for phi = {phi!r} rad "
                         f"(the bracket closes near 45 degrees)")
    sol_lo = _ife_shoot(phi, lo)[1]
    sol_hi = _ife_shoot(phi, hi)[1]
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if not lo < mid < hi:
            break
        kind, sol = _ife_shoot(phi, mid)
        if kind == "R":
            lo, sol_lo = mid, sol
        elif kind == "D":
            hi, sol_hi = mid, sol
        else:
            lo = hi = mid
            sol_lo = sol_hi = sol
            break
    s_lo, p_lo, q_lo = _sample(sol_lo)
    s_hi, p_hi, q_hi = _sample(sol_hi)
    # the truth lies between the two bracketing trajectories: keep the lower one while they agree
    raw = s_lo <= s_hi[-1]
    dp = np.abs(np.interp(s_lo[raw], s_hi, p_hi) - p_lo[raw])
    dq = np.abs(np.interp(s_lo[raw], s_hi, q_hi) - q_lo[raw])
    bad = np.nonzero((dp > 1e-7) | (dq > 1e-7))[0]
    j = int(bad[0]) - 1 if bad.size else int(np.count_nonzero(raw)) - 1
    if j < 1 or s_lo[j] < 0.9 * c:
        raise ValueError(f"IFE shooting did not converge for phi = {phi!r}")
    s_a, p_a, q_a = float(s_lo[j]), float(p_lo[j]), float(q_lo[j])
    sigma = np.linspace(0.0, c, int(npts))
    p = np.where(sigma <= s_a, np.interp(sigma, s_lo, p_lo), p_a * (c - sigma) / (c - s_a))
    q = np.where(sigma <= s_a, np.interp(sigma, s_lo, q_lo), q_a * (c - sigma) / (c - s_a))
    p[-1] = q[-1] = 0.0
    from scipy.integrate import trapezoid  # np.trapezoid is numpy >= 2.0 only

    # exact integral of the (piecewise linear) sampled p, plus the linear tail
    keep = s_lo <= s_a
    load = 2.0 * (trapezoid(p_lo[keep], s_lo[keep]) + 0.5 * p_a * (c - s_a))
    w = ife_wing(phi)
    out = {"sigma": sigma, "p": p, "q": q, "p0": 0.5 * (lo + hi), "load": float(load),
           "sigma_matched": float(s_a), "c": c, "wing_ratio": w["b"], "wing_slope": w["a"]}
    _IFE_CACHE[key] = out
    return dict(out)


def similarity_args(x, z, rho):
    """Checked arguments of an RSF profile: ``(x, |x|/z, z, rho)`` (``x`` as an array)."""
    rho = _check_rho(rho)
    z = _finite("z", z)
    if z <= 0.0:
        raise ValueError(f"depth z must be > 0, got {z!r}")
    x = np.asarray(x, dtype=float)
    return x, np.abs(x) / z, z, rho


def ife_active_profile(x, z: float, phi: float, rho: float):
    """Active IFE stresses ``(szz, sxz)`` at ``x``, depth ``z`` (interpolated, RSF-scaled)."""
    sim = ife_active_similarity(phi)
    x, sig, z, rho = similarity_args(x, z, rho)
    inside = sig < sim["c"]
    p = np.where(inside, np.interp(sig, sim["sigma"], sim["p"]), 0.0)
    q = np.where(inside, np.interp(sig, sim["sigma"], sim["q"]), 0.0)
    return rho * z * p, rho * z * np.sign(x) * q


# ----------------------------------------------------------------------------- cones


def _cone_rhs(c0sq, mu, hoop):
    """The cone's similarity equations (theory/pile.py, "cones") for (p, q, F1', F2') =
    (szz, srz)/(rho z) and the weighted integrals F1 = int s p ds, F2 = int s q ds."""
    from .pile import hoop_stress

    def rhs(s, y):
        p, q = y[0], y[1]
        R = c0sq * p + mu * q
        X = float(hoop_stress(p, q, R, hoop))
        b1 = 1.0 - p - q / s
        b2 = -q - (R - X) / s
        det = s * s - mu * s - c0sq                 # det [[-s, 1], [c0^2, mu - s]]
        dp = ((mu - s) * b1 - b2) / det
        dq = (-c0sq * b1 - s * b2) / det
        return [dp, dq, s * p, s * q]

    return rhs


_CONE_CACHE: dict = {}


def cone_similarity(c: float, c0sq: float, mu: float, hoop: str = "uniaxial") -> dict:
    """The cone's RSF solution ``szz = rho z p(r/z)``, ``srz = rho z q(r/z)`` by scipy.

    Outer region ``l+ < s < c``: the similarity ODE integrated from the stress-free surface to
    the apex ray (``solve_ivp``, DOP853, rtol 1e-12; it stops 1e-9 c short of the ray, where
    the solution is continuous with a continuous slope). Inner region ``0 <= s < l+``: for a
    linear hoop closure the line regular on the axis, ``p = 1 - A (2 + (mu + kappa) s / c0^2)``,
    ``q = A s``, with ``A`` matched to the outer solution on the ray (and compared, in the tests,
    with the quadrature ``theory.pile.cone_amplitude``); for the nonlinear uniaxial closure
    (``c0^2 != 1``) the ODE shot from the axis, ``p(0) = p0``, ``q ~ (1 - p0) s / 2``, with
    ``p0`` found by brentq so that ``q`` is continuous on the ray. Returns a dict: ``l_plus``,
    ``l_minus``, ``p0`` (centre value over ``rho z``), ``A`` (NaN if nonlinear), ``kappa``
    (None if nonlinear), ``mismatch`` (``|p_in - p_out|`` on the ray: the check that both
    sides meet), ``load`` (``int_0^c s p ds``, which must be ``c^2/6``) and the callables
    ``pq(s)`` and ``F(s)`` (``(F1, F2)``, the weighted integrals from the axis)."""
    import warnings

    from scipy.integrate import solve_ivp
    from scipy.optimize import brentq

    from .pile import characteristic_slopes_c0sq, check_wedge, hoop_kappa

    key = (float(c), float(c0sq), float(mu), hoop)
    if key in _CONE_CACHE:
        return _CONE_CACHE[key]
    check_wedge(c, math.sqrt(c0sq), mu)
    kappa = hoop_kappa(c0sq, mu, hoop)
    lp, lm = characteristic_slopes_c0sq(c0sq, mu)
    rhs = _cone_rhs(c0sq, mu, hoop)
    gap = 1e-9 * c
    opts = dict(rtol=1e-12, atol=1e-15, method="DOP853", dense_output=True)
    outer = solve_ivp(rhs, [c, lp + gap], [0.0, 0.0, 0.0, 0.0], **opts)
    if outer.status != 0:
        raise FloatingPointError(f"cone similarity ODE failed: {outer.message}")
    # one Euler step back onto the ray (the slope is continuous there): error O(gap^r+), r+ > 1
    end = outer.y[:, -1] - gap * np.asarray(rhs(lp + gap, outer.y[:, -1]))
    po, qo, F1o, F2o = end
    if kappa is not None:
        A = qo / lp
        slope = (mu + kappa) / c0sq

        def inner(s):
            s = np.asarray(s, dtype=float)
            return 1.0 - A * (2.0 + slope * s), A * s

        def inner_F(s):
            s = np.asarray(s, dtype=float)
            return (0.5 * (1.0 - 2.0 * A) * s ** 2 - A * slope * s ** 3 / 3.0), A * s ** 3 / 3.0

        p_in_l = float(inner(lp)[0])
        p0 = 1.0 - 2.0 * A
    else:
        A = math.nan
        s0 = 1e-7 * lp

        def shoot(p0, dense=False):
            b = 0.5 * (1.0 - p0)
            y0 = [p0, b * s0, 0.5 * p0 * s0 ** 2, b * s0 ** 3 / 3.0]
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                return solve_ivp(rhs, [s0, lp - gap], y0, **{**opts, "dense_output": dense})

        # q on the ray falls from its maximum to 0 at p0 = 1 (the trivial column p = 1, q = 0):
        # scan down from p0 = 1 for the first bracket (p0 smaller still gives a spurious root
        # where the stress turns tensile)
        miss = lambda a: shoot(a).y[1, -1] - qo  # noqa: E731
        hi = 1.0 - 1e-9
        for lo in np.arange(0.95, 0.0, -0.05):
            if miss(lo) > 0.0:
                break
            hi = lo
        else:
            raise ValueError(f"no cone solution bracketed for c0^2 = {c0sq!r}, mu = {mu!r}, hoop = {hoop!r}")
        p0 = brentq(miss, lo, hi, xtol=1e-14, rtol=1e-13)
        sol = shoot(p0, dense=True)

        def inner(s):
            s = np.clip(np.asarray(s, dtype=float), s0, lp - gap)
            y = sol.sol(s)
            return y[0], y[1]

        def inner_F(s):
            s = np.asarray(s, dtype=float)
            y = sol.sol(np.clip(s, s0, lp - gap))
            return np.where(s < s0, 0.5 * p0 * s * s, y[2]), np.where(s < s0, 0.0, y[3])

        p_in_l = float(sol.y[0, -1] + gap * rhs(lp - gap, sol.y[:, -1])[0])
    Fl1, Fl2 = (float(v) for v in inner_F(lp))

    def pq(s):
        s = np.abs(np.asarray(s, dtype=float))
        pin, qin = inner(np.minimum(s, lp))
        yo = outer.sol(np.clip(s, lp + gap, c))
        p = np.where(s <= lp, pin, np.where(s < c, yo[0], 0.0))
        q = np.where(s <= lp, qin, np.where(s < c, yo[1], 0.0))
        return p, q

    def F(s):
        s = np.abs(np.asarray(s, dtype=float))
        fi1, fi2 = inner_F(np.minimum(s, lp))
        yo = outer.sol(np.clip(s, lp + gap, c))
        # the outer integrals run from the surface: F(s) = F(l+) + (F_out(s) - F_out(l+))
        f1 = np.where(s <= lp, fi1, Fl1 + yo[2] - F1o)
        f2 = np.where(s <= lp, fi2, Fl2 + yo[3] - F2o)
        return f1, f2

    out = {"l_plus": lp, "l_minus": lm, "c": float(c), "kappa": kappa, "A": A, "p0": p0,
           "mismatch": abs(p_in_l - po), "load": Fl1 - F1o, "pq": pq, "F": F}
    _CONE_CACHE[key] = out
    return out


def cone_profile(x, z: float, c: float, c0sq: float, mu: float, rho: float, hoop: str = "uniaxial"):
    """Cone stresses ``(szz, srz)`` at signed distances ``x`` from the axis (``srz`` odd), depth ``z``."""
    sim = cone_similarity(c, c0sq, mu, hoop)
    x, _, z, rho = similarity_args(x, z, rho)
    p, q = sim["pq"](x / z)
    return rho * z * p, rho * z * np.sign(x) * q


def cone_cell_averages(edges, z: float, c: float, c0sq: float, mu: float, rho: float,
                       hoop: str = "uniaxial"):
    """The cone's ``(szz, srz)`` averaged over each cell ``[edges[i], edges[i+1]]`` with the weight
    ``|x|``, ``int |x| s dx / int |x| dx``: what the finite-volume march holds (it marches
    ``|x|`` times the stresses). The cells must not straddle the axis."""
    sim = cone_similarity(c, c0sq, mu, hoop)
    edges = np.asarray(edges, dtype=float)
    a, b = edges[:-1], edges[1:]
    if np.any((a < 0.0) & (b > 0.0)):
        raise ValueError("a cell straddles the axis x = 0")
    z = float(z)
    lo, hi = np.minimum(np.abs(a), np.abs(b)) / z, np.maximum(np.abs(a), np.abs(b)) / z
    F1h, F2h = sim["F"](hi)
    F1l, F2l = sim["F"](lo)
    den = 0.5 * (hi * hi - lo * lo)
    sg = np.sign(a + b)
    return rho * z * (F1h - F1l) / den, rho * z * sg * (F2h - F2l) / den
