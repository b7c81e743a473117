"""Stochastic wave equation d_tt s = d_xx[c0^2 (1 + v) s] (docs/physics.md section 4),
explicit leapfrog in the staggered conservation form.

In grid units (site spacing dx, layer spacing dz = r dx / c0, Courant number r), with
P = sigma_zz on sites and S = sigma_xz (times dz/dx) on the half sites i + 1/2:

    S[n+1/2, i+1/2] = S[n-1/2, i+1/2] - r^2 (u[i+1] - u[i]),   u = (1 + v[n]) P[n]
    P[n+1, i]       = P[n, i] + g - (S[n+1/2, i+1/2] - S[n+1/2, i-1/2])

Eliminating S gives the leapfrog of docs/physics.md section 4.2, P[n+1] - 2 P[n] + P[n-1] = r^2 D2 u,
for which mcwave/reference/wave.py three_level is the literal numpy transcription. The staggered form
is used because sum_i P changes only by the telescoping differences of S plus g L per
layer: round-off then drifts like a random walk, whereas the two-level leapfrog
integrates it twice (drift ~ n^(3/2)), which at 10^4 layers breaks E7 at 1e-12. The
top has zero shear (S = 0 at n = 0), so the first half step uses r^2/2; at r = 1 it
sends exactly half of a point load along each ray (E8).

Noise: v ~ U[-eps, eps], or a truncated gaussian, bimodal or discrete v drawn through a
quantile table (docs/physics.md 9.5), constant over cells of `ell` sites and `tau` layers
(drawn with layer counter n // tau and site counter = cell index; tau = 0: frozen, one
draw). The CFL condition r^2 (1 + max v) <= 1 is checked by the scene.
"""
import dataclasses
import functools
from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import numpy as np
from numba import njit

from .. import rng
from ..errors import SceneError
from ..schema import GRID_RANGE, NOISE_KINDS, Dist, noise
from .base import Model, medium_draw, skewed_arrays


@dataclass(frozen=True)
class WaveSpec:
    """Stochastic wave equation (docs/physics.md section 4) on a leapfrog grid.

    `noise` is the half-width eps of v ~ U[-eps, eps], or with a tabled `v` (gaussian,
    bimodal, discrete: docs/physics.md 9.5) the largest |v|; v is constant over cells of
    `ell` sites and `tau` layers (tau = 0 means frozen, never redrawn)."""

    kind: ClassVar[str] = "wave"
    c0: float
    courant: float
    dx: float
    noise: float
    ell: int
    tau: int
    v: Dist = None

    @property
    def frozen(self):
        return self.tau == 0

    @property
    def vbar2(self):
        """<v^2> of the noise actually drawn."""
        return self.noise**2 / 3.0 if self.v is None else self.v.moment(2)

    @property
    def law(self):
        """The noise as the theory of the ray speed takes it (theory.rays): eps for the
        uniform noise, the Dist for a tabled one."""
        return self.noise if self.v is None else self.v


def parse_spec(t):
    """The [model] table of kind = "wave"."""
    c0 = t.number("c0", 1.0, lo=GRID_RANGE[0], hi=GRID_RANGE[1])
    r = t.number("courant", 0.5, lo=GRID_RANGE[0], hi=1.0)
    dx = t.number("dx", 1.0, lo=GRID_RANGE[0], hi=GRID_RANGE[1])
    eps, v, ell, tau = noise(t.sub("noise", {}), NOISE_KINDS)
    top = eps if v is None else v.b                      # the largest v
    if r * r * (1.0 + top) > 1.0 + 1e-12:
        what = "noise.amplitude" if v is None else "the largest noise v"
        raise SceneError(f"model.courant: CFL violated: courant^2 * (1 + {what}) = "
                         f"{r * r * (1 + top):.6g} > 1 (leapfrog is unstable)")
    return WaveSpec(c0=c0, courant=r, dx=dx, noise=eps, ell=ell, tau=tau, v=v)



class Medium(NamedTuple):
    """The kernel's parameters: the medium's stream key, r^2, and the noise (eps, cells of
    ell sites, redrawn every tau layers; tau = 0: frozen): v ~ U[-eps, eps], or with qkind !=
    QUANTILE_NONE 1 + v = rng.quantile(x, qkind, cut, val) (val holds 1 + v)."""

    key: np.uint64
    r2: float
    eps: float
    ell: int
    tau: int
    qkind: int = rng.QUANTILE_NONE
    cut: np.ndarray = rng.NO_TABLE
    val: np.ndarray = rng.NO_TABLE


@njit(cache=True)
def draw_noise(A, key, layer, rid0, eps, first=0):
    """A[c, b] = 1 + v for every noise cell c, v ~ U[-eps, eps] (drawn as 1 - eps + 2 eps u),
    with site counter first + c (the pile counts its cells from the axis, models/pile.py)."""
    a, b = rng.affine(1.0 - eps, 2.0 * eps)
    rng.fill(A, key, layer, first, rid0, a, b)


@njit(inline="always")
def _u_row(out, P, A):
    for b in range(P.shape[0]):
        out[b] = A[b] * P[b]


