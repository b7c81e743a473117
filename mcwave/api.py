"""The Python API: `mcwave.load`, `mcwave.run` and `mcwave.Scene` (README, "Python API").

    import mcwave
    s = mcwave.Scene.read("jobs/wave_frozen.toml")
    s["ensemble.realisations"] = 512
    tree = mcwave.run(s, output__path="results/mine.h5", force=True)   # in-process, MPI if launched so
    tree["response"]["c_R"]                   # an xarray.DataArray: estimate, attrs, and
    tree["response"]["c_R_stderr"]            # its standard error
    mcwave.load("results/sweep.h5")           # a sweep: every point file stacked along `point`

`load` needs the analysis extra (xarray, h5netcdf): pip install 'mcwave[analysis]'.
"""
import os

from . import tomlw
from .errors import RunError

ANALYSIS = "pip install 'mcwave[analysis]' (xarray and h5netcdf)"


def _xarray():
    try:
        import xarray
    except ImportError:
        raise RunError(f"mcwave.load needs xarray: {ANALYSIS}") from None
    return xarray


def load(path):
    """Any file mcwave writes as an `xarray.DataTree` read into memory (the file is closed):
    one node per group (`tree["response"]` etc.), estimates with `<name>_stderr` beside them,
    the model's parameters and the provenance as the root's attributes. A sweep's index file
    gives its point files stacked along the dimension `point`, with the swept parameters,
    seeds and statuses as coordinates of `point` (points without a result yet are left out)."""
    from . import sweep
    from .store import file_format

    path = os.fspath(path)
    if not os.path.isfile(path):
        raise RunError(f"{path}: no such file")
    if file_format(path) == sweep.FORMAT:
        return _load_sweep(path)
    return _open(path)


def _open(path):
    xr = _xarray()
    # phony_dims: what h5netcdf does anyway, said explicitly (xarray >= 2025 warns when it is not)
    tree = xr.open_datatree(path, engine="h5netcdf", phony_dims="access")
    try:
        return tree.load().copy()
    finally:
        tree.close()


def _load_sweep(path):
    """The points' trees concatenated along `point`; the index's columns as its coordinates."""
    from . import sweep

    xr = _xarray()
    index = _open(path).to_dataset()
    _, rows = sweep.point_files(path)
    have = [(i, p) for i, _, status, p in rows if status not in ("pending", "unreadable") and os.path.exists(p)]
    if not have:
        raise RunError(f"{path}: no point of this sweep has a result file yet")
    trees = [_open(p) for _, p in have]
    points = index.isel(point=[i for i, _ in have])
    # every node gets the point coordinates (a tree's children inherit only indexed ones)
    coords = {name: ("point", points[name].values, points[name].attrs)
              for name in points.data_vars if points[name].dims == ("point",)}
    coords["point"] = ("point", points["point"].values)
    nodes, left_out = {}, []
    for node in trees[0].subtree:
        name = node.path
        parts = [_node(t, name) for t in trees]
        if any(p is None for p in parts):
            left_out.append(f"{name} (not in every point file)")
            continue
        try:
            stacked = xr.concat(parts, dim="point", data_vars="all", coords="different", compat="equals",
                                join="outer", combine_attrs="drop_conflicts")
        except ValueError as e:        # e.g. a dimension of another length in some point
            left_out.append(f"{name} ({str(e).splitlines()[0]})")
            continue
        nodes[name] = stacked.assign_coords(coords)
    root = nodes.get("/", xr.Dataset().assign_coords(coords))
    nodes["/"] = root.assign_attrs({**root.attrs, **{k: v for k, v in index.attrs.items() if k != "format_version"},
                                    "sweep_index": os.path.abspath(path), "not_stacked": left_out})
    return xr.DataTree.from_dict(nodes)


def _node(tree, path):
    """The dataset of the node at `path` of a tree (its own variables), or None."""
    try:
        return tree[path].to_dataset(inherit=False)
    except KeyError:
        return None


def paired(paths, quantity, index=-1):
    """A scalar estimate in result files of the same ensemble (a sweep with seeds = "common",
    or scenes differing only outside [ensemble]) and the differences of successive files, with
    errors from a delete-a-group jackknife paired over the groups they share: group g holds the
    same realisation ids, hence the same medium and loads, in every file, so the differences'
    errors are those of the differences themselves, usually far below the files' errors in
    quadrature. `quantity` is "observable.dataset" (e.g. "histogram.beta"), `index` the
    element (-1: the deepest depth). Returns (estimates, errors): arrays of the files' values,
    then the differences file[i] - file[i+1]. Each replicate refits what the estimate fits.
    A sweep's index file stands for its point files, in point order."""
    from . import sweep
    from .cost import paired_differences
    from .plan import prepare
    from .scene import parse_scene
    from .store import file_format, open_result, read_groups

    paths = [os.fspath(p) for p in ([paths] if isinstance(paths, (str, os.PathLike)) else paths)]
    if len(paths) == 1 and os.path.isfile(paths[0]) and file_format(paths[0]) == sweep.FORMAT:
        paths = [p for *_, p in sweep.point_files(paths[0])[1]]
    obs, _, name = quantity.partition(".")
    plans, states = [], []
    for path in paths:
        with open_result(path) as f:
            scene = parse_scene(f["scene"][()].decode(), path)
            plans.append(prepare(scene))
            states.append(read_groups(f, scene.ensemble))
    ens = [(s.seed, s.realisations, s.block, s.groups) for s in (p.scene.ensemble for p in plans)]
    if len(paths) < 2 or len(set(ens)) != 1:
        raise RunError(f"mcwave.paired: needs two or more files of the same ensemble (seed, realisations, block, "
                       f"groups), got {len(paths)} with {sorted(set(ens))}")
    plan = plans[0]
    if not any(o.name == obs for o in plan.observables) or name not in plan.observable(obs).estimates:
        raise RunError(f"mcwave.paired: {quantity!r}: no such observable.dataset in these files")
    return paired_differences(plans, states, (obs, name, index))


