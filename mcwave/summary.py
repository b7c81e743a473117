"""Readable text for the terminal: the summary of a run or of a result file, and whether
stderr reaches a person (progress lines)."""
import math
import os
import sys

from .errors import RunError, printable


def fmt(value, err=math.nan):
    """'value +- err' with the error to two significant digits."""
    if value is None or not math.isfinite(value):
        return "nan"
    if not math.isfinite(err) or err <= 1e-12 * abs(value):
        return f"{value:.6g}"
    digits = max(0, 1 - int(math.floor(math.log10(err))))
    return f"{value:.{digits}f} +- {err:.2g}"


def aligned(head, rows, indent=""):
    """A text table as lines: columns left-aligned two spaces apart, a dashed rule under the
    head (the one table layout of run, check and bench)."""
    head = [str(c) for c in head]
    rows = [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in [head] + rows) for i in range(len(head))]
    line = lambda r: indent + "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip()
    return [line(head), indent + "  ".join("-" * w for w in widths)] + [line(r) for r in rows]


def table(rows):
    """Rows (observable, label, value, stderr, reference, note, exact) as aligned text; an
    exact reference (the estimate's expectation) is marked '='."""
    head = ("observable", "quantity", "estimate", "reference", "note")
    body = [(o, lab, fmt(v, e), "" if not math.isfinite(r) else ("= " if exact else "") + f"{r:.6g}", note)
            for o, lab, v, e, r, note, exact in rows]
    return "\n".join(aligned(head, body))


def run_header(scene, result):
    t = result.timings
    return (f"{scene.title or scene.source}\n"
            f"  model {scene.kind}, width {scene.lattice.width}, depth {scene.lattice.depth}, "
            f"{t['realisations']} realisations on {result.n_ranks} rank(s), {result.stop_reason}\n"
            f"  wall {t['wall_s']:.2f} s (compile {t['compile_s']:.2f} s), "
            f"{t['site_updates_per_s']:.3g} site updates/s ({t['site_updates_per_s_per_rank']:.3g} per rank)\n"
            f"  -> {scene.output}")


def section_rows(sections):
    return [(s.name, r.label, r.value, r.stderr, r.reference, r.note, r.exact) for s in sections for r in s.rows]


def describe_file(f):
    """The text `mcwave show` prints for an open file mcwave wrote (store.FILE_FORMATS):
    a run's summary, or the report of a check, coverage or cost run; RunError naming what
    is missing or malformed when the file is not whole. Text read from the file is printed
    with its control characters escaped."""
    from .store import FORMAT

    fmt = f.attrs.get("format")
    what = {FORMAT: "result"}.get(fmt, str(fmt).replace("mcwave-", ""))
    try:
        if fmt == FORMAT:
            return _describe_result(f)
        from . import cost, mlmc
        from .check import coverage
        from .check.core import FORMAT_VERSION as CHECK_VERSION
        from .check.report import describe as check  # (mcwave.check.report is also a function)

        version, describe = {"mcwave-check": (CHECK_VERSION, check),
                             "mcwave-coverage": (coverage.FORMAT_VERSION, coverage.describe),
                             "mcwave-cost": (cost.FORMAT_VERSION, cost.describe),
                             "mcwave-mlmc": (mlmc.FORMAT_VERSION, mlmc.describe)}[fmt]
        if f.attrs.get("format_version", 1) != version:
            raise RunError(f"{f.filename}: an mcwave {what} file of format_version "
                           f"{shown(f.attrs.get('format_version', 1))}; this mcwave shows version {version}")
        return describe(f)
    except _Missing as e:
        raise RunError(f"{f.filename}: not a complete mcwave {what} file: {e}") from None
    except (KeyError, TypeError, ValueError, IndexError, AttributeError, OSError) as e:
        raise RunError(f"{f.filename}: damaged mcwave {what} file ({type(e).__name__}: {e})") from None


class _Missing(Exception):
    pass


def _need(obj, name, where):
    if name not in obj:
        raise _Missing(f"{where}{name} is missing")
    return obj[name]


def file_header(f, what):
    """The first lines of every `mcwave show`: the file, what it is, and where it comes from."""
    a = f.attrs
    v = {k: shown(a.get(k, "?")) for k in ("mcwave_version", "numpy_version", "numba_version", "mpi4py_version",
                                         "h5py_version", "mpi_library", "created", "host")}
    return [f"{printable(f.filename)}: {what}",
            f"  mcwave {v['mcwave_version']}, numpy {v['numpy_version']}, numba {v['numba_version']}, "
            f"mpi4py {v['mpi4py_version']}, h5py {v['h5py_version']}; {v['mpi_library']}",
            f"  created {v['created']} on {v['host']}"]


