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
  by at most 1/2 and a 3-sigma disagreement still means something; a truncated
  extrapolation (Richardson in depth) likewise, its residual estimated from a third depth;
  an asymptotic result only when the data have converged to it; and every row only when
  its mean is resolved (not buried in noise) and the run finished,
* measured      when there is no theory (negative-force frequencies): value +- error only.

Rows have a role: "check" rows carry the verdict of the suite (exit code 4 if any
disagrees); "reference" rows put the continuum formulas of docs/physics.md next to the same
measurement where the grid theory supersedes them, to show by how much they fail.

Estimators: the ones `mcwave run` stores, applied to the runs' group tallies with the
delete-a-group jackknife over groups, and to the theory's profiles through fake tallies:

* ray speed: Response.speeds, c_R/c0 from the growth of the first moment of the horizontal
  stress on the response's own windows (a, b]; the theory (theory.wave_ray_speed, with its
  validity gates) is the layer average over the same layers a .. b-1;
* peaks: Response.peak_table and peak_speed (refitted in every replicate) over the depths
  where the response finds the peaks resolved, against the baseline it stores (the same
  scheme without disorder) and the theory's mean response through the same estimator;
* correlation side peak: Correlation.side_peaks (position, and the width where the data
  resolve the peak), likewise on the predicted C(D); the q-model's full correlation C_total
  against the exact recursion with gravity and a mean load;
* q-model: <v^2> from the field (histogram/v2) against the exact recursion; P(v) and beta
  of P(v)/v (Histogram.betas) at depths j, 4j, 16j, Richardson-extrapolated from 4j and 16j
  to E1, with the residual estimated from j (tails.richardson). P(v) is compared bin by
  bin (max |z|, look-elsewhere) over the bins with >= MIN_BIN_COUNT counts at every depth
  whose estimated residual, from the neighbouring bins, is <= TRUNCATION_FRACTION x their
  error; the error of a bin is never below its Poisson floor (as in histogram/P_stderr);
  at least MIN_BINS bins must remain.
