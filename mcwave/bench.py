"""`mcwave bench`: throughput of every kernel against plain numpy, on 1 and 2 ranks,
what limits it, and what an effect a scene does not ask for costs.

A *site update* is one site of one layer of one realisation of one load channel. All
rates are site updates per second per core, float64, with the disorder on, numba
compile time (or cache load) excluded and reported apart. Every timing is the best of
several repetitions after a warm-up call (the median is kept in the JSON).

Sections, in order:

1. kernels    each model's numba kernel on one core, through `Model.advance`, and the
              same update in plain vectorised numpy (`mcwave.reference`), with the ratio
2. limits     the random numbers alone, the stencil alone (fixed disorder), batch size
              against cache, copy bandwidth, and (full run) the kernels compiled for
              256-bit against 512-bit vectors and the per-core rate with both cores busy
3. only what is asked  through the engine (`plan.Plan`), time per realisation of the
              same scene with disorder off or zero-width, with and without each
              observable, and with two loads in one pass against two scenes
4. ranks      real scenes under `mpirun -n 1` and `mpirun -n 2` (`mcwave run`), read
              from the result files' `timing` attrs; parallel efficiency
5. start-up   `mpirun -n 2 mcwave` (full run: the default scene, started twice, the
              first time with an empty numba cache): total wall against the launch
              alone and `timing/compile_s`, `timing/run_s` in the result file

Each section ends with the share of the cores that other processes took meanwhile
(/proc/stat minus our own CPU time): on a shared machine a full run reruns a disturbed
section after a quiet moment, within a time budget, and keeps the least disturbed one.
`--quick` runs every section once at small sizes (a smoke test, seconds); `--json PATH`
saves every number. The bench runs as one process (not under mpirun): it launches its
own `mpirun`, and a second process would compete for the cores.
"""
import json
import math
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from dataclasses import asdict, dataclass

import numpy as np

from .errors import RunError

# ----------------------------------------------------------------- what is measured

TARGETS = {  # site updates / s / core on this 2-core machine, float64, noise on
    "wave_noise": 4e8,
    "threeleg": 3e8,
    "qmodel": 3e8,
}
WAVE_NUMPY_RATIO_TARGET = 8.0
EFFICIENCY_TARGET = 0.90

# name: (label, [model] table body). The first four are the models of the issue; the
# others are the same kernels with the disorder fixed, off or zero-width.
CASES = {
    "wave_noise": ("wave equation, white noise eps=0.3",
                   'kind = "wave"\ncourant = 0.5\nnoise = { amplitude = 0.3, ell = 1, tau = 1 }'),
    "wave_clean": ("wave equation, no noise", 'kind = "wave"\ncourant = 0.5'),
    "threeleg": ("three-leg, p ~ U[0, 1]",
                 'kind = "threeleg"\np = { dist = "uniform", lo = 0.0, hi = 1.0 }'),
    "qmodel": ("q-model, q ~ U[0, 1]", 'kind = "qmodel"\nq = { dist = "uniform", lo = 0.0, hi = 1.0 }'),
    "wave_frozen": ("wave equation, frozen noise eps=0.3",
                    'kind = "wave"\ncourant = 0.5\nnoise = { amplitude = 0.3, ell = 1, tau = "frozen" }'),
    "wave_eps0": ("wave equation, noise amplitude 0",
                  'kind = "wave"\ncourant = 0.5\nnoise = { amplitude = 0.0, ell = 1, tau = 1 }'),
    "threeleg_fixed": ("three-leg, p fixed 0.5", 'kind = "threeleg"\np = { dist = "fixed", value = 0.5 }'),
    "threeleg_zero": ("three-leg, p ~ U[0.5, 0.5]",
                      'kind = "threeleg"\np = { dist = "uniform", lo = 0.5, hi = 0.5 }'),
    "qmodel_fixed": ("q-model, q fixed 0.5", 'kind = "qmodel"\nq = { dist = "fixed", value = 0.5 }'),
    "qmodel_zero": ("q-model, q ~ U[0.5, 0.5]", 'kind = "qmodel"\nq = { dist = "uniform", lo = 0.5, hi = 0.5 }'),
}
MODELS = ("wave_noise", "wave_clean", "threeleg", "qmodel")
SHORT = {"wave_noise": "wave, noise", "wave_clean": "wave, no noise", "threeleg": "three-leg",
         "qmodel": "q-model"}
# the same update without its random numbers: what the stencil alone costs
STENCIL_ALONE = {"wave_noise": "wave_frozen", "wave_clean": "wave_clean",
                 "threeleg": "threeleg_fixed", "qmodel": "qmodel_fixed"}
POINT_WIDTH = {"wave": 4.0}   # the wave jobs spread the point load over a few sites


@dataclass(frozen=True)
class Sizes:
    """How big each measurement is."""

    width: int            # sites of the kernel lattice
    batch: int            # realisations per kernel call
    layers: int           # layers per numba kernel call
    numpy_layers: int     # layers per numpy call (numpy is ~10x slower)
    repeats: int          # timed repetitions after the warm-up
    batches: tuple        # batch-size scan
    engine_width: int     # scenes run through the engine (sections 3-5)
    engine_depth: int
    engine_block: int     # realisations per timed block
    mpi_seconds: float    # aimed run_s of the 1-rank scenes
    mpi_models: tuple
    mpi_repeats: int
    copy_big_mib: int     # copy-bandwidth array beyond the caches
    full: bool            # cold-cache start, 512-bit and two-cores probes


FULL = Sizes(width=1024, batch=64, layers=256, numpy_layers=16, repeats=7,
             batches=(8, 16, 32, 64, 128, 256), engine_width=1024, engine_depth=256,
             engine_block=256, mpi_seconds=2.0, mpi_models=("wave_noise", "wave_clean", "threeleg", "qmodel"),
             mpi_repeats=2, copy_big_mib=1024, full=True)
QUICK = Sizes(width=256, batch=64, layers=32, numpy_layers=4, repeats=3, batches=(16, 64),
              engine_width=512, engine_depth=64, engine_block=64, mpi_seconds=0.25,
              mpi_models=("wave_noise",), mpi_repeats=1, copy_big_mib=64, full=False)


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
                          ("startup", lambda o: bench_startup(sizes, tmp, o))):
            report[name], report["other_load"][name], report["attempts"][name] = retry.section(run, out)
    report["targets"] = targets(report)
    report["machine"]["load_average_end"] = _loadavg()
    report["bench_s"] = time.perf_counter() - t0
    out.targets(report)
    out.readme_table(report)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=1, default=float)
    return 0


# ----------------------------------------------------------------- helpers


