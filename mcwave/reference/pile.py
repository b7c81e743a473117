"""Numpy twin of the pile engine's kernel: the depth-marching finite-volume scheme ``march_wedge``.

It solves, without using the closed form (mcwave/theory/pile.py),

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
local extrema (the FPA / ``mu < 0`` maximum at ``x = l+ z``); see
theory/pile_numerics.py's ``convergence_study`` and tests/test_pile.py for the measured values.

Random media. ``march_wedge`` marches on an explicit grid, with an optional ``c0^2`` per cell
and step (the stochastic wave equation in the pile, issue 8): it is the numpy twin of the
engine's numba kernel (mcwave/models/pile.py, compared in tests/test_pile_engine.py), and
theory/pile_numerics.py's ``solve_wedge`` calls it.

Cones. ``march_wedge(..., geometry="cone")`` marches the axisymmetric pile on a diameter of its
base with ``_cone_step`` (MUSCL-Hancock on the stresses, face fluxes times the faces' ``|x|``;
docs/physics.md section 7.7), the numpy twin of the kernel's ``_cone_step``.
"""

from __future__ import annotations

import numpy as np

from ..theory.pile import LIMITERS, characteristic_slopes_c0sq

__all__ = ["march_wedge", "wedge_edges", "LIMITER_FUNCTIONS"]


def _minmod(t):
    return np.maximum(0.0, np.minimum(1.0, t))


def _superbee(t):
    return np.maximum(0.0, np.maximum(np.minimum(1.0, 2.0 * t), np.minimum(2.0, t)))


def _mc(t):
    return np.maximum(0.0, np.minimum(np.minimum(0.5 * (1.0 + t), 2.0), 2.0 * t))


def _vanleer(t):
    return (t + np.abs(t)) / (1.0 + np.abs(t))


# by name, in the order of theory.pile.LIMITERS (whose "none" is limiter=None here)
LIMITER_FUNCTIONS = dict(zip(LIMITERS[1:], (_minmod, _superbee, _mc, _vanleer)))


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


def _cone_moment(a, b, z0, z1, c):
    """Exact ``int int |x| dx dz'`` over ``{a < x < b, z0 < z' < z1, |x| < c z'}`` (cells not
    straddling 0): the weight a cell of the cone's meridian line gains, over ``rho``.

    For ``0 <= lo < hi`` the moment at depth ``z'`` is ``G(c z')``, ``G(y) = (clip(y, lo, hi)^2 -
    lo^2)/2``, whose integral over ``z'`` is ``[H(c z1) - H(c z0)]/c`` with ``H`` the
    antiderivative of ``G``: ``(y - lo)^2 (y + 2 lo)/6`` inside the cell, linear beyond it."""
    lo = np.where(a >= 0.0, a, -b)
    w = b - a
    hi = lo + w

    def H(y):
        inside = (y - lo) * (y - lo) * (y + 2.0 * lo) / 6.0
        full = w * w * (hi + 2.0 * lo) / 6.0 + 0.5 * (hi * hi - lo * lo) * (y - hi)
        return np.where(y <= lo, 0.0, np.where(y < hi, inside, full))

    return (H(c * z1) - H(c * z0)) / c


def wedge_edges(ntot: int, dx: float) -> np.ndarray:
    """Cell edges of the marching grid: ``ntot`` (even) cells of width ``dx``, ``x = 0`` an edge."""
    return (np.arange(ntot + 1) - ntot / 2) * dx  # edges[ntot/2] == 0 exactly


def _hoop_gap(u1, u2, c2, mus, uniaxial):
    """``sxx - s_hh`` of the cone's hoop closure from the cell stresses ``u1 = szz``, ``u2 = sxz``
    (``c2 = c0^2``, ``mus = mu sign(x)``): 0 for the radial closure, ``sxx`` minus the minor
    principal stress for the uniaxial one."""
    sxx = c2 * u1 + mus * u2
    if not uniaxial:
        return sxx - sxx
    hd = 0.5 * (u1 - sxx)
    return sxx - (0.5 * (u1 + sxx) - np.sqrt(hd * hd + u2 * u2))