"""
import itertools
import os
import time
import traceback

from .. import progress
from ..errors import McwaveError, RunError
from ..tails import richardson  # noqa: F401

# the public names of the submodules, for scripts and tests: mcwave.check.Row, ...
from .core import (  # noqa: F401
    AGREES,
    DISAGREES,
    FORMAT,
    FULL_FACTOR,
    MEASURED,
    OUTSIDE,
    TRUNCATION_FRACTION,
    Z_AGREE,
    Check,
    Row,
    Run,
    _fake,  # noqa: F401
    dump_scene,
    load_template,
    look_elsewhere_z,
    make_scene,
    ray_speeds,
    template_names,
    templates_dir,
    verdict,
    z_score,
)
from .lattice import (  # noqa: F401
    CORRELATION_DIMS,
    DIFFERENTIAL_DIMS,
    MEAN_FIELD_DIMS,
    MIN_BIN_COUNT,
    MIN_BINS,
    NEGATIVE_DIMS,
    OSL_DIMS,
    QMODEL_DIMS,
    REARRANGE_DIMS,
    TAILS_DIMS,
    THREELEG_DIMS,
    _analyse_correlation,
    _analyse_differential,
    _analyse_mean_field,
    _analyse_negative,
    _analyse_osl,
    _analyse_qmodel,
    _analyse_rearrange,
    _analyse_tails,
    _analyse_threeleg,
    _binned_E1,
    _scenes_correlation,
    _scenes_differential,
    _scenes_mean_field,
    _scenes_negative,
    _scenes_osl,
    _scenes_qmodel,
    _scenes_rearrange,
    _scenes_tails,
    _scenes_threeleg,
    neighbour_mean,
)
from .pile import PILE_DIMS, POINT_DIMS, _analyse_pile, _analyse_pile_point, _scenes_pile, _scenes_pile_point
from .report import read_table, report, write_check  # noqa: F401
from .wave import (
    CR_BLOCK_DIMS,
    CR_FROZEN_DIMS,
    GAUSSIAN_DIMS,
    PEAKS_DIMS,
    WHITE_DIMS,
    _analyse_cR_block,
    _analyse_cR_frozen,
    _analyse_cR_gaussian,
    _analyse_peaks,
    _analyse_white,
    _scenes_cR_block,
    _scenes_cR_frozen,
    _scenes_cR_gaussian,
    _scenes_peaks,
    _scenes_white,
)

EXIT_DISAGREES = 4   # a check row disagrees with its theory

SUITE = [
    Check("cR_frozen", "c_R/c0 against eps, frozen noise (second moments; homogenised and second order)",
          _scenes_cR_frozen, _analyse_cR_frozen, CR_FROZEN_DIMS, ("eps",)),
    Check("cR_block", "c_R/c0 against eps, block noise (second moments; second order on the grid)",
          _scenes_cR_block, _analyse_cR_block, CR_BLOCK_DIMS, ("eps", "tau")),
    Check("cR_gaussian", "c_R/c0, truncated gaussian noise, frozen and block (the same theory with the sampled "
          "law's moments)", _scenes_cR_gaussian, _analyse_cR_gaussian, GAUSSIAN_DIMS),
    Check("white", "white-in-time noise: c_R = c0 (E9)", _scenes_white, _analyse_white, WHITE_DIMS),
    Check("threeleg", "three-leg lattice, random p: c_R = c0(<p>) (E5, E6)", _scenes_threeleg, _analyse_threeleg,
          THREELEG_DIMS),
    Check("rearrange", "three-leg lattice, rearrangement of tensile contacts: exact point response (3.6)",
          _scenes_rearrange, _analyse_rearrange, REARRANGE_DIMS),
    Check("osl", "three-leg lattice with a leaning middle leg: the OSL closure's two rays (E6, exact moments)",
          _scenes_osl, _analyse_osl, OSL_DIMS),
    Check("differential", "three-leg lattice, differential response on top of gravity: the point response (3.8)",
          _scenes_differential, _analyse_differential, DIFFERENTIAL_DIMS),
    Check("peaks", "ray peaks and their broadening against the same scheme without noise",
          _scenes_peaks, _analyse_peaks, PEAKS_DIMS),
    Check("correlation", "correlation side peak and its width; none in the q-model, whose C_total is exact "
          "(E11, E12)",
          _scenes_correlation, _analyse_correlation, CORRELATION_DIMS),
    Check("qmodel", "q-model P(v), <v^2>, beta, response (E1, E3, E4)", _scenes_qmodel, _analyse_qmodel,
          QMODEL_DIMS),
    Check("tails", "three-leg stress-histogram tails against disorder: beta extrapolated in depth (no theory)",
          _scenes_tails, _analyse_tails, TAILS_DIMS, ("p_M",)),
    Check("mean_field", "q-model on the mean-field tree: exact <v^2>, tail exponents of tree and lattice, E3",
          _scenes_mean_field, _analyse_mean_field, MEAN_FIELD_DIMS),
    Check("negative", "negative-force frequency against disorder (no theory)", _scenes_negative, _analyse_negative,
          NEGATIVE_DIMS, ("p_M",)),
    Check("pile", "BCC wedge at the slip plane: exact load and plastic edge; the IFE limit states (7.9)",
          _scenes_pile, _analyse_pile, PILE_DIMS),
    Check("pile_point", "point force on an OSL wedge: the apex rays, clean and homogenised; a flank force's split "
          "(7.10)",
          _scenes_pile_point, _analyse_pile_point, POINT_DIMS),
]


# ------------------------------------------------------------------ command line

def configure(parser):
    parser.add_argument("--quick", action="store_true",
                        help="the quick suite (under ~2 minutes on 2 ranks); default: the full suite")
    parser.add_argument("--output", metavar="PATH",
                        help="check file (HDF5; default results/check.h5, with --coverage "
                             "results/coverage.h5); the scenes' result files go to a folder beside it")
    parser.add_argument("--force", action="store_true", help="overwrite an existing check file")
    parser.add_argument("--only", metavar="NAMES", help="comma-separated check names to run (see --list)")
    parser.add_argument("--list", action="store_true", help="list the checks and their scenes, and exit")
    parser.add_argument("--scale", type=float, default=1.0, metavar="F",
                        help="multiply every scene's realisations by F (errors shrink like 1/sqrt(F))")
    parser.add_argument("--coverage", action="store_true",
                        help="instead of the suite: rerun the coverage scenes over many seeds and compare each "
                             "headline estimate's scatter with its quoted error (--only: coverage scene names)")
    parser.add_argument("--seeds", type=int, default=64, metavar="N",
                        help="seeds per coverage scene (default 64: the ratio to about +-0.09)")
    progress.add_option(parser)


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
    from .. import signals
    from ..ensemble import RunOptions, collective
    from ..plan import prepare
    from ..runner import run_scene
    from ..store import check_writable

    root = comm.Get_rank() == 0
    if not args.scale > 0:
        raise RunError(f"--scale: must be > 0, got {args.scale:g}")
    if args.coverage:
        from . import coverage

        args.output = args.output or os.path.join("results", "coverage.h5")
        collective(comm, lambda: check_writable(args.output, overwrite=args.force) if root else None)
        return coverage.main(args, comm)
    args.output = args.output or os.path.join("results", "check.h5")
    mode = "quick" if args.quick else "full"
    checks = _selected(args)
    scale = args.scale * (1.0 if args.quick else FULL_FACTOR)
    out_dir = scene_dir(args.output)
    plans = collective(comm, lambda: [(c, [(lab, prepare(make_scene(t, lab, out_dir, ch, scale)))
                                           for lab, t, ch in c.scenes(mode)]) for c in checks])
    if args.list:
        if root:
            for c, scenes in plans:
                print(f"{c.name}: {c.title}")
                for lab, p in scenes:
                    print(f"    {lab:28s} {p.scene.source}  ({p.scene.ensemble.realisations} realisations)")
        return 0
    collective(comm, lambda: check_writable(args.output, overwrite=args.force) if root else None)
    t_all = time.perf_counter()
    rows, data, timing = [], {}, {}
    steps = [(f"{c.name}: {lab}", progress.work(p)) for c, scenes in plans for lab, p in scenes]
    index = itertools.count()
    with progress.stages_for(root, args.progress, "check", steps) as stages:
        for c, scenes in plans:
            t0 = time.perf_counter()
            runs = {}
            for lab, prepared in scenes:
                s = prepared.scene
                ts = time.perf_counter()
                task = stages.begin(next(index))
                plan, result, sections = run_scene(prepared, comm, RunOptions(progress=task), force=True)
                signals.stop_if_caught(comm, f"check {c.name} interrupted at {lab}; no check file written")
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
    total = time.perf_counter() - t_all
    code = 0
    if root:
        print(report(rows, timing, total, mode, comm.Get_size()))
        path = write_check(args.output, rows, data, timing, total, mode, plans, comm.Get_size())
        print(f"-> {path}")
        code = EXIT_DISAGREES if any(r.verdict == DISAGREES and r.role == "check" for r in rows) else 0
    return comm.bcast(code, root=0)
