"""Scenes: what a job simulates, read from TOML and validated before any work.

A scene names the model and its disorder, the lattice, the load, the observables and
the depths at which to record them, the ensemble and the output file. `load_scene`
returns a frozen `Scene` or raises `SceneError` naming the offending key. The full
key reference is in the README ("Scene files").
"""
import dataclasses
import math
import os
import stat
import tomllib
from dataclasses import dataclass, field
from importlib import resources

import numpy as np

from .errors import SceneError, shorten
from .schema import Table

PILE_CLOSURES = ("bcc", "osl", "fpa")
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
GRID_RANGE = (1e-6, 1e6)       # dx, c0, c: spacings and speeds, so dz and every length is normal


@dataclass(frozen=True)
class Dist:
    """A scalar distribution: 'fixed' (a = b = value), 'uniform' on [a, b], or
    'exponential' with mean a."""

    kind: str
    a: float
    b: float = 0.0

    @property
    def random(self):
        return self.kind == "exponential" or (self.kind == "uniform" and self.b > self.a)

    @property
    def mean(self):
        return self.a if self.kind in ("fixed", "exponential") else 0.5 * (self.a + self.b)

    @property
    def variance(self):
        if self.kind == "uniform":
            return (self.b - self.a) ** 2 / 12.0
        return self.a**2 if self.kind == "exponential" else 0.0


@dataclass(frozen=True)
class ThreeLeg:
    """Random three-leg lattice (docs/physics.md section 3): p of the emitting grain ~ `p`."""

    tan_psi: float
    p: Dist


@dataclass(frozen=True)
class QModel:
    """Scalar q-model (docs/physics.md section 2): q+ of the emitting grain ~ `q`."""

    q: Dist


@dataclass(frozen=True)
class Wave:
    """Stochastic wave equation (docs/physics.md section 4) on a leapfrog grid.

    `noise` is the half-width eps of v ~ U[-eps, eps], constant over cells of `ell`
    sites and `tau` layers (tau = 0 means frozen, never redrawn)."""

    c0: float
    courant: float
    dx: float
    noise: float
    ell: int
    tau: int

    @property
    def frozen(self):
        return self.tau == 0


@dataclass(frozen=True)
class Pile:
    """A 2D sandpile (wedge) under its own weight (docs/physics.md section 7), marched in depth.

    Free surfaces x = +-c z, c = cot(phi); closure sxx = c0sq szz + mu sign(x) sxz
    (bcc: mu = 0; fpa: c0sq = 1, mu = -2 tan(phi)). `noise` is the half-width eps of
    c0^2 -> c0sq (1 + v), v ~ U[-eps, eps] on cells of `ell` sites and `tau` layers
    (tau = 0: frozen). Layers are dz = courant dx / max(l+, |l-|) apart (bare closure)."""

    closure: str
    phi: float          # repose angle, radians
    c: float            # cot(phi)
    c0sq: float
    mu: float
    slip_plane: bool
    courant: float
    dx: float
    limiter: str
    noise: float
    ell: int
    tau: int

    @property
    def frozen(self):
        return self.tau == 0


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
    model: ThreeLeg | QModel | Wave | Pile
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
        return next(k for k, (spec, _) in MODEL_SPECS.items() if type(self.model) is spec)

    def replace(self, **changes):
        return dataclasses.replace(self, **changes)


# ------------------------------------------------------------------ loading


def default_scene_path():
    """Path of the built-in default scene shipped inside the package."""
    return str(resources.files("mcwave") / "scenes" / "default.toml")


def load_scene(path):
    """Read and validate a scene file; raises SceneError naming the problem.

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
    return parse_scene(text, source=str(path))


def parse_scene(text, source="<string>"):
    """Validate scene TOML text as a scene (syntax, keys, types, ranges, the loads the
    observables need) and return a Scene. The physics of the model, the target's error bar
    and the memory are plan.prepare's checks."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"{source}: TOML syntax error: {e}") from None
    except RecursionError:
        raise SceneError(f"{source}: TOML syntax error: tables or arrays nested too deeply") from None
    except ValueError as e:     # an integer of more digits than Python converts (4300)
        raise SceneError(f"{source}: TOML syntax error: {e}") from None
    try:
        return _build(Table(data, ""), text, source)
    except SceneError as e:
        raise SceneError(f"{source}: {e}") from None


