"""Sections 4 and 5: real `mpirun -n 1` and `-n 2` runs (parallel efficiency) and the
start-up of `mpirun -n 2 mcwave`."""
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

from ..errors import RunError
from .common import CASES, EFFICIENCY_TARGET, POINT_WIDTH, QUIET_SHARE, OtherLoad, _e, _verdict, scene_text
from .kernels import _child_env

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
    for case in missed:   # is it the engine's cost per block against a short block?
        r = res[case]
        big = efficiency(sizes, case, r["realisations"], BIG_BLOCK, tmp)
        block_s = 64 * per_real / r["rank1_per_s"]
        r["block_s"], r["big_block"] = block_s, big
        out.line(f"{CASES[case][0]}: a block of 64 realisations takes {1e3 * block_s:.0f} ms on 1 rank; with "
                 f"ensemble.block = {BIG_BLOCK} the efficiency is {100 * big['efficiency']:.0f}% "
                 f"(others {100 * big['other_load']:.0f}%): what is lost at block 64 and not at "
                 f"{BIG_BLOCK} is a cost per block")
    return res


BIG_BLOCK = 256


def efficiency(sizes, case, realisations, block, tmp):
    """Best 1-rank and 2-rank throughput of the ranks scene of `case`, and the efficiency.
    Realisations are rounded to whole pairs of blocks, so both ranks own as many blocks."""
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
    from ..scene import default_scene_path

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
    imports = ("import mcwave.cli, mcwave.runner, mcwave.plan, h5py, scipy; "
               "from mpi4py import MPI; MPI.COMM_WORLD.Barrier()")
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
