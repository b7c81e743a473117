"""IFE (Mohr-Coulomb everywhere) limit states of the wedge at repose: active and passive.

docs/physics.md section 7.9. Every stress state at incipient failure is written through the
mean stress ``P`` and the angle ``psi`` of the major principal axis from the downward vertical
(towards ``+x``):

    szz = P (1 + sin(phi) cos 2psi),   sxx = P (1 - sin(phi) cos 2psi),   sxz = P sin(phi) sin 2psi

so the yield function is 1 identically and the two roots of the closure (``ife_sxx``) are the
two sides of ``cos 2psi = -sin(phi)``: ``psi < pi/4 + phi/2`` the active (``-``) root,
``psi > pi/4 + phi/2`` the passive (``+``) one. With RSF scaling ``P = rho z Pi(s)``, ``s = x/z``,
the equilibrium equations become a 2x2 linear system for ``(Pi', psi')`` (``_coefficients``),
regular where the closure's square root vanishes (the branch switch is smooth in ``psi``) and
singular only on the slip-line characteristics ``s = tan(psi -+ (pi/4 - phi/2))``.

The free surface ``s = c`` is stress-free; there the stresses vanish linearly in ``c - s`` and
equilibrium allows exactly one state at failure, on the active root: the wing state
``psi = pi/4 - phi/2``, ``szz = rho (c z - x) a``, ``sxz = b szz`` with ``b = t/(1 + 2 t^2)``,
``a = 1/(c - b)``, ``t = tan(phi)``. It is an exact solution of the similarity equations on any
interval reaching the surface.

Passive solution. From the axis on the passive root (``psi = pi/2``) every trajectory meets the
characteristic ``s = tan(psi - pi/4 + phi/2)`` where the numerators do not vanish: it cannot be
crossed with continuous stress (``passive_turning_point``). The passive solution therefore has a
stress discontinuity (the matching plane) on a ray ``s = s_m``, where the traction on the ray,
``(sxx - s_m sxz, sxz - s_m szz)``, is continuous. ``ife_passive_similarity`` takes the outer
region to be the exact wing state: the two traction conditions then fix the axis value ``Pi(0)``
and ``s_m``. This is one member of a one-parameter family: with ``s_m`` free, the outer state
behind the plane can instead be shot to the surface node as the active solution is
(``passive_outer_bracket`` shows the bracket). The seed does not say which member it draws.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from scipy.optimize import brentq

from .pile import _check_phi, osl_profile, slip_plane_c0sq
from .pile_numerics import ife_active_profile, ife_wing, similarity_args

__all__ = ["mohr_coulomb_stresses", "ife_wing", "ife_passive_similarity", "ife_passive_profile",
           "passive_turning_point", "passive_outer_bracket", "ife_bounds"]


def mohr_coulomb_stresses(P, psi, phi: float):
    """``(szz, sxz, sxx)`` of the state at failure with mean stress ``P`` and major axis ``psi``."""
    s = math.sin(phi)
    P, psi = np.asarray(P, dtype=float), np.asarray(psi, dtype=float)
    C, S = np.cos(2.0 * psi), np.sin(2.0 * psi)
    return P * (1.0 + s * C), P * s * S, P * (1.0 - s * C)


def _coefficients(phi, sig, P, psi):
    """``M (Pi', psi') = rhs`` of the two equilibrium equations in RSF form, as (M, rhs)."""
    s = math.sin(phi)
    C, S = math.cos(2.0 * psi), math.sin(2.0 * psi)
    # p - s p' + q' = 1 and q - s q' + g' = 0 with p, q, g = szz, sxz, sxx over rho z
    m = ((s * S - sig * (1.0 + s * C), 2.0 * P * s * (C + sig * S)),
         ((1.0 - s * C) - sig * s * S, 2.0 * P * s * (S - sig * C)))
    return m, (1.0 - P * (1.0 + s * C), -P * s * S)


def _rhs(phi):
    """The autonomous form ``d(s, Pi, psi)/dtau = (det M, Cramer numerators)``: a characteristic
    (``det M = 0``) is a turning point of ``s(tau)`` instead of a blow-up."""
    def f(tau, y):
        (a11, a12), (a21, a22) = (m := _coefficients(phi, *y))[0]
        b1, b2 = m[1]
        return [a11 * a22 - a12 * a21, b1 * a22 - a12 * b2, a11 * b2 - a21 * b1]
    return f


def _shoot(phi, y0, rtol=1e-12):
    """Integrate from ``y0 = (s, Pi, psi)`` with ``s`` increasing until a characteristic turns it
    (or ``Pi`` reaches 0); returns the dense ``solve_ivp`` solution in ``tau``."""
    from scipy.integrate import solve_ivp

    f = _rhs(phi)
    sign = 1.0 if f(0.0, y0)[0] > 0.0 else -1.0

    def g(tau, y):
        return [sign * v for v in f(tau, y)]

    def turn(tau, y):
        return g(tau, y)[0]

    def empty(tau, y):
        return y[1] - 1e-12

    turn.terminal = empty.terminal = True
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return solve_ivp(g, [0.0, 1e5], list(y0), events=(turn, empty), rtol=rtol, atol=1e-14,
                         method="DOP853", dense_output=True)


def _tau_at(sol, sig, hi=None):
    """The parameter ``tau`` at which the trajectory ``sol`` reaches ``s = sig`` (before turning;
    ``hi``: an upper bracket, the end of the trajectory by default)."""
    return brentq(lambda u: sol.sol(u)[0] - sig, sol.t[0], sol.t[-1] if hi is None else hi, xtol=1e-15, rtol=1e-14)


def _at(sol, sig):
    """The state ``(s, Pi, psi)`` where the trajectory ``sol`` reaches ``s = sig`` (before turning)."""
    return sol.sol(_tau_at(sol, sig))


def passive_turning_point(phi: float, Pi0: float) -> dict:
    """Shoot the passive root from the axis, ``(s, Pi, psi) = (0, Pi0, pi/2)``, to where it meets a
    characteristic; returns ``s``, ``Pi``, ``psi`` there, the characteristic's slope and the two
    numerators (nonzero: the characteristic cannot be crossed continuously)."""
    phi = _check_phi(phi)
    sol = _shoot(phi, (0.0, float(Pi0), math.pi / 2.0))
    y = sol.y[:, -1]
    f = _rhs(phi)(0.0, y)
    return {"s": float(y[0]), "Pi": float(y[1]), "psi": float(y[2]),
            "slope": math.tan(y[2] - (math.pi / 4.0 - phi / 2.0)),
            "det": float(f[0]), "numerators": (float(f[1]), float(f[2])), "turned": len(sol.t_events[0]) > 0}


def _traction(sig, szz, sxz, sxx):
    """Traction on the ray ``x = sig z`` (normal ``(1, -sig)``): ``(sxx - sig sxz, sxz - sig szz)``."""
    return sxx - sig * sxz, sxz - sig * szz


def _wing_stresses(phi, sig):
    w = ife_wing(phi)
    p = w["a"] * (w["c"] - np.asarray(sig, dtype=float))
    return p, w["b"] * p, w["c"] * w["b"] * p


_PASSIVE_CACHE: dict = {}


def ife_passive_similarity(phi: float, npts: int = 2001) -> dict:
    """Passive IFE wedge solution: passive root inside a matching plane ``s_m``, wing state outside.

    Solves the two traction conditions at the plane for ``(Pi(0), s_m)`` (scipy ``fsolve`` from a
    scan of ``Pi(0)``), with the inner trajectory integrated by ``_shoot`` (DOP853, rtol 1e-12).
    Returns a dict: ``sigma`` (``x/z``, 0..c; ``s_m`` appears twice, inner then outer value),
    ``p, q, sxx`` (``szz, sxz, sxx`` over ``rho z``), ``psi``, ``Pi0``, ``p0`` (the centre value
    ``szz(0)/(rho z)``), ``sigma_m``, ``p_in, p_out`` (``szz`` on both sides of the plane),
    ``load`` (``2 int p ds`` by quadrature, must be ``c``),
    ``sigma_switch`` (where the inner region passes continuously from the passive to the active
    root, ``psi = pi/4 + phi/2``, NaN if it stays passive up to the plane, as at 30 degrees),
    ``sigma_turn`` (where the inner trajectory would meet the characteristic, beyond ``s_m``).
    The traction conditions are solved to 1e-10 (else ValueError).
    """
    from scipy.optimize import fsolve

    phi = _check_phi(phi)
    key = (round(phi, 15), int(npts))
    if key in _PASSIVE_CACHE:
        return dict(_PASSIVE_CACHE[key])
    w = ife_wing(phi)
    c = w["c"]

    def mismatch(sol, sig):
        if not 0.0 < sig < sol.y[0, -1]:
            return None
        _, P, psi = _at(sol, sig)
        inner = _traction(sig, *mohr_coulomb_stresses(P, psi, phi))
        outer = _traction(sig, *_wing_stresses(phi, sig))
        return [inner[1] - outer[1], inner[0] - outer[0]]

    def shoot(Pi0):
        return _shoot(phi, (0.0, float(Pi0), math.pi / 2.0))

    # coarse scan for a starting point: the smallest residual over (Pi0, s)
    best = None
    for Pi0 in np.linspace(0.1, 1.5, 29):
        sol = shoot(Pi0)
        for sig in np.linspace(0.02, 0.98, 25) * sol.y[0, -1]:
            r = mismatch(sol, float(sig))
            if r is not None and (best is None or math.hypot(*r) < best[0]):
                best = (math.hypot(*r), float(Pi0), float(sig))

    def F(v):
        r = mismatch(shoot(v[0]), float(v[1]))
        return [1e3, 1e3] if r is None else r

    (Pi0, sm), info, ier, msg = fsolve(F, [best[1], best[2]], full_output=True, xtol=1e-13)
    sol = shoot(Pi0)
    res = mismatch(sol, float(sm))
    if ier != 1 or res is None or max(abs(v) for v in res) > 1e-10:
        raise ValueError(f"no passive IFE matching plane found for phi = {phi!r} rad ({msg})")
    sigma_turn = float(sol.y[0, -1])
    # the inner region sampled in s: invert s(tau), monotone before the turning point
    tau_m = _tau_at(sol, sm)
    n_in = max(3, int(round(npts * sm / c)))
    s_grid = np.linspace(0.0, sm, n_in)
    taus = [0.0] + [_tau_at(sol, v, tau_m) for v in s_grid[1:-1]]
    _, P_g, psi_g = sol.sol(np.array(taus + [tau_m]))
    p_i, q_i, g_i = mohr_coulomb_stresses(P_g, psi_g, phi)
    s_out = np.linspace(sm, c, max(3, int(npts) - n_in))
    p_o, q_o, g_o = _wing_stresses(phi, s_out)
    psi_o = np.full_like(s_out, w["psi"])
    p_o[-1] = q_o[-1] = g_o[-1] = 0.0
    # exact integral: inner by quadrature of the dense solution, outer the wing's triangle
    from scipy.integrate import quad

    def p_of(s):
        u = _tau_at(sol, s, tau_m) if s > 0 else 0.0
        return float(mohr_coulomb_stresses(*sol.sol(u)[1:], phi)[0])

    load_quad = quad(p_of, 0.0, sm, epsabs=1e-12, epsrel=1e-11, limit=200)[0]
    load = 2.0 * (load_quad + 0.5 * w["a"] * (c - sm) ** 2)
    # the continuous switch of root inside the inner region, where psi = pi/4 + phi/2, if any
    psi_b = math.pi / 4.0 + phi / 2.0
    switch = math.nan
    if sol.sol(tau_m)[2] < psi_b:
        switch = float(sol.sol(brentq(lambda u: sol.sol(u)[2] - psi_b, 0.0, tau_m, xtol=1e-15))[0])
    out = {"sigma_switch": switch, "sigma": np.concatenate([s_grid, s_out]), "p": np.concatenate([p_i, p_o]),
           "q": np.concatenate([q_i, q_o]), "sxx": np.concatenate([g_i, g_o]),
           "psi": np.concatenate([psi_g, psi_o]), "Pi0": float(Pi0), "p0": float(p_i[0]),
           "sigma_m": float(sm), "p_in": float(p_i[-1]), "p_out": float(p_o[0]),
           "load": float(load), "sigma_turn": sigma_turn, "c": c, "n_inner": n_in}
    _PASSIVE_CACHE[key] = out
    return dict(out)



def ife_passive_profile(x, z: float, phi: float, rho: float):
    """Passive IFE stresses ``(szz, sxz)`` at ``x``, depth ``z`` (``sxz`` odd; the inner value on the
    matching plane itself)."""
    sim = ife_passive_similarity(phi)
    x, sig, z, rho = similarity_args(x, z, rho)
    n = sim["n_inner"]
    s_i, p_i, q_i = sim["sigma"][:n], sim["p"][:n], sim["q"][:n]
    pw, qw, _ = _wing_stresses(phi, sig)
    inner = sig <= sim["sigma_m"]
    p = np.where(inner, np.interp(sig, s_i, p_i), np.where(sig < sim["c"], pw, 0.0))
    q = np.where(inner, np.interp(sig, s_i, q_i), np.where(sig < sim["c"], qw, 0.0))
    return rho * z * p, rho * z * np.sign(x) * q


def _jump(phi, sig, P, psi):
    """The states at failure behind a stress discontinuity on the ray ``s = sig`` from ``(P, psi)``:
    the roots other than ``psi`` itself of traction continuity, as ``[(P', psi'), ...]`` with
    ``P' > 0``."""
    s = math.sin(phi)
    tx, tz = _traction(sig, *mohr_coulomb_stresses(P, psi, phi))

    def h(u):
        C, S = math.cos(2.0 * u), math.sin(2.0 * u)
        return tz * ((1.0 - s * C) - sig * s * S) - tx * (s * S - sig * (1.0 + s * C))

    grid = np.linspace(-math.pi / 2.0, math.pi / 2.0, 1441)
    hv = [h(u) for u in grid]
    out = []
    for i in range(len(grid) - 1):
        if hv[i] * hv[i + 1] < 0.0:
            u = brentq(h, grid[i], grid[i + 1], xtol=1e-15)
            C, S = math.cos(2.0 * u), math.sin(2.0 * u)
            Pn = tz / (s * S - sig * (1.0 + s * C))
            if Pn > 0.0 and abs(math.remainder(u - psi, math.pi)) > 1e-7:
                out.append((float(Pn), float(u)))
    return out


