"""What the bench measures (cases, sizes, targets), its timers, the other-load meter
and the text output shared by every section."""
import math
import os
import statistics
import sys
import textwrap
import time
from dataclasses import dataclass

import numpy as np

# ----------------------------------------------------------------- what is measured

TARGETS = {  # site updates / s / core through the engine (`mpirun -n 1 mcwave run`), float64, noise on
    "wave_noise": 1.2e9,
    "threeleg": 1.2e9,
    "qmodel": 1.2e9,
}
NOISE_OVER_CLEAN_TARGET = 0.5   # white-noise wave through the engine against the same engine without noise
USER_NUMPY_RATIO_TARGET = 12.0  # every noisy kernel against the plain numpy a user would write (baselines.py)
NOISY = ("wave_noise", "threeleg", "qmodel")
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
    full: bool            # cold-cache start, 512-bit and two-cores probes, py-pde
    pde_steps: int = 4096  # steps of py-pde's WavePDE per timing


FULL = Sizes(width=1024, batch=64, layers=256, numpy_layers=16, repeats=7,
             batches=(8, 16, 32, 64, 128, 256), engine_width=1024, engine_depth=256,
             engine_block=256, mpi_seconds=2.0, mpi_models=("wave_noise", "wave_clean", "threeleg", "qmodel"),
             mpi_repeats=2, copy_big_mib=1024, full=True)
QUICK = Sizes(width=256, batch=64, layers=32, numpy_layers=4, repeats=3, batches=(16, 64),
              engine_width=512, engine_depth=64, engine_block=64, mpi_seconds=0.25,
              mpi_models=("wave_noise",), mpi_repeats=1, copy_big_mib=64, full=False)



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
    from ..models import model_for
    from ..scene import parse_scene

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
    """fn() -> seconds of the plain-numpy twin (mcwave.reference) of a kernel case: its
    `advance`, called as Model.advance calls the kernel, on the same state from the same top."""
    from .. import reference as ref

    model = kernel_model(case, width, layers)
    top = 1.0 + np.random.default_rng(1).random((width, batch))
    gravity = np.ones(1)
    state = model.new_state(1, batch)
    twin = getattr(ref, model.kind).advance
    call = lambda: twin(state, gravity, model.medium, 0, 0, layers)

    def once():
        for a in state[:model.n_fields]:
            a.fill(0.0)
        model.set_top(state, 0, top)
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
    """{case: {per_s, median_per_s}} of the numpy twins, and {"user:" + case: ...} of the
    numpy a user would write (baselines.py), all interleaved."""
    from . import baselines

    warm_allocator()
    timers = {c: numpy_timer(c, width, batch, layers) for c in cases}
    timers.update({"user:" + c: baselines.timer(c, width, batch, layers) for c in cases})
    n = float(width) * batch * layers
    return {c: {"per_s": n / best, "median_per_s": n / median}
            for c, (best, median) in interleaved(timers, repeats).items()}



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
        from ..summary import aligned

        for line in aligned(head, rows, indent="  "):
            print(line, file=self.stream)
        self.stream.flush()

    def header(self, report):
        m, s = report["machine"], report["sizes"]
        self.line(f"mcwave bench{' --quick' if report['quick'] else ''}: {m['cpu']}, {m['cores']} cores, "
                  f"numpy {m['numpy']}, numba {m['numba']}, Python {m['python']}")
        self.line("site update = one site of one layer of one realisation of one load channel; rates per "
                  f"core, float64, disorder on unless said; kernel width {s['width']}, batch {s['batch']}")
        self.line("each section ends with the share of the cores other processes took meanwhile: above a few "
                  "percent its numbers are low")
