"""Sections 1 and 2: each kernel on one core against plain numpy (as a user writes it, and
mcwave's twin) and py-pde, and what limits it (the generators, stencil, roofline, batch size
against cache, copy bandwidth, vector width, two cores at once)."""
import json
import math
import os
import statistics
import subprocess
import sys
import time

import numpy as np

from ..errors import RunError
from .common import (
    CASES,
    MODELS,
    NOISY,
    SHORT,
    STENCIL_ALONE,
    USER_NUMPY_RATIO_TARGET,
    OtherLoad,
    _e,
    _l2_bytes,
    _verdict,
    best_of,
    interleaved,
    numba_rates,
    numba_timer,
    numpy_rates,
    warm_allocator,
)

# ----------------------------------------------------------------- 1. kernels


def bench_kernels(sizes, out):
    """Numba rates of the four models (and of the fixed/zero-width variants) against the
    user-written numpy (numpy's Generator, np.roll), mcwave's numpy twins and py-pde."""
    out.section("1. Kernels, one core: site updates / s (numba compile or cache load timed apart)",
                f"width {sizes.width}, batch {sizes.batch} realisations, {sizes.layers} layers per call "
                f"(numpy: {sizes.numpy_layers}), one load channel under gravity, best of {sizes.repeats}; "
                f"numpy as a user writes it: default_rng().random((L, B)) per layer, np.roll (baselines.py); "
                f"numpy twin: mcwave/reference (the counter hash in numpy)")
    res = numba_rates(CASES, sizes.width, sizes.batch, sizes.layers, sizes.repeats)
    npr = numpy_rates(MODELS, sizes.width, sizes.batch, sizes.numpy_layers, max(3, sizes.repeats // 2))
    for case, r in res.items():
        r["label"] = CASES[case][0]
        if case in MODELS:
            r["numpy_per_s"], r["numpy_median_per_s"] = npr[case]["per_s"], npr[case]["median_per_s"]
            r["user_numpy_per_s"] = npr["user:" + case]["per_s"]
            r["ratio"] = r["per_s"] / r["numpy_per_s"]
            r["user_ratio"] = r["per_s"] / r["user_numpy_per_s"]
    rows = []
    for case in MODELS:
        r = res[case]
        rows.append([r["label"], _e(r["per_s"]), _e(r["median_per_s"]), _e(r["user_numpy_per_s"]),
                     f"{r['user_ratio']:.1f}x",
                     _verdict(r["user_ratio"], USER_NUMPY_RATIO_TARGET if case in NOISY else None,
                              lambda x: f"{x:.0f}x"),
                     _e(r["numpy_per_s"]), f"{r['ratio']:.1f}x", f"{r['first_call_s']:.2f} s ({r['compile']})"])
    out.table(["model", "numba", "(median)", "numpy (user)", "numba/user", "target", "numpy twin", "numba/twin",
               "first call"], rows)
    pde = pde_rate(sizes)
    res["py_pde"] = pde
    if pde.get("per_s"):
        w, c = res["wave_noise"], res["wave_clean"]
        pde["wave_noise_ratio"], pde["wave_clean_ratio"] = w["per_s"] / pde["per_s"], c["per_s"] / pde["per_s"]
        out.line(f"py-pde {pde['py_pde']} WavePDE on the same grid ({pde['solver']}; one realisation, no noise; "
                 f"compile {pde['compile_s']:.0f} s apart): {_e(pde['per_s'])} site updates/s; mcwave's wave kernel "
                 f"{pde['wave_noise_ratio']:.0f}x that with white noise, {pde['wave_clean_ratio']:.0f}x without")
    else:
        out.line(f"py-pde: {pde['note']}")
    out.line(f"compile / cache load, all kernels: {sum(r['first_call_s'] for c, r in res.items() if c in CASES):.2f} s "
             f"(not in any rate)")
    return res


def pde_python():
    """The Python of the environment `make bench-pde` builds (.venv-pde in the working
    directory or beside the mcwave package's folder), or None."""
    import mcwave

    for root in (os.getcwd(), os.path.dirname(os.path.dirname(os.path.abspath(mcwave.__file__)))):
        path = os.path.join(root, ".venv-pde", "bin", "python")
        if os.access(path, os.X_OK):
            return path
    return None


def pde_rate(sizes):
    """py-pde's WavePDE on the kernels' grid (pde_wave.py, in its own environment's Python)."""
    python = pde_python()
    if python is None:
        return {"note": "not installed, run make bench-pde"}
    if not sizes.full:
        return {"note": "not measured with --quick (its stepper compiles for ~30 s)"}
    script = os.path.join(os.path.dirname(os.path.abspath(__file__)), "pde_wave.py")
    try:
        r = subprocess.run([python, script, str(sizes.width), str(sizes.pde_steps), "3"], capture_output=True,
                           text=True, timeout=600, env=_child_env(), check=False)
    except subprocess.TimeoutExpired:
        return {"note": "py-pde run timed out (600 s)"}
    if r.returncode:
        return {"note": f"py-pde run failed: {(r.stderr.strip().splitlines() or ['?'])[-1]}"}
    return json.loads(r.stdout.strip().splitlines()[-1])


# ----------------------------------------------------------------- 2. limits


def bench_limits(sizes, kernels, tmp, out):
    """What limits the kernels: random numbers, stencil, batch size / cache, bandwidth, vectors."""
    out.section("2. What limits the kernels",
                "the generators alone and inside each noisy kernel; stencil alone: the same kernel with fixed "
                "disorder (wave: frozen noise, drawn once)")
    res = {"copy": copy_bandwidth(sizes)}
    res["generators"] = bench_generators(sizes, kernels, out)
    res["rng_per_s"] = res["generators"]["pair"]["per_s"]
    res["numpy_rng_per_s"] = res["generators"]["numpy twin"]["per_s"]
    res.update(roofline(sizes, kernels, res, out))
    c = res["copy"]
    out.line(f"copy bandwidth (read + write, np.copyto): {c['small_bytes'] // 1024} KiB arrays (in L2) "
             f"{c['small_per_s'] / 1e9:.0f} GB/s, {c['big_bytes'] // 2**20} MiB arrays "
             f"{c['big_per_s'] / 1e9:.0f} GB/s; a numba loop on 1 MiB in L2 {c['l2_stream_per_s'] / 1e9:.0f} GB/s; "
             f"the state of one batch fits in L2 (batch scan below)")
    res["batch_scan"] = batch_scan(sizes, out)
    if sizes.full:
        res["vector512"] = vector512_probe(sizes, kernels, tmp, out)
        res["two_cores"] = two_cores_probe(sizes, tmp, out)
    return res


def _two_pass_timers(fill, sizes, layers):
    """{model: fn() -> seconds} of each noisy kernel drawing its layer's disorder with `fill`
    into an (L, B) array, then running the model's fixed-disorder stencil on it (the kernels'
    structure before they drew in the sweep)."""
    from .. import rng
    from ..models import qmodel, threeleg, wave
    from ..models.base import skewed_arrays

    L, B = sizes.width, sizes.batch
    key = rng.stream_key(7, 0)
    top = 1.0 + np.random.default_rng(1).random((L, B))
    a, b, d, buf = skewed_arrays([(L, B), (L, B), (L, B), (5, B)])   # as the models' states: no 4K aliasing

    def timed(step):
        def once():
            a[...] = top
            b.fill(0.0)
            t = time.perf_counter()
            step()
            return time.perf_counter() - t
        return once
    return {"wave_noise": timed(lambda: _two_pass_wave(fill, wave._layer_noisy, a, b, d, buf, key, layers)),
            "threeleg": timed(lambda: _two_pass_threeleg(fill, threeleg._layer, a, b, d, buf, key, layers)),
            "qmodel": timed(lambda: _two_pass_qmodel(fill, qmodel._layer, a, d, buf, key, layers))}


def _njit(f):
    from numba import njit

    return njit(f)


@_njit
def _two_pass_wave(fill, layer, P, S, A, U, key, layers):
    for n in range(layers):
        fill(A, key, n, 0, 0.7, 0.6)                 # 1 + v, v ~ U[-0.3, 0.3]
        layer(P, S, A, 1, 0.25, 1.0, U)


@_njit
def _two_pass_threeleg(fill, layer, F, X, P, buf, key, layers):
    for n in range(layers):
        fill(P, key, n, 0, 0.0, 1.0)
        layer(F, X, P, 1.0, buf)


@_njit
def _two_pass_qmodel(fill, layer, W, Q, buf, key, layers):
    for n in range(layers):
        fill(Q, key, n, 0, 0.0, 1.0)
        layer(W, Q, 1.0, buf)


def bench_generators(sizes, kernels, out):
    """Draws / s of each candidate generator alone (one (width, batch) layer per call) and the
    noisy kernels' rate with it (two passes: draw the layer, then the stencil), against numpy's
    own generator and mcwave's numpy twin; mcwave's kernels draw in the sweep instead."""
    from .. import reference as ref
    from .. import rng
    from .candidates import CANDIDATES

    out_arr = np.empty((sizes.width, sizes.batch))
    key = rng.stream_key(7, 0)
    gen = np.random.default_rng(3)

    def alone(fill):
        def once():
            t = time.perf_counter()
            for n in range(sizes.layers):
                fill(out_arr, key, n, 0, 0.0, 1.0)
            return time.perf_counter() - t
        return once

    def numpy_once(draw):
        def once():
            t = time.perf_counter()
            for n in range(sizes.numpy_layers):
                draw(n)
            return time.perf_counter() - t
        return once

    warm_allocator()
    timers = {name: alone(c[0]) for name, c in CANDIDATES.items()}
    # (--quick: two generators inside the kernels; each of these compiles apart, uncached)
    inside = {name: _two_pass_timers(c[0], sizes, sizes.layers) for name, c in CANDIDATES.items()
              if sizes.full or name in ("splitmix64", "pair")}
    flat = dict(timers)
    flat.update({f"{name}|{m}": fn for name, t in inside.items() for m, fn in t.items()})
    flat.update({f"mcwave|{m}": numba_timer(m, sizes.width, sizes.batch, sizes.layers)[0] for m in NOISY})
    flat["numpy Generator.random"] = numpy_once(lambda n: gen.random((sizes.width, sizes.batch)))
    flat["numpy twin"] = numpy_once(lambda n: ref.helpers.uniform_block(key, n, sizes.width, 0, sizes.batch))
    best = interleaved(flat, max(3, sizes.repeats // 2))
    draws = float(sizes.width) * sizes.batch
    res = {}
    for name in list(CANDIDATES) + ["numpy Generator.random", "numpy twin"]:
        layers = sizes.layers if name in CANDIDATES else sizes.numpy_layers
        r = {"per_s": draws * layers / best[name][0]}
        if name in CANDIDATES:
            r["bits"], r["per_hash"], r["what"] = CANDIDATES[name][1:]
            r.update({m: draws * sizes.layers / best[f"{name}|{m}"][0] for m in NOISY if name in inside})
        res[name] = r
    rows = [[name, r.get("what", "numpy's PCG64" if "Generator" in name else "the counter hash on uint64 arrays"),
             str(r.get("bits", 53 if "Generator" in name else 32)), _e(r["per_s"])]
            + [_e(r[m]) if m in r else "-" for m in NOISY] for name, r in res.items()]
    res["mcwave's kernels"] = {m: draws * sizes.layers / best[f"mcwave|{m}"][0] for m in NOISY}
    rows.append(["mcwave's kernels", "pair, drawn as the sweep reaches it (one pass)", "32", "-"]
                + [_e(res["mcwave's kernels"][m]) for m in NOISY])
    out.line("counter-based generators (candidates.py): draws/s alone, filling a (width, batch) layer, and the "
             "noisy kernels with each (two passes per layer: draw, then the fixed-disorder stencil), all timed in "
             "turn with mcwave's own kernels (last row):")
    out.table(["generator", "what", "bits", "draws/s", "wave, noise", "three-leg", "q-model"], rows)
    return res


def roofline(sizes, kernels, lim, out):
    """What bounds each noisy kernel: its random numbers (one draw per site update, at the
    generator's rate alone), its stencil (fixed disorder, measured), their sum (no overlap)
    and the L2 traffic of the state it streams (bytes per update at the in-L2 copy rate)."""
    rows, res = [], {}
    l2 = lim["copy"]["l2_stream_per_s"]
    for case in MODELS:
        k, s = kernels[case], kernels[STENCIL_ALONE[case]]
        rng_rate = lim["rng_per_s"] if case in NOISY else math.inf
        sum_of_parts = 1.0 / (1.0 / rng_rate + 1.0 / s["per_s"])
        bound = min(rng_rate, s["per_s"])
        traffic = STREAMED_BYTES[case]
        res[case] = {"stencil_alone_per_s": s["per_s"], "sum_of_parts_per_s": sum_of_parts,
                     "overlap_bound_per_s": bound, "bytes_per_update": traffic, "l2_bound_per_s": l2 / traffic,
                     "rng_share": k["per_s"] / rng_rate if case in NOISY else 0.0,
                     "of_bound": k["per_s"] / bound, "state_bytes": k["state_bytes"]}
        r = res[case]
        rows.append([k["label"], _e(k["per_s"]), _e(rng_rate) if case in NOISY else "-", _e(s["per_s"]),
                     _e(sum_of_parts), _e(bound), f"{traffic} B", _e(l2 / traffic), f"{100 * r['of_bound']:.0f}%"])
    out.line("roofline: the kernel against its parts (one draw per update at the generator's rate alone; the "
             "stencil with the disorder fixed), their sum (no overlap) and the faster part alone (full overlap), "
             "and the state bytes streamed through L2 per update at the rate a numba loop streams an L2-resident "
             "working set (x += s y on 2 x 512 KiB):")
    out.table(["model", "measured", "draws alone", "stencil alone", "no overlap", "full overlap", "L2 bytes/update",
               "L2 bound", "of full overlap"], rows)
    out.line("per update the hash costs half a splitmix64: one 64-bit multiply (vpmullq, 3 uops on one port for "
             "8 lanes at 512 bits), three shifts and xors, and a conversion to float64; the stencils stream their "
             "fields through L2, read and written once per layer (wave: P, S; three-leg: F, X; q-model: W; 8 bytes "
             "each way), their disorder staying in L1")
    return res


# read + write of each field per site update, 8 bytes each: wave P, S; three-leg F, X; q-model W
STREAMED_BYTES = {"wave_noise": 32, "wave_clean": 32, "threeleg": 32, "qmodel": 16}


@_njit
def _stream(x, y, s, reps):
    for _ in range(reps):
        for i in range(x.shape[0]):
            x[i] += s * y[i]


def l2_stream():
    """Bytes / s (2 reads + 1 write per element) of a numba loop on an L2-resident 1 MiB."""
    x, y = np.ones(64 * 1024), np.ones(64 * 1024)
    _stream(x, y, 1e-9, 1)

    def once():
        t = time.perf_counter()
        _stream(x, y, 1e-9, 200)
        return time.perf_counter() - t
    best, _ = best_of(once, 5)
    return 24.0 * x.size * 200 / best


def copy_bandwidth(sizes):
    """Bytes / s (read + write) of np.copyto on an L2-resident and on a large array, and of
    a numba loop streaming an L2-resident working set."""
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
    res["l2_stream_per_s"] = l2_stream()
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
    mcwave/config.py) against numba's default 256-bit vectors (MCWAVE_VECTOR_BITS=256),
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
    out.line("512-bit vectors (mcwave's choice on AVX-512, mcwave/config.py) against numba's default 256-bit "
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
