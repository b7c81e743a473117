"""Scalar q-model (docs/physics.md section 2, seed eq. liudiscret).

    w(i, n+1) = w_g + q+(i-1, n) w(i-1, n) + q-(i+1, n) w(i+1, n),   q+ + q- = 1

q+ belongs to the emitting grain, i.i.d. per grain, so sum_i w is conserved row to row
(plus w_g per grain). Both sublattices (parities of i + n) are simulated; a point load
lives on one of them. There are no rays: the averaged response is the unbiased
binomial walk of variance n when <q+> = 1/2 (E4).

`mean_field = true` replaces the lattice by the random tree of the mean-field argument
(docs/physics.md section 2.5): every layer, each realisation's 2L half-edges (the q+ share and
the q- share of every grain) are dealt to the grains of the next layer by a uniform random
permutation, two per grain (advance_mean_field).
"""
import dataclasses
from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import numpy as np
from numba import njit

from .. import rng
from ..errors import SceneError
from ..schema import DIST_KINDS, Dist, dist
from .base import Model, medium_draw, skewed_arrays


@dataclass(frozen=True)
class QModelSpec:
    """Scalar q-model (docs/physics.md section 2): q+ of the emitting grain ~ `q`."""

    kind: ClassVar[str] = "qmodel"
    q: Dist
    mean_field: bool = False


def parse_spec(t):
    """The [model] table of kind = "qmodel"."""
    return QModelSpec(q=dist(t.sub("q", {"dist": "uniform", "lo": 0.0, "hi": 1.0}), 0.0, 1.0, DIST_KINDS),
                      mean_field=t.boolean("mean_field", False))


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


# ---------------------------------------------------------------- the mean-field tree


class MeanFieldMedium(NamedTuple):
    """The mean-field kernel's parameters: the q+ draws of the lattice (`q`, the same numbers
    grain by grain) and the key of the stream that deals the half-edges (rng.STREAM_TREE)."""

    q: Medium
    tree_key: np.uint64


@njit(cache=True)
def _deal(P, U, key, n, rid0):
    """P (2L, B) <- per realisation rid0 + b a uniform random permutation of the 2L half-edges
    (edge 2i: the q+ share of grain i, edge 2i + 1 its q- share), by Fisher-Yates from the top:
    for e = 2L - 1 .. 1, swap slots e and j = floor(u_e (e + 1)), u_e the uniform of site e at
    layer n of the stream with key `key` (one hash for the pair 2m, 2m + 1). Slots 2r and 2r + 1 feed grain r of
    the next layer. P holds the edge numbers as float64 (exact integers). U: scratch (2, B)."""
    N, B = P.shape
    for e in range(N):
        for b in range(B):
            P[e, b] = e
    a, bb = rng.affine(0.0, 1.0)
    kt = rng.layer_key(key, n)
    e = N - 1
    while e >= 1:
        rng.fill_pair(U[0], U[1], rng.pair_key(kt, e), rid0, a, bb)     # sites e - 1 (even), e (odd)
        for h in range(2):
            if e < 1:
                break
            u = U[1 - h]
            for b in range(B):
                j = int(u[b] * (e + 1))
                if j > e:
                    j = e
                t = P[e, b]
                P[e, b] = P[j, b]
                P[j, b] = t
            e -= 1


@njit(inline="always")
def _share(W, Q, e, b):
    """What half-edge e carries: q+ w of grain e // 2 for even e, w - q+ w for odd e (the
    lattice's split, _split_row)."""
    i = e >> 1
    w = W[i, b]
    r = Q[i, b] * w
    return w - r if e & 1 else r


@njit(cache=True)
def _gather(W, Q, P, g, Wn):
    """One mean-field layer of one channel: Wn[r] = g + share(P[2r]) + share(P[2r + 1]),
    then W <- Wn."""
    L, B = W.shape
    for r in range(L):
        for b in range(B):
            Wn[r, b] = g + _share(W, Q, int(P[2 * r, b]), b) + _share(W, Q, int(P[2 * r + 1, b]), b)
    W[:, :] = Wn


