"""`mcwave check --coverage`: are the error bars `mcwave run` quotes the real errors?

Each scene of a built-in set (mcwave/scenes/coverage: every model and observable family)
is run for many seeds. For every headline scalar of its observables (Observable.headline:
c_R, peak speed and width, <v^2>, beta, negative fractions, correlation peaks, pile
centre and dip) the seed-to-seed scatter of the estimate is compared with the mean of the
standard errors the runs quote:

    ratio = std over seeds of the estimate / mean over seeds of its quoted stderr,

which is 1 for honest error bars. Its uncertainty comes from the sample's own kurtosis k
(the relative variance of a sample standard deviation is (k - 1)/(4 (S - 1)), k at least
the Gaussian 3) and the scatter of the quoted errors, so 64 seeds know it to about +-0.09. Where theory knows the
estimate's exact expectation (c_R = c0 exactly for the three-leg lattice and white noise,
the q-model's <v^2> from the recursion and its width from E4, ...) the bias of the mean
over seeds is tested too, in standard errors of that mean.

Every other quantity a run stores with an error bar (the response G(x), the histogram
P(v), C(D), the profiles, every negative-fraction level, peak positions and widths per
depth, local exponents, ...) is tested too, pooled over its elements: the rms over
elements of the per-element ratio (label `name[*]`). An element enters the pool when it
is finite, nonzero and has a positive error in every seed: an element that is zero in a
seed is an empty histogram bin or a site the load has not reached, whose quoted error is
the one-count floor (a bound, not a standard error) or nothing.

A quantity passes when its ratio lies in RATIO_RANGE and its bias within Z_BIAS. The
exit code is 4 (like a disagreeing check) when any fails. Quantities that carry no error
(an exact zero, or a refusal) are listed as untested, with the reason.
"""
import math
import time
from importlib import resources

import numpy as np

SEEDS = 64
FIRST_SEED = 20000
RATIO_RANGE = (0.75, 1.3)
Z_BIAS = 3.0
PASS, FAIL, UNTESTED = "pass", "FAIL", "untested"
POOLED = "[*]"       # the label's suffix for a quantity tested pooled over its elements


def scene_names():
    return sorted(p.name[:-5] for p in (resources.files("mcwave") / "scenes" / "coverage").iterdir()
                  if p.name.endswith(".toml"))


def coverage_scene(name, seed, scale=1.0):
    """The coverage scene `name` with ensemble.seed = seed and realisations x scale."""
    import tomllib

    from .. import tomlw
    from ..scene import parse_scene

    d = tomllib.loads((resources.files("mcwave") / "scenes" / "coverage" / f"{name}.toml").read_text())
    ens = d.setdefault("ensemble", {})
    changes = {"ensemble.seed": seed, "output": {"path": f"coverage-{name}.h5"}}     # never written
    if scale != 1.0:
        block = int(ens.get("block", 64))
        changes["ensemble.realisations"] = max(2 * block, int(round(ens["realisations"] * scale / block)) * block)
    return parse_scene(tomlw.derive(d, changes), source=f"coverage/{name}.toml[seed {seed}]")


def run_once(scene, comm, task=None):
    """Headline (name, value, stderr, exact) of every observable of one run, on root
    (None elsewhere). Nothing is written to disk. `task`: the progress task root reports to."""
    from .. import signals
    from ..ensemble import RunOptions, collective, run_ensemble
    from ..plan import Plan
    from ..runner import finalize

    plan = collective(comm, lambda: Plan(scene))
    result = run_ensemble(plan, comm, RunOptions(progress=task))
    signals.stop_if_caught(comm, f"coverage interrupted at {scene.source}; no coverage file written")
    if comm.Get_rank() != 0:
        return None
    sections = {s.name: s for s in finalize(plan, result)}
    out = []
    for o in plan.observables:
        if o.name not in sections:
            continue
        sec = sections[o.name]
        head = o.headline(sec)
        for name, i, exact in head:
            q = sec.quantities[name]
            out.append((f"{o.name}.{name}" + ("" if np.size(q.data) == 1 else f"[n={plan.depths[i]}]"),
                        float(np.atleast_1d(q.data)[i]), float(np.atleast_1d(q.stderr)[i]), exact))
        named = {name for name, _, _ in head}
        for name, q in sec.quantities.items():      # every other quoted error, all its elements
            if q.stderr is not None and name not in named:
                out.append((f"{o.name}.{name}{POOLED}", np.ravel(np.asarray(q.data, dtype=np.float64)),
                            np.ravel(np.asarray(q.stderr, dtype=np.float64)), math.nan))
    return out


