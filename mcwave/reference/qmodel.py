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


# ---------------------------------------------------------------- the mean-field tree


def deal(P, U, key, n, rid0):
    """P (2L, B) <- per realisation rid0 + b the permutation of the 2L half-edges that
    models.qmodel._deal makes (Fisher-Yates from the top: for e = 2L - 1 .. 1 swap slots e and
    floor(u_e (e + 1)), u_e the uniform of site e at layer n of stream key `key`); U is left
    alone."""
    N, B = P.shape
    cols = np.arange(B)
    p = np.tile(np.arange(N, dtype=np.float64)[:, None], (1, B))
    a, b = rng.affine_np(0.0, 1.0)
    for e in range(N - 1, 0, -1):
        u = rng.draw_np(key, n, e, rid0 + cols, a, b)
        j = np.minimum((u * (e + 1)).astype(np.int64), e)
        top = p[e].copy()
        p[e] = p[j, cols]
        p[j, cols] = top
    P[...] = p


def advance_mean_field(state, gravity, m, rid0, n_from, n_to):
    """Advance W (K, L, B) of state = (W, Q, buf, Wn, P, U) on the mean-field tree (docs/physics.md
    section 2.5), m = models.qmodel.MeanFieldMedium(Medium, tree_key): per
    layer q+ as draw_q draws it, the half-edges dealt by deal under the layer's key of the tree
    stream, and grain r of the new layer gets w_g plus the shares of the edges in slots 2r,
    2r + 1 (edge 2i: q+ w of grain i; 2i + 1: w - q+ w). Wn and P end as the kernel's."""
    W, Q, _, Wn, P, _ = state
    mq, kt = m
    q_lo, q_hi = mq.q_lo, mq.q_hi
    L = W.shape[1]
    g = np.asarray(gravity, dtype=np.float64)[:, None, None]
    if not q_hi > q_lo:
        Q[...] = q_lo
    cols = np.arange(W.shape[2])[None, :]
    for n in range(n_from, n_to):
        if q_hi > q_lo:
            draw_q(Q[:L], mq, n, rid0)
        deal(P, None, kt, n, rid0)
        e = P.astype(np.int64)
        right = Q[:L] * W
        share = np.stack([right, W - right], axis=-2)      # (K, L, 2, B): edge 2i + s at [i, s]
        c = share[:, e >> 1, e & 1, cols]                  # (K, 2L, B): what slot s receives
        W[...] = g + c[:, 0::2] + c[:, 1::2]
        Wn[...] = W[-1]
