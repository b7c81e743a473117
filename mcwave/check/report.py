"""The check table as text, and the check file (HDF5)."""
import math

import numpy as np

from ..errors import RunError
from ..summary import aligned, fmt, shown_rows
from .core import AGREES, DISAGREES, FORMAT, FORMAT_VERSION, MEASURED, OUTSIDE, TRUNCATION_FRACTION, Z_AGREE


def _fmt_pred(p, e):
    """A prediction with as many decimals as its measurement shows."""
    if not math.isfinite(p):
        return "-"
    return fmt(p, e).split(" +- ")[0]


def _table(rows, with_time=True):
    head = ("check", "quantity", "theory", "prediction", "measured", "z", "verdict") + (("time",) if with_time else ())
    body = []
    for r in rows:
        z = r.zscore
        zs = "-" if not math.isfinite(z) and not math.isinf(z) else f"{z:+.2f}"
        body.append((r.check, r.quantity, r.theory, _fmt_pred(r.prediction, r.se), fmt(r.measured, r.se),
                     zs if r.role != "measurement" else "-", r.verdict) +
                    ((f"{r.time_s:.1f} s",) if with_time else ()))
    return aligned(head, body)


def report(rows, timing, total, mode, n_ranks):
    """The text mcwave check prints."""
    checks = [r for r in rows if r.role != "reference"]
    refs = [r for r in rows if r.role == "reference"]
    out = [f"mcwave check ({mode} suite, {n_ranks} rank(s)): simulation against theory; "
           f"agrees if |z| < {Z_AGREE:g}",
           f"z = (measured - prediction)/se; outside range: a validity condition fails (reasons below; a "
           f"truncated theory needs its next order <= {TRUNCATION_FRACTION:g} se);",
           "time: the row's own scene in sweeps, else its whole check (scenes and analysis)", ""]
    out += _table(checks)
    notes = [r for r in checks if r.reason and r.verdict in (OUTSIDE, DISAGREES)]
    if notes:
        out += ["", "outside range / disagreements:"]
        out += [f"  {r.check}: {r.quantity} [{r.theory}]: {r.reason}" for r in notes]
    if refs:
        out += ["", "docs/physics.md's continuum formulas against the same measurements "
                    "(superseded by the grid theory):"]
        out += _table(refs, with_time=False)
    counts = {v: sum(r.verdict == v for r in checks) for v in (AGREES, DISAGREES, OUTSIDE, MEASURED)}
    out += ["", "time per check: " + ", ".join(f"{k} {v['wall_s']:.1f} s" for k, v in timing.items()),
            f"{counts[AGREES]} agree, {counts[DISAGREES]} disagree, {counts[OUTSIDE]} outside range, "
            f"{counts[MEASURED]} measured without theory; total {total:.1f} s"]
    return "\n".join(out)


TABLE_COLUMNS = (("check", "str"), ("quantity", "str"), ("theory", "str"), ("prediction", "f8"),
                 ("se_theory", "f8"), ("measured", "f8"), ("stderr", "f8"), ("z", "f8"), ("verdict", "str"),
                 ("reason", "str"), ("role", "str"), ("time_s", "f8"), ("scene", "str"))


def _write_tree(g, d, check):
    """A check's data: text as attributes, arrays as variables with the check's dims."""
    from ..store import Var, write_group

    arrays = {}
    for k, v in d.items():
        if isinstance(v, dict):
            _write_tree(g.create_group(k), v, check)
        elif isinstance(v, str):
            g.attrs[k] = v
        else:
            a = np.asarray(v)
            arrays[k] = Var(np.asarray(v, dtype=float) if a.dtype == object else a, check.dims.get(k))
    write_group(g, arrays, coords=check.coords)


def write_check(path, rows, data, timing, total, mode, plans, n_ranks):
    """The check file: /table (one row per line of the report), /checks/<name>/... (the
    arrays the plots need), /scenes/<label> (scene text and result file), timing."""
    from ..store import provenance, write_h5, write_table

    table = [(r.check, r.quantity, r.theory, r.prediction, r.se_theory, r.measured, r.se, r.zscore, r.verdict,
              r.reason, r.role, r.time_s, r.scene) for r in rows]
    checks = {c.name: c for c, _ in plans}

    def fill(f):
        f.attrs.update({"format": FORMAT, "format_version": FORMAT_VERSION, "mode": mode, "total_s": total,
                        "z_agree": Z_AGREE})
        f.attrs.update(provenance(n_ranks))
        write_table(f, "table", TABLE_COLUMNS, table, "the check table, one row per line of the report")
        cg = f.create_group("checks")
        for name, d in data.items():
            _write_tree(cg.create_group(name), d, checks[name])
        sg = f.create_group("scenes")
        for c, scenes in plans:
            for lab, plan in scenes:
                sc = plan.scene
                ds = sg.create_dataset(lab, data=sc.text)
                ds.attrs.update({"check": c.name, "result": sc.output,
                                 "wall_s": timing.get(c.name, {}).get("scenes", {}).get(lab, math.nan)})
        tg = f.create_group("timing", track_order=True)
        for k, v in timing.items():
            tg.attrs[k] = v["wall_s"]

    write_h5(path, fill, key="--output")
    return path


def read_table(path):
    """The rows of a check file as a list of dicts (for scripts and tests)."""
    import h5py

    from ..store import read_table

    with h5py.File(path, "r") as f:
        if f.attrs.get("format") != FORMAT:
            raise RunError(f"{path}: not an mcwave check file")
        return read_table(f["table"])


def describe(f):
    """What `mcwave show` prints for a check file: the report as the check printed it."""
    from types import SimpleNamespace

    from ..store import read_table
    from ..summary import file_header, shown, variable_lines

    a = f.attrs
    rows = [SimpleNamespace(**r, se=r["stderr"], zscore=r["z"]) for r in shown_rows(read_table(f["table"]))]
    timing = {k: {"wall_s": float(v)} for k, v in f["timing"].attrs.items()}
    text = report(rows, timing, float(a["total_s"]), shown(a["mode"]), int(a["n_ranks"]))
    return "\n".join(file_header(f, f"mcwave check file (format_version {shown(a.get('format_version', 1))})")
                     + ["", text, "", "arrays:"] + variable_lines(f["checks"]))