def summarise(values, errors, exact=math.nan):
    """Coverage statistics of one quantity over seeds: dict with ratio, ratio_se, mean,
    mean_se, bias_z (nan without an exact value), verdict and reason."""
    v, e = np.asarray(values, float), np.asarray(errors, float)
    S = v.size
    out = {"seeds": S, "mean": float(np.mean(v)) if S else math.nan, "exact": exact,
           "ratio": math.nan, "ratio_se": math.nan, "mean_se": math.nan, "bias_z": math.nan}
    if S < 4 or not (np.isfinite(v).all() and np.isfinite(e).all()):
        return {**out, "verdict": UNTESTED, "reason": "not finite in every seed (a refusal or a failed fit)"}
    if not (e > 0).all():
        return {**out, "verdict": UNTESTED, "reason": "no error bar (an exact value)"}
    s = float(np.std(v, ddof=1))
    m4 = float(np.mean((v - v.mean()) ** 4))
    kurt = m4 / float(np.mean((v - v.mean()) ** 2)) ** 2
    ratio = s / float(e.mean())
    # a small sample's kurtosis is biased low: never below the Gaussian value 3
    rel_var = (max(kurt, 3.0) - 1.0) / (4.0 * (S - 1)) + float(np.var(e, ddof=1)) / (S * float(e.mean()) ** 2)
    out.update(ratio=ratio, ratio_se=ratio * math.sqrt(rel_var), mean_se=s / math.sqrt(S))
    if math.isfinite(exact):
        out["bias_z"] = (out["mean"] - exact) / out["mean_se"] if s > 0 else math.nan
    problems = []
    if not RATIO_RANGE[0] <= ratio <= RATIO_RANGE[1]:
        problems.append(f"scatter/stderr {ratio:.2f} outside [{RATIO_RANGE[0]:g}, {RATIO_RANGE[1]:g}]")
    if math.isfinite(exact) and not abs(out["bias_z"]) < Z_BIAS:
        problems.append(f"bias {out['bias_z']:+.1f} standard errors")
    return {**out, "verdict": FAIL if problems else PASS, "reason": "; ".join(problems)}


def summarise_pooled(values, errors):
    """Coverage of a quantity with many elements, values and errors of shape (seeds,
    elements): the rms over the pooled elements of each one's ratio (scatter over seeds /
    mean quoted error). Neighbouring elements are correlated, so no standard error is
    claimed for it (ratio_se is nan); the reason names the pool and its extreme ratios."""
    v, e = np.asarray(values, float), np.asarray(errors, float)
    S, m = v.shape
    out = {"seeds": S, "mean": math.nan, "exact": math.nan, "ratio": math.nan, "ratio_se": math.nan,
           "mean_se": math.nan, "bias_z": math.nan, "elements": 0}
    with np.errstate(invalid="ignore"):
        finite = np.isfinite(v).all(axis=0) & np.isfinite(e).all(axis=0)
        pool = finite & (e > 0).all(axis=0) & (v != 0).all(axis=0) & (np.ptp(v, axis=0) > 0)
    k = int(pool.sum())
    if S < 4 or k == 0:
        why = ("refused (nan) in some seed" if not finite.any() else
               "zero in some seed (an empty count: its error is the one-count bound) or the same in every seed")
        return {**out, "verdict": UNTESTED, "reason": f"none of its {m} elements enters: {why}"}
    r = np.std(v[:, pool], axis=0, ddof=1) / e[:, pool].mean(axis=0)
    ratio = float(np.sqrt(np.mean(r * r)))
    out.update(ratio=ratio, elements=k)
    pooled = f"rms over {k} of {m} elements (per element {r.min():.2f} to {r.max():.2f})"
    if not RATIO_RANGE[0] <= ratio <= RATIO_RANGE[1]:
        return {**out, "verdict": FAIL, "reason": f"scatter/stderr {ratio:.2f} outside "
                                                  f"[{RATIO_RANGE[0]:g}, {RATIO_RANGE[1]:g}]; {pooled}"}
    return {**out, "verdict": PASS, "reason": pooled}