def _build(top, text, source):
    title = top.string("title", "")
    lattice = _lattice(top.sub("lattice"))
    model = _model(top.sub("model"))
    load = _load(top.sub("load", {}))
    observables = _observables(top.sub("observables", {}), lattice)
    ensemble = _ensemble(top.sub("ensemble", {}))
    output = _output(top.sub("output", {}), source)
    run = _run(top.sub("run", {}), observables)
    top.finish()
    scene = Scene(title, model, lattice, load, observables, ensemble, output, text, source, run)
    _check_loads(scene)
    return scene


def _dist(t, lo, hi, kinds=("fixed", "uniform")):
    """A distribution table {dist = 'uniform', lo, hi} | {dist = 'fixed', value} |
    {dist = 'exponential', mean}, with support inside [lo, hi]."""
    kind = t.string("dist", choices=kinds)
    if kind == "fixed":
        v = t.number("value", lo=lo, hi=hi)
        d = Dist("fixed", v, v)
    elif kind == "uniform":
        a = t.number("lo", lo=lo, hi=hi)
        b = t.number("hi", lo=lo, hi=hi)
        if b < a:
            raise SceneError(f"{t.key('hi')}: must be >= {t.key('lo')} ({a:g}), got {b:g}")
        d = Dist("uniform", a, b)
    else:
        d = Dist("exponential", t.number("mean", lo=0.0, lo_open=True, hi=hi))
    t.finish()
    return d


def _threeleg(t):
    return ThreeLeg(tan_psi=t.number("tan_psi", 1.0, lo=0.0, lo_open=True, hi=1e6),
                    p=_dist(t.sub("p", {"dist": "fixed", "value": 0.5}), 0.0, 1.0))


def _qmodel(t):
    return QModel(q=_dist(t.sub("q", {"dist": "uniform", "lo": 0.0, "hi": 1.0}), 0.0, 1.0))


def _model(t):
    kind = t.string("kind", choices=MODEL_KINDS)
    m = MODEL_SPECS[kind][1](t)
    t.finish()
    return m


def _wave(t):
    c0 = t.number("c0", 1.0, lo=GRID_RANGE[0], hi=GRID_RANGE[1])
    r = t.number("courant", 0.5, lo=GRID_RANGE[0], hi=1.0)
    dx = t.number("dx", 1.0, lo=GRID_RANGE[0], hi=GRID_RANGE[1])
    eps, ell, tau = _noise(t.sub("noise", {}))
    if r * r * (1.0 + eps) > 1.0 + 1e-12:
        raise SceneError(f"model.courant: CFL violated: courant^2 * (1 + noise.amplitude) = "
                         f"{r * r * (1 + eps):.6g} > 1 (leapfrog is unstable)")
    return Wave(c0=c0, courant=r, dx=dx, noise=eps, ell=ell, tau=tau)


def _noise(n):
    """The noise table {amplitude = eps, ell = sites, tau = layers | "frozen"}: (eps, ell, tau),
    tau = 0 for frozen noise."""
    eps = n.number("amplitude", 0.0, lo=0.0)
    if eps >= 1.0:
        raise SceneError(f"{n.key('amplitude')}: must be < 1 so that 1 + v > 0 everywhere "
                         f"(the equation loses hyperbolicity where 1 + v <= 0), got {eps:g}")
    ell = n.integer("ell", 1, lo=1)
    tau_raw = n.raw("tau", 1)
    if tau_raw == "frozen":
        tau = 0
    elif isinstance(tau_raw, int) and not isinstance(tau_raw, bool) and tau_raw >= 1:
        tau = tau_raw
    else:
        raise SceneError(f"{n.key('tau')}: expected a positive integer (layers) or \"frozen\", "
                         f"got {shorten(repr(tau_raw))}")
    n.finish()
    return eps, ell, tau


