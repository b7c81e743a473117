"""Readable text for the terminal: the summary of a run or of a result file."""
import math


def fmt(value, err=math.nan):
    """'value +- err' with the error to two significant digits."""
    if value is None or not math.isfinite(value):
        return "nan"
    if not math.isfinite(err) or err <= 1e-12 * abs(value):
        return f"{value:.6g}"
    digits = max(0, 1 - int(math.floor(math.log10(err))))
    return f"{value:.{digits}f} +- {err:.2g}"


def table(rows):
    """Rows (observable, label, value, stderr, reference, note, exact) as aligned text; an
    exact reference (the estimate's expectation) is marked '='."""
    lines = []
    head = ("observable", "quantity", "estimate", "reference", "note")
    body = [(o, lab, fmt(v, e), "" if not math.isfinite(r) else ("= " if exact else "") + f"{r:.6g}", note)
            for o, lab, v, e, r, note, exact in rows]
    widths = [max(len(str(x[i])) for x in [head] + body) for i in range(len(head))]
    for x in [head] + body:
        lines.append("  ".join(str(c).ljust(w) for c, w in zip(x, widths)).rstrip())
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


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
    """The summary `mcwave show` prints for an open result file."""
    a = f.attrs
    t = f["timing"].attrs
    e = f["ensemble"].attrs
    out = [f"{f.filename}: {a.get('title') or '(untitled)'}",
           f"  model {a['model']}, status {a['status']} ({a['stop_reason']}), seed {a['seed']}",
           f"  {e['blocks_done']}/{e['n_blocks']} blocks of {e['block']} realisations "
           f"({t.get('realisations', 0)} done) on {a['n_ranks']} rank(s)",
           f"  wall {t.get('wall_s', math.nan):.2f} s, compile {t.get('compile_s', math.nan):.2f} s, "
           f"{t.get('site_updates_per_s', math.nan):.3g} site updates/s",
           f"  mcwave {a['mcwave_version']}, numpy {a['numpy_version']}, numba {a['numba_version']}, "
           f"mpi4py {a['mpi4py_version']}, h5py {a['h5py_version']}; {a['mpi_library']}",
           f"  created {a['created']} on {a['host']}", ""]
    rows = [(r["observable"].decode() if isinstance(r["observable"], bytes) else r["observable"],
             _s(r["label"]), float(r["value"]), float(r["stderr"]), float(r["reference"]), _s(r["note"]),
             bool(r["reference_exact"]) if "reference_exact" in r.dtype.names else False)
            for r in f["summary"][()]]
    out.append(table(rows) if rows else "(no estimates)")
    out.append("")
    out.append("datasets:")
    for name in f:
        if name in ("scene", "timing", "ensemble", "blocks", "summary"):
            continue
        for k, ds in f[name].items():
            if k.endswith("_stderr"):
                continue
            err = " +- stderr" if f"{k}_stderr" in f[name] else ""
            out.append(f"  /{name}/{k} {ds.shape}{err} [{ds.attrs.get('units', '')}] "
                       f"{ds.attrs.get('description', '')}")
    return "\n".join(out)


def _s(x):
    return x.decode() if isinstance(x, bytes) else str(x)