QUIET_SHARE = 0.05        # other processes' share of the cores below which a measurement counts as undisturbed
RETRY_BUDGET_S = 150.0    # full run: seconds spent at most on waiting for quiet and on reruns
MAX_ATTEMPTS = 3


class Retry:
    """Runs a section; on a shared machine, reruns it (after waiting for a quiet moment)
    while other processes took more than QUIET_SHARE of the cores, and keeps the least
    disturbed attempt. Each attempt prints into a buffer; the kept one is shown."""

    def __init__(self, budget_s):
        self.left = budget_s   # seconds still allowed for waiting and for reruns

    def section(self, run, out):
        """(result, other processes' share, attempts) of run(printer)."""
        import io

        best, attempts = None, 0
        while attempts < MAX_ATTEMPTS and (attempts == 0 or self._wait_quiet()):
            attempts += 1
            buf = Printer(io.StringIO())
            others = OtherLoad()
            t = time.perf_counter()
            result = run(buf)
            if attempts > 1:
                self.left -= time.perf_counter() - t
            share = others.since_last()
            if best is None or share < best[1]:
                best = (result, share, buf.stream.getvalue())
            if share <= QUIET_SHARE:
                break
        result, share, text = best
        out.stream.write(text)
        out.line(f"  (other processes used {100 * share:.0f}% of the cores during this section"
                 + ("; its numbers are low" if share > QUIET_SHARE else "")
                 + (f"; the least disturbed of {attempts} attempts)" if attempts > 1 else ")"))
        return result, share, attempts

    def _wait_quiet(self, window=5.0):
        """Wait for `window` seconds without other load; False once the budget is spent."""
        while self.left > window:
            others = OtherLoad()
            time.sleep(window)
            self.left -= window
            if others.since_last() <= QUIET_SHARE:
                return True
        return False


class OtherLoad:
    """How much of the machine processes other than this one and its children used:
    busy time of all cores (/proc/stat) minus our own CPU time (os.times)."""

    def __init__(self):
        self.last = self._now()

    @staticmethod
    def _now():
        t = os.times()
        own = t.user + t.system + t.children_user + t.children_system
        try:
            with open("/proc/stat") as f:
                fields = [float(x) for x in f.readline().split()[1:]]
            hz = os.sysconf("SC_CLK_TCK")
            busy = (sum(fields) - fields[3] - (fields[4] if len(fields) > 4 else 0.0)) / hz
        except (OSError, ValueError, IndexError):
            busy = math.nan
        return time.perf_counter(), busy, own

    def since_last(self):
        """Fraction of all cores' time used by other processes since the last call (nan if unknown)."""
        now = self._now()
        (t0, b0, o0), (t1, b1, o1) = self.last, now
        self.last = now
        cores = os.cpu_count() or 1
        return max(0.0, ((b1 - b0) - (o1 - o0)) / ((t1 - t0) * cores)) if t1 > t0 else math.nan


def _loadavg():
    try:
        return os.getloadavg()[0]
    except OSError:
        return math.nan


def machine():
    """What the numbers were measured on."""
    import numba

    cpu = "?"
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), "?")
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "l2_bytes": _l2_bytes(), "python": sys.version.split()[0],
            "numpy": np.__version__, "numba": numba.__version__, "load_average_start": _loadavg()}


def _l2_bytes():
    try:
        with open("/sys/devices/system/cpu/cpu0/cache/index2/size") as f:
            text = f.read().strip()
        return int(text[:-1]) * {"K": 1024, "M": 1024**2}[text[-1]] if text[-1] in "KM" else int(text)
    except (OSError, ValueError):
        return 0


def scene_text(model, width, depth, load="gravity = 1.0", observables="negative = true",
               depths=None, realisations=64, block=64, batch=64, output="bench.h5"):
    """The TOML text of a bench scene from its tables' bodies."""
    depths_line = f"depths = {list(depths)}\n" if depths else ""
    return (f'title = "mcwave bench"\n[model]\n{model}\n[lattice]\nwidth = {width}\ndepth = {depth}\n'
            f"[load]\n{load}\n[observables]\n{depths_line}{observables}\n"
            f"[ensemble]\nrealisations = {realisations}\nblock = {block}\nbatch = {batch}\nseed = 7\n"
            f'[output]\npath = "{output}"\n')


def kernel_model(case, width, layers):
    """The Model of a kernel case (body load: gravity, every site carries O(1) stress)."""
    from .models import model_for
    from .scene import parse_scene

    return model_for(parse_scene(scene_text(CASES[case][1], width, layers), source=f"bench:{case}"))


def best_of(fn, repeats):
    """(best, median) of `repeats` timings of fn() -> seconds, after one untimed warm-up."""
    fn()
    times = [fn() for _ in range(repeats)]
    return min(times), statistics.median(times)


def _dispatcher_stats(model):
    """(cache hits, cache misses) so far of the model module's `advance` dispatcher."""
    disp = getattr(sys.modules.get(type(model).__module__), "advance", None)
    stats = getattr(disp, "stats", None)
    if stats is None:
        return 0, 0
    return sum(stats.cache_hits.values()), sum(stats.cache_misses.values())


def interleaved(timers, repeats):
    """{name: (best, median)} of timers {name: fn() -> seconds}: one warm-up call each, then
    `repeats` rounds calling every timer in turn, so that a slow drift of the machine (other
    processes) hits every case alike and the best of each is taken over the whole span."""
    for fn in timers.values():
        fn()
    times = {k: [] for k in timers}
    for _ in range(repeats):
        for k, fn in timers.items():
            times[k].append(fn())
    return {k: (min(v), statistics.median(v)) for k, v in times.items()}


def numba_timer(case, width, batch, layers):
    """(fn() -> seconds of one kernel call of `layers` layers on one batch, the Model)."""
    model = kernel_model(case, width, layers)
    state = model.new_state(1, batch)
    top = 1.0 + np.random.default_rng(1).random((width, batch))   # O(1) everywhere: no denormals
    gravity = np.ones(1)

    def once():
        model.set_top(state, 0, top)
        t = time.perf_counter()
        model.advance(state, gravity, 0, 0, layers)
        return time.perf_counter() - t
    return once, model


_FIRST_CALLS = {}   # case: (seconds, how) of the first call of its kernel in this process