def _pile(t):
    """model.kind = "pile": geometry, closure, grid and noise of a 2D sandpile."""
    from .theory.pile import LIMITERS, characteristic_slopes, fpa_params, slip_plane_c0sq

    if t.has("phi") == t.has("c"):
        raise SceneError(f"{t.key('phi')}: give the repose angle phi (degrees) or c = cot(phi), "
                         f"exactly one of them")
    if t.has("phi"):
        deg = t.number("phi", lo=0.0, lo_open=True, hi=90.0)
        if deg >= 90.0:
            raise SceneError(f"{t.key('phi')}: must be < 90 degrees, got {deg:g}")
        phi = math.radians(deg)
        c = 1.0 / math.tan(phi)
    else:
        c = t.number("c", lo=GRID_RANGE[0], hi=GRID_RANGE[1])
        phi = math.atan(1.0 / c)
    closure = t.string("closure", choices=PILE_CLOSURES)
    given = [k for k in ("c0", "c0sq", "slip_plane") if t.has(k)]
    slip_plane = False
    if closure == "fpa":
        for k in given + (["mu"] if t.has("mu") else []):
            raise SceneError(f"{t.key(k)}: closure \"fpa\" fixes c0^2 = 1 and mu = -2 tan(phi); "
                             f"remove {k}")
        c0sq, mu = fpa_params(phi)
        c0_key = "closure"
    else:
        if closure == "osl":
            mu = t.number("mu", lo=-1e6, hi=1e6)
        elif t.has("mu"):
            raise SceneError(f"{t.key('mu')}: only for closure = \"osl\" (bcc has mu = 0)")
        else:
            mu = 0.0
        if len(given) != 1:
            raise SceneError(f"{t.key('c0')}: give exactly one of c0, c0sq or slip_plane = true "
                             f"(got {', '.join(given) or 'none'})")
        c0_key = given[0]
        if c0_key == "c0":
            c0sq = t.number("c0", lo=GRID_RANGE[0], hi=GRID_RANGE[1]) ** 2
        elif c0_key == "c0sq":
            c0sq = t.number("c0sq", lo=GRID_RANGE[0] ** 2, hi=GRID_RANGE[1] ** 2)
        else:
            slip_plane = t.boolean("slip_plane")
            if not slip_plane:
                raise SceneError(f"{t.key('slip_plane')}: false leaves c0^2 unset; give c0 or c0sq "
                                 f"instead, or slip_plane = true")
            if mu * math.tan(phi) >= 1.0:
                raise SceneError(f"{t.key('mu')}: no slip-plane closure for mu tan(phi) = "
                                 f"{mu * math.tan(phi):.6g} >= 1 (c0^2 would be <= 0)")
            c0sq = slip_plane_c0sq(phi, mu)
    courant = t.number("courant", 0.9, lo=GRID_RANGE[0], hi=1.0)
    dx = t.number("dx", 1.0, lo=GRID_RANGE[0], hi=GRID_RANGE[1])
    limiter = t.string("limiter", "mc", choices=LIMITERS)
    eps, ell, tau = _noise(t.sub("noise", {}))
    _check_slopes(t, closure, c0_key, c0sq, mu, phi)
    lp, lm = characteristic_slopes(math.sqrt(c0sq), mu)
    if not c > lp * (1.0 + 1e-12):
        raise SceneError(f"{t.key(c0_key)}: the wedge is ill-posed: the characteristic through the apex "
                         f"(slope l+ = {lp:.6g}) leaves the pile (c = cot(phi) = {c:.6g} must exceed it)")
    lp_e, lm_e = characteristic_slopes(math.sqrt(c0sq * (1.0 + eps)), mu)
    if not c > lp_e * (1.0 + 1e-12):
        raise SceneError(f"model.noise.amplitude: where c0^2 (1 + eps) the fastest ray (slope "
                         f"{lp_e:.6g}) would leave the pile through its free surface (c = {c:.6g}); "
                         f"use a smaller amplitude, got {eps:g}")
    speed, speed_e = max(lp, -lm), max(lp_e, -lm_e)
    if courant * speed_e / speed > 1.0 + 1e-12:
        raise SceneError(f"model.courant: CFL violated: courant * (fastest noisy ray / bare ray) = "
                         f"{courant * speed_e / speed:.6g} > 1; use courant <= {speed / speed_e:.6g}")
    if not GRID_RANGE[0] <= c <= GRID_RANGE[1]:       # phi given: c = cot(phi) checked like model.c
        raise SceneError(f"{t.key('phi')}: {t.raw('phi')!r} degrees gives c = cot(phi) = {c:.3g}, "
                         f"outside [{GRID_RANGE[0]:g}, {GRID_RANGE[1]:g}] (the range of model.c)")
    return Pile(closure, phi, c, c0sq, mu, slip_plane, courant, dx, limiter, eps, ell, tau)


