"""Parameter sweeps: a scene with a [sweep] table is a queue of point scenes.

    [sweep]
    "model.noise.amplitude" = [0.1, 0.2, 0.3]
    "model.noise.tau" = [4, "frozen"]
    zip = false              # false: every combination (the product); true: the lists in step
    seeds = "independent"    # or "common": every point with the scene's own seed

Point i is the scene with the swept keys set to the point's values, its own output file
`<output stem>.p<i>.h5` next to the sweep's index file (the scene's `output.path`) and, unless
`seeds = "common"` or `ensemble.seed` is itself swept, a seed derived from the scene's seed
and the point's values (sha256), so the points are independent ensembles and a point keeps
its seed when other points are added. Every point is validated (scene, physics, target,
memory, output) before any work starts; each is an ordinary result file, resumed on its own
by `--resume`. The index file (format "mcwave-sweep") lists the points along the dimension
`point`: their values (one variable per swept key, named by the key with dots as
underscores), seeds, files and statuses; root rewrites it after every point.
`mcwave.load(index)` stacks the point files along `point`.
"""
import hashlib
import itertools
import json
import os
from dataclasses import dataclass

import numpy as np

from . import tomlw
from .errors import RunError, SceneError, shorten
from .scene import MAX_SEED, output_path, parse_scene, read_scene_text, read_toml
from .schema import Table

FORMAT = "mcwave-sweep"
FORMAT_VERSION = 1
MAX_POINTS = 4096
SEEDS = ("independent", "common")
OPTIONS = ("zip", "seeds")
NOT_SWEPT = ("sweep", "output")       # tables a sweep may not change


@dataclass(frozen=True)
class Sweep:
    """A validated sweep: its text, the swept keys, each point's values and Scene."""

    text: str
    source: str
    title: str
    keys: tuple
    values: tuple          # per point: one value per key
    seeds: str
    zipped: bool
    index: str             # the index file (the scene's output.path)
    points: tuple          # the point Scenes, in point order

    def label(self, i):
        return ", ".join(f"{k} = {show_value(v)}" for k, v in zip(self.keys, self.values[i]))


def show_value(v):
    """A swept value as the scene writes it: strings quoted, inline tables as JSON."""
    return str(v).lower() if isinstance(v, bool) else repr(v) if isinstance(v, (int, float)) else \
        json.dumps(v, sort_keys=True, default=str)


def load_job(path):
    """The job in a scene file: a Scene, or a Sweep when it has a [sweep] table."""
    return job_from_text(read_scene_text(path), str(path))


def job_from_text(text, source="<string>"):
    """A Scene from scene text, or a Sweep (every point validated) when it has a [sweep] table."""
    data = read_toml(text, source)
    if "sweep" not in data:
        return parse_scene(text, source)
    try:
        return _expand(data, text, source)
    except SceneError as e:
        message = str(e)
        raise SceneError(message if message.startswith(source) else f"{source}: {message}") from None