def numba_rates(cases, width, batch, layers, repeats):
    """{case: {per_s, median_per_s, first_call_s, compile}}: rates of numba kernel cases.
    first_call_s is the first call's excess over the best call: compile or cache load."""
    timers, first, how, state_bytes = {}, {}, {}, {}
    for case in cases:
        once, model = numba_timer(case, width, batch, layers)
        h0, m0 = _dispatcher_stats(model)
        first[case] = once()
        h1, m1 = _dispatcher_stats(model)
        how[case] = "compiled" if m1 > m0 else "cache load" if h1 > h0 else "in memory"
        timers[case] = once
        state_bytes[case] = sum(a.nbytes for a in model.new_state(1, batch))
    n = float(width) * batch * layers
    res = {}
    for case, (best, median) in interleaved(timers, repeats).items():
        # a rerun of a section finds the kernels in memory: keep what this process's first call cost
        load = _FIRST_CALLS.setdefault(case, (max(first[case] - best, 0.0), how[case]))
        res[case] = {"per_s": n / best, "median_per_s": n / median, "first_call_s": load[0], "compile": load[1],
                     "width": width, "batch": batch, "layers": layers, "state_bytes": state_bytes[case]}
    return res


def numpy_timer(case, width, batch, layers):
    """fn() -> seconds of the plain-numpy twin (mcwave.reference) of a kernel case."""
    from . import reference as ref

    model = kernel_model(case, width, layers)
    top = 1.0 + np.random.default_rng(1).random((width, batch))
    key = model.medium_key
    if model.kind == "wave":
        s = model.spec
        call = lambda: ref.wave(top, 1.0, key, 0, layers, model.r, s.noise, s.ell, s.tau)
    elif model.kind == "threeleg":
        zero = np.zeros_like(top)
        call = lambda: ref.threeleg(top, zero, 1.0, key, 0, 0, layers, model.p_lo, model.p_hi,
                                    model.dx)
    else:
        call = lambda: ref.qmodel(top, 1.0, key, 0, 0, layers, model.q_lo, model.q_hi)

    def once():
        t = time.perf_counter()
        call()
        return time.perf_counter() - t
    return once


