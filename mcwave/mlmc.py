"""`mcwave mlmc SCENE --target response.c_R=SE|P%`: multilevel Monte Carlo over grids
(Giles) for the wave equation's renormalised ray speed c_R (docs/physics.md section 9.7).

Level l runs the scene refined f = 2^l times at fixed physics (cost.refined_text). Noise
is drawn per physical cell, so one realisation id is the same medium on every grid, and
level l >= 1 is the *difference* between grids 2^l and 2^(l-1) over the same ids: two
ordinary result files with the same ensemble (seed, realisations, blocks, groups), so
jackknife group g holds the same ids on both. Each level has its own seed (sweep.point_seed
of the scene's seed and the level), so the levels are independent ensembles.

The quantity is Y = c_R^2 (physical), linear in the tallies (the growth of <J>, section
9.1), so the telescoping sum E[Y_0] + sum_l E[Y_l - Y_(l-1)] is exact, and c_R = sqrt(sum).
Errors: within a level a delete-a-group jackknife that deletes the same group from both
grids; the levels are independent, so their jackknife variances of c_R add.

1. Pilot: `--pilot` realisations on levels 0..2 (more, up to `--max-level`, while the bias
   criterion fails). Per level the mean m_l, the variance per realisation V_l of the
   difference, and its cost.
2. Levels: the smallest L >= 0 with bias(L) = |m_L| / (2^alpha - 1) <= eps / sqrt 2 (Giles:
   half of eps^2 to the bias, half to the variance), alpha = log2(m_(L-1) / m_L) where both
   are resolved (> 2 stderr) and shrink, else the scheme's order 2 (assumed); an unresolved
   m_L counts as |m_L| + 2 stderr (a bound). L = 0 (plain Monte Carlo on the scene's grid,
   the pilot's finer levels only measuring its bias) uses 2^alpha |m_1| / (2^alpha - 1).
3. Allocation N_l = ceil(2 / eps^2 sqrt(V_l / W_l) sum_k sqrt(V_k W_k)) with W_l the site
   updates per realisation of level l (its grids' cells x layers: exactly 4^l W_0 per grid),
   which is proportional to the measured core-seconds and, unlike them, the same on every
   run: the allocation is a function of the pilot's tallies only, so a resume or another
   rank count makes the same choice (the measured C_l are stored beside). The extra
   N_l - pilot realisations run as a second independent ensemble per level (own seed),
   whose groups join the pilot's.

Every run is an ordinary resumable result file under `<output stem>/`; `--resume`
continues them, `--max-time` stops cleanly (exit 3) and writes no multilevel file.
"""
import math
import os

import numpy as np

from .cost import SCHEME_ORDER, refined_text
from .ensemble import RunOptions, collective
from .errors import RunError
from .observables.base import jackknife_groups
from .plan import prepare
from .runner import run_scene
from .scene import load_scene, parse_scene
from .store import Var, check_writable, provenance, write_group, write_h5
from .sweep import point_seed

FORMAT, FORMAT_VERSION = "mcwave-mlmc", 1
QUANTITY = "response.c_R"
FIRST_LEVELS = 3          # the pilot starts with levels 0, 1, 2 (two differences: alpha measurable)
MAX_LEVEL = 5
RESOLVED = 2.0            # a level mean is resolved when |m| > RESOLVED stderr


def configure(p):
    p.add_argument("scene", help="a wave-equation scene with the response observable")
    p.add_argument("--target", required=True, metavar="response.c_R=SE|P%",
                   help="root-mean-square error of c_R, grid bias included (absolute, or P%% of c_R)")
    p.add_argument("--pilot", type=int, metavar="N",
                   help="pilot realisations per level (default 16 blocks)")
    p.add_argument("--max-level", type=int, default=MAX_LEVEL, metavar="L",
                   help=f"finest level allowed, grid refined 2^L (default {MAX_LEVEL})")
    p.add_argument("--output", help="multilevel file (default results/mlmc-<scene>.h5)")
    p.add_argument("--force", action="store_true", help="overwrite existing files")
    p.add_argument("--resume", action="store_true", help="continue the per-level runs from their files")
    p.add_argument("--max-time", type=float, metavar="S", help="stop cleanly after S seconds (exit 3)")


