"""Numerical wedge solver for the OSL stress closure: a depth-marching finite-volume scheme.

It solves, without using the closed form,

    d_z U + d_x F(U, x) = (rho chi(x, z), 0),    U = (szz, sxz),
    F = A(x) U = (sxz, c0^2 szz + mu sign(x) sxz),

on a fixed x-grid covering the base ``|x| <= c z`` (plus a few always-empty cells), marching
in depth from ``U = 0`` at the apex. ``chi`` is the indicator of the pile ``|x| < c z'``.

Free surfaces. The surfaces move outward at speed ``c``, faster than every characteristic
(``c > l+`` is required), so the wedge solution extended by zero is the whole-line solution with
the source restricted to the pile: no information crosses the surface outward. The scheme
therefore (i) adds the weight only where there is pile, using the exact space-depth integral of
``chi`` over each cell and step (the pile grows through the grid), and (ii) holds every cell
lying entirely outside the pile at zero stress after each step (``enforce_surface``; what that
removes is reported as ``surface_loss``: zero when the numerical stencil cannot outrun the
surface, else O(dx), e.g. 2e-5 of the load for FPA at phi = 30 deg, nx = 400; pass
``enforce_surface=False`` to keep the load exact to round-off instead).

The axis. ``x = 0`` is a cell interface, where ``A`` jumps: the left cells use
``A(-) = [[0, 1], [c0^2, -mu]]`` (slopes ``-l-, -l+``), the right ones
``A(+) = [[0, 1], [c0^2, mu]]`` (slopes ``l+, l-``). The f-wave method (LeVeque, Bale et al.
2002) splits the flux jump ``F(U_R, +) - F(U_L, -)`` at every interface into a left-going wave
along the negative-slope eigenvector of the *left* cell and a right-going one along the
positive-slope eigenvector of the *right* cell. That is the exact Riemann solution of the
spatially varying linear flux (flux continuous across the axis, the stationary contact of the
``mu != 0`` case), and it keeps the scheme exactly conservative.

Order. ``limiter=None`` is the first-order Godunov (upwind) scheme; a limiter name gives the
wave-propagation high-resolution correction (second order where the solution is smooth). The
exact solution is continuous and piecewise linear with kinks on the axis, on the rays
``x = +-l+ z`` and at the surfaces, so the measured L1 order is about 1 for Godunov (it smears
each kink over ``~sqrt(dx z)``) and 1.4-1.75 with the MC limiter, which clips the kinks that are
local extrema (the FPA / ``mu < 0`` maximum at ``x = l+ z``); see ``convergence_study`` and
tests/test_pile.py for the measured values.

Random media. ``march_wedge`` is the same march on an explicit grid, with an optional
``c0^2`` per cell and step (the stochastic wave equation in the pile, issue 8): it is the numpy
twin of the engine's numba kernel (mcwave/models/pile.py), and ``solve_wedge`` calls it.

Stretch: the active IFE (Mohr-Coulomb everywhere, seed eq. ife) wedge solution, which is
nonlinear, is found by shooting the similarity ODE from the axis (``ife_active_similarity``).
"""

from __future__ import annotations

import math

import numpy as np

from .closed_form import _check_phi, _check_rho, _finite, base_load, check_wedge, osl_cell_averages

__all__ = ["solve_wedge", "march_wedge", "wedge_edges", "cell_slopes", "l1_error",
           "convergence_study", "fit_order", "LIMITERS", "ife_sxx", "ife_active_similarity",
           "ife_active_profile"]


def _minmod(t):
    return np.maximum(0.0, np.minimum(1.0, t))


def _superbee(t):
    return np.maximum(0.0, np.maximum(np.minimum(1.0, 2.0 * t), np.minimum(2.0, t)))


def _mc(t):
    return np.maximum(0.0, np.minimum(np.minimum(0.5 * (1.0 + t), 2.0), 2.0 * t))


def _vanleer(t):
    return (t + np.abs(t)) / (1.0 + np.abs(t))


LIMITERS = {"minmod": _minmod, "superbee": _superbee, "mc": _mc, "vanleer": _vanleer}


