"""The HDF5 result file: one per scene, self-describing, written atomically by root.

Layout (README, "Result files"):

    /                 attrs: format, status, stop_reason, provenance (versions, ranks, seed),
                      the scene's parameters (scene_attrs)
    /scene            the scene's TOML text
    /timing           attrs: wall_s, compile_s, run_s, site_updates, site_updates_per_s, ...
    /ensemble         group_blocks(group) (blocks merged per group); attrs realisations,
                      block, batch, n_blocks, groups, blocks_done
    /groups/<obs>/<key>/{n, mean, m2 | counts | maximum}   per-group tallies, group first
    /<obs>/<name>     estimates, attrs units, description, n_samples, stderr_method;
    /<obs>/<name>_stderr  their standard errors
    /summary/{observable, label, value, stderr, reference, note, reference_exact}(row)

Every dataset is a netCDF-4 variable (write_group): its axes are attached to HDF5
dimension scales of meaningful names (depth, x, group, row, ...), coordinates where the
axis has values, so that xarray.open_datatree(path, engine="h5netcdf") reads named
dimensions and coordinates; scalars are 0-d. mcwave check, check --coverage and cost
write their files through the same write_group.

Bulky datasets (the group tallies, profiles) are gzip + shuffle compressed; the file's
size is O(groups x tally), whatever the number of realisations. Every write goes to a
temporary file of its own next to PATH (mcwave.outputs: created exclusively, never
through a link) renamed over PATH, so an interrupted write never leaves a damaged file
behind.
"""
import datetime
import functools
import hashlib
import os
import platform

import h5py
import numpy as np

from . import __version__
from .errors import RunError
from .groups import GroupTallies
from .outputs import check_target, resolve
from .outputs import write_h5 as _write_h5
from .stats import Counts, Extreme, Moments

FORMAT = "mcwave-result"
FORMAT_VERSION = 3          # 3: netCDF-4 dimensions, 0-d scalars, /summary a group
COMPRESS_BYTES = 4096     # datasets at least this large are compressed


@functools.lru_cache(maxsize=1)
def code_fingerprint():
    """sha256 of mcwave's own Python sources: a resume must run the same code."""
    h = hashlib.sha256()
    top = os.path.dirname(os.path.abspath(__file__))
    for folder, dirs, files in sorted(os.walk(top)):
        dirs.sort()
        for name in sorted(files):
            if name.endswith(".py"):
                path = os.path.join(folder, name)
                h.update(os.path.relpath(path, top).encode())
                with open(path, "rb") as f:
                    h.update(f.read())
    return h.hexdigest()


def provenance(n_ranks):
    """Versions and environment stored with every result."""
    import mpi4py
    import numba
    import scipy
    from mpi4py import MPI

    from . import config

    return {
        "mcwave_version": __version__,
        "code_fingerprint": code_fingerprint(),
        "numpy_version": np.__version__,
        "numba_version": numba.__version__,
        "scipy_version": scipy.__version__,
        "mpi4py_version": mpi4py.__version__,
        "h5py_version": h5py.__version__,
        "hdf5_version": h5py.version.hdf5_version,
        "python_version": platform.python_version(),
        "mpi_library": MPI.Get_library_version().splitlines()[0].strip(),
        "n_ranks": n_ranks,
        "host": platform.node(),
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        **config.provenance(),    # vector_width, mcwave_memory_limit, mcwave_inject_fault
    }


def scene_attrs(scene):
    """The scene's physical parameters as flat attributes (model_*, lattice_*, load_*), so
    that a file can be read without parsing its scene text; distributions as
    <name>_dist, _lo, _hi, _mean (a gaussian's _sigma and _margin, a beta's shapes _a, _b); the
    wave noise's tau as 'frozen' or layers; model_dx,
    model_dz and model_c0 are the geometry actually simulated (physical units)."""
    import dataclasses

    from .models import model_for
    from .scene import Dist

    out = {"model_kind": scene.kind}

    def put(prefix, obj):
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            name = f"{prefix}_{f.name}"
            if isinstance(v, Dist):
                out.update({name + "_dist": v.kind, name + "_mean": v.mean, name + "_variance": v.variance})
                if v.kind == "uniform" or v.tabled:
                    out.update({name + "_lo": v.a, name + "_hi": v.b})
                if v.tabled:
                    out.update({name + "_label": v.label, name + "_cdf_error": v.cdf_error()})
                if v.kind == "gaussian":        # the scene's keys, so a file names its noise as a sweep does
                    out.update({name + "_sigma": v.values[0], name + "_margin": 1.0 - v.b})
                elif v.kind == "beta":
                    out.update({name + "_a": v.values[0], name + "_b": v.values[1]})
            elif v is None:
                out[name] = "none"
            elif isinstance(v, (bool, int, float, str)):
                out[name] = v
    put("model", scene.model)
    if out.get("model_geometry") == "wedge":
        # a wedge's file stays as it was before piles had a geometry (no hoop closure either)
        del out["model_geometry"], out["model_hoop"]
    if "model_noise" in out:
        out["model_noise_amplitude"] = out.pop("model_noise")
        out["model_noise_ell"] = out.pop("model_ell")
        tau = out.pop("model_tau")
        out["model_noise_tau"] = "frozen" if tau == 0 else tau
        # a tabled wave noise (docs/physics.md 9.5): model_noise_dist, _mean, _variance, ...;
        # its largest |v| is not an amplitude
        if out.pop("model_v", None) is None:
            out["model_noise_vmax"] = out.pop("model_noise_amplitude")
            for k in [k for k in out if k.startswith("model_v_")]:
                out["model_noise_" + k[len("model_v_"):]] = out.pop(k)
    put("lattice", scene.lattice)
    put("load", scene.load)
    m = model_for(scene)
    out.update({"model_dx": m.dx, "model_dz": m.dz, "model_c0": m.c0})
    return out