@njit(cache=True)
def advance_mean_field(state, gravity, m, rid0, n_from, n_to):
    """Advance W (K, L, B) of state = (W, Q, buf, Wn, P, U) on the mean-field tree from layer
    n_from to n_to: per layer, q+ of every grain drawn as the lattice draws it (_draw_q, into
    Q[:L]), the half-edges dealt by _deal (stream m.tree_key, the layer's key), and every
    channel gathered by _gather. Wn (L, B), P (2L, B), U (2, B) and buf are scratch (buf
    unused: the lattice's state shape, kept)."""
    W, Q, _, Wn, P, U = state
    K, L = W.shape[0], W.shape[1]
    q_lo, q_hi = m.q.q_lo, m.q.q_hi
    random = q_hi > q_lo
    if not random:
        Q[:, :] = q_lo
    for n in range(n_from, n_to):
        if random:
            _draw_q(Q[:L], m.q, n, rid0)
        _deal(P, U, m.tree_key, n, rid0)
        for k in range(K):
            _gather(W[k], Q, P, gravity[k], Wn)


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
        self.mean_field = self.spec.mean_field
        if self.mean_field:     # `medium` stays the lattice's record (the q draws); the tree's adds its key
            self.tree_medium = MeanFieldMedium(self.medium, rng.stream_key(scene.ensemble.seed, rng.STREAM_TREE))

    def advance(self, state, gravity, rid0, n_from, n_to):
        if not self.mean_field:
            return super().advance(state, gravity, rid0, n_from, n_to)
        advance_mean_field(state, np.asarray(gravity, dtype=np.float64), self.tree_medium, rid0, n_from, n_to)

    SPATIAL = ("response", "correlation")    # observables that need positions, which a tree has not

    def _check_mean_field(self):
        """Refuse what needs positions on the mean-field tree: the spatial observables, a point load."""
        if not self.mean_field:
            return
        for name in self.SPATIAL:
            if name in self.scene.observables.names:
                raise SceneError(f"observables.{name}: needs positions, which model.mean_field = true has not "
                                 "(histogram, negative and the diagnostics are available)")
        if self.scene.load.point != 0.0:
            raise SceneError("load.point: a point load needs positions, which model.mean_field = true has not "
                             "(use gravity or load.overload)")

    def check(self):
        self._check_mean_field()
        super().check()

    @property
    def c0_cells(self):
        return 0.0

    def diffusion_cells(self):
        return 1.0  # E4: the averaged response has variance n after n layers

    def cone_halfwidth(self, depth):
        return depth  # no light cone: the stencil's reach

    def new_state(self, K, B):
        shapes = [(K, self.L, B), (max(self.L, 5), B), (5, B)]
        if self.mean_field:
            shapes += [(self.L, B), (2 * self.L, B), (2, B)]
        return skewed_arrays(shapes)

    def state_arrays(self, K):
        return super().state_arrays(K) + (4 if self.mean_field else 0)

    def baseline_name(self):
        return "the pure q-model at <q+>"

    def mean_equals_baseline(self):
        return True    # E4: linear in the emitter's q+, independent of the weight it splits

    def clean_spec(self):
        q = self.spec.q
        return dataclasses.replace(self.spec, q=Dist("fixed", q.mean, q.mean)) if q.random else self.spec

    @property
    def exact_v2_name(self):
        return ("the mean-field tree's exact recursion (theory.mean_field_v2)" if self.mean_field
                else "the exact two-point recursion (theory.qmodel_two_point)")

    def exact_v2(self, depths):
        """<v^2> from the exact two-point recursion (derived for <q+> = 1/2, i.i.d. q+ of any
        distribution, which enters through its variance alone, and an i.i.d. overload;
        docs/physics.md section 2.4, theory.qmodel_two_point); on the mean-field tree, from its
        exact recursion (any <q+>; theory.mean_field_v2)."""
        from ..theory import mean_field_v2, qmodel_two_point

        q, load = self.spec.q, self.scene.load
        m0 = load.overload.mean if load.overload is not None else 0.0
        s2 = load.overload.variance if load.overload is not None else 0.0
        if self.mean_field:
            return mean_field_v2(depths, self.L, q.mean, q.variance, load.gravity, m0, s2)
        if abs(q.mean - 0.5) > 1e-12 or not depths or depths[-1] < 1:
            return None
        initial = np.full(self.L, m0 * m0)
        initial[0] += s2
        W = qmodel_two_point(depths[-1], self.L, q.variance, w_g=load.gravity, initial=initial, mean0=m0)
        return np.array([W[n][0] / self.mean_body_stress(n) ** 2 if n > 0 else np.nan for n in depths])
