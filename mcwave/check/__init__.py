"""`mcwave check`: the simulation against theory, side by side, with an honest verdict.

A built-in suite of check scenes (mcwave/scenes/checks, also jobs/checks) is run in turn;
for each, predictions of mcwave.theory are computed for the same parameters and the same
estimator, and a table prints: quantity, theory, prediction, measured +- standard error,
z-score, verdict, and the time each check took. `--quick` (under ~2 minutes on 2 ranks)
uses fewer realisations and sweep points than the full suite (an overnight job).

Verdicts. z = (measured - predicted) / sqrt(se^2 + se_theory^2), se_theory = 0 for the
closed forms and quadratures used here (their errors are < 1e-10). A row

* agrees        when |z| < 3 (Z_AGREE),
* disagrees     when |z| >= 3,
* outside range when a validity condition of its theory fails (the reason is printed):
  a truncated expansion (second order) is only in range while its estimated next term is
  at most half the measurement's standard error (TRUNCATION_FRACTION), so that it moves z
  by at most 1/2 and a 3-sigma disagreement still means something; an
  asymptotic result only when the data have converged to it; and every row only when
  its mean is resolved (not buried in noise) and the run finished,
* measured      when there is no theory (negative-force frequencies): value +- error only.

Rows have a role: "check" rows carry the verdict of the suite (exit code 4 if any
disagrees); "reference" rows put PHYSICS.md's continuum formulas next to the same
measurement where the grid theory supersedes them, to show by how much they fail.

Estimators (all computed here from the per-block tallies of the response, correlation and
histogram observables, errors by the delete-a-group jackknife over blocks):

* E10 ray speed: M2[n] = sum_i i^2 <G>(i, n); with layers n and n+1 recorded,
  1 - c_R^2/c0^2 = 1 - (dM2[n1] - dM2[n0]) / (2 r^2 (n1 - n0)), dM2[n] = M2[n+1] - M2[n],
  is the layer average over n0 < n <= n1 of -<sum_i v s>/F (E10 exactly). It is the k -> 0
  ray speed of the mean field, independent of the load's shape.
* peaks: the engine's own peak estimator (Response.peak_table, ray_speed) is applied to
  the theory's mean response, so prediction and measurement share it.
* correlation side peak: the engine's Correlation.side_peaks on the predicted C(D).
* q-model moments and tail exponent: from the stored integer histogram counts.
"""
import os
import sys
import time
import traceback

from ..errors import McwaveError, RunError
# the public names of the submodules, for scripts and tests: mcwave.check.Row, ...
from .core import (AGREES, DISAGREES, FORMAT, FULL_FACTOR, MEASURED, OUTSIDE, TRUNCATION_FRACTION,  # noqa: F401
                   Z_AGREE, Check, Row, Run, clean_changes, dump_scene, e10_estimator, load_template,
                   look_elsewhere_z, make_scene, template_names, templates_dir, verdict, z_score)
from .core import _fake  # noqa: F401
from .lattice import (_analyse_correlation, _analyse_negative, _analyse_qmodel, _analyse_threeleg,
                      _scenes_correlation, _scenes_negative, _scenes_qmodel, _scenes_threeleg)
from .lattice import _binned_E1, beta_fit  # noqa: F401
from .report import read_table, report, write_check  # noqa: F401
from .wave import (_analyse_cR_block, _analyse_cR_frozen, _analyse_peaks, _analyse_white, _scenes_cR_block,
                   _scenes_cR_frozen, _scenes_peaks, _scenes_white)
from .wave import block_truncation  # noqa: F401

EXIT_DISAGREES = 4   # a check row disagrees with its theory

SUITE = [
    Check("cR_frozen", "c_R/c0 against eps, frozen noise (E10; homogenised and second order)",
          _scenes_cR_frozen, _analyse_cR_frozen),
    Check("cR_block", "c_R/c0 against eps, block noise (E10; second order on the grid)",
          _scenes_cR_block, _analyse_cR_block),
    Check("white", "white-in-time noise: c_R = c0 (E9)", _scenes_white, _analyse_white),
    Check("threeleg", "three-leg lattice, random p: c_R = c0(<p>) (E5, E6)", _scenes_threeleg, _analyse_threeleg),
    Check("peaks", "ray peaks and their broadening against the same-scheme noiseless run",
          _scenes_peaks, _analyse_peaks),
    Check("correlation", "correlation side peak; none in the q-model (E11, E12)",
          _scenes_correlation, _analyse_correlation),
    Check("qmodel", "q-model P(v), <v^2>, beta, response (E1, E3, E4)", _scenes_qmodel, _analyse_qmodel),
    Check("negative", "negative-force frequency against disorder (no theory)", _scenes_negative, _analyse_negative),
]


