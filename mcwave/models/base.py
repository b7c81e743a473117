"""What every model offers the ensemble engine.

A model owns a state (a tuple of arrays of shape (K, L, B): load channel, site,
realisation, the realisation axis innermost and contiguous), advances it layer by
layer with a numba kernel, and exposes the stress field that observables read.
Sites are indexed j = 0..L-1 with horizontal position x = (j - L//2) * dx, so the
point load sits at j = L//2; layer n lies at depth z = n * dz. Layer 0 is the loaded
top row; gravity adds its weight to every layer n >= 1, so the mean stress at depth
n is (top load)/L + n * gravity in every model (docs/physics.md E2, E7).
"""
import functools
import math

import numpy as np
from numba import njit

from .. import rng
from ..errors import SceneError


class Model:
    """Base class; subclasses set `kind`, `n_fields` and implement the kernel calls."""

    kind = "?"
    kernel = None             # staticmethod: the numba kernel advance(state, gravity, medium, rid0, n_from, n_to)
    medium = None             # the kernel's parameters, a NamedTuple (set by the subclass)
    parse_spec = None         # staticmethod: the [model] table (a schema.Table) -> the model's frozen spec
    only_observables = None   # None: every registered observable whose `kinds` allow this model
    n_fields = 1
    has_rays = True
    rearranged = False      # a nonlinear contact rule acts (three-leg model.rearrange, docs/physics.md 3.6)
    negative_quantities = ("stress",)

    def __init__(self, scene):
        self.scene = scene
        self.spec = scene.model
        self.L = scene.lattice.width
        self.depth = scene.lattice.depth
        self.centre = self.L // 2
        self.medium_key = rng.stream_key(scene.ensemble.seed, rng.STREAM_MEDIUM)

    # ---- geometry and physics, in physical units unless said otherwise
    dx = 1.0
    dz = 1.0

    @property
    def c0(self):
        """Bare ray speed (physical units, dx per dz); 0 for models without rays."""
        return self.c0_cells * self.dx / self.dz

    @property
    def c0_cells(self):
        raise NotImplementedError

    def diffusion_cells(self):
        """Rough per-layer growth of a peak's variance, in cells^2 (for wrap-around checks)."""
        raise NotImplementedError

    def reach_cells(self, depth):
        """How far from its source a load's signal spreads by `depth`, with a margin
        (four widths of the spread plus four widths of a smoothed point load)."""
        return (self.c0_cells * depth + 4.0 * math.sqrt(self.diffusion_cells() * depth)
                + 4.0 * self.scene.load.point_width + 2.0)

    def light_cone(self, n):
        """Sites [i0, i1) of the point load's light cone |x| <= c0 z at layer n (models without
        rays: |x| <= n)."""
        h = self.cone_halfwidth(n) if self.has_rays else n
        return self.centre - h, self.centre + h + 1

    def cone_halfwidth(self, depth):
        """Half-width (sites) of the light cone |x| <= c0 z at `depth`."""
        return int(math.floor(self.c0_cells * depth + 1e-9))

    def offers(self, observable):
        """Whether this model produces the Observable subclass `observable`."""
        return ((self.only_observables is None or observable.name in self.only_observables)
                and (observable.kinds is None or self.kind in observable.kinds))

    def check_observables(self):
        """Refuse an observable this model does not produce."""
        from ..observables import REGISTRY

        for name in self.scene.observables.names:
            if not self.offers(REGISTRY[name]):
                offered = [n for n, cls in REGISTRY.items() if self.offers(cls)]
                raise SceneError(f"observables.{name}: not available for model.kind = {self.kind!r} (it offers "
                                 f"{', '.join(offered)})")

    def check(self):
        """Physics validation of the scene; raises SceneError naming the key."""
        obs = self.scene.observables
        half = self.L / 2.0
        H = self.depth
        if obs.response or (obs.negative and self.scene.load.point != 0.0):
            need = self.reach_cells(H)
            if need >= half:
                raise SceneError(
                    f"lattice.width: {self.L} is too narrow: the response to the point load spreads "
                    f"{need:.0f} sites either side by depth {H}, and would wrap around the periodic box "
                    f"(need width > {2 * need:.0f})")
        if obs.correlation:
            need = 2.0 * self.reach_cells(H)
            if need >= half:
                raise SceneError(
                    f"lattice.width: {self.L} is too narrow for the correlation: rays from one top site "
                    f"reach {need:.0f} sites apart by depth {H} (need width > {2 * need:.0f})")

    # ---- state and kernels
    def new_state(self, K, B):
        return skewed_arrays([(K, self.L, B)] * self.n_fields)

    def reset_state(self, state):
        """Put a state used before back to what new_state gives, in place, and return True;
        False where the model cannot (the engine then allocates a new one). The kernels write
        their scratch arrays before reading them (tests/test_twins.py starts them as NaN), so
        only the fields, state[:n_fields], are set (to zero, as new_state does)."""
        if not self.reusable_state:
            return False
        for a in state[:self.n_fields]:
            a.fill(0.0)
        return True

    reusable_state = True    # False: reset_state refuses (a model whose scratch is read before written)

    def set_top(self, state, k, top):
        """Load channel k: stress on the top row, shape (L, B)."""
        state[0][k] = top

    site_measure = 1.0        # what a site's G is multiplied by to sum to 1: stress per site (a pile: dx)

    @property
    def load_site(self):
        """The site the point load sits on (its peaks are fitted either side of it)."""
        return self.centre

    osl_rays_name = "OSL closure"

    def osl_rays(self):
        """(right slope, left slope, right weight, left weight) of the two rays of a leaning
        model's mean response (cells per layer; docs/physics.md sections 3.7, 7.10)."""
        raise NotImplementedError

    def point_row(self, load):
        """The point load on the top row, shape (L,): F at the centre site, or a Gaussian of
        rms load.point_width sites (cut at 8 widths) normalised to total F."""
        top = np.zeros(self.L)
        if load.point_width == 0.0:
            top[self.centre] = load.point
            return top
        x = np.arange(self.L) - self.centre
        g = np.where(np.abs(x) <= 8 * load.point_width, np.exp(-0.5 * (x / load.point_width) ** 2), 0.0)
        return load.point * g / g.sum()

    def x(self):
        """Horizontal position of each site (physical units), the load's site at 0."""
        return (np.arange(self.L) - self.centre) * self.dx

    def advance(self, state, gravity, rid0, n_from, n_to):
        """Advance all channels from layer n_from to n_to (gravity: per-channel weights)
        with the model's kernel, `kernel(state, gravity, medium, rid0, n_from, n_to)`:
        every model's kernel takes its state tuple and its `medium`, the typed record
        (a NamedTuple) of the model's parameters and stream key, built once per scene."""
        type(self).kernel(state, np.asarray(gravity, dtype=np.float64), self.medium, rid0, n_from, n_to)

    def stress(self, state, n):
        """The vertical stress at the current layer n, shape (K, L, B)."""
        return state[0]

    def negative_fractions(self, state, rid0, n, k, i0, i1, cuts):
        """Per-realisation fractions of negative quantities on sites [i0, i1) of channel k
        at layer n, for the batch starting at realisation rid0.

        Returns {name: array (1 + len(cuts), B)}: row 0 counts values below -NEGATIVE_RTOL
        times the region's mean |value| (any tension beyond round-off), row j the values
        below -cuts[j-1] (absolute stresses). Every model has 'stress'."""
        return {"stress": negative_levels(self.stress(state, n)[k], i0, i1, cuts)}

    def mean_body_stress(self, n):
        """The exact mean vertical stress per site at layer n under gravity and the mean
        overload (E2, E7): (mean top load) + n * gravity."""
        load = self.scene.load
        return (load.overload.mean if load.overload is not None else 0.0) + n * load.gravity

    exact_v2_name = ""        # where exact_v2 comes from, for the labels

    def exact_v2(self, depths):
        """<v^2> (v = w/<w>, under gravity) at each depth where theory knows it exactly, or None."""
        return None

    # ---- the ray speed from second moments (models with rays)
    def horizontal_moment(self, state, k):
        """Per realisation (B,): sum_i x_i h_i of the horizontal stress h = state[1] of channel
        k, x_i = moment_positions (cells from the load's axis), whose growth per layer is c^2
        times the load (see observables/response.py)."""
        return weighted_site_sums(state[1][k], self.moment_positions)

    @functools.cached_property
    def moment_positions(self):
        """Where each site's horizontal stress sits, in cells from the axis (models with rays)."""
        raise NotImplementedError

    def moment_time(self, n):
        """The depth (layers) at which the horizontal stress held at layer n lives."""
        return float(n)

    # ---- the same scene without disorder
    def clean_spec(self):
        """The model table of the same scheme without disorder (the baseline of the
        disorder's effects)."""
        raise NotImplementedError

    def baseline_name(self):
        """What the baseline (clean_spec) is, in words."""
        return "the same scheme without disorder"

    def mean_equals_baseline(self):
        """Whether the disorder-averaged response equals the baseline's exactly (then every
        linear estimate, c_R from second moments included, has the baseline's value as its
        expectation)."""
        return self.clean_spec() == self.spec

    mean_ray_speed_name = "c0"    # what mean_ray_speed is, in the response's reference note

    def mean_ray_speed(self, a, b):
        """c_R from second moments on the window (a, b] of the baseline (physical units), which
        is the disorder average's where mean_equals_baseline: c0 for a linear scheme."""
        return self.c0

    def ray_transient(self):
        """Layers before the disorder's shift of the ray speed settles (the headline c_R's
        window starts past them); none by default."""
        return 0

    def ray_speed_theory(self, a, b, se):
        """Predictions of c_R/c0 on the window (a, b] of a run whose c_R/c0 has standard error
        `se`: a list of (name, value, exact, valid, reason); none by default."""
        return []

    def broadening_cells(self):
        """Extra growth per layer (cells^2) that disorder adds to the variance of a mean
        peak over the baseline's: a rough upper estimate, to predict which peaks resolve."""
        return 0.0

    def state_arrays(self, K):
        """How many (L, B) float64 arrays the state of K channels holds (memory estimate)."""
        return self.n_fields * K + 1

    def site_updates(self, realisations, channels):
        return float(realisations) * channels * self.L * self.depth


