"""The check table as text, and the check file (HDF5)."""
import math

import numpy as np

from ..errors import RunError
from ..summary import aligned, fmt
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


def _write_tree(g, d):
    for k, v in d.items():
        if isinstance(v, dict):
            _write_tree(g.create_group(k), v)
        elif isinstance(v, str):
            g.attrs[k] = v
        else:
            a = np.asarray(v)
            if a.dtype == object:
                a = np.asarray(v, dtype=float)
            g.create_dataset(k, data=a)


def write_check(path, rows, data, timing, total, mode, plans, n_ranks):
    """The check file: /table (one row per line of the report), /checks/<name>/... (the
    arrays the plots need), /scenes/<label> (scene text and result file), timing."""
    import h5py

    from ..store import provenance, write_h5

    s = h5py.string_dtype()
    dt = np.dtype([("check", s), ("quantity", s), ("theory", s), ("prediction", "f8"), ("se_theory", "f8"),
                   ("measured", "f8"), ("stderr", "f8"), ("z", "f8"), ("verdict", s), ("reason", s),
                   ("role", s), ("time_s", "f8"), ("scene", s)])
    table = np.array([(r.check, r.quantity, r.theory, r.prediction, r.se_theory, r.measured, r.se, r.zscore,
                       r.verdict, r.reason, r.role, r.time_s, r.scene) for r in rows], dtype=dt)

    def fill(f):
        f.attrs.update({"format": FORMAT, "format_version": FORMAT_VERSION, "mode": mode, "total_s": total,
                        "z_agree": Z_AGREE})
        f.attrs.update(provenance(n_ranks))
        f.create_dataset("table", data=table)
        _write_tree(f.create_group("checks"), data)
        sg = f.create_group("scenes")
        for c, scenes in plans:
            for lab, plan in scenes:
                sc = plan.scene
                ds = sg.create_dataset(lab, data=sc.text)
                ds.attrs.update({"check": c.name, "result": sc.output,
                                 "wall_s": timing.get(c.name, {}).get("scenes", {}).get(lab, math.nan)})
        tg = f.create_group("timing")
        for k, v in timing.items():
            tg.attrs[k] = v["wall_s"]

    write_h5(path, fill, key="--output")
    return path


def read_table(path):
    """The rows of a check file as a list of dicts (for scripts and tests)."""
    import h5py

    with h5py.File(path, "r") as f:
        if f.attrs.get("format") != FORMAT:
            raise RunError(f"{path}: not an mcwave check file")
        t = f["table"][()]
    dec = lambda x: x.decode() if isinstance(x, bytes) else x  # noqa: E731
    return [{k: dec(row[k]) for k in t.dtype.names} for row in t]