def _expand(data, text, source):
    sweep = data["sweep"]
    if not isinstance(sweep, dict):
        raise SceneError("sweep: must be a table of \"table.key\" = [values, ...]")
    t = Table(sweep, "sweep")
    zipped = t.boolean("zip", False)
    seeds = t.string("seeds", "independent", choices=SEEDS)
    keys = tuple(k for k in sweep if k not in OPTIONS)
    if not keys:
        raise SceneError('sweep: nothing to sweep (give "table.key" = [value, ...], e.g. '
                         '"model.noise.amplitude" = [0.1, 0.2])')
    lists = [_values(t, k) for k in keys]
    t.finish()
    if zipped and len({len(v) for v in lists}) > 1:
        sizes = ", ".join(f"{k}: {len(v)}" for k, v in zip(keys, lists))
        raise SceneError(f"sweep.zip: with zip = true every list needs the same length ({sizes})")
    n = len(lists[0]) if zipped else int(np.prod([len(v) for v in lists]))
    if n > MAX_POINTS:
        raise SceneError(f"sweep: {n} points, more than the limit of {MAX_POINTS}")
    values = tuple(zip(*lists)) if zipped else tuple(itertools.product(*lists))
    base = {k: v for k, v in data.items() if k != "sweep"}
    seed = Table(base.get("ensemble", {}), "ensemble").integer("seed", 0, lo=0, hi=MAX_SEED)
    index = output_path(Table(base.get("output", {}), "output"), source)
    title = Table(base, "").string("title", "", multiline=True)
    sw = Sweep(text, source, title, keys, values, seeds, zipped, index, ())
    points = []
    for i, vals in enumerate(values):
        changes = dict(zip(keys, vals))
        if "ensemble.seed" not in changes:
            changes["ensemble.seed"] = seed if seeds == "common" else point_seed(seed, changes)
        changes["output.path"] = point_path(index, i, n)
        point = tomlw.derive(base, changes, header=f"point {i} of the sweep {source}: {sw.label(i)}")
        points.append(parse_scene(point, source=f"{source}[point {i}: {sw.label(i)}]"))
    return Sweep(text, source, title, keys, values, seeds, zipped, index, tuple(points))


def _values(t, k):
    parts = k.split(".")
    if len(parts) < 2 or not all(parts):
        raise SceneError(f"{t.key(k)}: expected a dotted key naming a scene key, e.g. \"model.noise.amplitude\"")
    if parts[0] in NOT_SWEPT:
        raise SceneError(f"{t.key(k)}: [{parts[0]}] cannot be swept (each point writes a file of its own)")
    v = t.raw(k)
    if not isinstance(v, list) or not v:
        raise SceneError(f"{t.key(k)}: expected a non-empty list of values, got {shorten(repr(v))}")
    if len(v) > MAX_POINTS:
        raise SceneError(f"{t.key(k)}: {len(v)} values, more than the limit of {MAX_POINTS} points")
    return v


def point_seed(seed, changes):
    """The seed of a sweep point: sha256 of the scene's seed and the point's values (its swept
    keys, sorted), reduced to 63 bits."""
    canon = json.dumps(sorted(changes.items()), sort_keys=True, default=str)
    digest = hashlib.sha256(f"mcwave sweep point\0{seed}\0{canon}".encode()).digest()
    return int.from_bytes(digest[:8], "little") & MAX_SEED


def point_path(index, i, n):
    """The result file of point i of n: <index stem>.p<i>.h5 (at least three digits)."""
    stem = index[:-3] if index.endswith(".h5") else index
    return f"{stem}.p{i:0{max(3, len(str(n - 1)))}d}.h5"


def variable(key):
    """The index file's variable of a swept key: its dots as underscores."""
    return key.replace(".", "_")


# ------------------------------------------------------------------ the index file


def claim_index(sweep, scenes, force, resume):
    """Root, before any work: the index file's output checked (as a result file's: a regular
    file, there only with --force or --resume, and then an index of this very sweep) and locked."""
    from .outputs import Lock, check_target, resolve

    real = resolve(sweep.index)
    if any(resolve(s.output) == real for s in scenes):
        raise RunError(f"{sweep.source}: output.path {sweep.index} is the sweep's index file and also "
                       f"the output of a scene in the queue")
    check_target(sweep.index, real, overwrite=force, existing_ok=resume)
    if resume and os.path.exists(real) and not force:
        _check_same(real, sweep)
    return Lock.acquire(sweep.index, real)


def _check_same(path, sweep):
    import h5py

    try:
        with h5py.File(path, "r") as f:
            same = f.attrs.get("format") == FORMAT and f["scene"][()].decode() == sweep.text
    except (OSError, KeyError, AttributeError, UnicodeDecodeError):
        same = False
    if not same:
        raise RunError(f"--resume: {sweep.index} is not the index file of this sweep; refusing to touch it "
                       f"(use --force to start again)")


