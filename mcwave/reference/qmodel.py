"""numpy twin of the q-model's kernels (mcwave/models/qmodel.py), written from
docs/physics.md section 2.1 on whole arrays: np.roll for the periodic neighbours.

Grain (i, n) sends q+ w to its lower-right neighbour and the rest, w - q+ w, to its
lower-left one (so every split conserves w to the bit), with q+ its own (the emitter's):
w(i, n+1) = w_g + q+(i-1) w(i-1) + q-(i+1) w(i+1). These are the kernel's operations in the
kernel's order, so the twin agrees with it to the bit.
"""
import numpy as np

from .. import rng


def draw_q(Q, m, n, rid0):
    """Q[i, b] = q+ of grain (i, n) in realisation rid0 + b: U[lo, hi], or Q(x) of m's
    quantile table (rng.quantile_np)."""
    L, B = Q.shape
    sites, rids = np.arange(L)[:, None], rid0 + np.arange(B)[None, :]
    Q[...] = rng.draw_dist_np(m.key, n, sites, rids, m.q_lo, m.q_hi, m.qkind, m.cut, m.val)


def advance(state, gravity, m, rid0, n_from, n_to):
    """Advance W (K, L, B) of state = (W, Q, buf) in place from layer n_from to n_to, with
    m = models.qmodel.Medium(key, q_lo, q_hi): q+ ~ U[q_lo, q_hi] per grain (fixed q_lo if
    q_hi <= q_lo); channel k gains gravity[k] per grain and layer. Q ends holding the last
    layer's q+, as the kernel's, except for random q+ in one channel (the kernel's one-sweep
    path uses Q's first rows as scratch: the twin leaves Q alone); buf is unused."""
    W, Q, _ = state
    q_lo, q_hi = m.q_lo, m.q_hi
    g = np.asarray(gravity, dtype=np.float64)[:, None, None]
    random = q_hi > q_lo
    if not random:
        Q[...] = q_lo
    Q = np.empty(W.shape[1:]) if random and W.shape[0] == 1 else Q[:W.shape[1]]
    for n in range(n_from, n_to):
        if random:
            draw_q(Q, m, n, rid0)
        right = Q * W                      # to (i+1, n+1)
        left = W - right                   # to (i-1, n+1)
        W[...] = g + np.roll(right, 1, axis=-2) + np.roll(left, -1, axis=-2)
