"""numpy twins of the three-leg lattice's kernels (mcwave/models/threeleg.py), written from
docs/physics.md section 3 on whole arrays: np.roll for the periodic neighbours.

The state is the kernel's: Ft and X = Fx / tan(psi), shape (K, L, B). A grain with force
(Ft, X) and middle-leg fraction p (its own, the emitter's) sends down its right and left legs
R = [(1 - p) Ft + X] / 2 and Lg = [(1 - p) Ft - X] / 2 (section 3.2), and the grain below
receives Ft = w0 + p Ft(i) + R(i-1) + Lg(i+1), X = R(i-1) - Lg(i+1) (section 3.3). These are
the kernel's operations in the kernel's order, so the twins agree with it to the bit.
"""
import numpy as np

from .. import rng
from .helpers import _count_below, tension_floor


def _from_left(a):
    """a[i-1] at site i (periodic; sites are axis -2)."""
    return np.roll(a, 1, axis=-2)


def _from_right(a):
    """a[i+1] at site i."""
    return np.roll(a, -1, axis=-2)


def legs_row(F, X, p, R, Lg):
    """Vertical components sent down the right (R) and left (Lg) legs, written into R, Lg
    (the kernel works on one row; this twin on any broadcastable shape)."""
    a = (1.0 - p) * F
    R[...] = 0.5 * (a + X)
    Lg[...] = 0.5 * (a - X)


def dropped_legs(F, X, p):
    """(R, Lg, M, rearranged) under model.rearrange = "drop_tensile" (section 3.6): where the
    linear split makes exactly one diagonal leg tensile, that leg carries 0, the other X and
    the middle leg the rest of Ft; elsewhere the linear split with M = p Ft."""
    R, Lg = np.empty(np.broadcast(F, X, p).shape), np.empty(np.broadcast(F, X, p).shape)
    legs_row(F, X, p, R, Lg)
    left, right = (Lg < 0) & (R >= 0), (R < 0) & (Lg >= 0)
    M = np.where(left, F - X, np.where(right, F + X, p * F))
    R = np.where(left, X, np.where(right, 0.0, R))
    Lg = np.where(left, 0.0, np.where(right, -X, Lg))
    return R, Lg, M, left | right


def leaning_legs(F, X, p, mu):
    """(R, Lg, M) with the middle leg leaning (section 3.7): M = p Ft - mu X, the diagonals
    sharing (1 - p) Ft + mu X and holding X = R - Lg."""
    a = (1.0 - p) * F + mu * X
    return 0.5 * (a + X), 0.5 * (a - X), p * F - mu * X


def draw_p(P, m, n, rid0):
    """P[i, b] = p of grain (i, n) in realisation rid0 + b: U[lo, hi], or Q(x) of m's
    quantile table (rng.quantile_np)."""
    L, B = P.shape
    sites, rids = np.arange(L)[:, None], rid0 + np.arange(B)[None, :]
    P[...] = rng.draw_dist_np(m.key, n, sites, rids, m.p_lo, m.p_hi, m.qkind, m.cut, m.val)


def advance(state, gravity, m, rid0, n_from, n_to):
    """Advance F, X (K, L, B) of state = (F, X, P, buf) in place from layer n_from to n_to,
    with m = models.threeleg.Medium (p ~ U[p_lo, p_hi] or its quantile table, rule, lean mu): p per grain (fixed p_lo
    if p_hi <= p_lo); channel k gains gravity[k] per grain and layer. P ends holding the last
    layer's p, as the kernel's, except for random p in one channel (the kernel's one-sweep
    path uses P's first rows as scratch: the twin leaves P alone); buf is unused."""
    F, X, P, _ = state
    p_lo, p_hi, rule, mu = m.p_lo, m.p_hi, m.rearrange, m.mu
    g = np.asarray(gravity, dtype=np.float64)[:, None, None]
    random = p_hi > p_lo
    if not random:
        P[...] = p_lo
    P = np.empty(F.shape[1:]) if random and F.shape[0] == 1 else P[:F.shape[1]]
    R, Lg = np.empty_like(F), np.empty_like(F)
    for n in range(n_from, n_to):
        if random:
            draw_p(P, m, n, rid0)
        if rule:
            R, Lg, M, _ = dropped_legs(F, X, P)
        elif mu != 0.0:
            R, Lg, M = leaning_legs(F, X, P, mu)
        else:
            legs_row(F, X, P, R, Lg)
            M = P * F
        F[...] = g + M + _from_left(R) + _from_right(Lg)
        X[...] = _from_left(R) - _from_right(Lg)


def tensile_levels(F, X, m, rid0, n, i0, i1, cuts):
    """Per realisation, shape (2, 1 + len(cuts), B): [0] fractions of the diagonal legs
    emitted by sites [i0, i1) of layer n that are tensile as sent (after the rule, if any),
    row 0 with R or Lg below -NEGATIVE_RTOL times the region's mean |Ft|, row j below
    -cuts[j-1] (section 3.5); [1] fractions of those grains the rule rearranges, row j those
    whose dropped leg was below -cuts[j-1] (zero without a rule, section 3.6)."""
    B = F.shape[1]
    rule, mu = m.rearrange, m.mu
    if m.p_hi > m.p_lo:
        full = np.empty((i1, B))
        draw_p(full, m, n, rid0)
        p = full[i0:i1]
    else:
        p = m.p_lo
    R, Lg = np.empty((i1 - i0, B)), np.empty((i1 - i0, B))
    legs_row(F[i0:i1], X[i0:i1], p, R, Lg)
    if mu != 0.0:
        R, Lg, _ = leaning_legs(F[i0:i1], X[i0:i1], p, mu)
    grains = np.zeros((len(cuts) + 1, B))
    if rule:
        dropped = np.minimum(R, Lg)
        R, Lg, _, moved = dropped_legs(F[i0:i1], X[i0:i1], p)
        grains = _count_below([np.where(moved, dropped, 0.0)], np.zeros(B), cuts)
    legs = _count_below([R, Lg], tension_floor(F, i0, i1), cuts) / (2.0 * (i1 - i0))
    return np.stack([legs, grains / (i1 - i0)])