def check_writable(path, overwrite=False, existing_ok=False):
    """Raise RunError unless `path` can be (over)written (see outputs.check_target);
    leaves nothing on disk. Returns the resolved path, the one to write."""
    real = resolve(path)
    check_target(path, real, overwrite=overwrite, existing_ok=existing_ok)
    return real


def write_h5(path, fill, key="output.path"):
    """Write any HDF5 file safely (outputs.write_h5), the path resolved first."""
    _write_h5(resolve(path), fill, key)


def write_result(path, scene, result, sections, status):
    """Write the whole result file atomically (root only) at `path`, already resolved."""
    _write_h5(path, lambda f: _write(f, scene, result, sections, status))


def check_format(f, path, what="--resume"):
    """Refuse a result file of another format or of a format version this code does not know."""
    fmt, version = f.attrs.get("format"), f.attrs.get("format_version")
    if isinstance(version, np.generic):
        version = version.item()
    if fmt != FORMAT:
        raise RunError(f"{what}: {path} is not an mcwave result file (format {fmt!r}); refusing to touch it")
    if version != FORMAT_VERSION:
        newer = isinstance(version, int) and version > FORMAT_VERSION
        shown = version if isinstance(version, int) else repr(version)
        raise RunError(f"{what}: {path} has format_version {shown}, "
                       f"{'newer than' if newer else 'unknown to'} this mcwave (which writes "
                       f"{FORMAT_VERSION}); refusing to touch it")


def _write(f, scene, result, sections, status):
    f.attrs.update({"format": FORMAT, "format_version": FORMAT_VERSION, "status": status,
                    "stop_reason": result.stop_reason, "title": scene.title, "model": scene.kind,
                    "seed": scene.ensemble.seed})
    f.attrs.update(provenance(result.n_ranks))
    f.attrs.update(scene_attrs(scene))
    d = f.create_dataset("scene", data=scene.text)
    d.attrs["source"] = scene.source
    t = f.create_group("timing")
    t.attrs.update(result.timings)
    t.attrs["note"] = "compile_s: numba compilation or cache load (max over ranks); run_s excludes it"
    e = f.create_group("ensemble")
    ens = scene.ensemble
    state = result.state
    e.attrs.update({"realisations": ens.realisations, "block": ens.block, "batch": ens.batch,
                    "n_blocks": ens.n_blocks, "groups": ens.groups, "blocks_done": state.blocks_done})
    write_group(e, {"group_blocks": Var(state.counts, ("group",), {
        "units": "1", "description": "blocks merged into each jackknife group (group g: blocks g, g + groups, ...)"})})
    _write_groups(f.create_group("groups"), state, {s.name: s.tally_dims for s in sections})
    rows = []
    for s in sections:
        g = f.create_group(s.name)
        g.attrs.update({k: v for k, v in s.attrs.items()})
        write_group(g, {k: v for name, q in s.quantities.items() for k, v in quantity_vars(name, q).items()},
                    coords=s.coords)
        rows += [(s.name, r.label, r.value, r.stderr, r.reference, r.note, r.exact) for r in s.rows]
    write_table(f, "summary", SUMMARY_COLUMNS, rows, "the summary table, one row per line")