SKEW_BYTES = 576   # between arrays of one state: 512 + one 64-byte cache line


def medium_draw(d):
    """A Dist as the kernels draw it: (lo, hi, table kind, cut, val) of rng.quantile. Fixed
    (or a tabled one with a single value): lo = hi; uniform: U[lo, hi] as a + b x; tabled:
    [lo, hi] its support and the table."""
    kind, cut, val = d.table
    if not d.random:
        return float(d.mean), float(d.mean), rng.QUANTILE_NONE, rng.NO_TABLE, rng.NO_TABLE
    lo, hi = (d.a, d.a) if d.kind == "fixed" else (d.a, d.b)
    return float(lo), float(hi), int(kind), np.ascontiguousarray(cut, dtype=np.float64), \
        np.ascontiguousarray(val, dtype=np.float64)


def skewed_arrays(shapes, fill=0.0):
    """Float64 arrays of the given shapes, carved from one buffer so that array k starts
    k * SKEW_BYTES past a 64-byte boundary within its page.

    The kernels stream several same-sized arrays row by row (e.g. P and S of the wave
    equation). Allocated separately, large arrays come page-aligned at the same offset,
    so element i of each falls on the same address modulo 4096 and loads from one wait
    on stores to the other (4K aliasing): measured 7.0e8 against 8.9e8 site updates/s
    for the noisy wave kernel."""
    sizes = [int(np.prod(s)) for s in shapes]
    step = SKEW_BYTES // 8
    buf = np.empty(sum(sizes) + (len(shapes) + 1) * (step + 512) + 8)
    base = (-buf.ctypes.data // 8) % 8          # first 64-byte boundary
    out, at = [], base
    for k, (shape, n) in enumerate(zip(shapes, sizes)):
        at += (-(at - base) % 512) + k * step if k else 0   # realign to a page offset, then skew
        a = buf[at:at + n].reshape(shape)
        a.fill(fill)
        out.append(a)
        at += n
    return tuple(out)


NEGATIVE_RTOL = 1e-12  # a value counts as negative below -NEGATIVE_RTOL * mean |value|


@njit(cache=True)
def tension_floor(field, i0, i1):
    """Per realisation, NEGATIVE_RTOL times the mean |field| over sites [i0, i1): a value
    below minus this is tension beyond round-off."""
    B = field.shape[1]
    floor = np.zeros(B)
    for i in range(i0, i1):
        for b in range(B):
            floor[b] += abs(field[i, b])
    for b in range(B):
        floor[b] *= NEGATIVE_RTOL / (i1 - i0)
    return floor


@njit(inline="always")
def count_tension(out, b, v, floor, cuts):
    """Count v in column b of out: row 0 if below -floor, row j if below -cuts[j-1]."""
    if v < -floor:
        out[0, b] += 1.0
    for j in range(cuts.shape[0]):
        if v < -cuts[j]:
            out[j + 1, b] += 1.0


@njit(cache=True)
def negative_levels(field, i0, i1, cuts):
    """Fractions of sites i0 <= i < i1 per realisation b (shape (1 + len(cuts), B)): row 0
    with field[i, b] < -NEGATIVE_RTOL * mean |field[., b]| over the region, row j with
    field[i, b] < -cuts[j-1]. Sites are visited in order, whatever B."""
    B = field.shape[1]
    floor = tension_floor(field, i0, i1)
    out = np.zeros((cuts.shape[0] + 1, B))
    for i in range(i0, i1):
        for b in range(B):
            count_tension(out, b, field[i, b], floor[b], cuts)
    return out / (i1 - i0)


_NO_CUTS = np.zeros(0)


def negative_fraction(field, i0, i1):
    """Row 0 of negative_levels: the fraction of sites with any tension, per realisation."""
    return negative_levels(field, i0, i1, _NO_CUTS)[0]


@njit(cache=True)
def weighted_site_sums(field, w):
    """sum_i w[i] field[i, b] for each b, summed in site order whatever the batch size."""
    L, B = field.shape
    out = np.zeros(B)
    for i in range(L):
        for b in range(B):
            out[b] += w[i] * field[i, b]
    return out