def _pile_area(a, b, z0, z1, c):
    """Exact area of ``{(x, z'): a < x < b, z0 < z' < z1, |x| < c z'}`` for cells not straddling 0.

    For ``0 <= a < b`` the overlap length at depth ``z'`` is ``clip(c z' - a, 0, b - a)``, whose
    integral over ``z'`` is ``[H(c z1 - a) - H(c z0 - a)]/c`` with ``H`` the antiderivative of
    ``clip(y, 0, w)``. Cells with ``b <= 0`` are mirrored.
    """
    lo = np.where(a >= 0.0, a, -b)
    w = b - a

    def H(y):
        return np.where(y <= 0.0, 0.0, np.where(y < w, 0.5 * y * y, 0.5 * w * w + w * (y - w)))

    return (H(c * z1 - lo) - H(c * z0 - lo)) / c


def wedge_edges(ntot: int, dx: float) -> np.ndarray:
    """Cell edges of the marching grid: ``ntot`` (even) cells of width ``dx``, ``x = 0`` an edge."""
    return (np.arange(ntot + 1) - ntot / 2) * dx  # edges[ntot/2] == 0 exactly


def cell_slopes(c0sq, mu: float):
    """Characteristic slopes ``(l+, l-)`` of the right-side matrix for each cell's ``c0^2``.

    ``l+ = (mu + sqrt(mu^2 + 4 c0^2))/2``, ``l- = -c0^2/l+`` (no cancellation), elementwise."""
    lp = 0.5 * (mu + np.sqrt(mu * mu + 4.0 * c0sq))
    return lp, -c0sq / lp