def quantity_vars(name, q):
    """The variables of a Quantity: its estimate and, beside it, its standard error."""
    units = {k: v for k, v in (("units", q.units), ("scene_units", q.scene_units)) if v}
    attrs = {**units, "description": q.description}
    if q.n_samples is not None:
        attrs["n_samples"] = q.n_samples
    out = {name: Var(q.data, q.dims, attrs)}
    if q.stderr is not None:
        attrs.update({"stderr_method": q.method, "ancillary_variables": name + "_stderr"})
        out[name + "_stderr"] = Var(q.stderr, q.dims,
                                    {**units, "description": f"standard error of {name} ({q.method})"})
    return out


# ------------------------------------------------------------------ netCDF-4 variables


NOT_A_VARIABLE = "This is a netCDF dimension but not a netCDF variable."


class Var:
    """A variable to write: its data, the name of each axis (() for a scalar) and attributes."""

    __slots__ = ("data", "dims", "attrs")

    def __init__(self, data, dims=None, attrs=None):
        self.data, self.dims, self.attrs = data, dims, attrs or {}


def write_group(g, variables, coords=(), standalone=False):
    """Write {name: Var} into the new HDF5 group g as netCDF-4 variables, which h5netcdf
    and xarray read with named dimensions: a one-dimensional variable named after its own
    axis is that dimension's coordinate (an HDF5 dimension scale); every other variable's
    axes are attached to the scale of their name in g or in a group above it, or to a
    dimension without values made here (so a dimension needs no coordinate). `coords`
    names more variables that are coordinates (g's `coordinates` attribute, as xarray
    writes it). An axis whose name is missing, is a variable's, or is a dimension of
    another length is named <variable>_dim<i> (a file is never lost to a wrong
    declaration; the tests look for these names). standalone: g uses no dimension of the
    groups above it (nothing is looked up: the group tallies, a thousand of them)."""
    is_coord = {k: tuple(v.dims or ()) == (k,) and np.ndim(v.data) == 1 for k, v in variables.items()}
    scales = {k: None for k, c in is_coord.items() if not c}    # a variable's name is no dimension's
    for name in sorted(variables, key=lambda k: not is_coord[k]):
        v = variables[name]
        ds = dataset(g, name, v.data)
        if is_coord[name]:
            ds.make_scale(name)
            scales[name] = ds
        else:
            for i, dim in enumerate(_axis_names(name, v.dims, ds.ndim)):
                if dim not in scales:
                    scales[dim] = _dimension(g, dim, ds.shape[i], look=not standalone)
                scale = scales[dim]
                if scale is None or scale.shape != (ds.shape[i],):
                    scale = _dimension(g, f"{name}_dim{i}", ds.shape[i], look=False)
                ds.dims[i].attach_scale(scale)
        if v.attrs:
            ds.attrs.update(v.attrs)
    aux = [c for c in coords if c in variables and not is_coord[c]]
    if aux:
        g.attrs["coordinates"] = " ".join(aux)


def _axis_names(name, dims, ndim):
    dims = tuple(dims) if dims is not None else ()
    return dims if len(dims) == ndim else tuple(f"{name}_dim{i}" for i in range(ndim))


def _dimension(g, name, size, look=True):
    """The dimension scale `name` that g sees (its own or a group's above it; not looked
    for without `look`), or one of length `size` made in g without values (and without
    storage) if there is none; None if the name is taken by something else."""
    path = g.name
    while look:
        full = f"{path.rstrip('/')}/{name}"
        if full in g.file:
            obj = g.file[full]
            return obj if isinstance(obj, h5py.Dataset) and h5py.h5ds.is_scale(obj.id) else None
        if path == "/":
            break
        path = path.rsplit("/", 1)[0] or "/"
    dsid = h5py.h5d.create(g.id, name.encode(), h5py.h5t.IEEE_F32LE, h5py.h5s.create_simple((size,)))
    h5py.h5ds.set_scale(dsid, f"{NOT_A_VARIABLE}{size:10d}".encode())
    return h5py.Dataset(dsid)


def write_table(g, name, columns, rows, description):
    """A table as the group g/name of one variable per column over a `row` dimension:
    columns are (name, kind) with kind "str", "f8" or "?"."""
    t = g.create_group(name, track_order=True)
    t.attrs["description"] = description
    write_group(t, {c: Var(np.array([r[i] for r in rows], dtype=_COLUMN_DTYPES[kind]), ("row",))
                    for i, (c, kind) in enumerate(columns)})
    return t


def read_table(g):
    """A table written by write_table as a list of dicts (strings decoded)."""
    cols = {k: (v.asstr()[()] if h5py.check_string_dtype(v.dtype) else v[()]) for k, v in g.items()
            if not is_dimension(v)}
    n = len(next(iter(cols.values()))) if cols else 0
    return [{k: c[i].item() if isinstance(c[i], np.generic) else c[i] for k, c in cols.items()} for i in range(n)]


