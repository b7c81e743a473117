"""Scalar q-model (docs/physics.md section 2, seed eq. liudiscret).

    w(i, n+1) = w_g + q+(i-1, n) w(i-1, n) + q-(i+1, n) w(i+1, n),   q+ + q- = 1

q+ belongs to the emitting grain, i.i.d. per grain, so sum_i w is conserved row to row
(plus w_g per grain). Both sublattices (parities of i + n) are simulated; a point load
lives on one of them. There are no rays: the averaged response is the unbiased
binomial walk of variance n when <q+> = 1/2 (E4).
"""
import dataclasses
from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import numpy as np
from numba import njit

from .. import rng
from ..schema import DIST_KINDS, Dist, dist
from .base import Model, medium_draw, skewed_arrays


@dataclass(frozen=True)
class QModelSpec:
    """Scalar q-model (docs/physics.md section 2): q+ of the emitting grain ~ `q`."""

    kind: ClassVar[str] = "qmodel"
    q: Dist


def parse_spec(t):
    """The [model] table of kind = "qmodel"."""
    return QModelSpec(q=dist(t.sub("q", {"dist": "uniform", "lo": 0.0, "hi": 1.0}), 0.0, 1.0, DIST_KINDS))


class Medium(NamedTuple):
    """The kernel's parameters: the medium's stream key and q+ ~ U[q_lo, q_hi] (fixed q_lo
    when q_hi <= q_lo), or, with qkind != QUANTILE_NONE, q+ = rng.quantile(x, qkind, cut, val)
    on the support [q_lo, q_hi] (models.base.medium_draw)."""

    key: np.uint64
    q_lo: float
    q_hi: float
    qkind: int = rng.QUANTILE_NONE
    cut: np.ndarray = rng.NO_TABLE
    val: np.ndarray = rng.NO_TABLE


@njit(inline="always")
def _split_row(w, q, R, Lg):
    """Weight sent right (q+ w) and left ((1 - q+) w) by one row."""
    for b in range(w.shape[0]):
        R[b] = q[b] * w[b]
        Lg[b] = w[b] - R[b]


@njit(inline="always")
def _update_row(w, Rprev, Lnext, g):
    for b in range(w.shape[0]):
        w[b] = g + Rprev[b] + Lnext[b]


@njit(cache=True)
def _layer(W, Q, g, buf):
    """One layer for one channel, in place, periodic in i (R of row i-1 is saved before
    the row is overwritten). buf: scratch (5, B)."""
    L = W.shape[0]
    Rprev, Rcur, Rnext, Lnext, Lwrap = buf[0], buf[1], buf[2], buf[3], buf[4]
    _split_row(W[L - 1], Q[L - 1], Rprev, Lnext)
    _split_row(W[0], Q[0], Rcur, Lwrap)
    for i in range(L - 1):
        _split_row(W[i + 1], Q[i + 1], Rnext, Lnext)
        _update_row(W[i], Rprev, Lnext, g)
        Rprev, Rcur, Rnext = Rcur, Rnext, Rprev
    _update_row(W[L - 1], Rprev, Lwrap, g)


@njit(cache=True)
def _draw_q(Q, m, n, rid0):
    """Q[i, b] = q of grain (i, n), realisation rid0 + b (U[lo, hi] or m's quantile table)."""
    rng.fill_dist(Q, m.key, n, 0, rid0, m.q_lo, m.q_hi, m.qkind, m.cut, m.val)


@njit(inline="always")
def _two_rows(W, i, q1, q2, g, Rc, Rn):
    """Rows i and i + 1 of one channel in one pass over the realisations: the splits of rows
    i + 1 and i + 2 (q+ in q1, q2), then the updates of rows i and i + 1, with R of rows
    i - 1 and i carried in Rc, Rn (left holding R of rows i + 1 and i + 2). Per element the
    operations of _split_row and _update_row, in their order."""
    W0, W1, W2 = W[i], W[i + 1], W[i + 2]
    for b in range(W0.shape[0]):
        w1 = W1[b]
        r1 = q1[b] * w1
        l1 = w1 - r1
        W0[b] = g + Rc[b] + l1
        w2 = W2[b]
        r2 = q2[b] * w2
        l2 = w2 - r2
        W1[b] = g + Rn[b] + l2
        Rc[b] = r1
        Rn[b] = r2


