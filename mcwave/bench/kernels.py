"""Sections 1 and 2: each kernel on one core against its numpy twin, and what limits it
(random numbers, stencil, batch size against cache, copy bandwidth, vector width, two
cores at once)."""
import json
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
    SHORT,
    STENCIL_ALONE,
    TARGETS,
    WAVE_NUMPY_RATIO_TARGET,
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
    out.line(f"RNG alone in numpy (reference.helpers.uniform_block, the same hash on uint64 arrays): "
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
    numpy (reference.helpers.uniform_block), one (width, batch) layer per call."""
    from .. import reference as ref
    from ..models import wave
    from ..rng import stream_key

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
            ref.helpers.uniform_block(key, n, sizes.width, 0, sizes.batch)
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
