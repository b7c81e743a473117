"""`mcwave cost SCENE`: what accuracy costs in time, measured on the scene itself.

1. Statistical error against realisations and core-seconds: the scene runs once, one
   block per jackknife group (up to MAX_COST_GROUPS); its groups, cut into disjoint
   sets of 1, 2, 4, ... groups, give independent estimates whose scatter is the error at
   that number of realisations; it is fitted to N^rate (rate = -1/2 for a healthy
   estimator) and converted to core-seconds with the measured time per realisation
   (compile time excluded).
2. Discretisation error (wave equation): the scene is rerun with the grid refined by
   f = 1, 2, 4 at fixed physics: dx/f, and width, depth, recorded depths, noise cells
   `ell`, noise time `tau` and the point load's width all times f. Noise is drawn per
   (cell, noise layer), so every grid sees the *same* medium realisation by
   realisation, and the differences between grids, which share that medium's
   fluctuations, are measured more precisely than the estimates themselves (a paired
   jackknife over the jackknife groups). Richardson's rule gives
   the order p, the continuum value and each grid's error.
3. The table: for a range of target errors eps, the grid needed (discretisation error
   below eps/sqrt 2) and the realisations needed (standard error below eps/sqrt 2),
   and so the core-seconds an answer to eps costs.

Everything is stored in an HDF5 file that `mcwave plot` draws.
"""
import math
import os
import time
import tomllib

import numpy as np

from . import progress, signals, tomlw
from .ensemble import RunOptions, collective
from .errors import RunError
from .observables.base import jackknife_groups
from .plan import prepare
from .runner import run_scene
from .scene import load_scene, parse_scene
from .store import Var, check_writable, provenance, read_table, write_group, write_h5, write_table

LEVELS = (1, 2, 4)
MAX_COST_GROUPS = 1024   # cost runs one block per jackknife group, up to this many groups
DEFAULT_EPS = (1e-2, 1e-3, 1e-4)     # relative errors


def configure(p):
    p.add_argument("scene", help="the scene whose estimates to cost")
    p.add_argument("--quick", action="store_true",
                   help="a quarter of the realisations and two grids: a rough answer in a fraction of the time")
    p.add_argument("--output", help="result file (default results/cost-<scene>.h5)")
    p.add_argument("--force", action="store_true", help="overwrite existing cost files")
    p.add_argument("--eps", type=float, nargs="+", help="target errors for the table (default 3e-2 ... 1e-4)")
    progress.add_option(p)


def scalar_quantities(plan, sections):
    """The scalar estimates a scene offers, as (observable, name, index): each
    observable's headline (ray speeds, widths, <v^2>, beta, negative fractions,
    correlation peaks)."""
    by_name = {s.name: s for s in sections}
    return [(o.name, name, i) for o in plan.observables if o.name in by_name
            for name, i, _ in o.headline(by_name[o.name])]


def label(q):
    return f"{q[0]}.{q[1]}" + ("" if q[1] in ("c_R", "peak_speed") else "[bottom]" if q[2] == -1 else f"[{q[2]}]")


def pick(sections, q):
    """(value, stderr) of quantity q from a list of Sections."""
    s = next(x for x in sections if x.name == q[0]).quantities[q[1]]
    return float(np.atleast_1d(s.data)[q[2]]), float(np.atleast_1d(s.stderr)[q[2]])


# ------------------------------------------------------------------ statistics