def _describe_result(f):
    a = f.attrs
    for name in ("model", "status", "stop_reason", "seed", "n_ranks"):
        _need(a, name, "attribute /")
    for name in ("timing", "ensemble", "summary"):
        _need(f, name, "/")
    t = f["timing"].attrs
    e = f["ensemble"].attrs
    for name in ("blocks_done", "n_blocks", "block"):
        _need(e, name, "attribute /ensemble/")
    status, reason = shown(a["status"]), shown(a["stop_reason"])
    num = lambda k: float(t.get(k, math.nan))
    head = file_header(f, shown(a.get("title", "")) or "(untitled)")
    out = [head[0],
           f"  model {shown(a['model'])}, status {status}{f' ({reason})' if reason not in ('', status) else ''}, "
           f"seed {shown(a['seed'])}",
           f"  {shown(e['blocks_done'])}/{shown(e['n_blocks'])} blocks of {shown(e['block'])} realisations "
           f"({shown(t.get('realisations', 0))} done) in {shown(e.get('groups', '?'))} "
           f"jackknife groups, on {shown(a['n_ranks'])} rank(s)",
           f"  wall {num('wall_s'):.2f} s, compile {num('compile_s'):.2f} s, "
           f"{num('site_updates_per_s'):.3g} site updates/s", *head[1:], ""]
    rows = [(shown(r["observable"]), shown(r["label"]), float(r["value"]), float(r["stderr"]), float(r["reference"]),
             shown(r["note"]), bool(r["reference_exact"])) for r in _summary_rows(f["summary"])]
    out.append(table(rows) if rows else "(no estimates)")
    out += ["", "datasets:"]
    for name in f:
        if name not in ("scene", "timing", "ensemble", "groups", "summary") and hasattr(f[name], "items"):
            out += variable_lines(f[name], recurse=False)
    return "\n".join(out)


def _summary_rows(g):
    """The rows of /summary: a group of columns (format 3), or the compound table of format 2."""
    from .store import SUMMARY_COLUMNS, read_table

    if hasattr(g, "items"):
        for c, _ in SUMMARY_COLUMNS:
            _need(g, c, "/summary/")
        return read_table(g)
    return [{k: r[k] for k in r.dtype.names} | {"reference_exact": bool(r["reference_exact"])
            if "reference_exact" in r.dtype.names else False} for r in g[()]]


def variable_lines(g, recurse=True, indent="  "):
    """One line per variable under group g (its subgroups too with recurse), as
    '/path (dim: size, ...) +- stderr [units] description'; standard errors and dimensions
    without values are not listed on their own."""
    from .store import is_dimension

    out = []
    for k, obj in g.items():
        if hasattr(obj, "items"):
            out += variable_lines(obj, recurse, indent) if recurse else []
            continue
        if (k.endswith("_stderr") and k[:-len("_stderr")] in g) or is_dimension(obj):
            continue
        err = " +- stderr" if f"{k}_stderr" in g else ""
        units = shown(obj.attrs.get("scene_units", obj.attrs.get("units", "")))
        axes = ", ".join(f"{d}: {n}" for d, n in zip(dims(obj), obj.shape))
        out.append(f"{indent}{printable(obj.name)} ({axes}){err}{f' [{units}]' if units else ''} "
                   f"{shown(obj.attrs.get('description', ''))}".rstrip())
    return out


def dims(ds):
    """The dimension names of a dataset written by store.write_group (its own name for a
    coordinate)."""
    names = []
    for i in range(ds.ndim):
        scales = ds.dims[i].values()
        names.append(scales[-1].name.rsplit("/", 1)[-1] if scales else ds.name.rsplit("/", 1)[-1])
    return names


def shown(x):
    """A value read from a file as printable text."""
    return printable(x.decode("utf-8", "replace") if isinstance(x, bytes) else str(x))


def shown_rows(rows):
    """Rows read from a file (dicts) with their text printable (shown)."""
    return [{k: shown(v) if isinstance(v, (str, bytes)) else v for k, v in r.items()} for r in rows]


MPI_LAUNCHERS = ("mpiexec", "mpirun", "orterun", "prterun")


def stderr_is_terminal():
    """Whether progress lines reach a person: stderr is a terminal, or, under an MPI
    launcher (which hands each rank a pipe), the launcher's own stderr is one (Linux)."""
    if sys.stderr.isatty():
        return True
    if not any(k in os.environ for k in ("PMI_RANK", "OMPI_COMM_WORLD_RANK")):
        return False
    pid = os.getppid()
    for _ in range(4):                    # rank -> proxy -> launcher
        try:
            with open(f"/proc/{pid}/comm") as f:
                name = f.read().strip()
            with open(f"/proc/{pid}/stat") as f:
                parent = int(f.read().rsplit(")", 1)[1].split()[1])
            if name.startswith(MPI_LAUNCHERS):
                return os.readlink(f"/proc/{pid}/fd/2").startswith(("/dev/pts/", "/dev/tty"))
        except (OSError, ValueError, IndexError):
            return False
        pid = parent
    return False