def measure(name, seeds, scale, comm, stages=None, at=0):
    """{quantity: summary} for one coverage scene over `seeds` seeds (root; None elsewhere);
    the runs are stages at, at + 1, ... of `stages` (progress.Stages, root)."""
    runs = [run_once(coverage_scene(name, FIRST_SEED + k, scale), comm, stages.begin(at + k) if stages else None)
            for k in range(seeds)]
    if comm.Get_rank() != 0:
        return None
    out = {}
    for j, (label, _, _, exact) in enumerate(runs[0]):
        values = np.array([r[j][1] for r in runs])
        errors = np.array([r[j][2] for r in runs])
        if label.endswith(POOLED) and not np.any(errors):
            continue                     # exact in every seed (a noise-free baseline): no error to test
        stats = summarise_pooled(values, errors) if label.endswith(POOLED) else summarise(values, errors, exact)
        out[label] = {**stats, "values": values, "errors": errors}
    return out


def report(results, seeds, times, total):
    lines = [f"mcwave check --coverage: {seeds} seeds per scene; ratio = scatter over seeds / mean quoted "
             f"stderr, must lie in [{RATIO_RANGE[0]:g}, {RATIO_RANGE[1]:g}]; bias = (mean - exact) / "
             f"stderr of the mean, |bias| < {Z_BIAS:g}", ""]
    head = f"{'scene':22s} {'quantity':40s} {'mean':>12s} {'ratio':>13s} {'exact':>11s} {'bias':>6s}  verdict"
    lines += [head, "-" * len(head)]
    for scene, qs in results.items():
        for label, r in qs.items():
            ratio = ("-" if not math.isfinite(r["ratio"]) else f"{r['ratio']:.2f}"
                     + (f" +- {r['ratio_se']:.2f}" if math.isfinite(r["ratio_se"]) else ""))
            exact = f"{r['exact']:.6g}" if math.isfinite(r["exact"]) else ""
            bias = f"{r['bias_z']:+.1f}" if math.isfinite(r["bias_z"]) else ""
            mean = f"{r['mean']:12.6g}" if math.isfinite(r["mean"]) else ""
            lines.append(f"{scene:22s} {label:40s} {mean:>12s} {ratio:>13s} {exact:>11s} {bias:>6s}  "
                         f"{r['verdict']}{': ' + r['reason'] if r['reason'] else ''}")
    n = [r["verdict"] for qs in results.values() for r in qs.values()]
    lines += ["", f"{n.count(PASS)} pass, {n.count(FAIL)} fail, {n.count(UNTESTED)} untested; "
              f"{total:.0f} s (" + ", ".join(f"{k} {v:.0f} s" for k, v in times.items()) + ")"]
    return "\n".join(lines)


# 2: netCDF-4 dimensions (store.write_group); 3: the pooled quantities, (seed, element)
FORMAT, FORMAT_VERSION = "mcwave-coverage", 3
STATS = ("ratio", "ratio_se", "mean", "mean_se", "exact", "bias_z", "verdict", "reason")


