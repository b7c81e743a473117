"""A sandpile under its own weight, a 2D wedge or an axisymmetric cone (geometry = "cone",
docs/physics.md section 7.7, marched by _cone_step), with a random c0^2 (section 7.5).
The wedge:

    d_z szz + d_x sxz = rho chi(x, z),     d_z sxz + d_x sxx = 0,
    sxx = c0^2 (1 + v) szz + mu sign(x) sxz,            chi: the pile |x| < c z,

marched in depth from the apex (z = 0, no stress) with the f-wave finite-volume scheme of
mcwave/reference/pile.py (``march_wedge`` is this kernel's numpy twin, and the tests hold them
to round-off): x = 0 is a cell interface, where sign(x) jumps; at every interface the flux
jump is split into a left-going wave along the left cell's eigenvector and a right-going one
along the right cell's, the exact Riemann solution of the spatially varying linear flux, so
the scheme is exactly conservative with any c0^2(x, z). ``limiter`` adds the wave-propagation
high-resolution correction. The weight enters as the exact space-depth integral of chi over
each cell and step (half before the flux update, half after); cells lying wholly outside the
pile are reset to zero stress after each step, and what that removes is kept per realisation
(``surface_loss``, O(dx) of the load). So, per realisation and to round-off,

    sum_i szz_i dx + surface_loss = rho c z^2             (the weight of the pile, E7).

Why not the staggered leapfrog of models/wave.py for mu = 0: it is non-dissipative, and at
r < 1 it disperses the kinks of the exact profile (axis, apex rays, surfaces) into
oscillations that make spurious negative stresses near the free surface, the very quantity a
disordered pile should measure. The upwind-based scheme has no such ringing without noise.

Grid: L (even) sites of width dx, site j centred at x = (j - L/2 + 1/2) dx; layer n at depth
z = n dz, dz = courant dx / max(l+, |l-|) of the bare closure, so the noise does not change the
grid (the scene checks the CFL condition with c0^2 (1 + eps)). Only the cells the pile can
have reached (|x| < c z plus four cells) are computed, which gives the same numbers as the
whole row. Noise: v ~ U[-eps, eps] on cells of ``ell`` sites and ``tau`` layers (tau = 0:
frozen), drawn as in models/wave.py (medium stream, layer counter n // tau, one site counter
per noise cell), so a realisation is the same on any rank and in any batch. The cells are
counted from the axis, which is always a cell boundary (the two halves of a pile have their
own histories), and the medium at a given x does not depend on the width of the grid. The
cell lattice is the same for every realisation (as in the wave model), so the ensemble is not
translation invariant: the mean profile carries structure on the scale of the cells, and at
a fixed x it depends on the depth modulo tau.
"""
import dataclasses
import functools
import math
from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import numpy as np
from numba import njit

from .. import rng
from ..errors import SceneError
from ..schema import GRID_RANGE, noise
from ..theory.pile import (
    GEOMETRIES,
    HOOPS,
    LIMITERS,
    characteristic_slopes,
    characteristic_slopes_c0sq,
    fpa_params,
    osl_homogenised_slopes,
    slip_plane_c0sq,
)
from .base import Model, negative_levels
from .wave import draw_noise

LIMITER_CODES = {name: code for code, name in enumerate(LIMITERS)}   # the codes of _limiter
PAD = 3                     # empty cells the grid must keep beyond each side of the base
MARGIN = 4                  # cells computed beyond the pile's reach at each step
AXIS_CLEARANCE = 8          # cells a flank force's inward ray keeps from the axis at the deepest recorded depth
CELL_COUNTER0 = 2**32       # site counter of the first noise cell right of the axis (cell q of a
                            # row with q0 cells left of the axis has counter CELL_COUNTER0 + q - q0,
                            # so the medium at a given x does not depend on the width)


PILE_CLOSURES = ("bcc", "osl", "fpa")


@dataclass(frozen=True)
class PileSpec:
    """A sandpile under its own weight (docs/physics.md section 7), marched in depth: a wedge, or
    a cone (geometry = "cone") whose hoop stress follows `hoop` (theory.pile.HOOPS).

    Free surfaces x = +-c z, c = cot(phi); closure sxx = c0sq szz + mu sign(x) sxz
    (bcc: mu = 0; fpa: c0sq = 1, mu = -2 tan(phi)). `noise` is the half-width eps of
    c0^2 -> c0sq (1 + v), v ~ U[-eps, eps] on cells of `ell` sites and `tau` layers
    (tau = 0: frozen). Layers are dz = courant dx / max(l+, |l-|) apart (bare closure)."""

    kind: ClassVar[str] = "pile"
    closure: str
    phi: float          # repose angle, radians
    c: float            # cot(phi)
    c0sq: float
    mu: float
    slip_plane: bool
    courant: float
    dx: float
    limiter: str
    noise: float
    ell: int
    tau: int
    geometry: str = "wedge"
    hoop: str = "uniaxial"

    @property
    def frozen(self):
        return self.tau == 0


