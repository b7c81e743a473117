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

Stretch: the active IFE (Mohr-Coulomb everywhere, seed eq. ife) wedge solution, which is
nonlinear, is found by shooting the similarity ODE from the axis (``ife_active_similarity``).
"""

from __future__ import annotations

import math

import numpy as np

from .pile import _check_phi, _check_rho, _finite, base_load, check_wedge, osl_cell_averages

__all__ = ["solve_wedge", "l1_error", "convergence_study", "fit_order", "ife_sxx", "ife_active_similarity",
           "ife_active_profile"]


def solve_wedge(c: float, c0: float, mu: float, rho: float, z: float, nx: int, *,
                cfl: float = 0.9, limiter: str | None = "mc", pad: int = 3,
                enforce_surface: bool = True, return_info: bool = False):
    """March the OSL wedge problem from the apex to depth ``z``; return ``(x, szz, sxz)``.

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
    P, S, loss = march_wedge(c, c0 * c0, mu, rho, dx, dz, nsteps, ntot, limiter=limiter,
                             enforce_surface=enforce_surface, z_end=z)
    P, S, surface_loss = P[:, 0], S[:, 0], float(loss[0])

    sl_ = slice(pad, pad + nx)
    x = xc[sl_]
    szz = P[sl_].copy()
    sxz = S[sl_].copy()
    if not (np.all(np.isfinite(szz)) and np.all(np.isfinite(sxz))):
        raise FloatingPointError("solve_wedge produced non-finite stresses")
    if return_info:
        info = {
            "edges": edges[pad:pad + nx + 1].copy(), "dx": dx, "dz": dz, "steps": nsteps,
            "cfl": dz / dx * smax, "load": float(np.sum(P)) * dx,
            "exact_load": base_load(c, z, rho),
            "surface_loss": surface_loss, "l_plus": lp, "l_minus": lm,
        }
        return x, szz, sxz, info
    return x, szz, sxz


def l1_error(c: float, c0: float, mu: float, rho: float, z: float, nx: int, **kw):
    """Relative L1 errors of ``solve_wedge`` against the exact OSL cell averages.

    Returns ``(err_szz, err_sxz)``, each ``sum |U_num - U_exact| dx / (rho c z^2)``.
    """
    x, szz, sxz, info = solve_wedge(c, c0, mu, rho, z, nx, return_info=True, **kw)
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
    t = math.tan(phi)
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
    out = {"sigma": sigma, "p": p, "q": q, "p0": 0.5 * (lo + hi), "load": float(load),
           "sigma_matched": float(s_a), "c": c, "wing_ratio": t / (1.0 + 2.0 * t * t),
           "wing_slope": t * (1.0 + 2.0 * t * t) / (1.0 + t * t)}
    _IFE_CACHE[key] = out
    return dict(out)


def ife_active_profile(x, z: float, phi: float, rho: float):
    """Active IFE stresses ``(szz, sxz)`` at ``x``, depth ``z`` (interpolated, RSF-scaled)."""
    sim = ife_active_similarity(phi)
    rho = _check_rho(rho)
    z = _finite("z", z)
    if z <= 0.0:
        raise ValueError(f"depth z must be > 0, got {z!r}")
    x = np.asarray(x, dtype=float)
    sig = np.abs(x) / z
    inside = sig < sim["c"]
    p = np.where(inside, np.interp(sig, sim["sigma"], sim["p"]), 0.0)
    q = np.where(inside, np.interp(sig, sim["sigma"], sim["q"]), 0.0)
    return rho * z * p, rho * z * np.sign(x) * q
