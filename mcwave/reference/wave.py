"""numpy twins of the wave equation's kernels (mcwave/models/wave.py), written from
docs/physics.md sections 4.2 and 4.3 on whole arrays: np.roll for the periodic neighbours.

The state is the kernel's: P = szz on the sites i at whole layers, S = sxz (times dz/dx) on
the half sites i + 1/2 at half layers, shape (K, L, B). One layer of the staggered leapfrog is

    S[n+1/2, i+1/2] = S[n-1/2, i+1/2] - r^2 (u[n, i+1] - u[n, i]),   u = (1 + v[n]) P[n]
    P[n+1, i]       = P[n, i] + g - (S[n+1/2, i+1/2] - S[n+1/2, i-1/2])

with r^2 / 2 in the first step (no shear at the top, S = 0 there). These are the kernel's
operations in the kernel's order, so the twins agree with it to the bit.
"""
import numpy as np

from .. import rng


def draw_noise(A, key, layer, rid0, eps, first=0):
    """A[c, b] = 1 + v of noise cell c in realisation rid0 + b, v ~ U[-eps, eps] drawn as
    1 - eps + 2 eps u, with site counter first + c of noise layer `layer`."""
    C, B = A.shape
    A[...] = rng.draw_np(key, layer, first + np.arange(C)[:, None], rid0 + np.arange(B)[None, :],
                         *rng.affine_np(1.0 - eps, 2.0 * eps))


def advance(state, gravity, m, rid0, n_from, n_to):
    """Advance P, S (K, L, B) of state = (P, S, A, U, N) in place from layer n_from to n_to,
    with m = models.wave.Medium(key, r2 = r^2, eps, ell, tau). The noise is constant on cells
    of ell sites and redrawn at the layers 0, tau, 2 tau, ... (noise layer n // tau; tau = 0:
    frozen, noise layer 0), kept in A (L // ell, B), which ends holding the last layer's 1 + v,
    as the kernel's; one channel under white noise on single sites (tau = 1, ell = 1, the
    kernel's one-sweep path) and no noise leave A untouched. U and N are unused."""
    P, S, A = state[:3]
    key, r2, eps, ell, tau = m.key, m.r2, m.eps, m.ell, m.tau
    g = np.asarray(gravity, dtype=np.float64)[:, None, None]
    noisy = eps > 0.0
    fused = m.qkind == rng.QUANTILE_NONE and tau == 1 and ell == 1 and P.shape[0] == 1 and P.shape[-2] >= 2
    cells = np.empty_like(A) if fused else A
    for n in range(n_from, n_to):
        if noisy and (n == n_from or (tau > 0 and n % tau == 0)):
            if m.qkind == rng.QUANTILE_NONE:
                draw_noise(cells, key, n // tau if tau > 0 else 0, rid0, eps)
            else:                                       # the table holds 1 + v
                C, B = cells.shape
                cells[...] = rng.draw_dist_np(key, n // tau if tau > 0 else 0, np.arange(C)[:, None],
                                              rid0 + np.arange(B)[None, :], 0.0, 0.0, m.qkind, m.cut, m.val)
        c = 0.5 * r2 if n == 0 else r2
        u = np.repeat(cells, ell, axis=0) * P if noisy else P
        S -= c * (np.roll(u, -1, axis=-2) - u)          # u[i+1] - u[i] at i + 1/2
        P += g - (S - np.roll(S, 1, axis=-2))           # S[i+1/2] - S[i-1/2] at i


def three_level(s0, gravity, key, rid0, n_to, r, eps, ell, tau):
    """Not a twin but an independent formulation of the same scheme: the three-level
    leapfrog P[n+1] - 2 P[n] + P[n-1] = r^2 D2[(1 + v) P] from P[0] = s0 with zero shear
    (docs/physics.md section 4.2, S eliminated). It agrees with the kernel's staggered form
    to round-off (~1e-12: it integrates round-off twice), which tests/test_wave.py checks."""
    L, B = s0.shape
    prev, cur = None, s0.copy()
    A = np.empty((L // ell, B))
    for n in range(n_to):
        if eps > 0:
            draw_noise(A, key, n // tau if tau > 0 else 0, rid0, eps)
            onev = np.repeat(A, ell, axis=0)
        else:
            onev = np.ones((L, B))
        u = onev * cur
        d2u = np.roll(u, -1, axis=0) - 2.0 * u + np.roll(u, 1, axis=0)
        nxt = cur + gravity + 0.5 * r * r * d2u if n == 0 else 2.0 * cur - prev + r * r * d2u
        prev, cur = cur, nxt
    return cur