def check_options(scene, args):
    """The target (absolute or relative eps on c_R) and pilot size, refused with one line
    naming the option before any work."""
    from .cli import parse_target

    if scene.kind != "wave":
        raise RunError(f"{scene.source}: model.kind = {scene.kind!r}: multilevel Monte Carlo refines a grid, "
                       f"which only the wave equation has")
    if not scene.observables.response:
        raise RunError(f"{scene.source}: observables.response: multilevel estimates c_R and needs response = true")
    target = parse_target(args.target)
    if target.quantity != QUANTITY:
        raise RunError(f"--target: multilevel estimates {QUANTITY} (linear tallies, then the estimator), "
                       f"not {target.quantity}")
    block = scene.ensemble.block
    pilot = 16 * block if args.pilot is None else args.pilot
    if pilot < 4 * block:
        raise RunError(f"--pilot: needs at least 4 blocks ({4 * block} realisations) for a jackknife, got {pilot}")
    if not FIRST_LEVELS - 1 <= args.max_level <= 8:
        raise RunError(f"--max-level: must be between {FIRST_LEVELS - 1} and 8 (the pilot measures levels 0 to "
                       f"{FIRST_LEVELS - 1} before it decides), got {args.max_level}")
    if args.max_time is not None and not (0 < args.max_time < math.inf):
        raise RunError(f"--max-time: must be a positive number of seconds, got {args.max_time:g}")
    return target, _round_up(pilot, block)


