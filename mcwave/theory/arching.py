"""Edwards' scalar arching in a 2D sandpile (seed eq. epe, docs/physics.md section 7.6).

    d_z w + d_x[V0 sign(x) w] = rho + D0 d_xx w,    |x| < c z,    w = 0 on x = +-c z,

``w`` the vertical stress ("weight"), ``z`` the depth below the apex.

Sign convention. As written (and in the seed), ``V0 > 0`` convects weight *outward*, away from the
axis on both sides (velocity ``+V0`` for ``x > 0``, ``-V0`` for ``x < 0``). That gives the weight
*minimum* (the dip) at ``x = 0``: with diffusion, flux continuity at the axis reads
``V0 w(0) = D0 d_x w(0+)``, so ``w`` rises away from the axis. ``V0 < 0`` convects weight onto the
axis and gives a sharp central peak; ``V0 = 0`` is the plain q-model hump ``w ~ local height``.

No diffusion (``D0 = 0``, ``0 <= V0 < c``): characteristics ``dx/dz = V0 sign(x)``; those in the
fan ``|x| < V0 z`` leave the axis, where ``w = 0``, and those outside come from the surface::

    w = rho min(|x|/V0, (c z - |x|)/(c - V0))           (``arching_profile_nodiff``)

a dip to zero on the axis and a peak ``rho z`` at ``|x| = V0 z``; base load ``rho c z^2``.

With ``D0 > 0`` the condition ``w = 0`` on the surfaces lets weight diffuse out through them
(flux ``-D0 d_x w`` there), so the base carries ``rho c z^2 - leak``; the relative leak is
``~ 2 D0/(c (c - V0) z)`` and the solver reports it (``info["leak"]``). (A zero-flux surface
would keep the whole weight; the seed's geometry with ``w = 0`` is what is solved here.)

Numerics. The moving domain is mapped to ``xi = x/(c z)`` in ``[-1, 1]``; with the Jacobian
``g = c z`` the conservation law becomes ``d_z(g w) + d_xi[(V0 sign(xi) - c xi) w -
(D0/g) d_xi w] = g rho``. Finite volumes on an odd number of cells (the axis is a cell centre,
so ``sign`` is never evaluated on a face), first-order upwind advection (explicit, steps
``dz ~ z``: geometric in depth), backward-Euler diffusion (tridiagonal), the exact integrated
source ``rho c (z1^2 - z0^2)/2`` per unit ``xi``. Weight is conserved to round-off:
``load + leak = rho c (z^2 - z_start^2)``. The march starts from ``w = 0`` at a small depth
``z_start = z0_frac z`` (the weight missed, ``rho c z_start^2``, is negligible).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_banded

from .pile import _check_rho, _check_z, _finite

__all__ = ["solve_arching", "arching_profile_nodiff"]


def _check_arching(c, V0, D0):
    c = _finite("c", c)
    V0 = _finite("V0", V0)
    D0 = _finite("D0", D0)
    if c <= 0.0:
        raise ValueError(f"c = cot(phi) must be > 0, got {c!r}")
    if D0 < 0.0:
        raise ValueError(f"diffusion constant D0 must be >= 0, got {D0!r}")
    if abs(V0) >= c:
        raise ValueError(f"need |V0| < c: the convection must not outrun the free surface "
                         f"(else weight would leave the pile along characteristics), "
                         f"got V0 = {V0!r}, c = {c!r}")
    if D0 == 0.0 and V0 < 0.0:
        raise ValueError("V0 < 0 with D0 = 0 focuses all weight onto the axis (a delta "
                         "function); give D0 > 0")
    return c, V0, D0


def arching_profile_nodiff(x, z, c: float, V0: float, rho: float):
    """Exact ``D0 = 0`` profile ``w = rho min(|x|/V0, (c z - |x|)/(c - V0))``, ``0 <= V0 < c``."""
    c, V0, _ = _check_arching(c, V0, 0.0)
    rho = _check_rho(rho)
    x = np.asarray(x, dtype=float)
    z = _check_z(z)
    x, z = np.broadcast_arrays(x, z)
    ax = np.abs(x)
    outer = rho * (c * z - ax) / (c - V0)
    w = outer if V0 == 0.0 else np.minimum(rho * ax / V0, outer)
    return np.where(ax < c * z, w, 0.0)


def solve_arching(c: float, V0: float, D0: float, rho: float, z: float, nx: int, *,
                  cfl: float = 0.9, z0_frac: float = 1e-4, return_info: bool = False):
    """Solve seed eq. (epe) in the wedge; return the base profile ``(x, w)`` at depth ``z``.

    ``nx`` (odd, >= 5) cells cover ``[-c z, c z]``; ``x`` are their centres (``x[nx//2] == 0``).
    ``return_info=True`` adds a dict: ``load`` (integral of ``w``), ``leak`` (weight lost through
    the surfaces by diffusion), ``exact_load`` (``rho c z^2``), ``steps``, ``z_start``.
    """
    c, V0, D0 = _check_arching(c, V0, D0)
    rho = _check_rho(rho)
    z = _finite("z", z)
    if z <= 0.0:
        raise ValueError(f"depth z must be > 0, got {z!r}")
    if int(nx) != nx or nx < 5 or nx % 2 == 0:
        raise ValueError(f"nx must be an odd integer >= 5 (the axis is a cell centre), got {nx!r}")
    nx = int(nx)
    cfl = _finite("cfl", cfl)
    if not 0.0 < cfl <= 1.0:
        raise ValueError(f"cfl must be in (0, 1], got {cfl!r}")
    z0_frac = _finite("z0_frac", z0_frac)
    if not 0.0 < z0_frac < 0.1:
        raise ValueError(f"z0_frac must be in (0, 0.1), got {z0_frac!r}")

    dxi = 2.0 / nx
    faces = -1.0 + dxi * np.arange(nx + 1)
    faces[nx // 2] = -0.5 * dxi  # guard round-off: the centre cell is symmetric about 0
    faces[nx // 2 + 1] = 0.5 * dxi
    a = V0 * np.sign(faces) - c * faces  # face velocities (never at xi = 0)
    a_int = a[1:-1]  # interior faces; boundary faces carry no advective flux (inflow of w = 0)
    amax = c + abs(V0)

    z_start = z0_frac * z
    q = np.zeros(nx)  # weight per unit xi: q = c z w
    zn = z_start
    leak = 0.0
    steps = 0
    ab = np.zeros((3, nx))
    while zn < z * (1.0 - 1e-14):
        dz = cfl * dxi * c * zn / amax
        z1 = min(zn + dz, z)
        if z - z1 < 1e-9 * z:
            z1 = z
        dz = z1 - zn
        # explicit upwind advection at depth zn
        w = q / (c * zn)
        G = np.where(a_int > 0.0, a_int * w[:-1], a_int * w[1:])
        qs = q.copy()
        qs[:-1] -= (dz / dxi) * G
        qs[1:] += (dz / dxi) * G
        qs += 0.5 * rho * c * (z1 * z1 - zn * zn)
        g1 = c * z1
        if D0 > 0.0:
            r = dz * D0 / (g1 * dxi * dxi)
            ab[0, 1:] = -r
            ab[2, :-1] = -r
            ab[1, :] = g1 + 2.0 * r
            ab[1, 0] += r  # Dirichlet w = 0 on the surface face: ghost = -w
            ab[1, -1] += r
            w1 = solve_banded((1, 1), ab, qs)
            leak += dz * 2.0 * D0 * (w1[0] + w1[-1]) / (g1 * dxi)
            q = g1 * w1
        else:
            q = qs
        zn = z1
        steps += 1

    w = q / (c * z)
    if not np.all(np.isfinite(w)):
        raise FloatingPointError("solve_arching produced non-finite weights")
    x = c * z * 0.5 * (faces[1:] + faces[:-1])
    if return_info:
        return x, w, {"load": float(np.sum(q) * dxi), "leak": leak, "steps": steps,
                      "exact_load": rho * c * z * z, "z_start": z_start,
                      "source": rho * c * (z * z - z_start * z_start)}
    return x, w