def statistical_curves(plan, result, sections, quantities):
    """The error of each quantity as a function of the number of realisations, measured
    as the scatter of independent estimates: the jackknife groups (one block each, see
    refined_text) are cut into disjoint sets of k = 1, 2, 4, ... groups (at least 4
    sets), each set gives an estimate, and their standard deviation is the error at N = k
    groups' realisations. Returns (N[k], error[q, k], m[k]) with m the number of
    independent estimates behind each error (the full run's own jackknife error, from its
    `sections`, is the last column)."""
    from .runner import finalize_groups

    groups = result.ordered()
    per_group = result.state.realisations() / len(groups)
    ns, cols, ms = [], [], []
    k = 1
    while len(groups) // k >= 4:
        sets = [groups[g * k:(g + 1) * k] for g in range(len(groups) // k)]
        est = np.array([[pick(finalize_groups(plan, grp), q)[0] for grp in sets] for q in quantities])
        ns.append(k * per_group)
        cols.append(est.std(axis=1, ddof=1))
        ms.append(len(sets))
        k *= 2
    ns.append(float(result.state.realisations()))
    cols.append(np.array([pick(sections, q)[1] for q in quantities]))
    ms.append(len(groups))
    return np.array(ns, dtype=float), np.stack(cols, axis=1), np.array(ms)


def fit_rate(n, err, m=None):
    """Slope of log error against log N, weighted by how well each error is known (an
    error estimated from m independent estimates has relative uncertainty
    1/sqrt(2 (m - 1))), with its standard error. Without m, unweighted."""
    n, err = np.asarray(n, float), np.asarray(err, float)
    m = np.full(n.shape, 1e6) if m is None else np.asarray(m, float)
    ok = np.isfinite(err) & (err > 0) & (m >= 2)
    if ok.sum() < 3:
        return math.nan, math.nan
    x, y = np.log(n[ok]), np.log(err[ok])
    w = 2.0 * (m[ok] - 1.0)                    # 1 / var(log error)
    A = np.vstack([x, np.ones_like(x)]).T
    cov = np.linalg.inv(A.T @ (A * w[:, None]))
    coef = cov @ (A.T @ (w * y))
    return float(coef[0]), float(math.sqrt(cov[0, 0]))


# ------------------------------------------------------------------ refinement


def refined_text(scene, f, realisations, output, seed=None, header=None):
    """Scene text with the grid refined f times at fixed physics (wave equation; f = 1
    leaves the scene as it is), `realisations` and the result written to `output`
    (and `seed` for ensemble.seed, when given)."""
    if f != 1 and scene.kind != "wave":
        raise RunError(f"{scene.source}: only the wave equation has a grid to refine")
    d = tomllib.loads(scene.text)
    lat, model = d["lattice"], d["model"]
    load, obs = d.get("load", {}), d.get("observables", {})
    changes = {"lattice.width": int(lat["width"]) * f, "lattice.depth": int(lat["depth"]) * f,
               "ensemble.realisations": realisations,
               "ensemble.groups": min(-(-realisations // scene.ensemble.block), MAX_COST_GROUPS),  # one block each
               "output": {"path": output}, "run": None}
    if seed is not None:
        changes["ensemble.seed"] = seed
    if f > 1:
        changes["model.dx"] = float(model.get("dx", 1.0)) / f
    noise = model.get("noise")
    if isinstance(noise, dict):
        changes["model.noise.ell"] = int(noise.get("ell", 1)) * f
        if noise.get("tau", 1) != "frozen":
            changes["model.noise.tau"] = int(noise.get("tau", 1)) * f
    if "point_width" in load:
        changes["load.point_width"] = float(load["point_width"]) * f
    if "depths" in obs:
        changes["observables.depths"] = [int(n) * f for n in obs["depths"]]
    header = header or f"{scene.source} refined x{f} by mcwave cost (same physics, dx/{f})"
    return tomlw.derive(d, changes, header=header)


def paired_differences(plans, states, q):
    """Q(f) and Q(f) - Q(2f) with jackknife errors over the groups the grids share (the
    grids run the same ensemble, so group g holds the same realisation ids on each); `states`:
    each grid's ensemble state (Result.state, or a file's store.read_groups)."""
    ids = [g for g in range(states[0].ensemble.groups)
           if all(st.ensemble.groups == states[0].ensemble.groups and st.counts[g] == states[0].counts[g] > 0
                  for st in states)]
    obs = q[0]

    def estimator(merged_groups):
        vals = []
        for plan, tallies in zip(plans, merged_groups):
            o = plan.observable(obs)
            s = o.finalize(tallies, [tallies])
            vals.append(float(np.atleast_1d(s.quantities[q[1]].data)[q[2]]))
        return np.array(vals + [a - b for a, b in zip(vals[:-1], vals[1:])])

    joined = [{level: st.tallies[g][obs] for level, st in enumerate(states)} for g in ids]
    return jackknife_groups(joined, lambda merged: estimator([merged[level] for level in range(len(states))]))


SCHEME_ORDER = 2   # the leapfrog's formal order, assumed when only two grids were run


def richardson(values, diffs, diff_err):
    """Order p, continuum value and each grid's error from successive differences
    d_f = Q(f) - Q(2f) (grids refined by 2). Three or more grids measure p from d1/d2;
    with two, p = SCHEME_ORDER is assumed. None where a difference is not resolved
    (|d| < 2 stderr) or the differences do not shrink."""
    if not diffs or not all(abs(d) > 2 * e for d, e in zip(diffs, diff_err)):
        return None
    if len(diffs) >= 2:
        ratio = diffs[0] / diffs[1]
        if ratio <= 1.0:
            return None
        p, measured = math.log(ratio) / math.log(2.0), True
    else:
        p, measured = float(SCHEME_ORDER), False
    q_inf = values[-1] - diffs[-1] / (2.0**p - 1.0)
    return p, q_inf, [v - q_inf for v in values], measured


# ------------------------------------------------------------------ driver


def main(args, comm):
    root = comm.Get_rank() == 0
    scene = load_scene(args.scene)
    name = os.path.splitext(os.path.basename(args.scene))[0]
    out = args.output or os.path.join("results", f"cost-{name}.h5")
    work = os.path.splitext(out)[0]
    eps_list = tuple(args.eps) if args.eps else DEFAULT_EPS
    if any(not e > 0 for e in eps_list):
        raise RunError("--eps: target errors must be positive")
    collective(comm, lambda: check_writable(out, overwrite=args.force) if root else None)
    quick = args.quick
    ens = scene.ensemble
    n_stat = max(ens.realisations // 4, 8 * ens.block) if quick else ens.realisations
    texts = [("statistics", refined_text(scene, 1, n_stat, os.path.join(work, "stat.h5")), scene.source)]
    levels = (LEVELS[:2] if quick else LEVELS) if scene.kind == "wave" else ()
    n_disc = max(min(n_stat // 2, 64 * ens.block), 16 * ens.block)
    texts += [(f"grid x{f}", refined_text(scene, f, n_disc, os.path.join(work, f"grid{f}.h5")), f"{scene.source} x{f}")
              for f in levels]
    # every run's scene checked on every rank before any work
    plans = collective(comm, lambda: [prepare(parse_scene(text, source=source)) for _, text, source in texts])
    stages = progress.stages_for(root, args.progress, "cost", [(lab, progress.work(p))
                                                               for (lab, _, _), p in zip(texts, plans)])
    t0 = time.perf_counter()
    runs = []
    with stages:
        for i, p in enumerate(plans):
            runs.append(run_scene(p, comm, RunOptions(checkpoint_every=1e9, progress=stages.begin(i)), force=True))
            signals.stop_if_caught(comm, "mcwave cost interrupted; no cost file written")
    rep = None
    if root:
        rep = _statistics(*runs[0])
        if levels:
            rep["disc"] = _discretisation(runs[1:], levels, rep["quantities"])
    if root:
        rep["eps"] = eps_list
        rep["table"] = _table(rep, eps_list)
        rep["wall_s"] = time.perf_counter() - t0
        _write(out, scene, rep, comm.Get_size())
        print(report_text(scene.source, scene.kind, rep))
        print(f"\n-> {out}")
    return 0


def _statistics(plan, result, sections):
    t = result.timings
    core_s = t["run_s"] * result.n_ranks / max(t["realisations"] - t.get("realisations_resumed", 0), 1)
    qs = scalar_quantities(plan, sections)
    n, errs, m = statistical_curves(plan, result, sections, qs)
    rates = [fit_rate(n, errs[i], m) for i in range(len(qs))]
    vals = [pick(sections, q) for q in qs]
    return {"quantities": qs, "labels": [label(q) for q in qs], "n": n, "errs": errs, "rates": rates, "values": vals,
            "core_s_per_realisation": core_s, "realisations": t["realisations"], "n_ranks": result.n_ranks}


def _discretisation(runs, levels, quantities):
    plans = [r[0] for r in runs]
    results = [r[1] for r in runs]
    costs = [r[1].timings["run_s"] * r[1].n_ranks / r[1].timings["realisations"] for r in runs]
    out = {"levels": list(levels), "core_s_per_realisation": costs, "quantities": {}}
    for q in quantities:
        if q[0] != "response":
            continue
        est, err = paired_differences(plans, [r.state for r in results], q)
        k = len(levels)
        values, diffs, diff_err = list(est[:k]), list(est[k:]), list(err[k:])
        out["quantities"][label(q)] = {"values": values, "stderr": list(err[:k]), "diffs": diffs,
                                       "diff_stderr": diff_err, "richardson": richardson(values, diffs, diff_err)}
    return out


def _table(rep, eps_list):
    """For each scalar quantity and relative target error eps (error eps |value|): the
    grid factor, the realisations and the core-seconds it takes. With a grid, the error
    budget is split evenly: discretisation and statistics each eps/sqrt 2."""
    rows = []
    c1 = rep["core_s_per_realisation"]
    disc = rep.get("disc")
    for i, q in enumerate(rep["quantities"]):
        value, err = rep["values"][i]
        sigma = err * math.sqrt(rep["realisations"])          # spread of one realisation
        if not (math.isfinite(sigma) and sigma > 0):
            continue
        d = disc["quantities"].get(label(q)) if disc else None
        for eps in eps_list:
            eps_abs = eps * abs(value)
            f, cost_per = 1.0, c1
            note = ""
            if d is not None:
                rich = d["richardson"]
                if rich is not None:
                    p, _, errors, measured = rich
                    e1 = abs(errors[0])
                    f = max(1.0, (e1 / (eps_abs / math.sqrt(2))) ** (1.0 / p))
                    note = f"grid error {e1:.2g} h^{p:.2f}" + ("" if measured else " (order assumed)")
                else:
                    bound = 2 * max(d["diff_stderr"])
                    note = f"grid error < {bound:.2g} (not resolved)"
                cost_per = c1 * f**2
            n = (sigma / (eps_abs / math.sqrt(2) if d is not None else eps_abs)) ** 2
            rows.append((label(q), eps, f, n, n * cost_per, note))
    return rows


def report_text(source, kind, rep):
    """The report of `mcwave cost` (and of `mcwave show` on its file, from read_report)."""
    lines = [f"what accuracy costs: {source} ({kind}), {rep['realisations']} realisations "
             f"on {rep['n_ranks']} rank(s), {rep['core_s_per_realisation']:.3g} core-s per realisation",
             "", "statistical error against realisations (scatter of independent estimates from sets of blocks)"]
    lines.append(f"  {'quantity':34s} {'value':>12s} {'stderr':>10s} {'rate (N^r)':>14s}")
    for name, (v, e), (r, re) in zip(rep["labels"], rep["values"], rep["rates"]):
        lines.append(f"  {name:34s} {v:12.6g} {e:10.3g} {r:8.3f} +- {re:.2f}")
    disc = rep.get("disc")
    if disc:
        lines += ["", f"discretisation error (grid x{disc['levels']}, same medium, paired jackknife)"]
        for name, d in disc["quantities"].items():
            vals = ", ".join(f"{v:.6g} +- {e:.2g}" for v, e in zip(d["values"], d["stderr"]))
            diffs = ", ".join(f"{v:.3g} +- {e:.2g}" for v, e in zip(d["diffs"], d["diff_stderr"]))
            lines.append(f"  {name}: {vals}")
            lines.append(f"    successive differences {diffs}")
            if d["richardson"]:
                p, qi, errs, measured = d["richardson"]
                lines.append(f"    order p = {p:.2f}{'' if measured else ' (assumed: two grids)'}, continuum "
                             f"{qi:.6g}, grid errors " + ", ".join(f"{x:.2g}" for x in errs))
            else:
                lines.append("    differences not resolved: grid error below the statistical resolution")
        lines.append("  core-s per realisation by grid: "
                     + ", ".join(f"x{f}: {c:.3g}" for f, c in zip(disc["levels"], disc["core_s_per_realisation"])))
    lines += ["", "relative error eps costs T core-seconds (grid: refinement factor needed)"]
    lines.append(f"  {'quantity':34s} {'eps':>8s} {'grid':>6s} {'realisations':>13s} {'core-s':>11s}  note")
    for name, eps, f, n, t, note in rep["table"]:
        lines.append(f"  {name:34s} {eps:8.1e} {f:6.2f} {n:13.3g} {t:11.3g}  {note}")
    return "\n".join(lines)


FORMAT, FORMAT_VERSION = "mcwave-cost", 2    # 2: netCDF-4 dimensions (store.write_group), quantity, level
TABLE_COLUMNS = (("quantity", "str"), ("eps", "f8"), ("grid", "f8"), ("realisations", "f8"),
                 ("core_seconds", "f8"), ("note", "str"))


def _write(path, scene, rep, n_ranks):
    write_h5(path, lambda f: _fill(f, scene, rep, n_ranks), key="--output")


def _fill(f, scene, rep, n_ranks):
    f.attrs.update({"format": FORMAT, "format_version": FORMAT_VERSION, "scene_source": scene.source,
                    "model": scene.kind, "core_s_per_realisation": rep["core_s_per_realisation"],
                    "realisations": rep["realisations"], "wall_s": rep["wall_s"]})
    f.attrs.update(provenance(n_ranks))
    f.create_dataset("scene", data=scene.text)
    q, n, one = ("quantity",), ("realisations",), {"units": "1"}
    write_group(f.create_group("statistical"), {
        "quantity": Var(np.array(rep["labels"], dtype=object), q, {"description": "observable.name[depth]"}),
        "realisations": Var(rep["n"], n, {**one, "description": "realisations behind each error"}),
        "core_seconds": Var(rep["n"] * rep["core_s_per_realisation"], n,
                            {"units": "s", "description": "core-seconds those realisations cost"}),
        "stderr": Var(rep["errs"], q + n, {"description": "scatter of independent estimates from that many "
                                                          "realisations (last: the run's own jackknife error)"}),
        "rate": Var(np.array([r for r, _ in rep["rates"]]), q, {**one, "description": "fitted error ~ N^rate"}),
        "rate_stderr": Var(np.array([e for _, e in rep["rates"]]), q, {**one, "description": "standard error of rate"}),
        "value": Var(np.array([v for v, _ in rep["values"]]), q, {"description": "the estimate on every realisation"}),
    }, coords=("core_seconds",))
    disc = rep.get("disc")
    if disc:
        d = f.create_group("discretisation", track_order=True)
        write_group(d, {"level": Var(np.array(disc["levels"]), ("level",),
                                     {**one, "description": "grid refinement f: dx/f"}),
                        "core_s_per_realisation": Var(np.array(disc["core_s_per_realisation"]), ("level",),
                                                      {"units": "s", "description": "core-seconds per realisation"})})
        for name, x in disc["quantities"].items():
            qg = d.create_group(name)
            out = {k: Var(np.array(x[k]), ("level",), {"description": what}) for k, what in
                   (("values", "the estimate on each grid"), ("stderr", "its standard error"))}
            out.update({k: Var(np.array(x[k]), ("step",), {"description": what}) for k, what in
                        (("diffs", "Q(f) - Q(2f), paired over the groups the grids share"),
                         ("diff_stderr", "standard error of diffs"))})
            if x["richardson"]:
                p, qi, errs, measured = x["richardson"]
                qg.attrs.update({"order": p, "order_measured": measured, "continuum": qi})
                out["grid_error"] = Var(np.array(errs), ("level",), {"description": "Q(f) - continuum"})
            write_group(qg, out)
    write_table(f, "table", TABLE_COLUMNS, rep["table"], "relative error eps: grid, realisations and core-seconds")


def read_report(f):
    """The report dict of a cost file (what report_text prints), with its scene's source and kind."""
    g = f["statistical"]
    rep = {"labels": list(g["quantity"].asstr()[()]), "n": g["realisations"][()],
           "values": list(zip(g["value"][()], g["stderr"][()][:, -1])),
           "rates": list(zip(g["rate"][()], g["rate_stderr"][()])),
           "core_s_per_realisation": float(f.attrs["core_s_per_realisation"]),
           "realisations": int(f.attrs["realisations"]), "n_ranks": int(f.attrs["n_ranks"]),
           "table": [tuple(r[c] for c, _ in TABLE_COLUMNS) for r in read_table(f["table"])]}
    if "discretisation" in f:
        d = f["discretisation"]
        rep["disc"] = {"levels": [int(v) for v in d["level"][()]],
                       "core_s_per_realisation": list(d["core_s_per_realisation"][()]), "quantities": {}}
        for name, qg in d.items():
            if not hasattr(qg, "items"):
                continue
            x = {k: list(qg[k][()]) for k in ("values", "stderr", "diffs", "diff_stderr")}
            a = qg.attrs
            x["richardson"] = ((float(a["order"]), float(a["continuum"]), list(qg["grid_error"][()]),
                                bool(a["order_measured"])) if "order" in a else None)
            rep["disc"]["quantities"][name] = x
    return rep


def describe(f):
    """What `mcwave show` prints for a cost file: the report as `mcwave cost` printed it."""
    from .summary import file_header, printable, shown, variable_lines

    a = f.attrs
    text = report_text(shown(a["scene_source"]), shown(a["model"]), read_report(f))
    return "\n".join(file_header(f, f"mcwave cost file (format_version {shown(a.get('format_version', 1))})")
                     + [""] + [printable(line) for line in text.split("\n")] + ["", "datasets:"]
                     + [line for n in ("statistical", "discretisation") if n in f for line in variable_lines(f[n])])