# ------------------------------------------------------------------ scenes


class Scene:
    """A scene to read, change and write: its TOML as nested dicts, indexed by dotted keys
    (`s["model.noise.amplitude"] = 0.2`), validated by `check()` as `mcwave run` would."""

    def __init__(self, text_or_dict="", source="<string>"):
        from .scene import read_toml

        self._text = None          # the text read, kept (comments and all) while nothing changes
        if isinstance(text_or_dict, dict):
            self.data = tomlw._copy(text_or_dict)
        else:
            self.data = read_toml(text_or_dict, source)
            self._text = (text_or_dict, tomlw._copy(self.data))
        self.source = source

    @classmethod
    def read(cls, path):
        from .scene import read_scene_text

        return cls(read_scene_text(path), os.fspath(path))

    def __getitem__(self, dotted):
        d = self.data
        for k in dotted.split("."):
            if not isinstance(d, dict) or k not in d:
                raise KeyError(dotted)
            d = d[k]
        return d

    def __setitem__(self, dotted, value):
        tomlw.set_key(self.data, dotted, value)

    def __contains__(self, dotted):
        try:
            self[dotted]
        except KeyError:
            return False
        return True

    def replace(self, changes=None, **dotted):
        """A new Scene with dotted-key changes: a dict {"model.noise.amplitude": 0.2}, or
        keywords with double underscores for the dots (model__noise__amplitude=0.2); None
        removes a key."""
        new = Scene(self.data, self.source)
        for k, v in {**dict(changes or {}), **_dotted(dotted)}.items():
            new[k] = v
        return new

    @property
    def text(self):
        """The TOML text: as read while unchanged (so a run of it may be resumed from the
        command line on the same file), else written anew."""
        if self._text is not None and self._text[1] == self.data:
            return self._text[0]
        return tomlw.dumps(self.data)

    def write(self, path, overwrite=False):
        """Write the scene's TOML to `path` (refusing to replace a file unless `overwrite`)."""
        path = os.fspath(path)
        if os.path.exists(path) and not overwrite:
            raise RunError(f"{path} exists; pass overwrite=True to replace it")
        with open(path, "w", encoding="utf-8") as f:
            f.write(self.text)
        return path

    def check(self):
        """Validate as `mcwave run` does before any work (scene, physics, target, memory;
        every point of a sweep): returns the validated job (a scene.Scene or a sweep.Sweep),
        raises SceneError naming the key otherwise."""
        from .plan import prepare
        from .sweep import Sweep, job_from_text

        job = job_from_text(self.text, self.source)
        for s in job.points if isinstance(job, Sweep) else (job,):
            prepare(s)
        return job

    def __repr__(self):
        return f"mcwave.Scene({self.source!r}, model.kind = {self.data.get('model', {}).get('kind')!r})"


def _dotted(kwargs):
    return {k.replace("__", "."): v for k, v in kwargs.items()}


def run(scene, changes=None, *, force=False, resume=False, quiet=True, progress=False, max_time=None,
        target=None, **dotted):
    """Run a scene (a path, or a Scene) in this process, as `mcwave run` does, and return
    its result, `load(output)`. Changes as in Scene.replace. Under an MPI launcher every rank
    calls it (it is collective); rank 0 gets the result, the others None. A run stopped
    before its end (max_time, a signal) returns its partial result (root attribute
    `status`); bad input raises SceneError or RunError with the message `mcwave run` prints."""
    from mpi4py import MPI

    from . import cli
    from .sweep import Sweep, job_from_text

    s = scene if isinstance(scene, Scene) else Scene.read(scene)
    if changes or dotted:
        s = s.replace(changes, **dotted)
    argv = ["run"] + ["--force"] * force + ["--resume"] * resume + ["--quiet"] * quiet \
        + ["--progress"] * progress + (["--max-time", str(max_time)] if max_time is not None else []) \
        + (["--target", target] if target else [])
    args = cli._parser().parse_args(argv)
    comm = MPI.COMM_WORLD
    job = job_from_text(s.text, s.source)
    code = cli.run_jobs([job], args, comm)
    if code not in (0, cli.EXIT_STOPPED) or comm.Get_rank() != 0:
        return None
    return load(job.index if isinstance(job, Sweep) else job.output)