# ------------------------------------------------------------------ command line

def configure(parser):
    parser.add_argument("--quick", action="store_true",
                        help="the quick suite (under ~2 minutes on 2 ranks); default: the full suite")
    parser.add_argument("--output", default=os.path.join("results", "check.h5"), metavar="PATH",
                        help="check file (HDF5; default results/check.h5); the scenes' result files go "
                             "to a folder beside it named after it")
    parser.add_argument("--force", action="store_true", help="overwrite an existing check file")
    parser.add_argument("--only", metavar="NAMES", help="comma-separated check names to run (see --list)")
    parser.add_argument("--list", action="store_true", help="list the checks and their scenes, and exit")
    parser.add_argument("--scale", type=float, default=1.0, metavar="F",
                        help="multiply every scene's realisations by F (errors shrink like 1/sqrt(F))")


def _selected(args):
    if not args.only:
        return list(SUITE)
    names = [n.strip() for n in args.only.split(",") if n.strip()]
    known = {c.name for c in SUITE}
    bad = [n for n in names if n not in known]
    if bad:
        raise RunError(f"--only: unknown check {', '.join(bad)} (known: {', '.join(sorted(known))})")
    return [c for c in SUITE if c.name in names]


def scene_dir(output):
    stem = os.path.splitext(output)[0]
    return stem + "_scenes"


def main(args, comm):
    from ..ensemble import RunOptions, collective
    from ..runner import run_scene
    from ..store import check_writable

    root = comm.Get_rank() == 0
    mode = "quick" if args.quick else "full"
    if not args.scale > 0:
        raise RunError(f"--scale: must be > 0, got {args.scale:g}")
    checks = _selected(args)
    scale = args.scale * (1.0 if args.quick else FULL_FACTOR)
    out_dir = scene_dir(args.output)
    plans = collective(comm, lambda: [(c, [(lab, make_scene(t, lab, out_dir, ch, scale))
                                           for lab, t, ch in c.scenes(mode)]) for c in checks])
    if args.list:
        if root:
            for c, scenes in plans:
                print(f"{c.name}: {c.title}")
                for lab, s in scenes:
                    print(f"    {lab:28s} {s.source}  ({s.ensemble.realisations} realisations)")
        return 0
    collective(comm, lambda: check_writable(args.output, overwrite=args.force) if root else None)
    t_all = time.perf_counter()
    rows, data, timing = [], {}, {}
    progress = root and sys.stderr.isatty()
    for c, scenes in plans:
        t0 = time.perf_counter()
        runs = {}
        for lab, s in scenes:
            ts = time.perf_counter()
            if progress:
                sys.stderr.write(f"\rcheck {c.name}: {lab} ...".ljust(60))
                sys.stderr.flush()
            plan, result, sections = run_scene(s, comm, RunOptions(label=lab), force=True)
            runs[lab] = Run(s, plan, result, sections, time.perf_counter() - ts)

        def analyse():
            if not root:
                return None
            try:
                return c.analyse(runs, mode)
            except McwaveError:
                raise
            except Exception:
                traceback.print_exc()
                raise
        out = collective(comm, analyse)
        dt = time.perf_counter() - t0
        if root:
            new, d = out
            for r in new:
                r.time_s = runs[r.scene].wall_s if r.scene in runs else dt
            rows += new
            data[c.name] = d
            timing[c.name] = {"wall_s": dt, "scenes": {lab: r.wall_s for lab, r in runs.items()}}
    if progress:
        sys.stderr.write("\r" + " " * 60 + "\r")
    total = time.perf_counter() - t_all
    code = 0
    if root:
        print(report(rows, timing, total, mode, comm.Get_size()))
        path = write_check(args.output, rows, data, timing, total, mode, plans, comm.Get_size())
        print(f"-> {path}")
        code = EXIT_DISAGREES if any(r.verdict == DISAGREES and r.role == "check" for r in rows) else 0
    return comm.bcast(code, root=0)
