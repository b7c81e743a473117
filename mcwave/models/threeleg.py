"""Random three-leg lattice (docs/physics.md section 3, seed eqs. wemicro1/2).

Grain (i, n) rests on (i-1, n+1), (i, n+1), (i+1, n+1). With X = Fx / tan(psi), the
vertical components sent down its right and left legs are

    R = 1/2 [(1-p) Ft + X],     Lg = 1/2 [(1-p) Ft - X]

and the grain below receives Ft = w0 + p Ft(i) + R(i-1) + Lg(i+1), X = R(i-1) - Lg(i+1),
with p that of the *emitting* grain. Working with X instead of Fx makes the kernel
independent of tan(psi): positions are x = i tan(psi) (layer spacing 1), so the bare
ray speed is c0 = sqrt(1 - <p>) tan(psi) (E5, E6). A leg is tensile when R < 0 or Lg < 0.

model.rearrange = "drop_tensile" (docs/physics.md section 3.6): a grain whose split would
make a diagonal leg tensile drops that leg and re-solves its balance with the other two:
Lg < 0 gives (R, Lg, M) = (X, 0, Ft - X), R < 0 gives (0, -X, Ft + X), M the middle leg
(p Ft otherwise). The lattice is then nonlinear; its kernel (_layer_middle) draws p
through _draw_p and leaves the linear ones untouched.

model.mu (docs/physics.md section 3.7): the middle leg leans, taking M = p Ft - mu X, so the
diagonals share (1 - p) Ft + mu X. The mean lattice then obeys the OSL closure with
c0^2 = 1 - <p> and this mu: two rays of slopes l+- = [mu +- sqrt(mu^2 + 4 c0^2)] / 2 cells
per layer, of weights -l-/(l+ - l-) and l+/(l+ - l-). Still linear in p, so E6 holds.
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
from ..schema import DIST_KINDS, Dist, dist
from .base import Model, count_tension, medium_draw, negative_levels, skewed_arrays, tension_floor


@dataclass(frozen=True)
class ThreeLegSpec:
    """Random three-leg lattice (docs/physics.md section 3): p of the emitting grain ~ `p`."""

    kind: ClassVar[str] = "threeleg"
    tan_psi: float
    p: Dist
    rearrange: str = "none"
    mu: float = 0.0


REARRANGE = ("none", "drop_tensile")    # model.rearrange; the kernels' Medium.rearrange is the index


def parse_spec(t):
    """The [model] table of kind = "threeleg"."""
    return ThreeLegSpec(tan_psi=t.number("tan_psi", 1.0, lo=0.0, lo_open=True, hi=1e6),
                        p=dist(t.sub("p", {"dist": "fixed", "value": 0.5}), 0.0, 1.0, DIST_KINDS),
                        rearrange=t.string("rearrange", "none", choices=REARRANGE),
                        mu=t.number("mu", 0.0, lo=-1.0, hi=1.0))


class Medium(NamedTuple):
    """The kernels' parameters: the medium's stream key and p ~ U[p_lo, p_hi] (fixed p_lo
    when p_hi <= p_lo), or, with qkind != QUANTILE_NONE, p = rng.quantile(x, qkind, cut, val)
    on the support [p_lo, p_hi] (models.base.medium_draw); the rearrangement rule (index in
    REARRANGE; 0: none) and the middle leg's lean mu (M = p Ft - mu X; docs/physics.md
    section 3.7)."""

    key: np.uint64
    p_lo: float
    p_hi: float
    qkind: int = rng.QUANTILE_NONE
    cut: np.ndarray = rng.NO_TABLE
    val: np.ndarray = rng.NO_TABLE
    rearrange: int = 0
    mu: float = 0.0


@njit(inline="always")
def _legs_row(F, X, p, R, Lg):
    """Leg forces of one row: R, Lg (vertical components) from F, X and per-realisation p."""
    for b in range(F.shape[0]):
        a = (1.0 - p[b]) * F[b]
        R[b] = 0.5 * (a + X[b])
        Lg[b] = 0.5 * (a - X[b])


@njit(inline="always")
def _update_row(F, X, p, Rprev, Lnext, g):
    for b in range(F.shape[0]):
        F[b] = g + p[b] * F[b] + Rprev[b] + Lnext[b]
        X[b] = Rprev[b] - Lnext[b]


@njit(cache=True)
def _layer(F, X, P, g, buf):
    """One layer for one channel, in place, periodic in i. P: p per (site, realisation).

    Row i is updated from R of old row i-1 and Lg of old row i+1; the R of a row is
    saved before that row is overwritten. buf: scratch of shape (5, B)."""
    L = F.shape[0]
    Rprev, Rcur, Rnext, Lnext, Lwrap = buf[0], buf[1], buf[2], buf[3], buf[4]
    _legs_row(F[L - 1], X[L - 1], P[L - 1], Rprev, Lnext)
    _legs_row(F[0], X[0], P[0], Rcur, Lwrap)
    for i in range(L - 1):
        _legs_row(F[i + 1], X[i + 1], P[i + 1], Rnext, Lnext)
        _update_row(F[i], X[i], P[i], Rprev, Lnext, g)
        Rprev, Rcur, Rnext = Rcur, Rnext, Rprev
    _update_row(F[L - 1], X[L - 1], P[L - 1], Rprev, Lwrap, g)


@njit(cache=True)
def _draw_p(P, m, n, rid0):
    """P[i, b] = p of grain (i, n), realisation rid0 + b (U[lo, hi] or m's quantile table)."""
    rng.fill_dist(P, m.key, n, 0, rid0, m.p_lo, m.p_hi, m.qkind, m.cut, m.val)


@njit(inline="always")
def _two_rows(F, X, i, p0, p1, p2, g, Rc, Rn):
    """Rows i and i + 1 of one channel in one pass over the realisations: the legs of rows
    i + 1 and i + 2, then the updates of rows i and i + 1 (p of rows i .. i + 2 in p0, p1,
    p2), with R of rows i - 1 and i carried in Rc, Rn (left holding R of rows i + 1 and
    i + 2). Per element the operations of _legs_row and _update_row, in their order."""
    F0, F1, F2, X0, X1, X2 = F[i], F[i + 1], F[i + 2], X[i], X[i + 1], X[i + 2]
    for b in range(F0.shape[0]):
        f1, x1, q1 = F1[b], X1[b], p1[b]
        a1 = (1.0 - q1) * f1
        r1 = 0.5 * (a1 + x1)
        l1 = 0.5 * (a1 - x1)
        rc = Rc[b]
        F0[b] = g + p0[b] * F0[b] + rc + l1
        X0[b] = rc - l1
        f2, x2 = F2[b], X2[b]
        a2 = (1.0 - p2[b]) * f2
        r2 = 0.5 * (a2 + x2)
        l2 = 0.5 * (a2 - x2)
        rn = Rn[b]
        F1[b] = g + q1 * f1 + rn + l2
        X1[b] = rn - l2
        Rc[b] = r1
        Rn[b] = r2


@njit(cache=True)
def _layer_random(F, X, kn, rid0, a, b, g, Pb, buf):
    """One layer of one channel with p drawn for this layer as the sweep reaches each site
    pair (one hash per element) into Pb (5, B): rows r & 3 hold p of the rows in hand, Pb[4]
    that of row L - 1 (needed first). The same numbers as _draw_p then _layer, in one sweep
    that updates two rows per pass over the realisations, the disorder never leaving L1.
    buf: scratch (5, B)."""
    L = F.shape[0]
    rng.fill_one(Pb[4], rng.pair_key(kn, L - 1), L - 1, rid0, a, b)
    rng.fill_ring(Pb, kn, 0, L, rid0, a, b)
    Rc, Rn, Lnext, Lwrap = buf[0], buf[1], buf[2], buf[3]
    _legs_row(F[L - 1], X[L - 1], Pb[4], Rc, Lnext)      # R of row L - 1 = R of row -1
    _legs_row(F[0], X[0], Pb[0], Rn, Lwrap)              # Lg of row 0 for row L - 1
    i = 0                                                # next row due; R of rows i - 1, i in Rc, Rn
    while i + 2 <= L - 1:
        rng.fill_ring(Pb, kn, i + 2, L, rid0, a, b)
        _two_rows(F, X, i, Pb[i & 3], Pb[(i + 1) & 3], Pb[(i + 2) & 3], g, Rc, Rn)
        i += 2
    if i < L - 1:                                        # the one or two rows left, row L - 1 last
        _legs_row(F[i + 1], X[i + 1], Pb[(i + 1) & 3], buf[4], Lnext)
        _update_row(F[i], X[i], Pb[i & 3], Rc, Lnext, g)
        Rc = Rn
    _update_row(F[L - 1], X[L - 1], Pb[(L - 1) & 3], Rc, Lwrap, g)


@njit(inline="always")
def _legs_dropped(f, x, p):
    """(R, Lg, M, rearranged) of one grain under drop_tensile (docs/physics.md section 3.6):
    the linear split (the operations of _legs_row, M = p Ft) unless a diagonal leg would pull;
    then that leg carries nothing and the other two hold the grain's X and Ft. Both legs pull
    only for Ft < 0, under a pulling load (refused by ThreeLegModel.check): such a grain keeps
    the linear split, as no compressive one exists."""
    a = (1.0 - p) * f
    r = 0.5 * (a + x)
    lg = 0.5 * (a - x)
    if lg < 0.0 and r >= 0.0:
        return x, 0.0, f - x, True
    if r < 0.0 and lg >= 0.0:
        return 0.0, -x, f + x, True
    return r, lg, p * f, False


@njit(inline="always")
def _legs_leaning(f, x, p, mu):
    """(R, Lg, M) of one grain whose middle leg takes M = p Ft - mu X (docs/physics.md
    section 3.7): the diagonals share Ft - M = (1 - p) Ft + mu X and hold X = R - Lg."""
    a = (1.0 - p) * f + mu * x
    return 0.5 * (a + x), 0.5 * (a - x), p * f - mu * x


@njit(inline="always")
def _legs_row_middle(F, X, p, R, Lg, M, mu, rule):
    """R, Lg and the middle leg M of one row: drop_tensile (rule 1) or the leaning split."""
    if rule != 0:
        for b in range(F.shape[0]):
            R[b], Lg[b], M[b], _ = _legs_dropped(F[b], X[b], p[b])
    else:
        for b in range(F.shape[0]):
            R[b], Lg[b], M[b] = _legs_leaning(F[b], X[b], p[b], mu)


@njit(inline="always")
def _update_row_dropped(F, X, Mcur, Rprev, Lnext, g):
    for b in range(F.shape[0]):
        F[b] = g + Mcur[b] + Rprev[b] + Lnext[b]
        X[b] = Rprev[b] - Lnext[b]


@njit(cache=True)
def _layer_middle(F, X, P, g, buf, mu, rule):
    """_layer with the middle leg M of each row kept beside its R, since it is not p Ft:
    under drop_tensile (rule 1) or with a leaning middle leg (mu != 0). buf: scratch of
    shape (8, B)."""
    L = F.shape[0]
    Rprev, Rcur, Rnext, Lnext, Lwrap = buf[0], buf[1], buf[2], buf[3], buf[4]
    Mcur, Mnext, Mlast = buf[5], buf[6], buf[7]
    _legs_row_middle(F[L - 1], X[L - 1], P[L - 1], Rprev, Lnext, Mlast, mu, rule)
    _legs_row_middle(F[0], X[0], P[0], Rcur, Lwrap, Mcur, mu, rule)
    for i in range(L - 1):
        _legs_row_middle(F[i + 1], X[i + 1], P[i + 1], Rnext, Lnext, Mnext, mu, rule)
        _update_row_dropped(F[i], X[i], Mcur, Rprev, Lnext, g)
        Rprev, Rcur, Rnext = Rcur, Rnext, Rprev
        Mcur, Mnext = Mnext, Mcur
    _update_row_dropped(F[L - 1], X[L - 1], Mlast, Rprev, Lwrap, g)


@njit(cache=True)
def advance(state, gravity, m, rid0, n_from, n_to):
    """Advance F, X (K, L, B) of state = (F, X, P, buf) from layer n_from to n_to; p ~
    U[m.p_lo, m.p_hi] per grain, or through m's quantile table (drawn into P a layer at a
    time, as for several channels).

    P (max(L, 5), B) and buf (5, B) are scratch. With one channel, random p is drawn a site
    pair at a time into P[:5] as the sweep reaches it (_layer_random); with several, the
    layer's p is drawn into P once and every channel's sweep reads it (_layer: a sweep over
    all channels at once ran 4x slower, their rows colliding in the caches), as is fixed p.
    Gravity adds gravity[k] to every new layer. A rearrangement rule (m.rearrange > 0) or a
    leaning middle leg (m.mu != 0) takes the _draw_p path for every number of channels
    (_layer_middle; buf then (8, B))."""
    F, X, P, buf = state
    K = F.shape[0]
    p_lo, p_hi = m.p_lo, m.p_hi
    random = p_hi > p_lo
    a, b = rng.affine(p_lo, p_hi - p_lo)
    if not random:
        P[:, :] = p_lo
    for n in range(n_from, n_to):
        if m.rearrange != 0 or m.mu != 0.0:
            if random:
                _draw_p(P[:F.shape[1]], m, n, rid0)
            for k in range(K):
                _layer_middle(F[k], X[k], P, gravity[k], buf, m.mu, m.rearrange)
            continue
        if random and K == 1 and m.qkind == rng.QUANTILE_NONE:
            _layer_random(F[0], X[0], rng.layer_key(m.key, n), rid0, a, b, gravity[0], P, buf)
            continue
        if random:
            _draw_p(P[:F.shape[1]], m, n, rid0)
        for k in range(K):
            _layer(F[k], X[k], P, gravity[k], buf)


@njit(cache=True)
def tensile_levels(F, X, m, rid0, n, i0, i1, cuts):
    """Per realisation, fractions of the diagonal legs emitted by sites [i0, i1) of layer n
    that are tensile, and of those sites' grains that the rule rearranges, shape
    (2, 1 + len(cuts), B).

    [0]: legs as sent (after the rule, if any), row 0 with R or Lg below -NEGATIVE_RTOL times
    the region's mean |Ft|, row j below -cuts[j-1] (absolute). [1]: grains rearranged (the
    kernel's test, a linear split's leg below 0), row j those whose dropped leg was below
    -cuts[j-1]; zero without a rule."""
    B = F.shape[1]
    p_lo, p_hi = m.p_lo, m.p_hi
    kn = rng.layer_key(m.key, n)
    da, db = rng.affine(p_lo, p_hi - p_lo)
    floor = tension_floor(F, i0, i1)
    legs = np.zeros((cuts.shape[0] + 1, B))
    grains = np.zeros((cuts.shape[0] + 1, B))
    for i in range(i0, i1):
        ki = rng.pair_key(kn, i)
        for b in range(B):
            p = p_lo
            if p_hi > p_lo and m.qkind == rng.QUANTILE_NONE:
                p = rng.draw(ki, i, rid0 + b, da, db)
            elif p_hi > p_lo:
                p = rng.quantile(rng.draw(ki, i, rid0 + b, 0.0, 1.0), m.qkind, m.cut, m.val)
            a = (1.0 - p) * F[i, b] + m.mu * X[i, b]
            r, lg = 0.5 * (a + X[i, b]), 0.5 * (a - X[i, b])
            if m.rearrange != 0:
                r_sent, lg_sent, _, moved = _legs_dropped(F[i, b], X[i, b], p)
                if moved:
                    count_tension(grains, b, min(r, lg), 0.0, cuts)
                r, lg = r_sent, lg_sent
            count_tension(legs, b, r, floor[b], cuts)
            count_tension(legs, b, lg, floor[b], cuts)
    out = np.empty((2, cuts.shape[0] + 1, B))
    out[0] = legs / (2.0 * (i1 - i0))
    out[1] = grains / (i1 - i0)
    return out


class ThreeLegModel(Model):
    """The random three-leg lattice on a periodic strip."""

    kind = "threeleg"
    n_fields = 2
    kernel = staticmethod(advance)
    parse_spec = staticmethod(parse_spec)
    negative_quantities = ("stress", "tensile_legs")

    def __init__(self, scene):
        super().__init__(scene)
        self.dx = self.spec.tan_psi
        self.rearranged = self.spec.rearrange != "none"
        self.medium = Medium(self.medium_key, *medium_draw(self.spec.p), REARRANGE.index(self.spec.rearrange),
                             float(self.spec.mu))
        self.p_lo, self.p_hi = self.medium.p_lo, self.medium.p_hi
        if self.rearranged:
            self.negative_quantities = ThreeLegModel.negative_quantities + ("rearranged",)
            self.mean_ray_speed_name = "the rule's exact c_R (docs/physics.md 3.6)"

    @property
    def c0_cells(self):
        # sqrt(-l+ l-): what the second moments measure whatever mu (docs/physics.md 3.7)
        return math.sqrt(1.0 - self.spec.p.mean)

    @property
    def max_slope(self):
        """The faster ray's |slope| in cells per layer (c0 when the middle leg does not lean)."""
        return max(abs(x) for x in self.osl_rays()[:2])

    @property
    def leaning(self):
        return self.spec.mu != 0.0

    def check(self):
        if self.rearranged:
            self._check_rearrange()
        if self.leaning:
            self._check_lean()
        super().check()
        if self.scene.observables.response and not self.spec.p.mean < 1.0:
            raise SceneError("model.p: <p> = 1 sends all of every grain's force down its middle leg: "
                             "c0 = sqrt(1 - <p>) tan(psi) = 0, no rays, and c_R and the peak estimates "
                             "(which divide by c0) are undefined; the response needs <p> < 1")

    def _check_rearrange(self):
        """The rule holds a grain in balance with compressive legs only if it is itself inside
        the cone |X| <= Ft, which every grain is when all loads are compressive (docs/physics.md
        section 3.6); a tensile load has no such grain to rearrange, so such scenes are refused."""
        load, rule = self.scene.load, f"model.rearrange = {self.spec.rearrange!r}"
        why = "cohesionless grains cannot carry a pulling load, and the rule cannot make its legs compressive"
        if load.point < 0.0:
            raise SceneError(f"load.point: {load.point:g} is a pull; {rule} needs compressive loads ({why})")
        if load.overload is not None and load.overload.a < 0.0:
            raise SceneError(f"load.overload: takes negative values (down to {load.overload.a:g}); {rule} needs "
                             f"compressive loads ({why})")
        corr = self.scene.observables.correlation
        if corr and "fluct" in corr.channels:
            where = "observables.correlation" if corr.channels == ("fluct",) else \
                'observables.correlation.channels: "fluct"'
            raise SceneError(f"{where}: the response to the zero-mean part of the overload pulls, and under "
                             f"{rule} (nonlinear) it is not physical; correlate the full weights instead "
                             f"(channels = [\"body\"], C_total)")

    def _check_lean(self):
        """|mu| <= <p>: otherwise the faster ray of the mean lattice, |l| = 1 at |mu| = <p>,
        would outrun the stencil's one cell per layer, and the recursion amplifies (section
        3.7; measured: 1e7 after 400 layers at mu = 0.55, <p> = 0.5)."""
        mu, p = self.spec.mu, self.spec.p.mean
        if abs(mu) > p:
            raise SceneError(f"model.mu: |mu| = {abs(mu):g} exceeds <p> = {p:g}: the mean lattice's ray of slope "
                             f"{self.max_slope:.4g} cells per layer would outrun the lattice's "
                             f"one cell per layer, and the recursion is unstable; need |mu| <= <p>")
        if self.rearranged:
            raise SceneError(f"model.mu: the rule model.rearrange = {self.spec.rearrange!r} is derived for a "
                             f"middle leg that does not lean; use mu = 0 with it")

    def cone_halfwidth(self, depth):
        return int(math.floor(self.max_slope * depth + 1e-9))

    def reach_cells(self, depth):
        if self.leaning:
            return super().reach_cells(depth) + (self.max_slope - self.c0_cells) * depth
        if not self.rearranged:
            return super().reach_cells(depth)
        # a grain fed from one side only has Ft = |X| and sends it all on: fronts at one cell per layer
        return depth + 4.0 * self.scene.load.point_width + 2.0

    def diffusion_cells(self):
        # per-peak variance ~ p n / 2 (E5); the largest p bounds the spread of one realisation
        return max(self.p_hi, 0.05) / 2.0

    def new_state(self, K, B):
        # the rule's and the leaning split's path (_layer_middle) keeps three more rows of scratch
        rows = 8 if self.rearranged or self.leaning else 5
        return skewed_arrays([(K, self.L, B), (K, self.L, B), (max(self.L, 5), B), (rows, B)])

    def negative_fractions(self, state, rid0, n, k, i0, i1, cuts):
        # a diagonal leg carries (1 - <p>)/2 of its grain's stress on average
        F, X = state[0][k], state[1][k]
        leg_cuts = np.asarray(cuts, dtype=np.float64) * 0.5 * (1.0 - self.spec.p.mean)
        legs = tensile_levels(F, X, self.medium, rid0, n, i0, i1, leg_cuts)
        out = {"stress": negative_levels(F, i0, i1, cuts), "tensile_legs": legs[0]}
        if self.rearranged:
            out["rearranged"] = legs[1]
        return out

    osl_rays_name = "OSL closure of the mean lattice"

    def osl_rays(self):
        from ..theory import threeleg_osl_rays

        return threeleg_osl_rays(self.spec.p.mean, self.spec.mu)

    @functools.cached_property
    def moment_positions(self):
        # X = Fx / tan(psi); sum_i x_i X_i grows by sum_i (R_i + Lg_i) per layer: (1 - p_i) Ft_i
        # (+ mu X_i, which sums to 0 under a vertical load), or |X_i| for a grain the rule
        # rearranged (docs/physics.md sections 3.6, 3.7)
        return (np.arange(self.L) - self.centre).astype(np.float64)

    def baseline_name(self):
        return "the pure lattice at <p>" + (f" with rearrange = {self.spec.rearrange!r}" if self.rearranged else "")

    def mean_equals_baseline(self):
        # E6: linear in the emitter's p, independent of the force it divides. The rule is not
        # linear, but under a one-site point load its solution is multilinear in distinct p's
        # (docs/physics.md section 3.6), so the mean is again the pure lattice's at <p>
        return not self.rearranged or self.scene.load.point_width == 0.0

    def mean_ray_speed(self, a, b):
        if not self.rearranged:
            return self.c0
        if self.scene.load.point_width > 0.0:
            return math.nan                           # no exact solution for a spread load
        from ..theory import threeleg_dropped_c2  # a one-site point load (section 3.6)

        return math.sqrt(threeleg_dropped_c2(self.spec.p.mean, a, b)) * self.dx

    def clean_spec(self):
        p = self.spec.p
        return dataclasses.replace(self.spec, p=Dist("fixed", p.mean, p.mean)) if p.random else self.spec
