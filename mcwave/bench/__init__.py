"""`mcwave bench`: throughput of every kernel against plain numpy, on 1 and 2 ranks,
what limits it, and what an effect a scene does not ask for costs.

A *site update* is one site of one layer of one realisation of one load channel. All
rates are site updates per second per core, float64, with the disorder on, numba
compile time (or cache load) excluded and reported apart. Every timing is the best of
several repetitions after a warm-up call (the median is kept in the JSON).

Sections, in order:

1. kernels    each model's numba kernel on one core, through `Model.advance`, against the
              same update in plain numpy twice: as a user would write it (numpy's own
              Generator, np.roll: baselines.py), and mcwave's numpy twin
              (`mcwave.reference`, the counter hash in numpy); and (full run, if `make
              bench-pde` built it) py-pde's WavePDE on the same grid, in a subprocess
2. limits     the counter-based generators measured against each other (candidates.py:
              draws/s alone and inside each noisy kernel), the stencil alone (fixed
              disorder), what bounds each noisy kernel (roofline), batch size against
              cache, copy bandwidth, and (full run) the kernels compiled for 256-bit
              against 512-bit vectors and the per-core rate with both cores busy
3. only what is asked  through the engine (`plan.Plan`), time per realisation of the
              same scene with disorder off or zero-width, with and without each
              observable, and with two loads in one pass against two scenes
4. ranks      real scenes under `mpirun -n 1` and `mpirun -n 2` (`mcwave run`), read
              from the result files' `timing` attrs; parallel efficiency
5. start-up   `mpirun -n 2 mcwave` (full run: the default scene, started twice, the
              first time with an empty numba cache): total wall against the launch
              alone and `timing/compile_s`, `timing/run_s` in the result file
6. ensemble   the engine's own costs with ~5 ms blocks: per block (merge, message
              probe) and per checkpoint (state sent, estimates, compressed file)
              against the work, and `mpirun -n 1, 2, 8` (8 oversubscribed: the
              coordination overhead)

Each section ends with the share of the cores that other processes took meanwhile
(/proc/stat minus our own CPU time): on a shared machine a full run reruns a disturbed
section after a quiet moment, within a time budget, and keeps the least disturbed one.
`--quick` runs every section once at small sizes (a smoke test, seconds); `--json PATH`
saves every number. The bench runs as one process (not under mpirun): it launches its
own `mpirun`, and a second process would compete for the cores.
"""
import json
import tempfile
import time
from dataclasses import asdict

from ..errors import RunError
from .common import FULL, QUICK, RETRY_BUDGET_S, Printer, Retry, _loadavg, machine
from .engine import bench_only_what_is_asked
from .ensemble import bench_ensemble
from .kernels import bench_kernels, bench_limits, probe  # noqa: F401 (probe: run by child processes)
from .mpi import bench_ranks, bench_startup
from .report import print_readme_table, print_targets, targets

# ----------------------------------------------------------------- command line


def configure(parser):
    """Arguments of `mcwave bench`."""
    parser.add_argument("--quick", action="store_true",
                        help="small sizes, every section once (a smoke run of a few seconds)")
    parser.add_argument("--json", metavar="PATH", help="also save every number to PATH (JSON)")


def main(args, comm):
    """Run the bench and print its tables; returns the exit code (0 also when a target is missed)."""
    if comm.Get_size() > 1:
        raise RunError("bench: run `mcwave bench` as one process, not under mpirun: it launches "
                       "its own `mpirun -n 1` and `-n 2`, and extra ranks would compete for the cores")
    sizes = QUICK if args.quick else FULL
    out = Printer()
    report = {"sizes": asdict(sizes), "machine": machine(), "quick": bool(args.quick)}
    out.header(report)
    t0 = time.perf_counter()
    report["other_load"], report["attempts"] = {}, {}
    retry = Retry(budget_s=RETRY_BUDGET_S if sizes.full else 0.0)
    with tempfile.TemporaryDirectory(prefix="mcwave-bench-") as tmp:
        for name, run in (("kernels", lambda o: bench_kernels(sizes, o)),
                          ("limits", lambda o: bench_limits(sizes, report["kernels"], tmp, o)),
                          ("only_what_is_asked", lambda o: bench_only_what_is_asked(sizes, o)),
                          ("ranks", lambda o: bench_ranks(sizes, report["kernels"], tmp, o)),
                          ("startup", lambda o: bench_startup(sizes, tmp, o)),
                          ("ensemble", lambda o: bench_ensemble(sizes, report["kernels"], tmp, o))):
            report[name], report["other_load"][name], report["attempts"][name] = retry.section(run, out)
    report["targets"] = targets(report)
    report["machine"]["load_average_end"] = _loadavg()
    report["bench_s"] = time.perf_counter() - t0
    print_targets(out, report)
    print_readme_table(out, report)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=1, default=float)
    return 0
