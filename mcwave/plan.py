"""From a scene to the work of one block: the model, the load channels, the observables.

Only what the scene asks for is simulated. Each load an observable needs becomes a
channel, and all channels travel through the same medium realisation in one pass,
stacked along the kernels' first axis:

    point  the point load F at x = 0 on the top row, no gravity (response, negative)
    body   gravity plus the full random overload, if any (histogram, negative, correlation)
    fluct  the zero-mean part of the random overload, no gravity (correlation)
    perturbed  the body channel's load plus the point load (response with background "body":
           perturbed - body is the differential response, both through the same medium)

The kernels run only down to the deepest recorded depth.
"""
import dataclasses
import os

import numpy as np
from numba import njit

from . import config, rng
from .errors import RunError, SceneError
from .models import model_for
from .observables import diagnostics_for, observables_for
from .observables.diagnostics import site_sums
from .scene import Run

CHANNELS = ("point", "body", "fluct", "perturbed")
MEMORY_FRACTION = 0.8   # of the memory available when the scene is validated
GROUP_COPIES = 7         # group tallies root may hold at once, per group (memory_estimate)
BASELINE_REALISATIONS = 256   # of a baseline whose loads are random (the run's first ids)
_DIST_CODES = {"fixed": 0, "uniform": 1, "exponential": 2}


@njit(cache=True)
def overload_rows(key, rid0, L, B, code, a, b, shift):
    """Random overload on the top row, shape (L, B), minus `shift`: fixed a (code 0),
    uniform on [a, b] (1), exponential of mean a (2); one draw per (realisation, site)."""
    out = np.empty((L, B))
    kn = rng.layer_key(key, 0)
    for i in range(L):
        ki = rng.pair_key(kn, i)
        for j in range(B):
            if code == 0:
                v = a
            elif code == 1:
                v = a + (b - a) * rng.uniform01(ki, i, rid0 + j)
            else:
                v = -a * np.log1p(-rng.uniform01(ki, i, rid0 + j))
            out[i, j] = v - shift
    return out


def channel_names(scene):
    """The load channels a scene's observables read (Observable.channels), in the fixed
    order of CHANNELS."""
    from .observables import REGISTRY

    need = {c for name in scene.observables.names for c in REGISTRY[name].channels(scene)}
    return tuple(c for c in CHANNELS if c in need)


def baseline_scene(scene, model):
    """The same scheme and load without disorder, for the observables that are compared
    with it, or None if the scene has none of them.

    Without random loads one realisation is the whole baseline; with a random overload it
    is the run's first BASELINE_REALISATIONS ids (the same overloads, so the comparison is
    paired)."""
    from .observables import REGISTRY

    obs = scene.observables
    if not any(REGISTRY[n].baseline for n in obs.names):
        return None
    random_load = scene.load.overload is not None and scene.load.overload.random
    n = min(scene.ensemble.realisations, BASELINE_REALISATIONS) if random_load else 1
    ens = dataclasses.replace(scene.ensemble, realisations=n, block=n, batch=min(n, scene.ensemble.batch), groups=1)
    keep = obs.without(*[n for n in obs.names if not REGISTRY[n].baseline])
    return scene.replace(model=model.clean_spec(), observables=keep, ensemble=ens, run=Run())


class Batch:
    """The state of B realisations starting at id rid0, as observables see it."""

    def __init__(self, plan, rid0, B, fresh=False):
        self.plan = plan
        self.rid0 = rid0
        self.B = B
        self.state = plan.model.new_state(len(plan.channel_names), B) if fresh else plan.state_for(B)

    def channel(self, name):
        return self.plan.channel_index[name]

    def stress(self, n):
        return self.plan.model.stress(self.state, n)


