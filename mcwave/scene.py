"""Scenes: what a job simulates, read from TOML and validated before any work.

A scene names the model and its disorder, the lattice, the load, the observables and
the depths at which to record them, the ensemble and the output file. `load_scene`
returns a frozen `Scene` or raises `SceneError` naming the offending key. The full
key reference is in the README ("Scene files").
"""
import dataclasses
import os
import stat
import tomllib
from dataclasses import dataclass, field
from importlib import resources

import numpy as np

from .errors import SceneError
from .schema import Dist, Table, dist  # noqa: F401  (Dist: the scene's distributions)

MAX_SEED = 2**63 - 1
DEFAULT_GROUPS = 128           # jackknife groups (and units of checkpointed state); >= the ranks
MAX_GROUPS = 1 << 16
MAX_SCENE_BYTES = 1 << 20      # a scene file is a page of TOML; anything larger is refused unread
# The smallest load a scene may have, other than 0: 2^-242 (about 1.4e-73). Every tallied quantity
# is a load times factors of order one, and the tallies keep second moments; the correlation
# tallies C = y y', a product of two stresses, and its square: the load's fourth power. With
# loads >= 2^-242 that stays >= 2^-968, a normal float with 53 bits to spare, so nothing a run
# stores underflows (a point load spreads over at most the width: |point| / width counts).
TINY_LOAD = 2.0**-242
MAX_OVERLOAD = 1e60            # the overload's variance and fourth moment stay finite


@dataclass(frozen=True)
class Lattice:
    width: int
    depth: int
    boundary: str = "periodic"


@dataclass(frozen=True)
class Load:
    """Point force at x = 0 on the top row (spread as a Gaussian of rms `point_width`
    sites when > 0), weight per grain, random overload per top site."""

    point: float
    gravity: float
    overload: Dist | None
    point_width: float = 0.0
    point_x: float = 0.0      # a pile's point force on its flank, at x (docs/physics.md section 7.10)


@dataclass(frozen=True)
class Observables:
    """The recorded depths and the observables a scene asks for: {name: option} in
    registry order (observables.REGISTRY); `obs.<name>` is an observable's option (True,
    or its options record) or None when it is off."""

    depths: tuple
    options: dict

    @property
    def names(self):
        return tuple(self.options)

    def __getattr__(self, name):
        options = self.__dict__.get("options")
        if options is None or name.startswith("__"):
            raise AttributeError(name)
        from .observables import REGISTRY

        if name not in REGISTRY:
            raise AttributeError(f"no observable {name!r}")
        return options.get(name)

    def without(self, *names):
        """The same depths without the given observables."""
        return Observables(self.depths, {k: v for k, v in self.options.items() if k not in names})