@njit(inline="always")
def _s_row(S, u0, u1, c):
    for b in range(S.shape[0]):
        S[b] -= c * (u1[b] - u0[b])


@njit(inline="always")
def _p_row(P, S, Sm, g):
    for b in range(P.shape[0]):
        P[b] += g - (S[b] - Sm[b])


@njit(cache=True)
def _layer_noisy(P, S, A, ell, c, g, U):
    """One layer with u = (1 + v) P. S[i] is updated from u of old rows i and i+1, then
    P[i] from the new S[i], S[i-1]; P[0] waits for S[L-1]. U: scratch (>= 2, B)."""
    L = P.shape[0]
    u0, u1 = U[0], U[1]
    _u_row(u0, P[0], A[0])
    for i in range(L):
        j = i + 1 if i + 1 < L else 0
        _u_row(u1, P[j], A[j // ell])
        _s_row(S[i], u0, u1, c)
        if i > 0:
            _p_row(P[i], S[i], S[i - 1], g)
        u0, u1 = u1, u0
    _p_row(P[0], S[0], S[L - 1], g)


@njit(cache=True)
def _layer_clean(P, S, c, g):
    """One layer without noise: u = P."""
    L = P.shape[0]
    for i in range(L):
        j = i + 1 if i + 1 < L else 0
        _s_row(S[i], P[i], P[j], c)
        if i > 0:
            _p_row(P[i], S[i], S[i - 1], g)
    _p_row(P[0], S[0], S[L - 1], g)


@njit(inline="always")
def _first_rows(P, S, N0, N1, c, uf, uc):
    """Rows 0 and 1 of the white-noise sweep for one channel: u of rows 0 and 1 (uf keeps
    u of row 0 for the wrap-around, uc carries u of row 1), then S[0]."""
    P0, P1, S0 = P[0], P[1], S[0]
    for b in range(P0.shape[0]):
        u0 = N0[b] * P0[b]
        u1 = N1[b] * P1[b]
        uf[b] = u0
        S0[b] -= c * (u1 - u0)
        uc[b] = u1


@njit(inline="always")
def _two_rows(P, S, i, N0, N1, c, g, uc):
    """Rows i and i + 1 of the sweep for one channel in one pass over the realisations, the
    noise of rows i + 1 and i + 2 in N0, N1 and u of row i in uc (left holding u of row
    i + 2). Per element the operations of _u_row, _s_row and _p_row, in their order."""
    Pi, Pj, Pk, Sm, Si, Sj = P[i], P[i + 1], P[i + 2], S[i - 1], S[i], S[i + 1]
    for b in range(Pi.shape[0]):
        ui = uc[b]
        uj = N0[b] * Pj[b]
        si = Si[b] - c * (uj - ui)
        Si[b] = si
        Pi[b] += g - (si - Sm[b])
        uk = N1[b] * Pk[b]
        sj = Sj[b] - c * (uk - uj)
        Sj[b] = sj
        Pj[b] += g - (sj - si)
        uc[b] = uk


@njit(inline="always")
def _last_row(P, S, i, uj, c, g, uc):
    """Row i for one channel, u of row i in uc and of row i + 1 in uj."""
    Pi, Sm, Si = P[i], S[i - 1], S[i]
    for b in range(Pi.shape[0]):
        si = Si[b] - c * (uj[b] - uc[b])
        Si[b] = si
        Pi[b] += g - (si - Sm[b])


@njit(cache=True)
def _layer_white(P, S, kn, rid0, a, b, c, g, U, N):
    """One layer of one channel under white noise on single sites (tau = 1, ell = 1), L >= 2:
    the same numbers as draw_noise then _layer_noisy, but in one sweep that draws the noise of
    a site pair (one hash per element) into N (2, B) just before the rows that use it and
    updates two rows per pass over the realisations, so that the noise never leaves L1.
    U: scratch (3, B)."""
    L = P.shape[0]
    N0, N1, uf, uc = N[0], N[1], U[0], U[1]
    rng.fill_pair(N0, N1, rng.pair_key(kn, 0), rid0, a, b)
    _first_rows(P, S, N0, N1, c, uf, uc)
    i = 1                                   # next row whose S and P are due; u of row i in uc
    while i + 2 <= L - 1:                   # rows i, i + 1 with the noise of pair (i + 1, i + 2)
        rng.fill_pair(N0, N1, rng.pair_key(kn, i + 1), rid0, a, b)
        _two_rows(P, S, i, N0, N1, c, g, uc)
        i += 2
    if i < L - 1:                           # L odd: row L - 2, with the noise of row L - 1 alone
        rng.fill_one(N0, rng.pair_key(kn, L - 1), L - 1, rid0, a, b)
        uj, Pj = U[2], P[L - 1]
        for j in range(uj.shape[0]):
            uj[j] = N0[j] * Pj[j]
        _last_row(P, S, L - 2, uj, c, g, uc)
        uc[:] = uj
    _last_row(P, S, L - 1, uf, c, g, uc)    # row L - 1 wraps to row 0 (u kept in uf), then P[0]
    _p_row(P[0], S[0], S[L - 1], g)


@njit(cache=True)
def advance(state, gravity, m, rid0, n_from, n_to):
    """Advance P, S (K, L, B) of state = (P, S, A, U, N) from layer n_from to n_to (S = 0
    before the first step); m: the Medium.

    The noise is drawn into A (L // ell, B), which then holds 1 + v of the current noise
    layer, and every channel's sweep reads it; except for one channel under white noise on
    single sites (tau = 1, ell = 1), whose noise is drawn a site pair at a time into N (2, B)
    as the sweep needs it (_layer_white), leaving A untouched. (A sweep over all channels at
    once ran 4x slower, their rows colliding in the caches.) U (3, B) is scratch."""
    P, S, A, U, N = state
    K = P.shape[0]
    eps, tau = m.eps, m.tau
    noisy = eps > 0.0
    white = noisy and m.qkind == rng.QUANTILE_NONE and tau == 1 and m.ell == 1 and K == 1 and P.shape[1] >= 2
    a, b = rng.affine(1.0 - eps, 2.0 * eps)
    for n in range(n_from, n_to):
        c = 0.5 * m.r2 if n == 0 else m.r2
        if white:
            _layer_white(P[0], S[0], rng.layer_key(m.key, n), rid0, a, b, c, gravity[0], U, N)
            continue
        if noisy and (n == n_from or (tau > 0 and n % tau == 0)):
            if m.qkind == rng.QUANTILE_NONE:
                draw_noise(A, m.key, n // tau if tau > 0 else 0, rid0, eps, 0)
            else:
                rng.fill_dist(A, m.key, n // tau if tau > 0 else 0, 0, rid0, 0.0, 0.0, m.qkind, m.cut, m.val)
        for k in range(K):
            if noisy:
                _layer_noisy(P[k], S[k], A, m.ell, c, gravity[k], U)
            else:
                _layer_clean(P[k], S[k], c, gravity[k])


class WaveModel(Model):
    """Leapfrog for the stochastic wave equation on a periodic strip."""

    kind = "wave"
    n_fields = 1
    kernel = staticmethod(advance)
    parse_spec = staticmethod(parse_spec)

    def __init__(self, scene):
        super().__init__(scene)
        s = self.spec
        self.r = s.courant
        self.dx = s.dx
        self.dz = s.courant * s.dx / s.c0
        table = () if s.v is None else medium_draw(s.v)[2:]
        if table:
            table = (table[0], table[1], 1.0 + table[2])       # the kernel multiplies by 1 + v
        self.medium = Medium(self.medium_key, float(self.r * self.r), float(s.noise), int(s.ell), int(s.tau), *table)

    @property
    def c0_cells(self):
        return self.r

    def diffusion_cells(self):
        # frozen-noise broadening 2 Gamma per layer, Gamma = r vbar2 ell / 4
        # (docs/physics.md section 6.5)
        return 0.5 * self.r * self.spec.vbar2 * self.spec.ell

    def reach_cells(self, depth):
        # plus the dispersive front of the leapfrog for r < 1, ~ n^(1/3) ahead of the ray
        return super().reach_cells(depth) + 3.0 * depth ** (1.0 / 3.0)

    def check(self):
        if self.L % self.spec.ell:
            raise SceneError(f"lattice.width: {self.L} must be a multiple of model.noise.ell "
                             f"({self.spec.ell}) so that noise cells tile the periodic box")
        super().check()

    def new_state(self, K, B):
        L = self.L
        P, S = skewed_arrays([(K, L, B), (K, L, B)])
        A, U, N = skewed_arrays([(L // self.spec.ell, B), (3, B), (2, B)], fill=1.0)
        return (P, S, A, U, N)

    def reset_state(self, state):
        # P and S (S = 0 before the first step); A, U and N are scratch
        state[0].fill(0.0)
        state[1].fill(0.0)
        return True

    def state_arrays(self, K):
        return 2 * K + 1

    @functools.cached_property
    def moment_positions(self):
        # S lives on the half sites i + 1/2; sum_i (x_i + 1/2) S_i grows by
        # r^2 sum_i (1 + v_i) P_i per layer (E10 summed once)
        return np.arange(self.L) - self.centre + 0.5

    def moment_time(self, n):
        # S held at layer n is S[n - 1/2]; the first half step starts it at S = 0
        return n - 0.5 if n > 0 else 0.0

    def clean_spec(self):
        return dataclasses.replace(self.spec, noise=0.0, v=None)

    def baseline_name(self):
        return "the same scheme without noise"

    def mean_equals_baseline(self):
        # E9: noise redrawn every layer is independent of the state it multiplies
        return self.spec.noise == 0.0 or self.spec.tau == 1

    def ray_transient(self):
        from ..theory import ray_transient

        s = self.spec
        return ray_transient(s.law, s.courant, s.ell, s.tau)

    def ray_speed_theory(self, a, b, se):
        from ..theory import wave_ray_speed

        s = self.spec
        return wave_ray_speed(s.law, s.courant, s.ell, s.tau, a, b, se)

    def broadening_cells(self):
        return self.diffusion_cells()