def passive_outer_bracket(phi: float, sigma_m: float, Pi0s) -> list:
    """For a matching plane at ``s = sigma_m`` and each axis value ``Pi0``: jump from the passive
    inner state to the state behind the plane and shoot on towards the surface; returns
    ``(Pi0, psi_behind, psi_end, s_end)`` per ``Pi0`` (``None`` entries when the inner trajectory
    turns before ``sigma_m``). The outer trajectory ends at a characteristic with ``psi`` either
    above or below the wing's ``pi/4 - phi/2``; a sign change of ``psi_end - psi_wing`` between two
    ``Pi0`` brackets a passive solution with its plane at ``sigma_m``."""
    phi = _check_phi(phi)
    out = []
    for Pi0 in Pi0s:
        sol = _shoot(phi, (0.0, float(Pi0), math.pi / 2.0))
        if sol.y[0, -1] <= sigma_m:
            out.append(None)
            continue
        _, P, psi = _at(sol, sigma_m)
        behind = [j for j in _jump(phi, sigma_m, P, psi) if j[1] < math.pi / 4.0 + phi / 2.0]
        if not behind:
            out.append(None)
            continue
        Pn, psin = behind[0]
        end = _shoot(phi, (sigma_m, Pn, psin), rtol=1e-11).y[:, -1]
        out.append((float(Pi0), psin, float(end[2]), float(end[0])))
    return out