def warm_allocator(nbytes=8 * 2**20):
    """Put glibc malloc in the state a long numpy run reaches: freeing one large block raises
    its dynamic mmap threshold, so that numpy's temporaries (here 0.5 MiB each) come from the
    heap instead of fresh pages. In a fresh process they are mmap'ed and page-faulted on every
    operation, and the numpy twins run up to 1.5x slower: the baseline would be too easy."""
    np.empty(nbytes // 8).fill(0.0)


def numpy_rates(cases, width, batch, layers, repeats):
    """{case: {per_s, median_per_s}} of the numpy twins."""
    warm_allocator()
    timers = {c: numpy_timer(c, width, batch, layers) for c in cases}
    n = float(width) * batch * layers
    return {c: {"per_s": n / best, "median_per_s": n / median}
            for c, (best, median) in interleaved(timers, repeats).items()}


# ----------------------------------------------------------------- 1. kernels


def bench_kernels(sizes, out):
    """Numba and numpy rates of the four models, and of the fixed/zero-width variants."""
    out.section("1. Kernels, one core: site updates / s (numba compile or cache load timed apart)",
                f"width {sizes.width}, batch {sizes.batch} realisations, {sizes.layers} layers per call "
                f"(numpy: {sizes.numpy_layers}), one load channel under gravity, best of {sizes.repeats}")
    res = numba_rates(CASES, sizes.width, sizes.batch, sizes.layers, sizes.repeats)
    npr = numpy_rates(MODELS, sizes.width, sizes.batch, sizes.numpy_layers, max(3, sizes.repeats // 2))
    for case, r in res.items():
        r["label"] = CASES[case][0]
        if case in MODELS:
            r["numpy_per_s"], r["numpy_median_per_s"] = npr[case]["per_s"], npr[case]["median_per_s"]
            r["ratio"] = r["per_s"] / r["numpy_per_s"]
    rows = []
    for case in MODELS:
        r = res[case]
        target = TARGETS.get(case)
        rows.append([r["label"], _e(r["per_s"]), _e(r["median_per_s"]), _e(r["numpy_per_s"]),
                     f"{r['ratio']:.1f}x", _verdict(r["per_s"], target, _e),
                     f"{r['first_call_s']:.2f} s ({r['compile']})"])
    out.table(["model", "numba", "(median)", "numpy", "numba/numpy", "target", "first call"], rows)
    w = res["wave_noise"]
    out.line(f"wave equation with noise against numpy: {w['ratio']:.1f}x  "
             f"{_verdict(w['ratio'], WAVE_NUMPY_RATIO_TARGET, lambda x: f'{x:.0f}x')}")
    out.line(f"compile / cache load, all kernels: {sum(r['first_call_s'] for r in res.values()):.2f} s "
             f"(not in any rate)")
    return res


# ----------------------------------------------------------------- 2. limits


def bench_limits(sizes, kernels, tmp, out):
    """What limits the kernels: random numbers, stencil, batch size / cache, bandwidth, vectors."""
    out.section("2. What limits the kernels",
                "RNG alone: the counter hash filling one (width, batch) array per layer; stencil alone: "
                "the same kernel with fixed disorder (wave: frozen noise, drawn once)")
    rng = rng_rates(sizes)
    res = {"rng_per_s": rng["numba"], "numpy_rng_per_s": rng["numpy"], "copy": copy_bandwidth(sizes)}
    rows = []
    for case in MODELS:
        k, s = kernels[case], kernels[STENCIL_ALONE[case]]
        rng_share = 0.0 if case == "wave_clean" else k["per_s"] / res["rng_per_s"]
        both = 1.0 / (1.0 / res["rng_per_s"] + 1.0 / s["per_s"]) if case != "wave_clean" else s["per_s"]
        res[case] = {"stencil_alone_per_s": s["per_s"], "rng_share": rng_share, "sum_of_parts_per_s": both,
                     "state_bytes": k["state_bytes"]}
        rows.append([k["label"], _e(k["per_s"]), _e(res["rng_per_s"]) if case != "wave_clean" else "-",
                     _e(s["per_s"]), _e(both), f"{100 * rng_share:.0f}%", f"{k['state_bytes'] / 2**20:.2f} MiB"])
    out.table(["model", "measured", "RNG alone", "stencil alone", "RNG + stencil", "time in RNG",
               "state + disorder"], rows)
    out.line(f"RNG alone in numpy (reference.uniform_layer, the same hash on uint64 arrays): "
             f"{_e(res['numpy_rng_per_s'])} draws/s, numba {res['rng_per_s'] / res['numpy_rng_per_s']:.1f}x faster")
    c = res["copy"]
    out.line(f"copy bandwidth (read + write): {c['small_bytes'] // 1024} KiB arrays (in L2) "
             f"{c['small_per_s'] / 1e9:.0f} GB/s, {c['big_bytes'] // 2**20} MiB arrays "
             f"{c['big_per_s'] / 1e9:.0f} GB/s; the state of one batch fits in L2 (last column; batch scan "
             f"below), so the kernels are bound by arithmetic (the hash's 64-bit multiplies, the stencil), "
             f"not by memory")
    res["batch_scan"] = batch_scan(sizes, out)
    if sizes.full:
        res["vector512"] = vector512_probe(sizes, kernels, tmp, out)
        res["two_cores"] = two_cores_probe(sizes, tmp, out)
    return res


def rng_rates(sizes):
    """Draws / s of the counter-based generator alone, in numba (wave.draw_noise) and in
    numpy (reference.uniform_layer), one (width, batch) layer per call."""
    from . import reference as ref
    from .models import wave
    from .rng import stream_key

    A = np.ones((sizes.width, sizes.batch))
    key = stream_key(7, 0)

    def numba_once():
        t = time.perf_counter()
        for n in range(sizes.layers):
            wave.draw_noise(A, key, n, 0, 0.3)
        return time.perf_counter() - t

    def numpy_once():
        t = time.perf_counter()
        for n in range(sizes.numpy_layers):
            ref.uniform_layer(key, n, sizes.width, 0, sizes.batch)
        return time.perf_counter() - t

    warm_allocator()
    best = interleaved({"numba": numba_once, "numpy": numpy_once}, sizes.repeats)
    return {"numba": A.size * sizes.layers / best["numba"][0], "numpy": A.size * sizes.numpy_layers / best["numpy"][0]}


def copy_bandwidth(sizes):
    """Bytes / s (read + write) of np.copyto on an L2-resident and on a large array."""
    small = np.ones(32 * 1024)   # 256 KiB
    big = np.ones(sizes.copy_big_mib * 2**20 // 8)
    res = {}
    for name, a, reps in (("small", small, 400), ("big", big, 1)):
        b = np.empty_like(a)

        def once(a=a, b=b, reps=reps):
            t = time.perf_counter()
            for _ in range(reps):
                np.copyto(b, a)
            return time.perf_counter() - t

        best, _ = best_of(once, 3)
        res[f"{name}_bytes"] = a.nbytes
        res[f"{name}_per_s"] = 2.0 * a.nbytes * reps / best
    return res


def batch_scan(sizes, out):
    """Rate of each model against the batch size (cache effects); same work per call."""
    res = {}
    rows = []
    for B in sizes.batches:
        layers = max(16, sizes.layers * sizes.batch // B)
        measured = numba_rates(MODELS, sizes.width, B, layers, sizes.repeats)
        rates = {c: r["per_s"] for c, r in measured.items()}
        ws = measured["wave_noise"]["state_bytes"]
        res[str(B)] = dict(rates, wave_noise_state_bytes=ws)
        rows.append([str(B)] + [_e(rates[c]) for c in MODELS] + [f"{ws / 2**20:.2f} MiB"])
    out.line(f"batch size (realisations per kernel call), width {sizes.width}; L2 is "
             f"{_l2_bytes() / 2**20:.0f} MiB per core:")
    out.table(["batch"] + [SHORT[c] for c in MODELS] + ["wave, noise: state + noise"], rows)
    return res


def _child_env(**extra):
    """Environment for child processes: no inherited MPI process-manager variables."""
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("PMI_", "PMIX_", "HYDRA_", "MPI_LOCALRANKID", "MPI_LOCALNRANKS"))}
    env.update(extra)
    return env


def _host_features():
    import llvmlite.binding as llvm

    try:
        llvm.initialize_native_target()
    except RuntimeError:
        pass
    return llvm.get_host_cpu_features().flatten()


def run_probe(spec, env):
    """Start `probe(spec)` in a fresh Python process; returns the Popen (stdout: JSON)."""
    code = "import sys, json; from mcwave.bench import probe; print(json.dumps(probe(json.loads(sys.argv[1]))))"
    return subprocess.Popen([sys.executable, "-c", code, json.dumps(spec)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def probe_result(proc, timeout=300):
    stdout, stderr = proc.communicate(timeout=timeout)
    if proc.returncode:
        raise RunError(f"bench: probe process failed (exit {proc.returncode}): "
                       f"{(stderr.strip().splitlines() or ['?'])[-1]}")
    return json.loads(stdout.strip().splitlines()[-1])


def probe(spec):
    """Kernel rates in this process: {case: {per_s, median_per_s}}. With spec['start_at']
    (a time.time()), every case runs in its own slot of spec['slot'] seconds from then, so
    that probes in several processes measure the same case at the same time."""
    args = (spec["width"], spec["batch"], spec["layers"])
    if spec.get("start_at") is None:
        return numba_rates(spec["cases"], *args, spec["repeats"])
    timers = {case: numba_timer(case, *args)[0] for case in spec["cases"]}
    for fn in timers.values():
        fn()   # compile or load every kernel before the first slot
    res = {}
    for i, (case, fn) in enumerate(timers.items()):
        begin = spec["start_at"] + i * spec["slot"]
        time.sleep(max(0.0, begin - time.time()))
        times = []
        while time.time() < begin + spec["slot"] or not times:
            times.append(fn())
        n = float(spec["width"]) * spec["batch"] * spec["layers"]
        res[case] = {"per_s": n / min(times), "median_per_s": n / statistics.median(times)}
    return res


def vector512_probe(sizes, kernels, tmp, out):
    """The kernels as mcwave compiles them on AVX-512 parts (512-bit vectors, see
    mcwave/vectors.py) against numba's default 256-bit vectors (MCWAVE_VECTOR_BITS=256),
    each in a separate process, the 256-bit one with its own cache."""
    if "+avx512f" not in _host_features().split(","):
        out.line("512-bit vectors: this CPU has no AVX-512; skipped")
        return {}
    spec = {"cases": list(MODELS), "width": sizes.width, "batch": sizes.batch, "layers": sizes.layers,
            "repeats": sizes.repeats}
    narrow = _child_env(NUMBA_CACHE_DIR=os.path.join(tmp, "numba-256"), MCWAVE_VECTOR_BITS="256")
    narrow.pop("NUMBA_CPU_FEATURES", None)      # set by mcwave in this process, inherited otherwise
    envs = {"narrow": narrow, "wide": _child_env()}
    got = {"narrow": [], "wide": []}
    for _ in range(2):   # alternate, best of two each: other load hits both alike
        for name, env in envs.items():
            got[name].append(probe_result(run_probe(spec, env)))
    narrow, wide = ({c: max(r[c]["per_s"] for r in got[name]) for c in MODELS} for name in ("narrow", "wide"))
    res = {c: {"per_s": wide[c], "per_s_256": narrow[c], "speedup": wide[c] / narrow[c]} for c in MODELS}
    out.line("512-bit vectors (mcwave's choice on AVX-512, mcwave/vectors.py) against numba's default 256-bit "
             "(MCWAVE_VECTOR_BITS=256), each in a fresh process: " + "; ".join(
                 f"{SHORT[c]} {_e(r['per_s'])} vs {_e(r['per_s_256'])} ({r['speedup']:.2f}x)" for c, r in res.items()))
    return res


def two_cores_probe(sizes, tmp, out):
    """Per-core kernel rate of one process alone against two processes at once (2 cores):
    what the machine itself (clock, shared cache, memory, hypervisor) leaves of 2x."""
    cases = ["wave_noise", "threeleg"]
    spec = {"cases": cases, "width": sizes.width, "batch": sizes.batch, "layers": sizes.layers,
            "repeats": 1, "slot": 1.5}
    env = _child_env()
    others = OtherLoad()
    alone = probe_result(run_probe(dict(spec, start_at=time.time() + 2.5), env))
    share_alone = others.since_last()
    start = time.time() + 2.5
    procs = [run_probe(dict(spec, start_at=start), env) for _ in range(2)]
    both = [probe_result(p) for p in procs]
    res = {"other_load": max(share_alone, others.since_last())}
    for c in cases:
        pair = [b[c]["per_s"] for b in both]
        res[c] = {"alone_per_s": alone[c]["per_s"], "both_per_s": pair,
                  "ratio": sum(pair) / (2.0 * alone[c]["per_s"])}
    out.line("two kernel processes at once, per core: " + "; ".join(
        f"{SHORT[c]} {_e(min(res[c]['both_per_s']))}-{_e(max(res[c]['both_per_s']))} "
        f"vs {_e(res[c]['alone_per_s'])} alone ({100 * res[c]['ratio']:.0f}%)" for c in cases)
        + f": the most any 2-rank run can reach without MPI costs (others took "
          f"{100 * res['other_load']:.0f}% of the cores meanwhile)")
    return res


# ----------------------------------------------------------------- 3. only what is asked


def _block_timer(plan):
    """fn() -> seconds of plan.compute_block(0): realisations of one block, observables included."""
    def once():
        t = time.perf_counter()
        plan.compute_block(0)
        return time.perf_counter() - t
    return once


def _kernel_timer(plan, batch):
    """fn() -> seconds of the kernels alone, for the channels of `plan`, on one batch."""
    from .plan import Batch

    b = Batch(plan, 0, batch)
    tops = {k: plan.top_row(c, 0, batch) for c, k in plan.channel_index.items()}

    def once():
        for k, top in tops.items():
            plan.model.set_top(b.state, k, top)
        t = time.perf_counter()
        plan.model.advance(b.state, plan.gravity, 0, 0, plan.n_layers)
        return time.perf_counter() - t
    return once


def _engine_scene(sizes, case, load, observables):
    from .scene import parse_scene

    d = sizes.engine_depth
    block = sizes.engine_block
    kind = re.search(r'kind = "(\w+)"', CASES[case][1]).group(1)
    if "point" in load and kind in POINT_WIDTH:
        load += f"\npoint_width = {POINT_WIDTH[kind]}"
    text = scene_text(CASES[case][1], sizes.engine_width, d, load, observables,
                      depths=[d // 4, d // 2, 3 * d // 4, d], realisations=block, block=block,
                      batch=min(64, block))
    return parse_scene(text, source=f"bench:{case}")


def variants(sizes, specs):
    """Engine time per realisation of scene variants (case, load, observables), with their
    channels and the kernels' time alone. The variants are timed in turn, repetition by
    repetition, so that a slow drift of the machine hits them all alike."""
    from .plan import Plan

    plans = [Plan(_engine_scene(sizes, *spec)) for spec in specs]
    timers = []
    for plan in plans:
        plan.warmup()
        timers.append((_block_timer(plan), _kernel_timer(plan, plan.scene.ensemble.batch)))
        timers[-1][0](), timers[-1][1]()
    block, kern = [[] for _ in plans], [[] for _ in plans]
    for _ in range(sizes.repeats):
        for i, (tb, tk) in enumerate(timers):
            block[i].append(tb())
            kern[i].append(tk())
    out = []
    for plan, tb, tk in zip(plans, block, kern):
        start, stop = plan.scene.ensemble.block_range(0)
        per_real = min(tb) / (stop - start)
        out.append({"s_per_realisation": per_real, "kernel_s_per_realisation": min(tk) / plan.scene.ensemble.batch,
                    "channels": list(plan.channel_names), "site_updates_per_s": plan.site_updates(1) / per_real})
    return out


def bench_only_what_is_asked(sizes, out):
    """Disorder off costs nothing, unasked observables cost nothing, loads share one pass."""
    out.section("3. Simulate only what the scene calls for (engine: plan.Plan, one core)",
                f"width {sizes.engine_width}, depth {sizes.engine_depth}, 4 recorded depths, "
                f"{sizes.engine_block} realisations per timed block, batch {min(64, sizes.engine_block)}")
    res = {"disorder": bench_disorder(sizes, out), "observables": bench_observables(sizes, out),
           "shared_pass": bench_shared_pass(sizes, out)}
    return res


def bench_disorder(sizes, out):
    groups = (("wave_noise", "wave_frozen", "wave_eps0", "wave_clean"),
              ("threeleg", "threeleg_zero", "threeleg_fixed"), ("qmodel", "qmodel_zero", "qmodel_fixed"))
    res, rows = {}, []
    for group in groups:
        times = dict(zip(group, variants(sizes, [(c, "point = 1.0", "response = true") for c in group])))
        off = times[group[-1]]["s_per_realisation"]
        for c in group:
            t = times[c]["s_per_realisation"]
            res[c] = dict(times[c], relative_to_disorder_off=t / off)
            rows.append([CASES[c][0], f"{1e3 * t:.3f} ms", _e(times[c]["site_updates_per_s"]), f"{t / off:.2f}"])
    out.line("disorder: response to a point load; amplitude 0 or a zero-width p/q takes the "
             "disorder-free kernel path (last row of each group = 1):")
    out.table(["scene", "time / realisation", "site updates / s", "relative"], rows)
    return res


OBSERVABLE_VARIANTS = (  # name, load, observables
    ("response; point load only", "point = 1.0", "response = true"),
    ("response; point + gravity + overload", None, "response = true"),
    ("response + negative", None, "response = true\nnegative = true"),
    ("response + histogram", None, "response = true\nhistogram = { bins = 160, range = [-2.0, 6.0] }"),
    ("response + correlation", None, "response = true\ncorrelation = true"),
    ("all four", None, ("response = true\nnegative = true\nhistogram = { bins = 160, range = [-2.0, 6.0] }"
                        "\ncorrelation = true")),
)
FULL_LOAD = 'point = 1.0\ngravity = 1.0\noverload = { dist = "uniform", lo = 0.0, hi = 2.0 }'


def bench_observables(sizes, out):
    res, rows = {}, []
    measured = variants(sizes, [("threeleg", load or FULL_LOAD, obs) for _, load, obs in OBSERVABLE_VARIANTS])
    for (name, _, _), v in zip(OBSERVABLE_VARIANTS, measured):
        t, k = v["s_per_realisation"], v["kernel_s_per_realisation"]
        res[name] = dict(v, observables_share=max(t - k, 0.0) / t)
        rows.append([name, "+".join(v["channels"]), f"{1e3 * t:.3f} ms", f"{1e3 * k:.3f} ms",
                     f"{100 * max(t - k, 0.0) / t:.0f}%"])
    out.line("observables (three-leg, p ~ U[0, 1]): channels follow from the observables, not from the "
             "loads; 'kernel' is the kernels alone for those channels:")
    out.table(["observables", "channels", "time / realisation", "kernel", "observables' share"], rows)
    return res


def bench_shared_pass(sizes, out):
    res, rows = {}, []
    for case in ("wave_noise", "threeleg", "qmodel"):
        load = 'point = 1.0\noverload = { dist = "uniform", lo = 0.0, hi = 2.0 }'
        a, b, ab = variants(sizes, [(case, load, "response = true"), (case, load, "correlation = true"),
                                    (case, load, "response = true\ncorrelation = true")])
        two, one = a["s_per_realisation"] + b["s_per_realisation"], ab["s_per_realisation"]
        res[case] = {"point_s": a["s_per_realisation"], "fluct_s": b["s_per_realisation"],
                     "one_pass_s": one, "two_scenes_s": two, "saved_fraction": 1.0 - one / two}
        parts = f"{1e3 * a['s_per_realisation']:.3f} + {1e3 * b['s_per_realisation']:.3f} = {1e3 * two:.3f} ms"
        rows.append([CASES[case][0], parts, f"{1e3 * one:.3f} ms", f"{100 * (1 - one / two):.0f}%"])
    out.line("two loads (point: response, overload: correlation) in one pass against two scenes of one "
             "each; the medium is drawn once per layer for both channels:")
    out.table(["model", "two scenes", "one pass", "saved"], rows)
    return res


# ----------------------------------------------------------------- 4. ranks


def _tool(name):
    path = os.path.join(os.path.dirname(sys.executable), name)
    found = path if os.path.exists(path) else shutil.which(name)
    if not found:
        raise RunError(f"bench: `{name}` not found next to {sys.executable} or on PATH")
    return found


def mpirun(n, args, cwd, env=None, timeout=600):
    """Run `mpirun -n n ARGS` (ARGS[0] a tool next to this Python); returns its wall seconds."""
    cmd = [_tool("mpirun"), "-n", str(n), _tool(args[0])] + list(args[1:])
    t = time.perf_counter()
    r = subprocess.run(cmd, cwd=cwd, env=env or _child_env(), capture_output=True, text=True, timeout=timeout,
                       check=False)
    wall = time.perf_counter() - t
    if r.returncode:
        last = (r.stderr.strip().splitlines() or ["?"])[-1]
        raise RunError(f"bench: `mpirun -n {n} {' '.join(args)}` failed (exit {r.returncode}): {last}")
    return wall


def read_timing(path):
    """The `timing` attrs of a result file, as floats."""
    import h5py

    with h5py.File(path, "r") as f:
        return {k: float(v) for k, v in f["timing"].attrs.items() if np.ndim(v) == 0 and _is_number(v)}


def _is_number(v):
    try:
        float(v)
        return True
    except (TypeError, ValueError):
        return False


def _mpi_scene(sizes, case, realisations, output, block=64):
    d = sizes.engine_depth
    kind = re.search(r'kind = "(\w+)"', CASES[case][1]).group(1)
    load = "point = 1.0" + (f"\npoint_width = {POINT_WIDTH[kind]}" if kind in POINT_WIDTH else "")
    return scene_text(CASES[case][1], sizes.engine_width, d, load, "response = true",
                      depths=[d // 4, d // 2, 3 * d // 4, d], realisations=realisations, block=block,
                      batch=64, output=output)


MAX_EXTRA_ROUNDS = 2      # extra 1-rank + 2-rank rounds while other processes disturb the best runs


def _timed_run(ranks, path, tmp):
    """(site updates / s of one `mpirun -n ranks mcwave run`, other processes' share meanwhile)."""
    others = OtherLoad()
    mpirun(ranks, ["mcwave", "run", "--quiet", "--force", path], cwd=tmp)
    share = others.since_last()
    return read_timing(os.path.splitext(path)[0] + ".h5")["site_updates_per_s"], share


def bench_ranks(sizes, kernels, tmp, out):
    """Engine throughput of real scenes on 1 and 2 ranks under mpirun; parallel efficiency."""
    out.section("4. Ranks: real scenes through `mpirun -n N mcwave run` (timing/site_updates_per_s)",
                f"width {sizes.engine_width}, depth {sizes.engine_depth}, response at 4 depths, block 64, "
                f"batch 64; realisations sized for ~{sizes.mpi_seconds:g} s on 1 rank; best of "
                f"{sizes.mpi_repeats} rounds (1 rank, then 2), up to {MAX_EXTRA_ROUNDS} more while other "
                f"processes took over {100 * QUIET_SHARE:.0f}% of the cores during the best run")
    res, rows = {}, []
    for case in sizes.mpi_models:
        per_real = sizes.engine_width * sizes.engine_depth
        n = max(256, int(sizes.mpi_seconds * kernels[case]["per_s"] / per_real))
        r = efficiency(sizes, case, n, 64, tmp)
        r["kernel_per_s"] = kernels[case]["per_s"]
        res[case] = r
        rows.append([CASES[case][0], str(r["realisations"]), _e(kernels[case]["per_s"]), _e(r["rank1_per_s"]),
                     _e(r["rank2_per_s"]), _e(r["rank2_per_rank_per_s"]),
                     _verdict(r["efficiency"], EFFICIENCY_TARGET, lambda x: f"{100 * x:.0f}%"),
                     f"{100 * r['other_load']:.0f}%"])
    out.table(["model", "realisations", "kernel, 1 core", "1 rank", "2 ranks", "2 ranks, per rank",
               "efficiency (target)", "others"], rows)
    out.line("efficiency = 2-rank throughput / (2 x 1-rank throughput), both measured in this run; others = "
             "other processes' share of the cores during the best runs")
    missed = [c for c, r in res.items() if r["efficiency"] < EFFICIENCY_TARGET]
    for case in missed:   # is it the fixed cost per round (gather, decision, bcast) against a short block?
        r = res[case]
        big = efficiency(sizes, case, r["realisations"], BIG_BLOCK, tmp)
        block_s = 64 * per_real / r["rank1_per_s"]
        r["block_s"], r["big_block"] = block_s, big
        out.line(f"{CASES[case][0]}: a block of 64 realisations takes {1e3 * block_s:.0f} ms on 1 rank; with "
                 f"ensemble.block = {BIG_BLOCK} the efficiency is {100 * big['efficiency']:.0f}% "
                 f"(others {100 * big['other_load']:.0f}%): the loss at block 64 is the fixed cost of a round")
    return res


BIG_BLOCK = 256


def efficiency(sizes, case, realisations, block, tmp):
    """Best 1-rank and 2-rank throughput of the ranks scene of `case`, and the efficiency.
    Realisations are rounded to whole rounds of two blocks, so no rank idles at the end."""
    n = max(2 * block, realisations // (2 * block) * (2 * block))
    path = os.path.join(tmp, f"ranks_{case}_{block}.toml")
    with open(path, "w") as f:
        f.write(_mpi_scene(sizes, case, n, os.path.splitext(path)[0] + ".h5", block=block))
    runs = {1: [], 2: []}
    for round_ in range(sizes.mpi_repeats + MAX_EXTRA_ROUNDS):
        if round_ >= sizes.mpi_repeats and max(max(runs[1])[1], max(runs[2])[1]) <= QUIET_SHARE:
            break
        for ranks in (1, 2):
            runs[ranks].append(_timed_run(ranks, path, tmp))
    (r1, o1), (r2, o2) = max(runs[1]), max(runs[2])
    return {"realisations": n, "block": block, "rank1_per_s": r1, "rank2_per_s": r2,
            "rank2_per_rank_per_s": r2 / 2, "efficiency": r2 / (2.0 * r1), "other_load": max(o1, o2),
            "rank1_runs": runs[1], "rank2_runs": runs[2]}


# ----------------------------------------------------------------- 5. start-up


def bench_startup(sizes, tmp, out):
    """Wall of `mpirun -n 2 mcwave` starts against compile_s and run_s in the result file."""
    from .scene import default_scene_path

    where = tempfile.mkdtemp(prefix="startup-", dir=tmp)
    args = ["mcwave", "run", "--quiet", "--force"]
    scene = "the built-in default scene"
    if not sizes.full:   # the default scene with fewer realisations
        with open(default_scene_path()) as f:
            text = re.sub(r"(?m)^realisations\s*=\s*\d+", "realisations = 512", f.read())
        with open(os.path.join(where, "default.toml"), "w") as f:
            f.write(text)
        args.append("default.toml")
        scene = "the default scene cut to 512 realisations"
    out.section("5. Start-up: `mpirun -n 2 mcwave` (numba kernels are cached: cache=True)",
                f"{scene}; launch = mpirun + Python + imports + MPI init (measured apart), compile_s and "
                f"run_s from the result file, after = the rest (estimates with jackknife, file, exit)")
    env = _child_env(NUMBA_CACHE_DIR=tempfile.mkdtemp(prefix="numba-cold-", dir=tmp)) if sizes.full else _child_env()
    imports = "import mcwave.cli, mcwave.runner, mcwave.plan, h5py, scipy; from mpi4py import MPI; MPI.COMM_WORLD.Barrier()"
    launch = mpirun(2, ["python", "-c", imports], cwd=where)
    starts = ("first (empty numba cache)", "second") if sizes.full else ("second (package cache)",)
    res, rows = {"launch_s": launch, "starts": {}}, []
    for name in starts:
        wall = mpirun(2, args, cwd=where, env=env)
        t = read_timing(os.path.join(where, "results", "default.h5"))
        inside = t.get("wall_s", t["compile_s"] + t["run_s"])
        r = {"total_s": wall, "launch_s": launch, "compile_s": t["compile_s"], "run_s": t["run_s"],
             "after_s": wall - launch - inside, "to_first_realisation_s": launch + t["compile_s"]}
        res["starts"][name] = r
        rows.append([name, f"{wall:.2f} s", f"{launch:.2f} s", f"{t['compile_s']:.2f} s", f"{t['run_s']:.2f} s",
                     f"{r['after_s']:.2f} s", f"{r['to_first_realisation_s']:.2f} s"])
    out.table(["start", "total wall", "launch", "compile_s", "run_s", "after", "until simulating"], rows)
    last = res["starts"][starts[-1]]
    res["second_start_s"] = last["total_s"]
    res["second_start_to_first_realisation_s"] = last["to_first_realisation_s"]
    return res


# ----------------------------------------------------------------- targets and output


def targets(report):
    """Every target with its measurement and verdict."""
    k, ranks = report["kernels"], report["ranks"]
    rows = [{"name": f"{k[c]['label']}: site updates/s/core", "measured": k[c]["per_s"], "target": TARGETS[c]}
            for c in ("wave_noise", "threeleg", "qmodel")]
    rows.append({"name": "wave equation with noise: numba / numpy", "measured": k["wave_noise"]["ratio"],
                 "target": WAVE_NUMPY_RATIO_TARGET})
    for c, r in ranks.items():
        rows.append({"name": f"{k[c]['label']}: 2-rank efficiency", "measured": r["efficiency"],
                     "target": EFFICIENCY_TARGET})
    for r in rows:
        r["pass"] = bool(r["measured"] >= r["target"])
    return rows


def _e(x):
    """A rate in the form 5.9e8."""
    if not math.isfinite(x) or x <= 0:
        return f"{x:g}"
    exp = math.floor(math.log10(x))
    mant = x / 10**exp
    if round(mant, 1) >= 10.0:
        mant, exp = mant / 10, exp + 1
    return f"{mant:.1f}e{exp}"


def _verdict(x, target, fmt):
    if target is None:
        return "-"
    return f"{'PASS' if x >= target else 'MISS'} (>= {fmt(target)})"


class Printer:
    """Readable text on stdout (the bench runs on one rank only)."""

    def __init__(self, stream=None):
        self.stream = stream or sys.stdout

    def line(self, text=""):
        for para in text.split("\n"):
            print(textwrap.fill(para, 100, subsequent_indent="  ") if para else "", file=self.stream)
        self.stream.flush()

    def section(self, title, subtitle):
        self.line()
        self.line(title)
        if subtitle:
            self.line("  " + subtitle)

    def table(self, head, rows):
        widths = [max(len(str(r[i])) for r in [head] + rows) for i in range(len(head))]
        fmt = lambda r: "  " + "  ".join(str(c).ljust(w) for c, w in zip(r, widths)).rstrip()
        print(fmt(head), file=self.stream)
        print("  " + "  ".join("-" * w for w in widths), file=self.stream)
        for r in rows:
            print(fmt(r), file=self.stream)
        self.stream.flush()

    def header(self, report):
        m, s = report["machine"], report["sizes"]
        self.line(f"mcwave bench{' --quick' if report['quick'] else ''}: {m['cpu']}, {m['cores']} cores, "
                  f"numpy {m['numpy']}, numba {m['numba']}, Python {m['python']}")
        self.line("site update = one site of one layer of one realisation of one load channel; rates per "
                  f"core, float64, disorder on unless said; kernel width {s['width']}, batch {s['batch']}")
        self.line("each section ends with the share of the cores other processes took meanwhile: above a few "
                  "percent its numbers are low")

    def targets(self, report):
        self.section("Targets (this 2-core machine, float64, noise on)", "")
        self.table(["target", "measured", "needed", ""],
                   [[t["name"], _fmt_target(t["measured"], t["name"]), _fmt_target(t["target"], t["name"]),
                     "PASS" if t["pass"] else "MISS"] for t in report["targets"]])
        reasons = [_why(t, report) for t in report["targets"] if not t["pass"]]
        for r in dict.fromkeys(reasons):   # once each, in order
            self.line(r)
        self.line(f"bench took {report['bench_s']:.0f} s; load average at the end "
                  f"{report['machine']['load_average_end']:.2f}")

    def readme_table(self, report):
        self.section("For the README (measured on this machine)", "")
        for row in readme_rows(report):
            print(row, file=self.stream)
        self.stream.flush()


def _fmt_target(x, name):
    if "efficiency" in name:
        return f"{100 * x:.0f}%"
    if "numpy" in name:
        return f"{x:.1f}x"
    return _e(x)


def _why(t, report):
    """A line naming what the measurements say limits a missed target."""
    lim = report["limits"]
    if "efficiency" in t["name"]:
        two = lim.get("two_cores", {})
        ranks = "; ".join(f"{SHORT[c]} {_e(r['rank1_per_s'])} on 1 rank, {_e(r['rank2_per_rank_per_s'])} per "
                          f"rank on 2" for c, r in report["ranks"].items())
        bare = "; ".join(f"{SHORT[c]} {100 * v['ratio']:.0f}%" for c, v in two.items() if c in SHORT)
        big = "; ".join(f"{SHORT[c]} {100 * r['big_block']['efficiency']:.0f}% at block {BIG_BLOCK} "
                        f"(a block of 64 takes {1e3 * r['block_s']:.0f} ms)"
                        for c, r in report["ranks"].items() if "big_block" in r)
        return (f"  why the 2-rank efficiency misses: per-rank rate {ranks}. Two bare kernel processes at once "
                f"reach {bare or '(not measured with --quick)'} of 2x (section 2): that share is the machine "
                f"(clock, shared cache, hypervisor, other load); the rest is the engine's fixed cost per "
                f"round (gather of the block tallies, decision, broadcast) against the time of one block: "
                f"{big} (section 4)")
    if "numpy" in t["name"]:
        k = report["kernels"]
        wide = lim.get("vector512", {}).get("wave_noise")
        return (f"  why {t['name']} misses: numpy computes the same counter hash, vectorised over whole arrays, "
                f"and the hash is half of the numba kernel's time: RNG alone numba/numpy "
                f"{lim['rng_per_s'] / lim['numpy_rng_per_s']:.1f}x, noise-free stencil numba/numpy "
                f"{k['wave_clean']['ratio']:.1f}x, the noisy kernel {k['wave_noise']['ratio']:.1f}x. The kernel "
                f"draws the noise into an array and then runs the stencil (two passes)"
                + (f"; 512-bit vectors make it {wide['speedup']:.2f}x faster than 256-bit (section 2)" if wide
                   else ""))
    case = next(c for c in MODELS if report["kernels"][c]["label"] in t["name"])
    return (f"  why {t['name']} misses: {100 * lim[case]['rng_share']:.0f}% of its time is the random "
            f"numbers (RNG alone {_e(lim['rng_per_s'])}/s, stencil alone "
            f"{_e(lim[case]['stencil_alone_per_s'])}/s); see the batch scan and 512-bit rows in section 2")


def readme_rows(report):
    """A markdown table of the headline numbers."""
    k, ranks, s = report["kernels"], report["ranks"], report["sizes"]
    caption = (f"Measured on this machine ({report['machine']['cpu']}, {report['machine']['cores']} cores), "
               f"float64, `mcwave bench{' --quick' if report['quick'] else ''}`: site updates per second per "
               f"core, kernels at width {s['width']}, batch {s['batch']}; `mpirun` runs: width "
               f"{s['engine_width']}, depth {s['engine_depth']}, batch 64, response at 4 depths.")
    head = ("| model | numba, 1 core | numpy, 1 core | numba / numpy | `mpirun -n 1` | `mpirun -n 2` (per rank) "
            "| efficiency | target |")
    rows = [caption, "", head, "|---|---|---|---|---|---|---|---|"]
    for c in MODELS:
        r = ranks.get(c)
        eng1 = _e(r["rank1_per_s"]) if r else "-"
        eng2 = f"{_e(r['rank2_per_s'])} ({_e(r['rank2_per_rank_per_s'])})" if r else "-"
        eff = f"{100 * r['efficiency']:.0f}%" if r else "-"
        goal = [f">= {_e(TARGETS[c])}/core" if c in TARGETS else "", ">= 8x numpy" if c == "wave_noise" else "",
                ">= 90% eff." if r else ""]
        rows.append(f"| {k[c]['label']} | {_e(k[c]['per_s'])} | {_e(k[c]['numpy_per_s'])} | "
                    f"{k[c]['ratio']:.1f}x | {eng1} | {eng2} | {eff} | {', '.join(g for g in goal if g)} |")
    st = report["startup"]
    comp = sum(v["first_call_s"] for v in k.values())
    first = st["starts"].get("first (empty numba cache)")
    rows.append("")
    last = list(st["starts"].values())[-1]
    rows.append(f"Start-up of `mpirun -n 2 mcwave` with the numba cache warm: {last['to_first_realisation_s']:.1f} s "
                f"until simulating (launch {last['launch_s']:.1f} s, cache load {last['compile_s']:.1f} s); the "
                f"default scene then takes {last['total_s']:.1f} s in all ({last['run_s']:.1f} s simulating, "
                f"{last['after_s']:.1f} s estimates and file)"
                + (f". First start with an empty cache: compile {first['compile_s']:.1f} s, {first['total_s']:.1f} s "
                   f"in all" if first else "") + f". Kernel compile or cache load in the bench: {comp:.1f} s, not in "
                f"any rate.")
    return rows