@dataclass(frozen=True)
class Ensemble:
    """Realisations cut into blocks (the unit of work), blocks dealt into `groups` fixed
    jackknife groups: block b belongs to group b mod groups (README, "How a run works")."""

    realisations: int
    block: int
    batch: int
    seed: int
    groups: int = 1

    @property
    def n_blocks(self):
        return -(-self.realisations // self.block)

    def group_sizes(self):
        """Blocks in each group: group g holds blocks g, g + groups, g + 2 groups, ..."""
        g = np.arange(self.groups)
        return (self.n_blocks - g + self.groups - 1) // self.groups

    def prefix_counts(self, k):
        """Blocks of each group among the first k blocks (ids 0 .. k-1)."""
        g = np.arange(self.groups)
        return np.maximum(0, (k - g + self.groups - 1) // self.groups)

    def block_range(self, block_id):
        """Realisation ids [start, stop) of one block."""
        start = block_id * self.block
        return start, min(start + self.block, self.realisations)

    def groups_of(self, rank, size):
        """The groups rank `rank` of `size` computes: g = rank, rank + size, ..."""
        return range(rank, self.groups, size)

    def realisations_in(self, counts):
        """Realisations in the blocks that group counts stand for: counts[g] blocks of each
        group g (every block is full but possibly the last one)."""
        n = int(np.sum(counts)) * self.block
        last = self.n_blocks - 1
        g = last % self.groups
        if counts[g] * self.groups + g > last:          # the last block is in
            n -= self.block * self.n_blocks - self.realisations
        return n


@dataclass(frozen=True)
class Target:
    """Stop when every element of `quantity` ("observable.name") has a standard error
    below `stderr` (absolute), or below `relative` times its magnitude."""

    quantity: str
    stderr: float | None = None
    relative: float | None = None
    key: str = "run.target.quantity"     # where it was given, for messages ("--target" from the CLI)

    @property
    def observable(self):
        return self.quantity.split(".", 1)[0]

    @property
    def name(self):
        return self.quantity.split(".", 1)[1]


@dataclass(frozen=True)
class Run:
    """How a run is driven: checkpoint interval and stopping rules (seconds)."""

    checkpoint_every: float = 60.0
    max_time: float | None = None
    target: Target | None = None


@dataclass(frozen=True)
class Scene:
    title: str
    model: object       # the model's spec, a frozen dataclass (models.<kind>.parse_spec)
    lattice: Lattice
    load: Load
    observables: Observables
    ensemble: Ensemble
    output: str
    text: str = field(repr=False)
    source: str = "<string>"
    run: Run = Run()

    @property
    def kind(self):
        return self.model.kind

    def replace(self, **changes):
        return dataclasses.replace(self, **changes)


# ------------------------------------------------------------------ loading


def default_scene_path():
    """Path of the built-in default scene shipped inside the package."""
    return str(resources.files("mcwave") / "scenes" / "default.toml")


def load_scene(path):
    """Read and validate a scene file; raises SceneError naming the problem."""
    return parse_scene(read_scene_text(path), source=str(path))


def read_scene_text(path):
    """The text of a scene file, refused (SceneError) unless it is UTF-8 text of a regular file.

    Only a regular file of at most MAX_SCENE_BYTES is read: a FIFO, a device (/dev/zero)
    or a directory is refused before reading (the file is opened non-blocking, so a FIFO
    without a writer does not hang the open)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as e:
        raise SceneError(f"{path}: cannot read scene ({e.strerror or e})") from None
    except ValueError:    # a NUL in the name
        raise SceneError(f"{path}: cannot read scene (the file name contains a NUL character)") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            what = "a directory" if stat.S_ISDIR(st.st_mode) else "not a regular file"
            raise SceneError(f"{path}: cannot read scene ({what})")
        if st.st_size > MAX_SCENE_BYTES:
            raise SceneError(f"{path}: scene file is {st.st_size} bytes, more than the limit of "
                             f"{MAX_SCENE_BYTES} (1 MiB)")
        with os.fdopen(fd, "rb", closefd=False) as f:
            raw = f.read(MAX_SCENE_BYTES + 1)
    except OSError as e:
        raise SceneError(f"{path}: cannot read scene ({e.strerror or e})") from None
    finally:
        os.close(fd)
    if len(raw) > MAX_SCENE_BYTES:
        raise SceneError(f"{path}: scene file is more than the limit of {MAX_SCENE_BYTES} bytes (1 MiB)")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise SceneError(f"{path}: scene is not UTF-8 text") from None
    return text


def parse_scene(text, source="<string>"):
    """Validate scene TOML text as a scene (syntax, keys, types, ranges, the loads the
    observables need) and return a Scene. The physics of the model, the target's error bar
    and the memory are plan.prepare's checks."""
    data = read_toml(text, source)
    if "sweep" in data:
        raise SceneError(f"{source}: [sweep]: this is a sweep, a queue of scenes, not one scene; run it "
                         f"with mcwave run (or read it with mcwave.sweep.load_job)")
    try:
        return _build(Table(data, ""), text, source)
    except SceneError as e:
        raise SceneError(f"{source}: {e}") from None


def read_toml(text, source):
    """The TOML text as a dict, or a SceneError naming `source` and the syntax error."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"{source}: TOML syntax error: {e}") from None
    except RecursionError:
        raise SceneError(f"{source}: TOML syntax error: tables or arrays nested too deeply") from None
    except ValueError as e:     # an integer of more digits than Python converts (4300)
        raise SceneError(f"{source}: TOML syntax error: {e}") from None


def _build(top, text, source):
    title = top.string("title", "", multiline=True)
    lattice = _lattice(top.sub("lattice"))
    model = _model(top.sub("model"))
    load = _load(top.sub("load", {}))
    observables = _observables(top.sub("observables", {}), lattice)
    ensemble = _ensemble(top.sub("ensemble", {}))
    output = output_path(top.sub("output", {}), source)
    run = _run(top.sub("run", {}), observables)
    top.finish()
    scene = Scene(title, model, lattice, load, observables, ensemble, output, text, source, run)
    _check_loads(scene)
    return scene


def _model(t):
    """The [model] table, parsed by the model's own module (models.MODELS names them)."""
    from .models import MODELS, model_class

    kind = t.string("kind", choices=tuple(MODELS))
    m = model_class(kind).parse_spec(t)
    t.finish()
    return m


def _lattice(t):
    width = t.integer("width", lo=4, hi=10**8)
    depth = t.integer("depth", lo=1, hi=10**8)
    boundary = t.string("boundary", "periodic", choices=("periodic",))
    t.finish()
    return Lattice(width, depth, boundary)


def _load(t):
    point = t.number("point", 0.0)
    point_width = t.number("point_width", 0.0, lo=0.0, hi=1e6)
    if 0.0 < point_width < 0.1:
        raise SceneError(f"{t.key('point_width')}: must be 0 (a point) or at least 0.1 sites, got {point_width:g}")
    point_x = t.number("point_x", 0.0, lo=-1e12, hi=1e12)
    gravity = t.number("gravity", 0.0, lo=0.0)
    if 0.0 < gravity < TINY_LOAD:
        raise SceneError(f"{t.key('gravity')}: {gravity:g} is so small that the stresses it makes would "
                         f"underflow; use 0 or at least {TINY_LOAD:.3g} (2^-242)")
    overload = None
    if t.has("overload"):
        o = t.sub("overload")
        overload = dist(o, -MAX_OVERLOAD, MAX_OVERLOAD, kinds=("fixed", "uniform", "exponential"))
        scale = max(abs(overload.a), abs(overload.b))
        if 0.0 < scale < TINY_LOAD:
            raise SceneError(f"{o.path}: its values (at most {scale:g}) are so small that the stresses and "
                             f"their correlation would underflow; use 0 or at least {TINY_LOAD:.3g} (2^-242)")
    t.finish()
    return Load(point, gravity, overload, point_width, point_x)


def _observables(t, lattice):
    from .observables import REGISTRY

    depths = t.int_list("depths", [lattice.depth], lo=0, hi=lattice.depth)
    if len(set(depths)) != len(depths) or depths != sorted(depths):
        raise SceneError(f"{t.key('depths')}: must be strictly increasing, got {depths}")
    options = {name: cls.option(t) for name, cls in REGISTRY.items()}
    t.finish()
    obs = Observables(tuple(depths), {k: v for k, v in options.items() if v is not None})
    if not obs.names:
        names = list(REGISTRY)
        raise SceneError(f"observables: none requested (set {', '.join(names[:-1])} or {names[-1]})")
    return obs


def _ensemble(t):
    realisations = t.integer("realisations", 1024, lo=1, hi=10**12)
    block = t.integer("block", min(realisations, 64), lo=1, hi=10**9)
    batch = t.integer("batch", min(block, 64), lo=1, hi=block)
    seed = t.integer("seed", 0, lo=0, hi=MAX_SEED)
    groups = t.integer("groups", DEFAULT_GROUPS, lo=1, hi=MAX_GROUPS)
    t.finish()
    n_blocks = -(-realisations // block)
    return Ensemble(realisations, block, batch, seed, min(groups, n_blocks))


def _run(t, observables):
    every = t.number("checkpoint_every", 60.0, lo=0.0, lo_open=True)
    max_time = t.number("max_time", lo=0.0, lo_open=True) if t.has("max_time") else None
    target = _target(t.sub("target"), observables) if t.has("target") else None
    t.finish()
    return Run(every, max_time, target)


def _target(t, observables):
    quantity = t.string("quantity")
    check_target(Target(quantity, key=t.key("quantity")), observables)
    stderr = t.number("stderr", lo=0.0, lo_open=True) if t.has("stderr") else None
    relative = t.number("relative", lo=0.0, lo_open=True) if t.has("relative") else None
    if (stderr is None) == (relative is None):
        raise SceneError(f"{t.key('stderr')}: give exactly one of stderr (absolute) or relative")
    t.finish()
    return Target(quantity, stderr, relative, t.key("quantity"))


def check_target(target, observables):
    """Refuse a target whose quantity is not 'observable.name' of a requested observable
    (the scene's run.target and --target alike; whether that quantity has an error bar is
    the plan's check)."""
    q = target.quantity
    if q.count(".") != 1 or q.split(".")[0] not in observables.names or not q.split(".")[1]:
        raise SceneError(f"{target.key}: {q!r} must be 'observable.name' with the observable "
                         f"one of those requested ({', '.join(observables.names)})")


def output_path(t, source):
    """The [output] table's path (default results/<scene file's stem>.h5)."""
    default = os.path.splitext(os.path.basename(source))[0] if source != "<string>" else "mcwave"
    path = t.string("path", os.path.join("results", default + ".h5"))
    if not path.strip():
        raise SceneError(f"{t.key('path')}: must not be empty")
    t.finish()
    return path


def _check_loads(scene):
    """Each observable needs a load that produces it (Observable.check)."""
    from .observables import REGISTRY

    load = scene.load
    least = TINY_LOAD * scene.lattice.width
    if 0.0 < abs(load.point) < least:
        raise SceneError(f"load.point: {load.point:g} is so small that the stress per site (at least "
                         f"|point| / width once spread) would underflow and the estimates with it; use 0 "
                         f"or |point| >= {least:.3g} (width x 2^-242; the response is per unit load, so "
                         f"any larger value gives the same)")
    if load.point_x != 0.0 and (scene.kind != "pile" or load.point == 0.0):
        raise SceneError("load.point_x: places a point force on a pile's flank (model.kind = \"pile\" with "
                         "load.point); the strip models are translation invariant, their load sits at x = 0")
    for name in scene.observables.names:
        REGISTRY[name].check(scene)