def parse_spec(t):
    """The [model] table of kind = "pile": geometry (wedge or cone, with the cone's hoop
    closure), closure, grid and noise of a sandpile."""
    if t.has("phi") == t.has("c"):
        raise SceneError(f"{t.key('phi')}: give the repose angle phi (degrees) or c = cot(phi), "
                         f"exactly one of them")
    if t.has("phi"):
        deg = t.number("phi", lo=0.0, lo_open=True, hi=90.0)
        if deg >= 90.0:
            raise SceneError(f"{t.key('phi')}: must be < 90 degrees, got {deg:g}")
        phi = math.radians(deg)
        c = 1.0 / math.tan(phi)
    else:
        c = t.number("c", lo=GRID_RANGE[0], hi=GRID_RANGE[1])
        phi = math.atan(1.0 / c)
    closure = t.string("closure", choices=PILE_CLOSURES)
    given = [k for k in ("c0", "c0sq", "slip_plane") if t.has(k)]
    slip_plane = False
    if closure == "fpa":
        for k in given + (["mu"] if t.has("mu") else []):
            raise SceneError(f"{t.key(k)}: closure \"fpa\" fixes c0^2 = 1 and mu = -2 tan(phi); "
                             f"remove {k}")
        c0sq, mu = fpa_params(phi)
        c0_key = "closure"
    else:
        if closure == "osl":
            mu = t.number("mu", lo=-1e6, hi=1e6)
        elif t.has("mu"):
            raise SceneError(f"{t.key('mu')}: only for closure = \"osl\" (bcc has mu = 0)")
        else:
            mu = 0.0
        if len(given) != 1:
            raise SceneError(f"{t.key('c0')}: give exactly one of c0, c0sq or slip_plane = true "
                             f"(got {', '.join(given) or 'none'})")
        c0_key = given[0]
        if c0_key == "c0":
            c0sq = t.number("c0", lo=GRID_RANGE[0], hi=GRID_RANGE[1]) ** 2
        elif c0_key == "c0sq":
            c0sq = t.number("c0sq", lo=GRID_RANGE[0] ** 2, hi=GRID_RANGE[1] ** 2)
        else:
            slip_plane = t.boolean("slip_plane")
            if not slip_plane:
                raise SceneError(f"{t.key('slip_plane')}: false leaves c0^2 unset; give c0 or c0sq "
                                 f"instead, or slip_plane = true")
            if mu * math.tan(phi) >= 1.0:
                raise SceneError(f"{t.key('mu')}: no slip-plane closure for mu tan(phi) = "
                                 f"{mu * math.tan(phi):.6g} >= 1 (c0^2 would be <= 0)")
            c0sq = slip_plane_c0sq(phi, mu)
    courant = t.number("courant", 0.9, lo=GRID_RANGE[0], hi=1.0)
    dx = t.number("dx", 1.0, lo=GRID_RANGE[0], hi=GRID_RANGE[1])
    limiter = t.string("limiter", "mc", choices=LIMITERS)
    eps, _, ell, tau = noise(t.sub("noise", {}))
    geometry = t.string("geometry", "wedge", choices=GEOMETRIES)
    if geometry == "cone":
        hoop = t.string("hoop", HOOPS[0], choices=HOOPS)
    elif t.has("hoop"):
        raise SceneError(f"{t.key('hoop')}: the hoop-stress closure is for geometry = \"cone\" only")
    else:
        hoop = HOOPS[0]
    if geometry == "cone" and hoop == "uniaxial" and eps > 0:
        # next to the axis the noise turns srz round, and the minor principal stress has a kink
        # at srz = 0 where the meridian-plane stress is isotropic (FPA's is, on the axis): on its
        # wrong side the hoop term drives srz away at the rate 1/(l+ r). Measured (bcc, eps = 0.1
        # and 0.5, fpa eps = 0.2): the stress next to the axis grows without bound with depth
        # (docs/physics.md section 7.7)
        raise SceneError("model.noise.amplitude: a disordered cone needs hoop = \"radial\": with a random c0^2 "
                         "the uniaxial hoop closure is unstable next to the axis, where the noise turns srz "
                         "round the closure's kink at srz = 0")
    _check_slopes(t, closure, c0_key, c0sq, mu, phi)
    lp, lm = characteristic_slopes(math.sqrt(c0sq), mu)
    if not c > lp * (1.0 + 1e-12):
        raise SceneError(f"{t.key(c0_key)}: the wedge is ill-posed: the characteristic through the apex "
                         f"(slope l+ = {lp:.6g}) leaves the pile (c = cot(phi) = {c:.6g} must exceed it)")
    lp_e, lm_e = characteristic_slopes(math.sqrt(c0sq * (1.0 + eps)), mu)
    if not c > lp_e * (1.0 + 1e-12):
        raise SceneError(f"model.noise.amplitude: where c0^2 (1 + eps) the fastest ray (slope "
                         f"{lp_e:.6g}) would leave the pile through its free surface (c = {c:.6g}); "
                         f"use a smaller amplitude, got {eps:g}")
    speed, speed_e = max(lp, -lm), max(lp_e, -lm_e)
    if courant * speed_e / speed > 1.0 + 1e-12:
        raise SceneError(f"model.courant: CFL violated: courant * (fastest noisy ray / bare ray) = "
                         f"{courant * speed_e / speed:.6g} > 1; use courant <= {speed / speed_e:.6g}")
    if not GRID_RANGE[0] <= c <= GRID_RANGE[1]:       # phi given: c = cot(phi) checked like model.c
        raise SceneError(f"{t.key('phi')}: {t.raw('phi')!r} degrees gives c = cot(phi) = {c:.3g}, "
                         f"outside [{GRID_RANGE[0]:g}, {GRID_RANGE[1]:g}] (the range of model.c)")
    return PileSpec(closure, phi, c, c0sq, mu, slip_plane, courant, dx, limiter, eps, ell, tau, geometry, hoop)