def is_dimension(ds):
    """Whether a dataset is a dimension without values (write_group), not a variable."""
    name = ds.attrs.get("NAME", b"")
    return NOT_A_VARIABLE in (name.decode("utf-8", "replace") if isinstance(name, bytes) else str(name))


_COLUMN_DTYPES = {"str": h5py.string_dtype(), "f8": np.float64, "?": np.bool_}
SUMMARY_COLUMNS = (("observable", "str"), ("label", "str"), ("value", "f8"), ("stderr", "f8"),
                   ("reference", "f8"), ("note", "str"), ("reference_exact", "?"))


def dataset(g, name, data):
    """A dataset in group g, compressed (gzip + shuffle, lossless) when it is bulky; text
    as UTF-8 strings."""
    data = np.asarray(data)
    if data.dtype.kind in "UO":
        data = np.array(data, dtype=h5py.string_dtype())
    if data.nbytes >= COMPRESS_BYTES and data.dtype.kind in "biuf":
        return g.create_dataset(name, data=data, compression="gzip", compression_opts=4, shuffle=True)
    return g.create_dataset(name, data=data)


def _write_groups(g, state, dims):
    """Every group's tally, group index first (zeros where a group has no block yet); the
    axes after it named by the observables' tally_dims ({obs: {tally name: dims}})."""
    from .observables.base import tally_name

    g.attrs["description"] = ("per jackknife group, <observable>/<tally>@<depth index>/: n (samples), mean "
                              "and m2 (sum of squared deviations from the mean), or counts, or maximum")
    full = state.ordered()
    if not full:
        return
    G, rows = state.ensemble.groups, np.flatnonzero(state.counts)
    for obs, tally in full[0].items():
        og = g.create_group(obs)
        for k, item in tally.items():
            kg = og.create_group(k)
            parts = [state.tallies[i][obs][k] for i in rows]
            tail = tuple(dims.get(obs, {}).get(tally_name(k), ()))
            if isinstance(item, Moments):
                fields = {"n": [p.n for p in parts], "mean": [p.mean for p in parts], "m2": [p.m2 for p in parts]}
            elif isinstance(item, Counts):
                fields = {"counts": [p.counts for p in parts]}
            else:
                fields = {"maximum": [p.values for p in parts]}
            out = {}
            for name, values in fields.items():
                values = np.asarray(values)
                full_rows = np.zeros((G,) + values.shape[1:], dtype=values.dtype)
                full_rows[rows] = values
                out[name] = Var(full_rows, ("group",) + (tail if name != "n" else ()))
            write_group(kg, out, standalone=True)


# ------------------------------------------------------------------ reading


FILE_FORMATS = (FORMAT, "mcwave-check", "mcwave-coverage", "mcwave-cost", "mcwave-mlmc")   # every file mcwave writes


def file_format(path):
    """The `format` attribute of an HDF5 file (None when it has none); RunError naming the
    path when it is not a readable HDF5 file."""
    try:
        with h5py.File(path, "r") as f:
            return f.attrs.get("format")
    except (OSError, ValueError) as e:
        raise RunError(f"{path}: not a readable HDF5 file ({e})") from None


def open_result(path, formats=(FORMAT,)):
    """Open a result file for reading, checking that it is one (or of one of `formats`)."""
    try:
        f = h5py.File(path, "r")
    except (OSError, ValueError) as e:
        raise RunError(f"{path}: not a readable HDF5 file ({e})") from None
    if f.attrs.get("format") not in formats:
        f.close()
        raise RunError(f"{path}: not an mcwave result file" if formats == (FORMAT,) else
                       f"{path}: not a file mcwave writes (format {', '.join(formats)})")
    return f


def read_groups(f, ensemble):
    """The group tallies of a result file written for `ensemble`, as a GroupTallies."""
    counts = f["ensemble/group_blocks"][()]
    rows = np.flatnonzero(counts).tolist()
    tallies = {g: {} for g in rows}
    for obs, og in f["groups"].items() if "groups" in f else ():
        for k, kg in og.items():
            if "counts" in kg:
                c = kg["counts"][()]
                make = lambda g: Counts(c[g])  # noqa: E731
            elif "maximum" in kg:
                m = kg["maximum"][()]
                make = lambda g: Extreme(m[g])  # noqa: E731
            else:
                n, mean, m2 = kg["n"][()], kg["mean"][()], kg["m2"][()]
                make = lambda g: Moments(int(n[g]), mean[g], m2[g])  # noqa: E731
            for g in rows:
                tallies[g].setdefault(obs, {})[k] = make(g)
    return GroupTallies(ensemble, counts, tallies)