def march_wedge(c: float, c0sq, mu: float, rho: float, dx: float, dz: float, nsteps: int,
                ntot: int, *, limiter: str | None = "mc", enforce_surface: bool = True,
                z_end: float | None = None, c0sq_at=None):
    """The depth march of ``solve_wedge`` on an explicit grid; returns ``(P, S, surface_loss)``.

    ``ntot`` (even) cells of width ``dx`` centred on the axis (``wedge_edges``), ``nsteps``
    steps of ``dz`` from the apex; step ``n`` goes from ``n dz`` to ``(n + 1) dz`` (the last one
    to ``z_end`` if given). ``P, S`` (``szz, sxz`` cell averages) have shape ``(ntot, B)`` and
    ``surface_loss`` shape ``(B,)``. The closure is ``sxx = c0^2 szz + mu sign(x) sxz`` with
    ``c0^2 = c0sq`` (a number, B = 1), or, for a random medium, ``c0^2 = c0sq_at(n)``, an array
    ``(ntot, B)`` of each cell's ``c0^2`` during step ``n`` (B realisations at once). With a
    varying ``c0^2`` the f-wave split still uses the left cell's left-going and the right
    cell's right-going eigenvector, so the scheme stays exactly conservative. This is the
    numpy twin of the engine's kernel (mcwave/models/pile.py). No validation: callers check.
    """
    edges = wedge_edges(ntot, dx)
    xc = 0.5 * (edges[1:] + edges[:-1])
    left, right = edges[:-1], edges[1:]
    inner_edge = np.where(xc > 0.0, left, -right)  # edge nearest the axis, as |x|
    side = np.where(xc > 0.0, 1.0, -1.0)
    nu = dz / dx
    limit = LIMITERS[limiter] if limiter is not None else None
    mu_cell = (mu * side)[:, None]
    sl = side[:-1, None]
    sr = side[1:, None]

    def waves_geometry(c0sq_cells):
        lp, lm = cell_slopes(c0sq_cells, mu)
        # interface j sits between cells j and j+1: the left-going wave takes the negative
        # slope of the left cell's matrix, the right-going one the positive slope of the right's
        s1 = np.where(sl > 0, lm[:-1], -lp[:-1])  # < 0
        s2 = np.where(sr > 0, lp[1:], -lm[1:])  # > 0
        k1 = 0.5 * (-1.0) * (1.0 - nu * np.abs(s1))  # sign(s1) (1 - nu|s1|)/2
        k2 = 0.5 * (1.0 - nu * np.abs(s2))
        return s1, s2, 1.0 / (s2 - s1), k1, k2

    if c0sq_at is None:
        c0sq_cells = np.full((ntot, 1), float(c0sq))
        geometry = waves_geometry(c0sq_cells)
        B = 1
    else:
        B = np.shape(c0sq_at(0))[1]
    P = np.zeros((ntot, B))
    S = np.zeros((ntot, B))
    surface_loss = np.zeros(B)
    zero_row = np.zeros((1, B))

    def add_source(za, zb):
        P[:] += (rho * _pile_area(left, right, za, zb, c) / dx)[:, None]

    for n in range(nsteps):
        if c0sq_at is not None:
            c0sq_cells = np.asarray(c0sq_at(n), dtype=float)
            geometry = waves_geometry(c0sq_cells)
        s1, s2, inv_ds, k1, k2 = geometry
        z0 = n * dz
        z1 = (n + 1) * dz if (z_end is None or n + 1 < nsteps) else z_end
        zm = 0.5 * (z0 + z1)
        add_source(z0, zm)

        f0 = S
        f1 = c0sq_cells * P + mu_cell * S
        d0 = f0[1:] - f0[:-1]
        d1 = f1[1:] - f1[:-1]
        b2 = (d1 - s1 * d0) * inv_ds
        b1 = d0 - b2
        # first-order fluctuations: Z1 = b1 (1, s1) into cell j, Z2 = b2 (1, s2) into cell j+1
        dP = np.zeros((ntot, B))
        dS = np.zeros((ntot, B))
        dP[:-1] += b1
        dS[:-1] += b1 * s1
        dP[1:] += b2
        dS[1:] += b2 * s2
        if limit is not None:
            # limit each wave against the same family at the upwind interface (projection)
            z1a, z1b = b1, b1 * s1
            z2a, z2b = b2, b2 * s2
            n1 = z1a * z1a + z1b * z1b
            n2 = z2a * z2a + z2b * z2b
            # family 1 (left-going): upwind interface is j+1
            up1a = np.concatenate([z1a[1:], zero_row])
            up1b = np.concatenate([z1b[1:], zero_row])
            th1 = np.divide(up1a * z1a + up1b * z1b, n1, out=np.zeros_like(n1), where=n1 > 0)
            # family 2 (right-going): upwind interface is j-1
            up2a = np.concatenate([zero_row, z2a[:-1]])
            up2b = np.concatenate([zero_row, z2b[:-1]])
            th2 = np.divide(up2a * z2a + up2b * z2b, n2, out=np.zeros_like(n2), where=n2 > 0)
            l1 = limit(th1) * k1
            l2 = limit(th2) * k2
            ftP = l1 * z1a + l2 * z2a
            ftS = l1 * z1b + l2 * z2b
            # correction flux at interface j: cell j loses, cell j+1 gains
            dP[:-1] += ftP
            dS[:-1] += ftS
            dP[1:] -= ftP
            dS[1:] -= ftS
        P -= nu * dP
        S -= nu * dS

        add_source(zm, z1)
        if enforce_surface:
            out = inner_edge >= c * z1
            surface_loss += np.sum(P[out], axis=0) * dx
            P[out] = 0.0
            S[out] = 0.0
    return P, S, surface_loss


def solve_wedge(c: float, c0: float, mu: float, rho: float, z: float, nx: int, *,
                cfl: float = 0.9, limiter: str | None = "mc", pad: int = 3,
                enforce_surface: bool = True, return_info: bool = False):
    """March the OSL wedge problem from the apex to depth ``z``; return ``(x, szz, sxz)``.

    ``nx`` (even, >= 4) cells cover the base ``[-c z, c z]``; ``x`` are their centres and
    ``szz, sxz`` the cell averages at depth ``z``. The step is ``dz = cfl dx / max(l+, |l-|)``,
    shortened so that the last step ends at ``z``. ``limiter``: ``None`` (first-order Godunov)
    or one of ``LIMITERS`` (high resolution). ``pad`` empty cells are added on each side.
    ``return_info=True`` also returns a dict (edges, dx, dz, steps, load, surface_loss, ...).

    Raises ``ValueError`` for an ill-posed wedge (see ``closed_form.check_wedge``), a bad grid
    (odd or too small ``nx``), ``cfl`` outside (0, 1] or an unknown limiter.
    """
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
    if limiter is not None and limiter not in LIMITERS:
        raise ValueError(f"unknown limiter {limiter!r}; use None or one of {sorted(LIMITERS)}")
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