# l+ = (mu + sqrt(mu^2 + 4 c0^2)) / 2 (theory/pile.py characteristic_slopes_c0sq) cancels
# for mu < 0: l+ ~ c0^2/|mu| comes out with a relative error ~ 2^-53 mu^2 / c0^2, and is 0 (then
# l- = -c0^2/l+ divides by zero) once mu^2 > 2^53 c0^2. Refused where that error would pass 1e-8.
MAX_MU_OVER_C0 = math.sqrt(1e-8 * 2.0**53)     # about 9.5e3



def _check_slopes(t, closure, c0_key, c0sq, mu, phi):
    """Refuse closures whose apex ray slope l+ cannot be computed to 8 digits."""
    if mu >= 0 or -mu <= MAX_MU_OVER_C0 * math.sqrt(c0sq):
        return
    if closure == "fpa":    # mu / c0 = -2 tan(phi)
        limit = math.degrees(math.atan(0.5 * MAX_MU_OVER_C0))
        key = t.key("phi") if t.has("phi") else t.key("c")
        raise SceneError(f"{key}: the fpa closure at phi = {math.degrees(phi):.10g} degrees has |mu| / c0 = "
                         f"2 tan(phi) = {-mu:.6g}, above {MAX_MU_OVER_C0:.3g}: its apex ray slope l+ would "
                         f"lose its digits (need phi < {limit:.6g} degrees)")
    key = t.key("mu") if closure == "osl" and not t.has("slip_plane") else t.key(c0_key)
    raise SceneError(f"{key}: |mu| / c0 = {-mu / math.sqrt(c0sq):.6g} is above {MAX_MU_OVER_C0:.3g}: the apex ray "
                     f"slope l+ = (mu + sqrt(mu^2 + 4 c0^2)) / 2 would lose its digits; use a smaller |mu| "
                     f"or a larger c0")


class Medium(NamedTuple):
    """The kernel's parameters: the medium's stream key, the surface slope c = cot(phi), the
    closure (c0sq, mu), the grid (dx, dz), the noise (eps on cells of ell sites redrawn every
    tau layers, tau = 0: frozen; ell = L without noise), the limiter's code and the
    geometry (wedge or cone, with the cone's hoop closure)."""

    key: np.uint64
    c: float
    c0sq: float
    mu: float
    dx: float
    dz: float
    eps: float
    ell: int
    tau: int
    limiter: int
    geometry: int       # 0: wedge, 1: cone (the state then holds |x| szz, |x| sxz)
    hoop: int           # the cone's hoop closure, its index in theory.pile.HOOPS
    inject: int         # the layer at which the load row Q joins szz (a point force; -1: none)