def point_status(path):
    """The status of a point's result file: 'pending' while there is none."""
    if not os.path.exists(path):
        return "pending"
    import h5py

    try:
        with h5py.File(path, "r") as f:
            return str(f.attrs.get("status", "unreadable"))
    except OSError:
        return "unreadable"


def write_index(sweep, path):
    """Write the index file at `path` (resolved) atomically, with each point's status as its
    file says now."""
    from . import __version__
    from .outputs import write_h5

    statuses = [point_status(os.path.join(os.path.dirname(path), os.path.basename(s.output)))
                for s in sweep.points]

    def fill(f):
        import h5py

        done = all(s in ("complete", "target_reached") for s in statuses)
        f.attrs.update({"format": FORMAT, "format_version": FORMAT_VERSION, "title": sweep.title,
                        "source": sweep.source, "keys": list(sweep.keys), "zip": sweep.zipped,
                        "seeds": sweep.seeds, "n_points": len(sweep.points), "mcwave_version": __version__,
                        "status": "complete" if done else "partial"})
        f.create_dataset("scene", data=sweep.text)
        point = f.create_dataset("point", data=np.arange(len(sweep.points)))
        point.make_scale("point")
        columns = {variable(k): _column([v[j] for v in sweep.values]) for j, k in enumerate(sweep.keys)}
        text = h5py.string_dtype()
        columns.update({"file": np.array([os.path.basename(s.output) for s in sweep.points], dtype=text),
                        "status": np.array(statuses, dtype=text),
                        "seed": np.array([s.ensemble.seed for s in sweep.points], dtype=np.int64)})
        for name, data in columns.items():
            d = f.create_dataset(name, data=data)
            d.dims[0].attach_scale(point)
        for k in sweep.keys:
            f[variable(k)].attrs["key"] = k
        f["file"].attrs["description"] = "each point's result file, in the index file's directory"
    write_h5(path, fill)


def _column(values):
    """Swept values as one array: numbers as float64 (int64 when all are integers), booleans,
    or else their scene text."""
    if all(isinstance(v, bool) for v in values):
        return np.array(values, dtype=bool)
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return np.array(values, dtype=np.int64)
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return np.array(values, dtype=np.float64)
    import h5py

    return np.array([v if isinstance(v, str) else show_value(v) for v in values], dtype=h5py.string_dtype())


def point_files(index_path):
    """(the index file's attributes, [(point, values {variable: value}, status, path)]) of an
    index file: the paths of the point files, in the index file's directory."""
    import h5py

    with h5py.File(index_path, "r") as f:
        if f.attrs.get("format") != FORMAT:
            raise RunError(f"{index_path}: not an mcwave sweep index")
        attrs = dict(f.attrs)
        names = [variable(k) for k in attrs["keys"]]
        cols = {n: f[n][()] for n in names + ["file", "status"]}
    d = os.path.dirname(os.path.abspath(index_path))
    dec = lambda x: x.decode() if isinstance(x, bytes) else x.item() if isinstance(x, np.generic) else x  # noqa: E731
    rows = [(i, {n: dec(cols[n][i]) for n in names}, dec(cols["status"][i]), os.path.join(d, dec(cols["file"][i])))
            for i in range(len(cols["file"]))]
    return attrs, rows


def describe_index(path):
    """The text `mcwave show` prints for an index file: the points, their values and status."""
    from .summary import aligned

    attrs, rows = point_files(path)
    keys = [str(k) for k in attrs["keys"]]
    head = [f"{path}: {attrs.get('title') or '(untitled)'}",
            f"sweep of {attrs['source']}: {len(rows)} points ({'zipped' if attrs['zip'] else 'product'} of "
            f"{', '.join(keys)}), seeds {attrs['seeds']}, status {attrs['status']}"]
    body = [[i, *vals.values(), status, os.path.basename(p)] for i, vals, status, p in rows]
    return "\n".join(head + [""] + aligned(["point", *keys, "status", "file"], body))