# l+ = (mu + sqrt(mu^2 + 4 c0^2)) / 2 (theory/pile.py characteristic_slopes_c0sq) cancels
# for mu < 0: l+ ~ c0^2/|mu| comes out with a relative error ~ 2^-53 mu^2 / c0^2, and is 0 (then
# l- = -c0^2/l+ divides by zero) once mu^2 > 2^53 c0^2. Refused where that error would pass 1e-8.
MAX_MU_OVER_C0 = math.sqrt(1e-8 * 2.0**53)     # about 9.5e3


# model.kind -> (its spec, the parser of its [model] table); models.MODELS holds the Model classes
MODEL_SPECS = {"threeleg": (ThreeLeg, _threeleg), "qmodel": (QModel, _qmodel), "wave": (Wave, _wave),
               "pile": (Pile, _pile)}
MODEL_KINDS = tuple(MODEL_SPECS)


def _check_slopes(t, closure, c0_key, c0sq, mu, phi):
    """Refuse closures whose apex ray slope l+ cannot be computed to 8 digits."""
    if mu >= 0 or -mu <= MAX_MU_OVER_C0 * math.sqrt(c0sq):
        return
    if closure == "fpa":    # mu / c0 = -2 tan(phi)
        limit = math.degrees(math.atan(0.5 * MAX_MU_OVER_C0))
        key = t.key("phi") if t.has("phi") else t.key("c")
        raise SceneError(f"{key}: the fpa closure at phi = {math.degrees(phi):.10g} degrees has |mu| / c0 = "
                         f"2 tan(phi) = {-mu:.6g}, above {MAX_MU_OVER_C0:.3g}: its apex ray slope l+ would "
                         f"lose its digits (need phi < {limit:.6g} degrees)")
    key = t.key("mu") if closure == "osl" and not t.has("slip_plane") else t.key(c0_key)
    raise SceneError(f"{key}: |mu| / c0 = {-mu / math.sqrt(c0sq):.6g} is above {MAX_MU_OVER_C0:.3g}: the apex ray "
                     f"slope l+ = (mu + sqrt(mu^2 + 4 c0^2)) / 2 would lose its digits; use a smaller |mu| "
                     f"or a larger c0")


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
    gravity = t.number("gravity", 0.0, lo=0.0)
    if 0.0 < gravity < TINY_LOAD:
        raise SceneError(f"{t.key('gravity')}: {gravity:g} is so small that the stresses it makes would "
                         f"underflow; use 0 or at least {TINY_LOAD:.3g} (2^-242)")
    overload = None
    if t.has("overload"):
        o = t.sub("overload")
        overload = _dist(o, -MAX_OVERLOAD, MAX_OVERLOAD, kinds=("fixed", "uniform", "exponential"))
        scale = max(abs(overload.a), abs(overload.b))
        if 0.0 < scale < TINY_LOAD:
            raise SceneError(f"{o.path}: its values (at most {scale:g}) are so small that the stresses and "
                             f"their correlation would underflow; use 0 or at least {TINY_LOAD:.3g} (2^-242)")
    t.finish()
    return Load(point, gravity, overload, point_width)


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


def _output(t, source):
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
    for name in scene.observables.names:
        REGISTRY[name].check(scene)