def _cone_step(P, S, loss, c, C2, m, side, w, wf, left, right, inner_edge, rho, dx, z0, z1,
               s1, s2, inv_ds, limit, uniaxial, enforce_surface):
    """One depth step of the cone in place: MUSCL-Hancock on the stresses ``U = (P, S)/|x_c|``.

    The weight's first half; limited slopes of ``U`` (the limiter function of the ratio of the
    left to the right difference, times the right one; none beside the axis, nor with
    ``limit=None``); a half-step predictor of ``U_z = -A U_x - sign(x) (sxz, sxx - s_hh)/|x|``;
    the f-wave Godunov flux of the face states, times the face's ``|x|`` (zero on the axis, so
    the two halves of the diameter are independent); the conservative update of ``|x| U`` and the
    hoop stress ``sign(x) s_hh`` at the predictor; the weight's second half; the free surfaces.
    ``sum_i P_i`` changes only by the weight and the surface loss."""
    ntot = P.shape[0]
    zm = 0.5 * (z0 + z1)
    h = z1 - z0
    P += (rho * _cone_moment(left, right, z0, zm, c) / dx)[:, None]
    U1 = P / w
    U2 = S / w
    g = []
    for U in (U1, U2):
        dl = U[1:-1] - U[:-2]
        dr = U[2:] - U[1:-1]
        gk = np.zeros_like(U)
        if limit is not None:
            theta = np.divide(dl, dr, out=np.zeros_like(dl), where=dr != 0.0)
            gk[1:-1] = np.where(dr != 0.0, limit(theta) * dr, 0.0)
        gk[ntot // 2 - 1:ntot // 2 + 1] = 0.0
        g.append(gk)
    g1, g2 = g
    V1 = U1 - (0.5 * h) * (g2 / dx + side * U2 / w)
    V2 = U2 - (0.5 * h) * ((C2 * g1 + m * g2) / dx + side * _hoop_gap(U1, U2, C2, m, uniaxial) / w)
    l1 = (V1 + 0.5 * g1)[:-1]
    l2 = (V2 + 0.5 * g2)[:-1]
    r1 = (V1 - 0.5 * g1)[1:]
    r2 = (V2 - 0.5 * g2)[1:]
    fl2 = C2[:-1] * l1 + m[:-1] * l2
    fr2 = C2[1:] * r1 + m[1:] * r2
    d0 = r2 - l2
    d1 = fr2 - fl2
    b2 = (d1 - s1 * d0) * inv_ds
    b1 = d0 - b2
    G1 = wf * (l2 + b1)
    G2 = wf * (fl2 + b1 * s1)
    G1[ntot // 2 - 1] = 0.0
    G2[ntot // 2 - 1] = 0.0
    dP = np.zeros_like(P)
    dS = np.zeros_like(S)
    dP[:-1] += G1
    dP[1:] -= G1
    dS[:-1] += G2
    dS[1:] -= G2
    P -= (h / dx) * dP
    S -= (h / dx) * dS
    S += (h * side) * ((C2 * V1 + m * V2) - _hoop_gap(V1, V2, C2, m, uniaxial))
    P += (rho * _cone_moment(left, right, zm, z1, c) / dx)[:, None]
    if enforce_surface:
        out = inner_edge >= c * z1
        loss += np.sum(P[out], axis=0) * dx
        P[out] = 0.0
        S[out] = 0.0


def march_wedge(c: float, c0sq, mu: float, rho: float, dx: float, dz: float, nsteps: int,
                ntot: int, *, limiter: str | None = "mc", enforce_surface: bool = True,
                z_end: float | None = None, c0sq_at=None, geometry: str = "wedge",
                hoop: str = "uniaxial", top=None, top_layer: int = 0):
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

    ``geometry="cone"``: the axisymmetric pile on its meridian line, ``|x| = r``, with the hoop
    closure ``hoop`` (theory/pile.py ``hoop_stress``). ``P, S`` are then ``|x| szz`` and
    ``|x| sxz``, whose conservation law has the wedge's flux times ``|x|``, ``d_z (|x| U) +
    d_x (|x| A(x) U) = (rho |x| chi, sign(x) s_hh)``, marched by ``_cone_step`` (MUSCL-Hancock).

    ``top``: ``szz`` added to the wedge as step ``top_layer`` begins, shape ``(ntot,)`` (a point
    force at the apex, layer 0, or on the flank, docs/physics.md section 7.10; none by default).
    """
    edges = wedge_edges(ntot, dx)
    xc = 0.5 * (edges[1:] + edges[:-1])
    left, right = edges[:-1], edges[1:]
    inner_edge = np.where(xc > 0.0, left, -right)  # edge nearest the axis, as |x|
    side = np.where(xc > 0.0, 1.0, -1.0)
    nu = dz / dx
    limit = LIMITER_FUNCTIONS[limiter] if limiter is not None else None
    mu_cell = (mu * side)[:, None]
    sl = side[:-1, None]
    sr = side[1:, None]

    def waves_geometry(c0sq_cells):
        lp, lm = characteristic_slopes_c0sq(c0sq_cells, mu)
        # interface j sits between cells j and j+1: the left-going wave takes the negative
        # slope of the left cell's matrix, the right-going one the positive slope of the right's
        s1 = np.where(sl > 0, lm[:-1], -lp[:-1])  # < 0
        s2 = np.where(sr > 0, lp[1:], -lm[1:])  # > 0
        k1 = 0.5 * (-1.0) * (1.0 - nu * np.abs(s1))  # sign(s1) (1 - nu|s1|)/2
        k2 = 0.5 * (1.0 - nu * np.abs(s2))
        return s1, s2, 1.0 / (s2 - s1), k1, k2

    if c0sq_at is None:
        c0sq_cells = np.full((ntot, 1), float(c0sq))
        waves = waves_geometry(c0sq_cells)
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
        if top is not None and n == top_layer:
            P += np.asarray(top, dtype=float)[:, None]
        if c0sq_at is not None:
            c0sq_cells = np.asarray(c0sq_at(n), dtype=float)
            waves = waves_geometry(c0sq_cells)
        s1, s2, inv_ds, k1, k2 = waves
        z0 = n * dz
        z1 = (n + 1) * dz if (z_end is None or n + 1 < nsteps) else z_end
        zm = 0.5 * (z0 + z1)
        if geometry == "cone":
            _cone_step(P, S, surface_loss, c, c0sq_cells, mu_cell, side[:, None], np.abs(xc)[:, None],
                       np.abs(edges[1:-1])[:, None], left, right, inner_edge, rho, dx, z0, z1,
                       s1, s2, inv_ds, limit, hoop == "uniaxial", enforce_surface)
            continue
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