def cells_left(L, ell):
    """Noise cells left of the axis on a row of L sites (cells are counted from the axis)."""
    return -(-(L // 2) // ell)


def noise_np(key, layer, L, ell, rid0, B, eps):
    """numpy twin of the medium: 1 + v on every site of a row, shape (L, B)."""
    q = (np.arange(L) - L // 2) // ell
    return rng.draw_np(key, layer, (CELL_COUNTER0 + q)[:, None], rid0 + np.arange(B)[None, :],
                       *rng.affine_np(1.0 - eps, 2.0 * eps))


@njit(inline="always")
def _limiter(code, t):
    if code == 1:                                   # minmod
        return max(0.0, min(1.0, t))
    if code == 2:                                   # superbee
        return max(0.0, max(min(1.0, 2.0 * t), min(2.0, t)))
    if code == 3:                                   # MC
        return max(0.0, min(min(0.5 * (1.0 + t), 2.0), 2.0 * t))
    return (t + abs(t)) / (1.0 + abs(t))            # van Leer


@njit(inline="always")
def _antiderivative(y, w):
    """Integral of clip(y', 0, w) dy' from 0 to y."""
    if y <= 0.0:
        return 0.0
    if y < w:
        return 0.5 * y * y
    return 0.5 * w * w + w * (y - w)


@njit(inline="always")
def _pile_area(a, b, z0, z1, c):
    """Area of {a < x < b, z0 < z < z1, |x| < c z} for a cell not straddling x = 0
    (the numba twin of reference/pile.py's _pile_area)."""
    lo = a if a >= 0.0 else -b
    w = b - a
    return (_antiderivative(c * z1 - lo, w) - _antiderivative(c * z0 - lo, w)) / c


@njit(inline="always")
def _moment_antiderivative(y, lo, hi, w):
    if y <= lo:
        return 0.0
    if y < hi:
        return (y - lo) * (y - lo) * (y + 2.0 * lo) / 6.0
    return w * w * (hi + 2.0 * lo) / 6.0 + 0.5 * (hi * hi - lo * lo) * (y - hi)


@njit(inline="always")
def _cone_moment(a, b, z0, z1, c):
    """int int |x| over {a < x < b, z0 < z < z1, |x| < c z} for a cell not straddling x = 0
    (the numba twin of reference/pile.py's _cone_moment)."""
    lo = a if a >= 0.0 else -b
    w = b - a
    hi = lo + w
    return (_moment_antiderivative(c * z1, lo, hi, w) - _moment_antiderivative(c * z0, lo, hi, w)) / c


@njit(inline="always")
def _add_source(P, a, e, half, dx, za, zb, c, rho, cone):
    for j in range(a, e):
        if cone:
            g = rho * _cone_moment((j - half) * dx, (j + 1 - half) * dx, za, zb, c) / dx
        else:
            g = rho * _pile_area((j - half) * dx, (j + 1 - half) * dx, za, zb, c) / dx
        if g != 0.0:
            for b in range(P.shape[1]):
                P[j, b] += g


@njit(inline="always")
def _hoop_gap(u1, u2, c2, mus, uniaxial):
    """sxx - s_hh of the cone's hoop closure from the cell stresses u1 = szz, u2 = sxz
    (reference/pile.py's hoop_gap)."""
    sxx = c2 * u1 + mus * u2
    if not uniaxial:
        return sxx - sxx
    hd = 0.5 * (u1 - sxx)
    return sxx - (0.5 * (u1 + sxx) - math.sqrt(hd * hd + u2 * u2))


@njit(inline="always")
def _free_surfaces(P, S, loss, a, e, half, dx, c, z1, W):
    """Cells wholly outside the pile hold zero stress; what that removes joins the loss
    (W[0, 0] is scratch)."""
    B = P.shape[1]
    for b in range(B):
        W[0, 0, b] = 0.0
    for j in range(a, e):
        inner = (j - half) * dx if j >= half else -((j + 1 - half) * dx)
        if inner >= c * z1:
            for b in range(B):
                W[0, 0, b] += P[j, b]
                P[j, b] = 0.0
                S[j, b] = 0.0
    for b in range(B):
        loss[b] += W[0, 0, b] * dx


@njit(cache=True)
def _cone_step(P, S, loss, rho, m, a, e, half, nu, z0, z1, q0, C2, LP, LM, W):
    """One depth step of a cone (P, S = |x| szz, |x| sxz on cells [a, e)): MUSCL-Hancock on the
    stresses U = (P, S)/|x_c| with face fluxes weighted by the faces' |x| (the numba twin of
    reference/pile.py's cone march; docs/physics.md section 7.7). Scratch: W[8], W[9] = U,
    W[0], W[1] the limited slopes, W[2], W[3] the half-step predictor, W[4], W[5] the
    weighted face fluxes."""
    B = P.shape[1]
    L = P.shape[0]
    dx, c, mu, ell, limiter = m.dx, m.c, m.mu, m.ell, m.limiter
    uniaxial = m.hoop == 0
    zm = 0.5 * (z0 + z1)
    h = z1 - z0
    _add_source(P, a, e, half, dx, z0, zm, c, rho, True)
    for j in range(a, e):
        w = abs(0.5 * ((j + 1 - half) * dx + (j - half) * dx))
        for b in range(B):
            W[8, j, b] = P[j, b] / w
            W[9, j, b] = S[j, b] / w
    # limited slopes, none in the two cells beside the axis (nor at the grid's ends)
    for j in range(a, e):
        edge = j == 0 or j == L - 1 or j == half - 1 or j == half or limiter == 0
        for b in range(B):
            for k in range(2):
                g = 0.0
                if not edge:
                    dl = W[8 + k, j, b] - W[8 + k, j - 1, b]
                    dr = W[8 + k, j + 1, b] - W[8 + k, j, b]
                    if dr != 0.0:
                        g = _limiter(limiter, dl / dr) * dr
                W[k, j, b] = g
    # predictor: half a step of U_z = -A U_x - sign(x) (sxz, sxx - s_hh) / |x|
    for j in range(a, e):
        q = (j - half) // ell + q0
        sg = 1.0 if j >= half else -1.0
        mus = mu if j >= half else -mu
        w = abs(0.5 * ((j + 1 - half) * dx + (j - half) * dx))
        for b in range(B):
            u1, u2, g1, g2 = W[8, j, b], W[9, j, b], W[0, j, b], W[1, j, b]
            W[2, j, b] = u1 - (0.5 * h) * (g2 / dx + sg * u2 / w)
            W[3, j, b] = u2 - (0.5 * h) * ((C2[q, b] * g1 + mus * g2) / dx
                                           + sg * _hoop_gap(u1, u2, C2[q, b], mus, uniaxial) / w)
    # the f-wave flux of the face states, times the face's |x| (zero on the axis)
    for j in range(a, e - 1):
        ql, qr = (j - half) // ell + q0, (j + 1 - half) // ell + q0
        right_l, right_r = j >= half, j + 1 >= half
        mul = mu if right_l else -mu
        mur = mu if right_r else -mu
        wf = abs((j + 1 - half) * dx)
        for b in range(B):
            if j + 1 == half:
                W[4, j, b] = 0.0
                W[5, j, b] = 0.0
                continue
            s1 = LM[ql, b] if right_l else -LP[ql, b]
            s2 = LP[qr, b] if right_r else -LM[qr, b]
            l1 = W[2, j, b] + 0.5 * W[0, j, b]
            l2 = W[3, j, b] + 0.5 * W[1, j, b]
            r1 = W[2, j + 1, b] - 0.5 * W[0, j + 1, b]
            r2 = W[3, j + 1, b] - 0.5 * W[1, j + 1, b]
            fl2 = C2[ql, b] * l1 + mul * l2
            fr2 = C2[qr, b] * r1 + mur * r2
            d0 = r2 - l2
            d1 = fr2 - fl2
            b2 = (d1 - s1 * d0) * (1.0 / (s2 - s1))
            b1 = d0 - b2
            W[4, j, b] = wf * (l2 + b1)
            W[5, j, b] = wf * (fl2 + b1 * s1)
    # the conservative update of |x| U and the hoop stress at mid-step
    for j in range(a, e):
        has_r = j < e - 1
        has_l = j > a
        q = (j - half) // ell + q0
        sg = 1.0 if j >= half else -1.0
        mus = mu if j >= half else -mu
        for b in range(B):
            # the weighted flux out through the right face minus that in through the left one
            dp = (W[4, j, b] if has_r else 0.0) - (W[4, j - 1, b] if has_l else 0.0)
            ds = (W[5, j, b] if has_r else 0.0) - (W[5, j - 1, b] if has_l else 0.0)
            P[j, b] -= (h / dx) * dp
            S[j, b] -= (h / dx) * ds
            v1, v2 = W[2, j, b], W[3, j, b]
            S[j, b] += (h * sg) * ((C2[q, b] * v1 + mus * v2) - _hoop_gap(v1, v2, C2[q, b], mus, uniaxial))
    _add_source(P, a, e, half, dx, zm, z1, c, rho, True)
    _free_surfaces(P, S, loss, a, e, half, dx, c, z1, W)


@njit(cache=True)
def _step(P, S, loss, rho, m, a, e, half, nu, z0, z1, q0, C2, LP, LM, W):
    """One depth step of one channel on cells [a, e) (zero stress outside them); site j
    lies in noise cell (j - half) // ell + q0."""
    B = P.shape[1]
    dx, c, mu, ell, limiter = m.dx, m.c, m.mu, m.ell, m.limiter
    zm = 0.5 * (z0 + z1)
    _add_source(P, a, e, half, dx, z0, zm, c, rho, False)
    # waves at interface j (between cells j and j+1): W[0:2] = b1 (1, s1), W[2:4] = b2 (1, s2)
    for j in range(a, e - 1):
        ql, qr = (j - half) // ell + q0, (j + 1 - half) // ell + q0
        right_l, right_r = j >= half, j + 1 >= half
        mul = mu if right_l else -mu
        mur = mu if right_r else -mu
        for b in range(B):
            s1 = LM[ql, b] if right_l else -LP[ql, b]
            s2 = LP[qr, b] if right_r else -LM[qr, b]
            d0 = S[j + 1, b] - S[j, b]
            d1 = (C2[qr, b] * P[j + 1, b] + mur * S[j + 1, b]) - (C2[ql, b] * P[j, b] + mul * S[j, b])
            b2 = (d1 - s1 * d0) * (1.0 / (s2 - s1))
            b1 = d0 - b2
            W[0, j, b] = b1
            W[1, j, b] = b1 * s1
            W[2, j, b] = b2
            W[3, j, b] = b2 * s2
            W[4, j, b] = s1
            W[5, j, b] = s2
    if limiter > 0:
        # correction flux at interface j from each wave limited against the same family
        # at its upwind interface (j+1 for the left-going, j-1 for the right-going one)
        for j in range(a, e - 1):
            up1 = j + 1 < e - 1
            up2 = j - 1 >= a
            for b in range(B):
                z1a, z1b, z2a, z2b = W[0, j, b], W[1, j, b], W[2, j, b], W[3, j, b]
                n1 = z1a * z1a + z1b * z1b
                n2 = z2a * z2a + z2b * z2b
                th1 = 0.0
                th2 = 0.0
                if n1 > 0.0 and up1:
                    th1 = (W[0, j + 1, b] * z1a + W[1, j + 1, b] * z1b) / n1
                if n2 > 0.0 and up2:
                    th2 = (W[2, j - 1, b] * z2a + W[3, j - 1, b] * z2b) / n2
                k1 = -0.5 * (1.0 - nu * abs(W[4, j, b]))
                k2 = 0.5 * (1.0 - nu * abs(W[5, j, b]))
                l1 = _limiter(limiter, th1) * k1
                l2 = _limiter(limiter, th2) * k2
                W[6, j, b] = l1 * z1a + l2 * z2a
                W[7, j, b] = l1 * z1b + l2 * z2b
    for j in range(a, e):
        has_r = j < e - 1
        has_l = j > a
        for b in range(B):
            dp = 0.0
            ds = 0.0
            if has_r:
                dp = W[0, j, b]
                ds = W[1, j, b]
            if has_l:
                dp += W[2, j - 1, b]
                ds += W[3, j - 1, b]
            if limiter > 0:
                if has_r:
                    dp += W[6, j, b]
                    ds += W[7, j, b]
                if has_l:
                    dp -= W[6, j - 1, b]
                    ds -= W[7, j - 1, b]
            P[j, b] -= nu * dp
            S[j, b] -= nu * ds
    _add_source(P, a, e, half, dx, zm, z1, c, rho, False)
    _free_surfaces(P, S, loss, a, e, half, dx, c, z1, W)


@njit(cache=True)
def _set_medium(C2, LP, LM, c0sq, mu, A):
    """Each noise cell's c0^2 = c0sq (1 + v) and its slopes l+ and l- = -c0^2 / l+."""
    for q in range(C2.shape[0]):
        for b in range(C2.shape[1]):
            c2 = c0sq * A[q, b]
            lp = 0.5 * (mu + math.sqrt(mu * mu + 4.0 * c2))
            C2[q, b] = c2
            LP[q, b] = lp
            LM[q, b] = -c2 / lp


@njit(cache=True)
def advance(state, rho, m, rid0, n_from, n_to):
    """Advance P = szz, S = sxz (K, L, B) and the surface loss (K, B) of state = (P, S, loss,
    A, C2, LP, LM, W, Q) from layer n_from to n_to; m: the Medium. Q (K, L, B): each channel's
    load row (a point force), added to P as layer m.inject begins.

    rho[k]: weight density of channel k. A, C2, LP, LM (2 cells_left(L, ell), B): 1 + v,
    c0^2 and the slopes of each noise cell, counted from the axis (cells of width L, i.e.
    one each side, when eps = 0); W (10, L, B): scratch. For a cone P, S hold |x| szz and
    |x| sxz (x the cell centre), see PileModel.stress."""
    P, S, loss, A, C2, LP, LM, W, Q = state
    K, L, B = P.shape
    half = L // 2
    q0 = (half + m.ell - 1) // m.ell
    nu = m.dz / m.dx
    eps, tau = m.eps, m.tau
    noisy = eps > 0.0
    if not noisy:
        A[:, :] = 1.0
        _set_medium(C2, LP, LM, m.c0sq, m.mu, A)
    for n in range(n_from, n_to):
        if n == m.inject:
            P += Q
        if noisy and (n == n_from or (tau > 0 and n % tau == 0)):
            draw_noise(A, m.key, n // tau if tau > 0 else 0, rid0, eps, CELL_COUNTER0 - q0)
            _set_medium(C2, LP, LM, m.c0sq, m.mu, A)
        z0 = n * m.dz
        z1 = (n + 1) * m.dz
        reach = int(math.ceil(m.c * z1 / m.dx)) + MARGIN
        a = max(0, half - reach)
        e = min(L, half + reach)
        for k in range(K):
            if m.geometry == 1:
                _cone_step(P[k], S[k], loss[k], rho[k], m, a, e, half, nu, z0, z1, q0, C2, LP, LM, W)
            else:
                _step(P[k], S[k], loss[k], rho[k], m, a, e, half, nu, z0, z1, q0, C2, LP, LM, W)


class PileModel(Model):
    """The sandpile: szz, sxz on a fixed x-grid covering the base, marched in depth."""

    kind = "pile"
    kernel = staticmethod(advance)
    parse_spec = staticmethod(parse_spec)
    only_observables = ("profile", "negative", "response")
    n_fields = 2
    has_rays = True

    def __init__(self, scene):
        super().__init__(scene)
        s = self.spec
        self.dx = s.dx
        self.lp, self.lm = characteristic_slopes_c0sq(s.c0sq, s.mu)
        self.speed = max(self.lp, -self.lm)
        self.dz = s.courant * s.dx / self.speed
        self.limiter = LIMITER_CODES[s.limiter]
        self.rho = scene.load.gravity
        ell, _ = self.noise_cells()
        self.cone = s.geometry == "cone"
        self.site_measure = self.dx
        self._place_point(scene.load)
        self.medium = Medium(self.medium_key, float(s.c), float(s.c0sq), float(s.mu), float(self.dx),
                             float(self.dz), float(s.noise), int(ell), int(s.tau), self.limiter,
                             int(self.cone), HOOPS.index(s.hoop), self.inject_layer)
        # |x| of the cell centres (the cone's weights), computed as the kernel does
        e = (np.arange(self.L + 1) - self.L // 2) * self.dx
        self.radius = np.abs(0.5 * (e[1:] + e[:-1]))

    # ---- geometry
    @property
    def c0_cells(self):
        return self.lp * self.dz / self.dx

    def diffusion_cells(self):
        return 0.0

    @property
    def height(self):
        """Physical height H of the pile (lattice.depth layers)."""
        return self.depth * self.dz

    def x(self):
        """Cell centres (physical units)."""
        return (np.arange(self.L) - self.L // 2 + 0.5) * self.dx

    def edges(self):
        return (np.arange(self.L + 1) - self.L // 2) * self.dx

    def _place_point(self, load):
        """Where the point force enters (docs/physics.md section 7.10): at the apex (layer 0, the
        two cells beside the axis) or, on the flank (load.point_x = x0 != 0), in the cell holding
        x0 at the first layer that has the cell wholly inside the pile."""
        self.inject_layer = -1 if load.point == 0.0 else 0
        self.point_site = self.centre
        self.flank = load.point != 0.0 and load.point_x != 0.0
        if not self.flank:
            return
        j = self.centre + int(math.floor(load.point_x / self.dx))
        self.point_site = j
        outer = (j - self.centre + 1 if j >= self.centre else self.centre - j) * self.dx
        self.inject_layer = int(math.ceil(outer / (self.spec.c * self.dz) - 1e-9))

    @property
    def load_site(self):
        return self.point_site

    @property
    def leaning(self):
        return self.flank          # a flank force's two rays have slopes l+ and l- (an apex force's +-l+)

    def point_row(self, load):
        """The point force F: szz = F / (2 dx) in the two cells beside the axis at the apex, or
        F / dx in the flank cell; sum_i szz_i dx = F (docs/physics.md section 7.10)."""
        top = np.zeros(self.L)
        if self.flank:
            top[self.point_site] = load.point / self.dx
        else:
            top[self.centre - 1:self.centre + 1] = 0.5 * load.point / self.dx
        return top

    def point_position(self):
        """(x, z) where the point force acts: the cell centre and the layer it enters."""
        x = (self.point_site - self.centre + 0.5) * self.dx if self.flank else 0.0
        return x, self.inject_layer * self.dz

    def axis_layer(self):
        """The deepest layer at which a flank force's inward ray is still AXIS_CLEARANCE cells
        from the axis, at the fastest slope the noise allows (c0^2 (1 + eps))."""
        x, z = self.point_position()
        # the inward ray has slope l- right of the axis and -l- left of it (the closure's -mu)
        lm = characteristic_slopes_c0sq(self.spec.c0sq * (1.0 + self.spec.noise), self.spec.mu)[1]
        return int(math.floor((z + (abs(x) - AXIS_CLEARANCE * self.dx) / -lm) / self.dz))

    osl_rays_name = "OSL closure"

    def osl_rays(self):
        lp, lm = self.lp, self.lm
        if self.point_position()[0] < 0:           # left of the axis the closure has -mu
            lp, lm = -lm, -lp
        scale = self.dz / self.dx
        return lp * scale, lm * scale, -lm / (lp - lm), lp / (lp - lm)

    def light_cone(self, n):
        # the cells whose centres lie within |x| <= l+ z of the axis (the axis is a cell interface)
        h = int(math.floor(self.c0_cells * n + 0.5 + 1e-9))
        return self.centre - h, self.centre + h

    def pile_cells(self, n):
        """Sites [i0, i1) whose centres lie inside the pile, |x| < c z, at layer n."""
        h = self.spec.c * n * self.dz / self.dx - 0.5
        m = max(0, int(math.ceil(h))) if h > 0 else 0
        return self.centre - m, self.centre + m

    def check(self):
        s, scene = self.spec, self.scene
        load = scene.load
        if load.point != 0.0 and self.cone:
            raise SceneError("load.point: a point load on a cone is not built (only on a wedge); "
                             "set load.point = 0 or geometry = \"wedge\"")
        if self.flank:
            self._check_flank()
        if load.point_width != 0.0:
            raise SceneError("load.point_width: a pile's point force is not spread: it sits in one cell (on the "
                             "flank) or the two beside the axis (at the apex); set load.point_width = 0")
        if load.overload is not None:
            raise SceneError("load.overload: a pile carries its own weight (load.gravity = rho) and at most "
                             "a point force (load.point); "
                             "remove load.overload")
        if not load.gravity > 0.0:
            raise SceneError("load.gravity: a pile needs its weight density rho > 0 (e.g. gravity = 1.0)")
        if self.L % 2:
            raise SceneError(f"lattice.width: {self.L} must be even for a pile (the axis x = 0 is a "
                             f"cell interface)")
        half_base = int(math.ceil(s.c * self.height / self.dx - 1e-9))
        need = 2 * (half_base + PAD)
        if self.L < need:
            raise SceneError(
                f"lattice.width: {self.L} does not cover the pile's base 2 c H = "
                f"{2 * s.c * self.height / self.dx:.6g} sites (H = depth * dz = {self.height:.6g}) "
                f"plus {PAD} empty cells each side: need width >= {need}")

    def _check_flank(self):
        x, z = self.point_position()
        n0, depths = self.inject_layer, self.scene.observables.depths
        where = f"the force at x = {x:.6g} (the cell holding load.point_x) enters at layer {n0} (z = {z:.6g})"
        if self.cone:
            return                                  # refused as a cone's point load
        if n0 >= self.depth:
            raise SceneError(f"load.point_x: {where}, below the pile's depth {self.depth}; put it higher on "
                             f"the flank (|x| < c H = {self.spec.c * self.height:.6g})")
        if depths[0] <= n0:
            raise SceneError(f"observables.depths: {where}; record only deeper layers (the shallowest "
                             f"recorded is {depths[0]})")
        na = self.axis_layer()
        if depths[-1] > na:
            raise SceneError(f"observables.depths: {where}, and its inward ray comes within {AXIS_CLEARANCE} "
                             f"cells of the axis at layer {na}, where it reflects and transmits (not estimated); "
                             f"record depths <= {na}, or move the force out (load.point_x)")
        if self.scene.observables.negative:
            raise SceneError("observables.negative: counts the light cone of a force on the axis; remove it "
                             "with load.point_x, or put the force at the apex (load.point_x = 0)")

    # ---- state and kernels
    def noise_cells(self):
        """(cell width, number of cells) of the medium, counted from the axis: one cell each
        side without noise."""
        ell = self.spec.ell if self.spec.noise > 0 else self.L
        return ell, 2 * cells_left(self.L, ell)

    def new_state(self, K, B):
        L = self.L
        _, nq = self.noise_cells()
        return (np.zeros((K, L, B)), np.zeros((K, L, B)), np.zeros((K, B)),
                np.ones((nq, B)), np.empty((nq, B)), np.empty((nq, B)), np.empty((nq, B)),
                np.zeros((10, L, B)), np.zeros((K, L, B)))

    reusable_state = False   # its state holds running sums and ones, not only fields and scratch

    def state_arrays(self, K):
        return 3 * K + 10 + 4

    def set_top(self, state, k, top):
        # the load row waits in Q for its layer (0: the apex; a flank force enters below the surface)
        state[8][k] = top

    def stress(self, state, n):
        """szz at the current layer, shape (K, L, B) (a cone's state holds |x| szz)."""
        if self.cone:
            return state[0] / self.radius[None, :, None]
        return state[0]

    def shear(self, state):
        """sxz at the current layer, shape (K, L, B)."""
        if self.cone:
            return state[1] / self.radius[None, :, None]
        return state[1]

    def weight(self, z, rho=None):
        """The pile's weight above depth z: rho c z^2 (wedge, per unit length) or rho pi (c z)^2
        z / 3 (cone); rho: the scene's gravity unless given."""
        rho = self.rho if rho is None else rho
        if self.cone:
            return rho * math.pi * (self.spec.c * z) ** 2 * z / 3.0
        return rho * self.spec.c * z * z

    def base_load(self, state):
        """The load on the base per channel and realisation (K, B), summed in site order:
        sum_i szz_i dx, or for a cone pi sum_i |x_i| szz_i dx (the state's own |x| szz; the
        two halves of the diameter each cover half the base)."""
        from ..observables.diagnostics import site_sums

        return site_sums(state[0])[0] * self.dx * self.load_factor()

    def load_factor(self):
        """pi for a cone, 1 for a wedge: what sum_i P_i dx of the state (and its surface loss)
        is multiplied by to be the load on the base."""
        return math.pi if self.cone else 1.0

    def surface_loss(self, state):
        """Weight removed at the free surfaces so far, per channel and realisation (K, B)."""
        return state[2] * self.load_factor()

    def negative_fractions(self, state, rid0, n, k, i0, i1, cuts):
        """Negative szz among the sites [i0, i1) that lie inside the pile at layer n."""
        p0, p1 = self.pile_cells(n)
        i0, i1 = max(i0, p0), min(i1, p1)
        if i1 <= i0:
            return {"stress": np.zeros((1 + len(cuts), state[0].shape[2]))}
        return {"stress": negative_levels(self.stress(state, n)[k], i0, i1, cuts)}

    def mean_body_stress(self, n):
        # the pile's weight spread over its base: rho c z^2 over 2 c z (wedge), rho pi (c z)^2 z / 3
        # over pi (c z)^2 (cone)
        return (1.0 / 3.0 if self.cone else 0.5) * self.rho * n * self.dz

    # ---- the response to a point force at the apex (docs/physics.md section 7.10)
    @functools.cached_property
    def moment_positions(self):
        # J = sum_i x_i sxz_i dx grows by int sxx dx per unit depth, l+^2 F for the two apex rays;
        # in the units of observables/response.py (cells, per layer): dz/dx^2 times that
        return self.x() * (self.dz / self.dx)

    @property
    def mean_ray_speed_name(self):
        return ("c0 = sqrt(-l+ l-) of the closure (continuum)" if self.flank
                else "l+ of the closure (continuum)")

    def mean_ray_speed(self, a, b):
        # an apex force's rays both have slope l+; a flank force's rays l+ and l- with the weights
        # of the OSL closure, whose second moment grows by -l+ l- = c0^2
        return math.sqrt(self.spec.c0sq) if self.flank else self.lp

    def mean_equals_baseline(self):
        # no exact statement for the scheme: its c_R and peaks tend to l+ as dx -> 0
        return False

    def broadening_cells(self):
        # frozen-noise broadening of the wave equation's rays (docs/physics.md 6.5), Gamma =
        # c vbar2 ell / 4 with c the apex ray in cells per layer: a rough estimate
        return 0.5 * self.c0_cells * self.spec.noise ** 2 / 3.0 * self.noise_cells()[0] if self.spec.noise else 0.0

    def ray_transient(self):
        # the layer after the force enters, plus the medium's own transient for the apex ray
        from ..theory import ray_transient

        s = self.spec
        t = max(self.inject_layer + 1, 0) if self.flank else 0
        return t + ray_transient(s.noise, self.c0_cells, s.ell, s.tau)

    def ray_speed_theory(self, a, b, se):
        s = self.spec
        if s.noise == 0.0 or s.tau != 0:      # no noise: the reference row is l+ already
            return []
        lp, lm = osl_homogenised_slopes(s.c0sq, s.mu, s.noise)
        t = self.ray_transient()
        c = math.sqrt(-lp * lm) if self.flank else lp
        return [("homogenised OSL, c0^2 / <(1+v)^-1> (as k -> 0)", c / self.lp, False, a >= t,
                 "" if a >= t else f"the window starts before the transient, 4 ell / l+ = {t} layers")]

    def clean_spec(self):
        return dataclasses.replace(self.spec, noise=0.0)

    def baseline_name(self):
        return "the same scheme without noise"

    def site_updates(self, realisations, channels):
        return float(realisations) * channels * self.L * self.depth