@njit(cache=True)
def _layer_random(W, kn, rid0, a, b, g, Qb, buf):
    """One layer of one channel with q+ drawn for this layer as the sweep reaches each site
    pair (one hash per element) into Qb (5, B): rows r & 3 hold q+ of the rows in hand, Qb[4]
    that of row L - 1 (needed first). The same numbers as _draw_q then _layer, in one sweep
    that updates two rows per pass over the realisations, the disorder never leaving L1.
    buf: scratch (5, B)."""
    L = W.shape[0]
    rng.fill_one(Qb[4], rng.pair_key(kn, L - 1), L - 1, rid0, a, b)
    rng.fill_ring(Qb, kn, 0, L, rid0, a, b)
    Rc, Rn, Lnext, Lwrap = buf[0], buf[1], buf[2], buf[3]
    _split_row(W[L - 1], Qb[4], Rc, Lnext)              # R of row L - 1 = R of row -1
    _split_row(W[0], Qb[0], Rn, Lwrap)                  # Lg of row 0 for row L - 1
    i = 0                                               # next row due; R of rows i - 1, i in Rc, Rn
    while i + 2 <= L - 1:
        rng.fill_ring(Qb, kn, i + 2, L, rid0, a, b)
        _two_rows(W, i, Qb[(i + 1) & 3], Qb[(i + 2) & 3], g, Rc, Rn)
        i += 2
    if i < L - 1:                                       # the one or two rows left, row L - 1 last
        _split_row(W[i + 1], Qb[(i + 1) & 3], buf[4], Lnext)
        _update_row(W[i], Rc, Lnext, g)
        Rc = Rn
    _update_row(W[L - 1], Rc, Lwrap, g)


@njit(cache=True)
def advance(state, gravity, m, rid0, n_from, n_to):
    """Advance W (K, L, B) of state = (W, Q, buf) from layer n_from to n_to; q+ ~
    U[m.q_lo, m.q_hi] per grain, or through m's quantile table (drawn into Q a layer at a
    time, as for several channels).

    Q (max(L, 5), B) and buf (5, B) are scratch. With one channel, random q+ is drawn a site
    pair at a time into Q[:5] as the sweep reaches it (_layer_random); with several, the
    layer's q+ is drawn into Q once and every channel's sweep reads it (_layer), as is fixed
    q+. Gravity adds gravity[k] to every new layer."""
    W, Q, buf = state
    K = W.shape[0]
    q_lo, q_hi = m.q_lo, m.q_hi
    random = q_hi > q_lo
    a, b = rng.affine(q_lo, q_hi - q_lo)
    if not random:
        Q[:, :] = q_lo
    for n in range(n_from, n_to):
        if random and K == 1 and m.qkind == rng.QUANTILE_NONE:
            _layer_random(W[0], rng.layer_key(m.key, n), rid0, a, b, gravity[0], Q, buf)
            continue
        if random:
            _draw_q(Q[:W.shape[1]], m, n, rid0)
        for k in range(K):
            _layer(W[k], Q, gravity[k], buf)


class QModel(Model):
    """The scalar q-model on a periodic strip."""

    kind = "qmodel"
    n_fields = 1
    kernel = staticmethod(advance)
    parse_spec = staticmethod(parse_spec)
    has_rays = False

    def __init__(self, scene):
        super().__init__(scene)
        self.medium = Medium(self.medium_key, *medium_draw(self.spec.q))
        self.q_lo, self.q_hi = self.medium.q_lo, self.medium.q_hi

    @property
    def c0_cells(self):
        return 0.0

    def diffusion_cells(self):
        return 1.0  # E4: the averaged response has variance n after n layers

    def cone_halfwidth(self, depth):
        return depth  # no light cone: the stencil's reach

    def new_state(self, K, B):
        return skewed_arrays([(K, self.L, B), (max(self.L, 5), B), (5, B)])

    def baseline_name(self):
        return "the pure q-model at <q+>"

    def mean_equals_baseline(self):
        return True    # E4: linear in the emitter's q+, independent of the weight it splits

    def clean_spec(self):
        q = self.spec.q
        return dataclasses.replace(self.spec, q=Dist("fixed", q.mean, q.mean)) if q.random else self.spec

    def exact_v2(self, depths):
        """<v^2> from the exact two-point recursion (derived for <q+> = 1/2, i.i.d. q+ of any
        distribution, which enters through its variance alone, and an i.i.d. overload;
        docs/physics.md section 2.4, theory.qmodel_two_point)."""
        from ..theory import qmodel_two_point

        q, load = self.spec.q, self.scene.load
        if abs(q.mean - 0.5) > 1e-12 or not depths or depths[-1] < 1:
            return None
        m0 = load.overload.mean if load.overload is not None else 0.0
        s2 = load.overload.variance if load.overload is not None else 0.0
        initial = np.full(self.L, m0 * m0)
        initial[0] += s2
        W = qmodel_two_point(depths[-1], self.L, q.variance, w_g=load.gravity, initial=initial, mean0=m0)
        return np.array([W[n][0] / self.mean_body_stress(n) ** 2 if n > 0 else np.nan for n in depths])
