"""Stochastic wave equation d_tt s = d_xx[c0^2 (1 + v) s] (PHYSICS.md 1.3), explicit leapfrog.

In grid units (site spacing dx, layer spacing dz = r dx / c0, Courant number r):

    s[n+1] = 2 s[n] - s[n-1] + r^2 (u[i+1] - 2 u[i] + u[i-1]),   u = (1 + v[n]) s[n]

which is the staggered conservation form d_t P + d_x S = rho, d_t S + d_x[c0^2 (1+v) P] = 0
eliminated for P: sum_i s is conserved exactly. The first step starts from zero shear,
s[1] = s[0] + g + r^2/2 (u[i+1] - 2 u[i] + u[i-1]), which at r = 1 sends exactly half
of a point load along each ray (E8); gravity g enters there and only there, because in
the conservation form the source cancels from the second difference in time.

Noise: v ~ U[-eps, eps], constant over cells of `ell` sites and `tau` layers (drawn
with layer counter n // tau and site counter = cell index; tau = 0: frozen, one draw).
The CFL condition r^2 (1 + eps) <= 1 is checked by the scene.
"""
import numpy as np
from numba import njit

from .. import rng
from ..errors import SceneError
from .base import Model


@njit(cache=True)
def draw_noise(A, key, layer, rid0, eps):
    """A[c, b] = 1 + v for every noise cell c, v ~ U[-eps, eps]."""
    kn = rng.layer_key(key, layer)
    for c in range(A.shape[0]):
        kc = rng.site_key(kn, c)
        for b in range(A.shape[1]):
            A[c, b] = 1.0 + eps * (2.0 * rng.uniform01(kc, rid0 + b) - 1.0)


@njit(inline="always")
def _row(nxt, cur, um, u0, up, a, c, g):
    for b in range(cur.shape[0]):
        nxt[b] = a * cur[b] - c[0] * nxt[b] + c[1] * (up[b] - 2.0 * u0[b] + um[b]) + g


@njit(cache=True)
def _step_clean(nxt, cur, a, c, g):
    """One layer without noise: u = s."""
    L = cur.shape[0]
    _row(nxt[0], cur[0], cur[L - 1], cur[0], cur[1], a, c, g)
    for i in range(1, L - 1):
        _row(nxt[i], cur[i], cur[i - 1], cur[i], cur[i + 1], a, c, g)
    _row(nxt[L - 1], cur[L - 1], cur[L - 2], cur[L - 1], cur[0], a, c, g)


@njit(inline="always")
def _u_row(out, cur, A):
    for b in range(cur.shape[0]):
        out[b] = A[b] * cur[b]


@njit(cache=True)
def _step_noisy(nxt, cur, A, ell, a, c, g, U):
    """One layer with u = (1 + v) s; U (3, B) holds u of rows i-1, i, i+1 in rotation."""
    L = cur.shape[0]
    um, u0, up = U[0], U[1], U[2]
    _u_row(um, cur[L - 1], A[(L - 1) // ell])
    _u_row(u0, cur[0], A[0])
    for i in range(L):
        j = i + 1 if i + 1 < L else 0
        _u_row(up, cur[j], A[j // ell])
        _row(nxt[i], cur[i], um, u0, up, a, c, g)
        um, u0, up = u0, up, um


@njit(cache=True)
def advance(S, gravity, key, rid0, n_from, n_to, r2, eps, ell, tau, A, U):
    """Advance the leapfrog state S (2, K, L, B), S[n & 1] = s[n], from layer n_from to n_to.

    A (L // ell, B) holds 1 + v of the current noise layer; U (3, B) is scratch."""
    K = S.shape[1]
    noisy = eps > 0.0
    first = np.array([0.0, 0.5 * r2])   # s[1] = s[0] + g + r^2/2 D2 u
    later = np.array([1.0, r2])         # s[n+1] = 2 s[n] - s[n-1] + r^2 D2 u
    for n in range(n_from, n_to):
        if noisy and (n == n_from or (tau > 0 and n % tau == 0)):
            draw_noise(A, key, n // tau if tau > 0 else 0, rid0, eps)
        cur, nxt = S[n & 1], S[(n + 1) & 1]
        a, c = (1.0, first) if n == 0 else (2.0, later)
        for k in range(K):
            g = gravity[k] if n == 0 else 0.0
            if noisy:
                _step_noisy(nxt[k], cur[k], A, ell, a, c, g, U)
            else:
                _step_clean(nxt[k], cur[k], a, c, g)


class WaveModel(Model):
    """Leapfrog for the stochastic wave equation on a periodic strip."""

    kind = "wave"
    n_fields = 1

    def __init__(self, scene):
        super().__init__(scene)
        s = self.spec
        self.r = s.courant
        self.dx = s.dx
        self.dz = s.courant * s.dx / s.c0

    @property
    def c0_cells(self):
        return self.r

    def diffusion_cells(self):
        # frozen-noise broadening 2 Gamma per layer, Gamma = r vbar2 ell / 4 (PHYSICS.md 3)
        return 0.5 * self.r * self.spec.noise**2 / 3.0 * self.spec.ell

    def reach_cells(self, depth):
        # plus the dispersive front of the leapfrog for r < 1, ~ n^(1/3) ahead of the ray
        return super().reach_cells(depth) + 3.0 * depth ** (1.0 / 3.0)

    def check(self):
        if self.L % self.spec.ell:
            raise SceneError(f"lattice.width: {self.L} must be a multiple of model.noise.ell "
                             f"({self.spec.ell}) so that noise cells tile the periodic box")
        super().check()

    def new_state(self, K, B):
        return (np.zeros((2, K, self.L, B)), np.ones((self.L // self.spec.ell, B)), np.empty((3, B)))

    def state_arrays(self, K):
        return 2 * K + 1

    def set_top(self, state, k, top):
        state[0][0, k] = top

    def advance(self, state, gravity, rid0, n_from, n_to):
        S, A, U = state
        s = self.spec
        advance(S, gravity, self.medium_key, rid0, n_from, n_to, self.r * self.r, s.noise,
                s.ell, s.tau, A, U)

    def stress(self, state, n):
        return state[0][n & 1]

    def noise_layer(self, n):
        """The noise-redraw counter of layer n (0 for frozen noise)."""
        return n // self.spec.tau if self.spec.tau > 0 else 0