def write(path, results, seeds, times, total, n_ranks):
    """The coverage file: per scene a group with the `seed` coordinate, and per quantity
    a group of its estimate and quoted error over the seeds, its statistics as attributes."""
    from ..store import Var, provenance, write_group, write_h5

    def fill(f):
        f.attrs.update({"format": FORMAT, "format_version": FORMAT_VERSION, "seeds": seeds,
                        "first_seed": FIRST_SEED, "ratio_range": list(RATIO_RANGE), "z_bias": Z_BIAS,
                        "wall_s": total})
        f.attrs.update(provenance(n_ranks))
        for scene, qs in results.items():
            g = f.create_group(scene, track_order=True)
            g.attrs["wall_s"] = times[scene]
            write_group(g, {"seed": Var(FIRST_SEED + np.arange(seeds), ("seed",),
                                        {"description": "ensemble.seed of each run"})})
            for label, r in qs.items():
                d = g.create_group(label.replace("/", "_"))
                dims = ("seed",) if np.ndim(r["values"]) == 1 else ("seed", "element")
                write_group(d, {"values": Var(np.asarray(r["values"]), dims, {"description": "the estimate"}),
                                "stderr": Var(np.asarray(r["errors"]), dims,
                                              {"description": "the standard error the run quotes"})})
                d.attrs.update({k: r[k] for k in STATS})
                if label.endswith(POOLED):
                    d.attrs["elements"] = r["elements"]       # how many entered the pool
    write_h5(path, fill, key="--output")
    return path


def describe(f):
    """What `mcwave show` prints for a coverage file: the table as the coverage run printed it."""
    from ..summary import file_header, shown, shown_rows

    a = f.attrs
    results = {shown(scene): {shown(label): shown_rows([dict(d.attrs)])[0] for label, d in g.items()
                              if hasattr(d, "items")} for scene, g in f.items()}
    times = {shown(scene): float(g.attrs["wall_s"]) for scene, g in f.items()}
    return "\n".join(file_header(f, f"mcwave coverage file (format_version {shown(a.get('format_version', 1))})")
                     + ["", report(results, int(a["seeds"]), times, float(a["wall_s"]))])


def main(args, comm):
    """Run the coverage scenes (args.only: a comma-separated subset) over args.seeds seeds."""
    from .. import progress
    from ..ensemble import collective
    from ..errors import RunError
    from ..plan import Plan

    names = scene_names()
    if args.only:
        pick = [n.strip() for n in args.only.split(",") if n.strip()]
        bad = [n for n in pick if n not in names]
        if bad:
            raise RunError(f"--only: unknown coverage scene {', '.join(bad)} (known: {', '.join(names)})")
        names = pick
    if args.seeds < 4:
        raise RunError(f"--seeds: at least 4 seeds are needed for a scatter, got {args.seeds}")
    root = comm.Get_rank() == 0
    costs = collective(comm, lambda: [progress.work(Plan(coverage_scene(name, FIRST_SEED, args.scale)))
                                      for name in names])
    stages = progress.stages_for(root, args.progress, "coverage", [(f"{name} seed {k + 1}/{args.seeds}", w)
                                                                   for name, w in zip(names, costs)
                                                                   for k in range(args.seeds)])
    results, times = {}, {}
    t0 = time.perf_counter()
    with stages:
        for j, name in enumerate(names):
            ts = time.perf_counter()
            results[name] = measure(name, args.seeds, args.scale, comm, stages, j * args.seeds)
            times[name] = time.perf_counter() - ts
    total = time.perf_counter() - t0
    code = 0
    if root:
        print(report(results, args.seeds, times, total))
        path = write(args.output, results, args.seeds, times, total, comm.Get_size())
        print(f"-> {path}")
        code = 4 if any(r["verdict"] == FAIL for qs in results.values() for r in qs.values()) else 0
    return comm.bcast(code, root=0)
