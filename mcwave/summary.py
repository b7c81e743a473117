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
    """The summary `mcwave show` prints for an open result file; RunError naming what is
    missing or malformed when the file is not a whole mcwave result. Text read from the
    file is printed with its control characters escaped."""
    try:
        return _describe_file(f)
    except _Missing as e:
        raise RunError(f"{f.filename}: not a complete mcwave result file: {e}") from None
    except (KeyError, TypeError, ValueError, IndexError, AttributeError, OSError) as e:
        raise RunError(f"{f.filename}: damaged mcwave result file ({type(e).__name__}: {e})") from None


class _Missing(Exception):
    pass


def _need(obj, name, where):
    if name not in obj:
        raise _Missing(f"{where}{name} is missing")
    return obj[name]


def _describe_file(f):
    a = f.attrs
    for name in ("model", "status", "stop_reason", "seed", "n_ranks"):
        _need(a, name, "attribute /")
    for name in ("timing", "ensemble", "summary"):
        _need(f, name, "/")
    t = f["timing"].attrs
    e = f["ensemble"].attrs
    for name in ("blocks_done", "n_blocks", "block"):
        _need(e, name, "attribute /ensemble/")
    v = {k: _s(a.get(k, "?")) for k in ("mcwave_version", "numpy_version", "numba_version", "mpi4py_version",
                                         "h5py_version", "mpi_library", "created", "host")}
    num = lambda k: float(t.get(k, math.nan))
    out = [f"{printable(f.filename)}: {_s(a.get('title', '')) or '(untitled)'}",
           f"  model {_s(a['model'])}, status {_s(a['status'])} ({_s(a['stop_reason'])}), seed {_s(a['seed'])}",
           f"  {_s(e['blocks_done'])}/{_s(e['n_blocks'])} blocks of {_s(e['block'])} realisations "
           f"({_s(t.get('realisations', 0))} done) in {_s(e.get('groups', '?'))} "
           f"jackknife groups, on {_s(a['n_ranks'])} rank(s)",
           f"  wall {num('wall_s'):.2f} s, compile {num('compile_s'):.2f} s, "
           f"{num('site_updates_per_s'):.3g} site updates/s",
           f"  mcwave {v['mcwave_version']}, numpy {v['numpy_version']}, numba {v['numba_version']}, "
           f"mpi4py {v['mpi4py_version']}, h5py {v['h5py_version']}; {v['mpi_library']}",
           f"  created {v['created']} on {v['host']}", ""]
    summary = f["summary"][()]
    rows = [(_s(r["observable"]), _s(r["label"]), float(r["value"]), float(r["stderr"]), float(r["reference"]),
             _s(r["note"]), bool(r["reference_exact"]) if "reference_exact" in r.dtype.names else False)
            for r in summary]
    out.append(table(rows) if rows else "(no estimates)")
    out.append("")
    out.append("datasets:")
    for name in f:
        if name in ("scene", "timing", "ensemble", "groups", "summary") or not hasattr(f[name], "items"):
            continue
        for k, ds in f[name].items():
            if k.endswith("_stderr") or not hasattr(ds, "shape"):
                continue
            err = " +- stderr" if f"{k}_stderr" in f[name] else ""
            out.append(f"  /{printable(name)}/{printable(k)} {ds.shape}{err} [{_s(ds.attrs.get('units', ''))}] "
                       f"{_s(ds.attrs.get('description', ''))}")
    return "\n".join(out)


def _s(x):
    """A value read from a file as printable text."""
    return printable(x.decode("utf-8", "replace") if isinstance(x, bytes) else str(x))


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
