"""Section 6: what the ensemble itself costs against the work, and how it scales.

On a wave scene whose blocks take ~5 ms (the short blocks of an overnight run):

* per block, in one process: the block's time; the engine's own work after it (merging
  the block into its group's tally, one probe for control messages); their ratio;
* per checkpoint: the state a rank sends (pickled bytes and time), the estimates and
  the compressed file root writes (seconds, bytes), against the checkpoint interval;
* real `mpirun -n 1`, `-n 2` and, oversubscribed on this machine, `-n 8` runs of the
  same scene: throughput, the 2-rank efficiency, and -n 8 against -n 2 (same cores,
  4x the ranks and messages: the coordination overhead).
"""
import os
import pickle
import time

import numpy as np

from ..scene import DEFAULT_GROUPS
from .common import CASES, POINT_WIDTH, _e, _verdict, scene_text
from .mpi import _timed_run

BLOCK_SECONDS = 0.005
EFFICIENCY_TARGET_SHORT = 0.95     # 2 ranks with ~5 ms blocks
CHECKPOINT_SHARE = 0.01            # of the time between checkpoints
OVERSUBSCRIBED = 8
LARGE_GROUPS = 1024
DEPTHS = 4


def _scene(sizes, block, realisations, output, groups=None):
    d = sizes.engine_depth
    load = f"point = 1.0\npoint_width = {POINT_WIDTH['wave']}"
    text = scene_text(CASES["wave_noise"][1], sizes.engine_width, d, load, "response = true\nnegative = true",
                      depths=[d * (i + 1) // DEPTHS for i in range(DEPTHS)], realisations=realisations,
                      block=block, batch=min(block, 64), output=output)
    return text if groups is None else text.replace("seed = 7\n", f"seed = 7\ngroups = {groups}\n")


def _median(fn, repeats):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def in_process(sizes, block, tmp, G=DEFAULT_GROUPS):
    """Block time, per-block engine work, checkpoint costs with G groups, on one process."""
    from mpi4py import MPI

    from ..ensemble import CONTROL, EnsembleResult, _messages
    from ..groups import GroupTallies
    from ..plan import Plan
    from ..runner import finalize
    from ..scene import parse_scene
    from ..stats import merge
    from ..store import write_result

    path = os.path.join(tmp, "ensemble_inproc.h5")
    scene = parse_scene(_scene(sizes, block, block * G * 4, path, groups=G), source="bench:ensemble")
    plan = Plan(scene)
    plan.warmup()
    tallies = [plan.compute_block(b) for b in range(G)]            # one block per group
    block_s = _median(lambda: plan.compute_block(G), 5)
    state = GroupTallies(scene.ensemble)
    for b, t in enumerate(tallies):
        state.add(b, t)
    more = plan.compute_block(G)
    merge_s = _median(lambda: merge(state.tallies[0], more), 20)
    comm = MPI.COMM_WORLD
    probe_s = _median(lambda: list(_messages(comm, 0, CONTROL)), 200)
    part = state.part(range(0, G, 2))                     # what one of two ranks sends
    pickled = pickle.dumps(part, protocol=pickle.HIGHEST_PROTOCOL)
    pickle_s = _median(lambda: pickle.loads(pickle.dumps(part, protocol=pickle.HIGHEST_PROTOCOL)), 5)
    result = EnsembleResult(state, False, "", 1, {}, None)
    from ..ensemble import _finish_timings

    _finish_timings(result, plan, 0.0, time.perf_counter(), time.perf_counter())
    estimates_s = _median(lambda: finalize(plan, result), 3)
    sections = finalize(plan, result)
    write_s = _median(lambda: write_result(path, scene, result, sections, "partial"), 3)
    tally_bytes = float(sum(o.tally_bytes() for o in plan.observables))
    return {"block": block, "groups": G, "block_s": block_s, "merge_s": merge_s, "probe_s": probe_s,
            "per_block_overhead": (merge_s + probe_s) / block_s, "tally_bytes": tally_bytes,
            "part_bytes": len(pickled), "pickle_s": pickle_s, "estimates_s": estimates_s, "write_s": write_s,
            "file_bytes": os.path.getsize(path), "checkpoint_s": estimates_s + write_s,
            "checkpoint_every_s": scene.run.checkpoint_every}


def bench_ensemble(sizes, kernels, tmp, out):
    """The ensemble's own costs (section 6)."""
    per_real = sizes.engine_width * sizes.engine_depth * 1.0
    rate = kernels["wave_noise"]["per_s"]
    block = max(1, int(round(BLOCK_SECONDS * rate / per_real)))
    out.section("6. Ensemble: the engine's own costs against ~5 ms blocks (wave, noise)",
                f"width {sizes.engine_width}, depth {sizes.engine_depth}, response + negative at {DEPTHS} depths, "
                f"block {block} realisations, {DEFAULT_GROUPS} jackknife groups (the default); "
                f"rank r computes groups r, r + P, ...; no message per block, states travel only at checkpoints")
    ip = in_process(sizes, block, tmp)
    big = in_process(sizes, block, tmp, LARGE_GROUPS) if sizes.full else None
    out.table(["per block", "seconds", "share of the block"],
              [["the block (compute_block)", f"{1e3 * ip['block_s']:.2f} ms", "100%"],
               ["merge into its group", f"{1e6 * ip['merge_s']:.1f} us", f"{100 * ip['merge_s'] / ip['block_s']:.2f}%"],
               ["probe for control messages", f"{1e6 * ip['probe_s']:.2f} us",
                f"{100 * ip['probe_s'] / ip['block_s']:.3f}%"]])
    every = ip["checkpoint_every_s"]
    out.table(["per checkpoint", "value", "share of the interval"],
              [["a rank's state (half the groups), pickled", f"{ip['part_bytes'] / 2**20:.2f} MiB, "
                f"{1e3 * ip['pickle_s']:.1f} ms to pickle + unpickle", "(while it computes on)"],
               ["root: estimates of all groups", f"{ip['estimates_s']:.3f} s",
                f"{100 * ip['estimates_s'] / every:.2f}%"],
               ["root: the compressed file", f"{ip['write_s']:.3f} s, {ip['file_bytes'] / 2**20:.2f} MiB",
                f"{100 * ip['write_s'] / every:.2f}%"],
               ["root: checkpoint in all", f"{ip['checkpoint_s']:.3f} s", (
                   f"{'PASS' if ip['checkpoint_s'] / every <= CHECKPOINT_SHARE else 'MISS'} "
                   f"({100 * ip['checkpoint_s'] / every:.2f}% <= {100 * CHECKPOINT_SHARE:g}%)")]])
    if big:
        out.table([f"with {LARGE_GROUPS} groups (a cluster's)", "value", "share of the interval"],
                  [["a rank's state (half the groups), pickled", f"{big['part_bytes'] / 2**20:.1f} MiB", ""],
                   ["root: estimates + compressed file", f"{big['estimates_s']:.2f} s + {big['write_s']:.2f} s, "
                    f"{big['file_bytes'] / 2**20:.1f} MiB", f"{100 * big['checkpoint_s'] / every:.2f}%"]])
    out.line(f"share of the interval: against run.checkpoint_every = {every:g} s (the default); only root's own "
             f"blocks wait meanwhile")
    n = max(4 * block, int(sizes.mpi_seconds * 2 * rate / per_real) // (2 * block) * (2 * block))
    path = os.path.join(tmp, "ensemble_ranks.toml")
    with open(path, "w") as f:
        f.write(_scene(sizes, block, n, os.path.splitext(path)[0] + ".h5"))
    runs = {}
    for ranks in (1, 2, OVERSUBSCRIBED, 1, 2):
        runs.setdefault(ranks, []).append(_timed_run(ranks, path, tmp))
    best = {r: max(v) for r, v in runs.items()}
    r1, r2, r8 = (best[k][0] for k in (1, 2, OVERSUBSCRIBED))
    eff = r2 / (2.0 * r1)
    rows = [["1", _e(r1), "-", f"{100 * best[1][1]:.0f}%"],
            ["2", _e(r2), _verdict(eff, EFFICIENCY_TARGET_SHORT, lambda x: f"{100 * x:.0f}% of 2x"),
             f"{100 * best[2][1]:.0f}%"],
            [f"{OVERSUBSCRIBED} (on {os.cpu_count()} cores)", _e(r8), f"{100 * r8 / r2:.0f}% of -n 2",
             f"{100 * best[OVERSUBSCRIBED][1]:.0f}%"]]
    out.table(["ranks", "site updates/s", "efficiency", "others"], rows)
    out.line(f"{n} realisations in blocks of {block}; best of 2 runs at -n 1 and -n 2, 1 at -n {OVERSUBSCRIBED}; "
             f"-n {OVERSUBSCRIBED} shares the same cores, so against -n 2 it shows what 4x the ranks cost "
             f"(time-slicing, idle polls, imbalance at the end)")
    return {**ip, "large_groups": big, "realisations": n, "rank1_per_s": r1, "rank2_per_s": r2,
            f"rank{OVERSUBSCRIBED}_per_s": r8,
            "efficiency": eff, "oversubscribed_over_rank2": r8 / r2,
            "other_load": max(v[1] for v in best.values())}