class Plan:
    """Everything needed to compute blocks of a scene."""

    def __init__(self, scene):
        config.check()     # the MCWAVE_* variables, validated like scene keys; the fault hook
        self.scene = scene
        self.model = model_for(scene)
        self.depths = scene.observables.depths
        self.channel_names = channel_names(scene)
        self.channel_index = {c: k for k, c in enumerate(self.channel_names)}
        load = scene.load
        self.gravity = np.array([load.gravity if c in ("body", "perturbed") else 0.0 for c in self.channel_names])
        self.overload_key = rng.stream_key(scene.ensemble.seed, rng.STREAM_OVERLOAD)
        self.model.check()
        self.model.check_observables()
        self.observables = observables_for(self) + [diagnostics_for(self)]
        self._check_target()
        check_memory(self.memory_estimate())
        self._baseline = None
        self._states = {}

    def baseline(self):
        """Merged tallies {observable: tally} of the scene without disorder (computed once,
        here, deterministically: the same on every rank and after a resume), or None when
        no observable compares with it."""
        if self._baseline is None:
            scene = baseline_scene(self.scene, self.model)
            if scene is None:
                return None
            plan = Plan(scene)
            tallies = plan.new_tallies()
            n, step = scene.ensemble.realisations, scene.ensemble.batch
            for rid0 in range(0, n, step):
                plan.run_batch(tallies, rid0, min(step, n - rid0))
            self._baseline = tallies
        return self._baseline

    def state_for(self, B):
        """A state for a batch of B realisations, as Model.new_state gives it: the one of the
        last batch of that size, reset (Model.reset_state), where the model can. Allocating a
        fresh state per batch cost ~5% of a run (its pages are faulted in anew each time)."""
        K = len(self.channel_names)
        state = self._states.get(B)
        if state is None or not self.model.reset_state(state):
            state = self._states[B] = self.model.new_state(K, B)
        return state

    def observable(self, name):
        """The scene's Observable called `name` (KeyError if the scene has none)."""
        for o in self.observables:
            if o.name == name:
                return o
        raise KeyError(name)

    def _check_target(self):
        t = self.scene.run.target
        if t is None:
            return
        obs = self.observable(t.observable)
        if t.name not in obs.estimates:
            raise SceneError(f"{t.key}: {t.quantity!r} has no error bar to aim at; "
                             f"choose one of {', '.join(t.observable + '.' + n for n in obs.estimates)}")

    def memory_estimate(self):
        """Bytes root needs at most: the batch state and temporaries, plus the group
        tallies a few times over (the assembled state, the parts the ranks send, the
        jackknife's prefix and suffix merges); none of it grows with the realisations."""
        ens = self.scene.ensemble
        K, L, B = len(self.channel_names), self.model.L, ens.batch
        batch = 8.0 * L * B * (self.model.state_arrays(K) + 3)
        tally = float(sum(o.tally_bytes() for o in self.observables))
        return batch + tally * (GROUP_COPIES * ens.groups + 4)

    @property
    def n_layers(self):
        """Layers actually simulated: down to the deepest recorded depth."""
        return self.depths[-1]

    def site_updates(self, realisations):
        return float(realisations) * len(self.channel_names) * self.model.L * self.n_layers

    def top_row(self, channel, rid0, B):
        L, load = self.model.L, self.scene.load
        if channel == "point":
            return np.repeat(self.model.point_row(load)[:, None], B, axis=1)
        o = load.overload
        if o is None:
            top = np.zeros((L, B))
        else:
            shift = o.mean if channel == "fluct" else 0.0
            top = overload_rows(self.overload_key, rid0, L, B, _DIST_CODES[o.kind], o.a, o.b, shift)
        if channel == "perturbed":
            top += self.model.point_row(load)[:, None]
        return top

    def new_tallies(self):
        return {o.name: o.new_tally() for o in self.observables}

    def run_batch(self, tallies, rid0, B):
        """Simulate realisations rid0 .. rid0+B-1 and add them to the block tallies."""
        batch = Batch(self, rid0, B)
        self.load_top(batch)
        n = 0
        for di, d in enumerate(self.depths):
            if d > n:
                self.model.advance(batch.state, self.gravity, rid0, n, d)
                n = d
            self._check_finite(batch, n)
            for o in self.observables:
                o.accumulate(tallies[o.name], di, n, batch)

    def load_top(self, batch):
        """Put every channel's load on the top row; remember each realisation's total."""
        tops = np.stack([self.top_row(c, batch.rid0, batch.B) for c in self.channel_names])
        batch.top_sums = site_sums(tops)[0]
        for k in range(len(self.channel_names)):
            self.model.set_top(batch.state, k, tops[k])

    def compute_block(self, block_id):
        """Block tallies {observable: tally} of one block, realisations in id order."""
        inject_fault(block_id)
        start, stop = self.scene.ensemble.block_range(block_id)
        tallies = self.new_tallies()
        step = self.scene.ensemble.batch
        for rid0 in range(start, stop, step):
            self.run_batch(tallies, rid0, min(step, stop - rid0))
        return tallies

    def warmup(self):
        """Compile (or load from cache) every kernel on a one-realisation batch."""
        self.run_batch(self.new_tallies(), 0, 1)

    def _check_finite(self, batch, n):
        s = batch.stress(n)
        if np.isfinite(s).all():
            return
        bad = np.argwhere(~np.isfinite(s))[0]
        rid = batch.rid0 + int(bad[2])
        layer = self.first_nonfinite_layer(rid, n)
        raise RunError(f"non-finite stress in realisation {rid} (channel {self.channel_names[bad[0]]}) "
                       f"first at layer {layer}, site {int(bad[1]) - self.model.centre:+d}; "
                       f"the scheme is unstable for this scene")

    def first_nonfinite_layer(self, rid, n_max):
        """Re-run one realisation layer by layer to find where it first goes non-finite."""
        batch = Batch(self, rid, 1, fresh=True)
        self.load_top(batch)
        for n in range(n_max):
            self.model.advance(batch.state, self.gravity, rid, n, n + 1)
            if not np.isfinite(batch.stress(n + 1)).all():
                return n + 1
        return n_max


def prepare(scene):
    """The Plan of a validated scene: the model's physics checks (CFL, wrap-around,
    closures), the target's error bar and the memory estimate, once, before any work; a
    SceneError names the scene and the key."""
    try:
        return Plan(scene)
    except SceneError as e:
        raise SceneError(f"{scene.source}: {e}") from None


def available_memory():
    """Bytes this process may use: MCWAVE_MEMORY_LIMIT if set, else MemAvailable."""
    limit = config.memory_limit()
    if limit is not None:
        return limit
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0
    except OSError:
        pass
    return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))


def check_memory(need):
    """Refuse, before allocating, a scene that would not fit in memory."""
    have = MEMORY_FRACTION * available_memory()
    if need > have:
        raise SceneError(f"ensemble: the run needs about {need / 2**30:.3g} GiB of memory, more than the "
                         f"{have / 2**30:.3g} GiB available; use a smaller lattice or batch, fewer depths, "
                         f"or fewer jackknife groups (ensemble.groups)")


def inject_fault(where):
    """Fault injection for the failure tests: calls config.fault_hook(where), if one is
    installed (None in real runs: nothing is looked up here). MCWAVE_INJECT_FAULT installs
    one when the Plan is made (config.check): "raise:B" raises in block B, "exit:B" kills
    the rank computing it without a word, "signal:final" sends root a SIGTERM as it starts
    the final write."""
    hook = config.fault_hook
    if hook is not None:
        hook(where)