def ife_bounds(phi: float, n: int = 4001, tol: float = 1e-6) -> dict:
    """BCC at the slip plane (``c0^2 = 1/(1 + 2 tan^2 phi)``) against the active and passive IFE
    profiles on ``x/(c z)`` in ``[0, 1]``: ``xi``, ``bcc``, ``active``, ``passive``, ``below``,
    ``above`` (where BCC lies below both, or above both, by more than ``tol``), ``outside``: the
    intervals ``(xi_from, xi_to)`` of ``below | above``, and ``max_excursion`` (the largest distance
    from the band, over ``rho z``)."""
    phi = _check_phi(phi)
    c = 1.0 / math.tan(phi)
    xi = np.linspace(0.0, 1.0, int(n))
    x = xi * c
    bcc = osl_profile(x, 1.0, c, math.sqrt(slip_plane_c0sq(phi)), 0.0, 1.0)[0]
    act = ife_active_profile(x, 1.0, phi, 1.0)[0]
    pas = ife_passive_profile(x, 1.0, phi, 1.0)[0]
    lo, hi = np.minimum(act, pas), np.maximum(act, pas)
    below, above = bcc < lo - tol, bcc > hi + tol
    flag = below | above
    edges = np.flatnonzero(np.diff(np.concatenate([[0], flag.astype(int), [0]])))
    outside = [(float(xi[a]), float(xi[b - 1])) for a, b in zip(edges[::2], edges[1::2])]
    exc = np.where(below, lo - bcc, np.where(above, bcc - hi, 0.0))
    return {"xi": xi, "bcc": bcc, "active": act, "passive": pas, "below": below, "above": above,
            "outside": outside, "max_excursion": float(exc.max())}