def _round_up(n, block):
    return -(-int(n) // block) * block


def level_seed(seed, level, part):
    """The seed of level `level`'s pilot or extra ensemble: independent of every other level's."""
    return point_seed(seed, {"multilevel.level": level, "multilevel.part": part})


# ------------------------------------------------------------------ statistics


def squared_speed(plan, tally):
    """Physical c_R^2 (horizontal length per unit depth, squared) of a response tally:
    linear in the tally (the growth of <J> on the headline window)."""
    o = plan.observable("response")
    a, b = o.c_window            # _Runner.level refused a plan without one
    m = plan.model
    return float(o.squared_speeds(tally, [(a, b)])[0]) * (m.dx / m.dz) ** 2


def level_groups(runs):
    """The groups of one level: for each of its ensembles (pilot, extra), its result pair
    (fine, coarse or None), the groups both grids hold with the same count, as
    {"f": tally, "c": tally}."""
    out = []
    for fine, coarse in runs:
        pair = [fine] if coarse is None else [fine, coarse]
        st = [r.state for r in pair]
        for g in range(st[0].ensemble.groups):
            if st[0].counts[g] > 0 and all(s.counts[g] == st[0].counts[g] for s in st):
                out.append({k: s.tallies[g]["response"] for k, s in zip("fc", st)})
    return out


def level_stats(plans, groups):
    """(mean of the difference, its stderr, fine-grid Y, its stderr, realisations) of one
    level, the jackknife deleting the same group from both grids."""
    pf, pc = plans

    def est(m):
        yf = squared_speed(pf, m["f"])
        return np.array([yf - (squared_speed(pc, m["c"]) if pc is not None else 0.0), yf])

    value, err = jackknife_groups(groups, est)
    n = int(sum(next(iter(g["f"].values())).n for g in groups))
    return float(value[0]), float(err[0]), float(value[1]), float(err[1]), n


def bias_estimate(means, errs, L):
    """Giles' bias of level L's estimate: |m_L| / (2^alpha - 1); alpha from m_(L-1) / m_L
    where both are resolved and shrink, else SCHEME_ORDER. Returns (bias, alpha, measured,
    note)."""
    k = max(L, 1)          # L = 0 (plain Monte Carlo on the scene's grid): from m_1, times 2^alpha
    mk, ek = abs(means[k]), errs[k]
    alpha, measured = float(SCHEME_ORDER), False
    if k >= 2 and all(abs(means[j]) > RESOLVED * errs[j] for j in (k - 1, k)):
        ratio = abs(means[k - 1]) / mk
        if ratio > 1.0:
            alpha, measured = math.log2(ratio), True
    resolved = mk > RESOLVED * ek
    size = (mk if resolved else mk + RESOLVED * ek) * (2.0**alpha if L == 0 else 1.0)
    note = (f"{'2^alpha ' if L == 0 else ''}|m_{k}| / (2^alpha - 1), alpha = {alpha:.2f} "
            + ("measured" if measured else "assumed (scheme order)")
            + ("" if resolved else f"; m_{k} not resolved: bound from |m_{k}| + {RESOLVED:g} stderr"))
    return size / (2.0**alpha - 1.0), alpha, measured, note


def allocate(V, W, eps2):
    """N_l = ceil(2 / eps2 sqrt(V_l / W_l) sum_k sqrt(V_k W_k)): the variance eps2 / 2 at the
    least total work sum N_l W_l (Lagrange)."""
    V, W = np.asarray(V, float), np.asarray(W, float)
    lam = 2.0 / eps2 * np.sum(np.sqrt(V * W))
    return np.ceil(lam * np.sqrt(V / W)).astype(np.int64)


def combine(plans_by_level, groups_by_level, stats):
    """(c_R, its error, Y = c_R^2) from the telescoping sum of the levels' Y differences
    (`stats`: each level's level_stats): per level the jackknife of c_R with that level's
    groups deleted one at a time (the others at their full value); the levels are independent,
    so the variances add. The error is NaN when a replicate has Y <= 0."""
    means = [s[0] for s in stats]
    Y = sum(means)
    if not Y > 0:
        return math.nan, math.nan, Y
    var = 0.0
    for level, (plans, groups) in enumerate(zip(plans_by_level, groups_by_level)):
        rest = Y - means[level]
        pf, pc = plans

        def est(m, rest=rest, pf=pf, pc=pc):
            d = squared_speed(pf, m["f"]) - (squared_speed(pc, m["c"]) if pc is not None else 0.0)
            return np.array([math.sqrt(rest + d) if rest + d > 0 else math.nan])

        var += float(jackknife_groups(groups, est)[1][0]) ** 2
    return math.sqrt(Y), math.sqrt(var), Y


# ------------------------------------------------------------------ driver


class _Runner:
    """Runs the per-level result files in turn on every rank (root holds the results)."""

    def __init__(self, scene, work, args, comm):
        import time

        self.scene, self.work, self.args, self.comm = scene, work, args, comm
        self.t0, self.clock = time.perf_counter(), time.perf_counter
        self.files, self.core_s = [], {}

    def plan(self, level, f, part, n, seed):
        path = os.path.join(self.work, f"L{level}.{part}.x{f}.h5")
        text = refined_text(self.scene, f, n, path, seed=seed,
                            header=f"{self.scene.source}, multilevel level {level} {part}, grid x{f} "
                                   f"(same physics, dx/{f}), by mcwave mlmc")
        source = f"{self.scene.source}[level {level} {part} x{f}]"
        return collective(self.comm, lambda: prepare(parse_scene(text, source=source)))

    def run(self, plan):
        from . import signals

        left = None
        if self.args.max_time is not None:     # root's clock decides, for every rank
            left = self.comm.bcast(self.args.max_time - (self.clock() - self.t0), root=0)
            if left <= 0:
                raise signals.Stopped(f"--max-time used up; continue with mcwave mlmc --resume "
                                      f"(done so far: {len(self.files)} runs)")
        _, result, _ = run_scene(plan, self.comm, RunOptions(max_time=left, checkpoint_every=1e9),
                                 force=self.args.force and not self.args.resume, resume=self.args.resume)
        signals.stop_if_caught(self.comm, "mcwave mlmc interrupted; continue with mcwave mlmc --resume")
        stopped = self.comm.bcast(None if result is None else not result.complete, root=0)
        if stopped:
            raise signals.Stopped(f"{plan.scene.source}: stopped (--max-time); partial result in "
                                  f"{plan.scene.output}, continue with mcwave mlmc --resume")
        self.files.append(plan.scene.output)
        if result is not None:
            t = result.timings
            n = t["realisations"] - t.get("realisations_resumed", 0)
            # measured core-seconds per realisation of this run (this session's, else the run's own)
            self.core_s[plan.scene.output] = (t["run_s"] * result.n_ranks, max(n, 0), t["realisations"])
        return result

    def level(self, level, part, n, seed):
        """(plans (fine, coarse or None), results (fine, coarse or None)) of one ensemble of a level."""
        grids = [2**level] + ([2 ** (level - 1)] if level else [])
        plans = [self.plan(level, f, part, n, seed) for f in grids]
        for p in plans:         # before any run: level 0's refusal leaves no file behind
            a, why = p.observable("response").c_window
            if a is None:
                raise RunError(f"{p.scene.source}: c_R: {why}")
        results = [self.run(p) for p in plans]
        return (plans + [None])[:2], (results + [None])[:2]


def main(args, comm):
    root = comm.Get_rank() == 0
    scene = load_scene(args.scene)
    target, pilot = check_options(scene, args)
    name = os.path.splitext(os.path.basename(args.scene))[0]
    out = args.output or os.path.join("results", f"mlmc-{name}.h5")
    collective(comm, lambda: check_writable(out, overwrite=args.force or args.resume) if root else None)
    work = os.path.splitext(out)[0]
    runner = _Runner(scene, work, args, comm)
    seed = scene.ensemble.seed

    plans, pilots = [], []          # per level: (fine, coarse) plans and pilot results
    decision = None
    for level in range(args.max_level + 1):
        p, r = runner.level(level, "pilot", pilot, level_seed(seed, level, "pilot"))
        plans.append(p)
        pilots.append(r)
        if level + 1 < FIRST_LEVELS:
            continue
        decision = comm.bcast(_decide(plans, pilots, target, args.max_level) if root else None, root=0)
        if decision["L"] is not None or decision["give_up"]:
            break
    L = decision["L"]
    extra = [None] * len(plans)
    if L is not None:
        for level in range(L + 1):
            n = decision["extra"][level]
            if n > 0:
                extra[level] = runner.level(level, "extra", n, level_seed(seed, level, "extra"))[1]
    if root:
        rep = _report(scene, target, plans, pilots, extra, decision, runner, comm.Get_size())
        write_h5(out, lambda f: _fill(f, scene, rep, comm.Get_size()), key="--output")
        print(report_text(rep))
        print(f"\n-> {out}")
    return 0


def _decide(plans, pilots, target, max_level):
    """Root, from the pilot tallies only: the levels L and each level's extra realisations."""
    stats = [level_stats(p, level_groups([r])) for p, r in zip(plans, pilots)]
    means, errs = [s[0] for s in stats], [s[1] for s in stats]
    c = math.sqrt(sum(means)) if sum(means) > 0 else math.nan
    eps = target.stderr if target.stderr is not None else target.relative * c
    eps_y = 2.0 * c * eps                                   # the error of Y = c_R^2 that eps in c_R means
    top = len(plans) - 1
    L = next((k for k in range(top + 1) if bias_estimate(means, errs, k)[0] <= eps_y / math.sqrt(2)), None)
    out = {"L": L, "give_up": top >= max_level or not math.isfinite(eps_y), "eps": eps, "eps_y": eps_y}
    if L is None:
        out["extra"] = []
        return out
    V = [e**2 * s[4] for e, s in zip(errs[:L + 1], stats)]
    W = [work_per_realisation(p) for p in plans[:L + 1]]
    N = allocate(V, W, eps_y**2)
    block = plans[0][0].scene.ensemble.block
    n_pilot = stats[0][4]
    out["N"] = [int(n) for n in N]
    out["extra"] = [_round_up(max(int(n) - n_pilot, 0), block) for n in N]
    return out


def work_per_realisation(plans):
    """Site updates per realisation of a level (both grids of a difference)."""
    return sum(p.site_updates(1) for p in plans if p is not None)


def _report(scene, target, plans, pilots, extra, decision, runner, n_ranks):
    L = decision["L"]
    top = L if L is not None else len(plans) - 1
    groups = [level_groups([r] + ([extra[k]] if extra[k] is not None else [])) for k, r in enumerate(pilots)]
    stats = [level_stats(p, g) for p, g in zip(plans, groups)]     # every level run (pilot-only ones too)
    c, c_err, Y = combine(plans[:top + 1], groups[:top + 1], stats[:top + 1])
    means, errs = [s[0] for s in stats], [s[1] for s in stats]
    bias_y, alpha, measured, bias_note = bias_estimate(means, errs, top)
    N = np.array([s[4] for s in stats])
    V = np.array([e**2 * n for e, n in zip(errs, N)])
    cost_of = runner.core_s

    def per_real(level):
        """Measured core-seconds per realisation of a level's pilot (both grids)."""
        total = 0.0
        for p in plans[level]:
            if p is not None:
                s, n, _ = cost_of[p.scene.output]
                total += s / n if n else math.nan
        return total

    C = np.array([per_real(k) for k in range(len(plans))])
    W = np.array([work_per_realisation(p) for p in plans])
    eps = decision["eps"]
    planned = decision.get("N") or []
    notes = []
    if not Y > 0:
        notes.append("REFUSED: c_R^2 <= 0 from the telescoping sum: no real ray speed")
    elif L is None:
        notes.append(f"REFUSED: the bias criterion |m_L| / (2^alpha - 1) <= eps / sqrt 2 fails up to level {top} "
                     f"(--max-level {len(plans) - 1}): refine further or ask for less")
    elif not math.isfinite(c_err):
        notes.append("REFUSED: c_R^2 <= 0 in a jackknife replicate: its error is as large as c_R^2 itself; "
                     "use more realisations (--pilot)")
    bias_c = bias_y / (2.0 * c) if math.isfinite(c) else math.nan
    var_y = (2.0 * c * c_err) ** 2          # the variance of Y the levels reached (before any refusal)
    if notes:
        c, c_err = math.nan, math.nan
    total_cost = float(sum(s for s, _, _ in cost_of.values()))
    # plain Monte Carlo on the finest grid to the variance the levels reached: that grid's measured
    # variance of Y per realisation and cost per realisation
    fine = plans[top][0]
    s_f, n_f, _ = cost_of[fine.scene.output]
    v_fine = stats[top][3] ** 2 * stats[top][4]
    n_single = v_fine / var_y if var_y > 0 else math.nan
    cost_single = n_single * (s_f / n_f if n_f else math.nan)
    k_req, cost_req = required_grid(plans, stats, cost_of, top, bias_y, decision["eps_y"], var_y)
    return {"source": scene.source, "target": target, "eps": eps, "levels": top, "L_chosen": L,
            "c_R": c, "c_R_stderr": c_err, "bias": bias_c, "bias_note": bias_note, "alpha": alpha,
            "alpha_measured": measured, "rmse": math.hypot(c_err, bias_c), "notes": notes,
            "N": N, "V": V, "C": C, "W": W, "mean": np.array(means), "stderr": np.array(errs),
            "N_planned": np.array(planned + [0] * (len(plans) - len(planned)), dtype=np.int64),
            "in_estimate": np.arange(len(plans)) <= top,
            "cost": total_cost, "cost_single_level": cost_single, "saving": cost_single / total_cost,
            "grid_required": 2**k_req if k_req is not None else -1, "cost_grid_required": cost_req,
            "n_single": n_single, "files": [os.path.basename(x) for x in runner.files], "n_ranks": n_ranks}


def required_grid(plans, stats, cost_of, top, bias_top, eps_y, var_y):
    """(k, core-s): the coarsest grid 2^k whose own bias, bounded from the measured level
    means as |sum_(l = k+1..top) m_l| + 2 stderr + bias(top), is below eps_y / sqrt 2, and
    what plain Monte Carlo on it costs to the variance var_y (its measured variance and
    core-s per realisation); (None, NaN) when none is."""
    for k in range(top + 1):
        tail = stats[k + 1:top + 1]
        bound = abs(sum(s[0] for s in tail)) + RESOLVED * math.sqrt(sum(s[1] ** 2 for s in tail)) + bias_top
        if bound <= eps_y / math.sqrt(2):
            s_k, n_k, _ = cost_of[plans[k][0].scene.output]
            v_k = stats[k][3] ** 2 * stats[k][4]
            return k, (v_k / var_y * s_k / n_k if var_y > 0 and n_k else math.nan)
    return None, math.nan


def report_text(rep):
    lines = [f"multilevel Monte Carlo over grids: {rep['source']}, c_R to {rep['eps']:.3g} (rms, grid bias included)",
             "", f"  {'level':>5s} {'grid':>5s} {'N':>8s} {'mean (c_R^2 diff)':>20s} {'V':>10s} {'C core-s':>10s}"]
    for k in range(len(rep["N"])):
        used = "" if rep["in_estimate"][k] else "  (pilot only: measures the bias)"
        lines.append(f"  {k:5d} {2**k:5d} {rep['N'][k]:8d} {rep['mean'][k]:12.4g} +- {rep['stderr'][k]:.2g} "
                     f"{rep['V'][k]:10.3g} {rep['C'][k]:10.3g}{used}")
    lines += ["", f"  c_R = {rep['c_R']:.7g} +- {rep['c_R_stderr']:.2g} (stat), grid bias {rep['bias']:.2g} "
              f"({rep['bias_note']}), rms {rep['rmse']:.2g}",
              f"  cost {rep['cost']:.3g} core-s (pilots included); plain Monte Carlo on grid x{2 ** rep['levels']}: "
              f"{rep['n_single']:.3g} realisations, {rep['cost_single_level']:.3g} core-s; saving {rep['saving']:.3g}x",
              f"  the coarsest grid whose own bias the level means bound below eps / sqrt 2: x{rep['grid_required']}; "
              f"plain Monte Carlo there: {rep['cost_grid_required']:.3g} core-s "
              f"(saving {rep['cost_grid_required'] / rep['cost']:.3g}x)"]
    lines += [f"  {n}" for n in rep["notes"]]
    return "\n".join(lines)


def _fill(f, scene, rep, n_ranks):
    f.attrs.update({"format": FORMAT, "format_version": FORMAT_VERSION, "scene_source": scene.source,
                    "model": scene.kind, "target": rep["target"].quantity})
    f.attrs.update(provenance(n_ranks))
    f.create_dataset("scene", data=scene.text)
    g = f.create_group("multilevel")
    lv, one, n = ("level",), {"units": "1"}, len(rep["N"])
    write_group(g, {
        "level": Var(np.arange(n), lv, {**one, "description": "level l: grid refined 2^l"}),
        "grid": Var(2 ** np.arange(n), lv, {**one, "description": "grid refinement f = 2^l"}),
        "in_estimate": Var(rep["in_estimate"], lv, {"description": "level in the telescoping sum (levels <= "
                                                                     "`levels`); the others are pilots only"}),
        "N": Var(rep["N"], lv, {**one, "description": "realisations (pilot + extra) of the level"}),
        "N_planned": Var(rep["N_planned"], lv, {**one, "description": "the allocation from the pilot"}),
        "mean": Var(rep["mean"], lv, {"units": "1", "description": "level mean of c_R^2: Y_0, then Y_l - Y_(l-1)"}),
        "mean_stderr": Var(rep["stderr"], lv, {"units": "1", "description": "paired jackknife stderr of mean"}),
        "V": Var(rep["V"], lv, {"units": "1", "description": "variance per realisation of the level's difference"}),
        "W": Var(rep["W"], lv, {**one, "description": "site updates per realisation (what the allocation uses)"}),
        "C": Var(rep["C"], lv, {"units": "s", "description": "measured core-seconds per realisation (pilot)"}),
        "files": Var(np.array(rep["files"], dtype=object), ("run",), {"description": "per-level result files"}),
    })
    g.attrs.update({"levels": rep["levels"], "bias": rep["bias"], "bias_note": rep["bias_note"],
                    "alpha": rep["alpha"], "alpha_measured": rep["alpha_measured"], "eps": rep["eps"],
                    "c_R": rep["c_R"], "c_R_stderr": rep["c_R_stderr"], "rmse": rep["rmse"],
                    "c_R_note": "; ".join(rep["notes"]), "cost": rep["cost"],
                    "cost_single_level": rep["cost_single_level"], "saving": rep["saving"],
                    "n_single_level": rep["n_single"], "grid_required": rep["grid_required"],
                    "cost_grid_required": rep["cost_grid_required"],
                    "saving_grid_required": rep["cost_grid_required"] / rep["cost"]})


def describe(f):
    """What `mcwave show` prints for a multilevel file: its summary and variables."""
    from .summary import file_header, printable, shown, variable_lines

    g = f["multilevel"]
    a = g.attrs
    lines = [f"multilevel c_R of {shown(f.attrs['scene_source'])}: {a['c_R']:.7g} +- {a['c_R_stderr']:.2g} (stat), "
             f"grid bias {a['bias']:.2g} ({shown(a['bias_note'])}), rms {a['rmse']:.2g} for a target of {a['eps']:.3g}",
             f"levels 0..{a['levels']}; cost {a['cost']:.3g} core-s, plain Monte Carlo on the finest grid "
             f"{a['cost_single_level']:.3g} core-s: saving {a['saving']:.3g}x"]
    if a["c_R_note"]:
        lines.append(shown(a["c_R_note"]))
    return "\n".join(file_header(f, f"mcwave multilevel file (format_version {shown(f.attrs['format_version'])})")
                     + [""] + [printable(x) for x in lines] + ["", "datasets:"] + variable_lines(g))
