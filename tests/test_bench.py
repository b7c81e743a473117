"""`mcwave bench`: it runs, prints every model with its numba and numpy rates, and saves
its numbers as JSON. Speed itself is never asserted (it depends on the machine)."""
import json
import math

import pytest
from conftest import mcwave

from mcwave.bench import common as bench_common
from mcwave.bench import engine as bench_engine


def _positive(x):
    return isinstance(x, (int, float)) and math.isfinite(x) and x > 0


def test_every_bench_scene_is_valid():
    """The kernel cases and the engine variants are scenes the validator accepts."""
    from mcwave.plan import Plan

    for case in bench_common.CASES:
        assert bench_common.kernel_model(case, 64, 8).L == 64
    for sizes in (bench_common.QUICK, bench_common.FULL):
        specs = [("threeleg", load or bench_engine.FULL_LOAD, obs) for _, load, obs in bench_engine.OBSERVABLE_VARIANTS]
        specs += [(c, 'point = 1.0\noverload = { dist = "uniform", lo = 0.0, hi = 2.0 }',
                   "response = true\ncorrelation = true") for c in ("wave_noise", "threeleg", "qmodel")]
        for spec in specs:
            Plan(bench_engine._engine_scene(sizes, *spec))
    plan = Plan(bench_engine._engine_scene(bench_common.FULL, "threeleg", bench_engine.FULL_LOAD, "response = true"))
    assert plan.channel_names == ("point",)


def test_rate_format_and_verdicts():
    assert bench_common._e(5.93e8) == "5.9e8"
    assert bench_common._e(9.97e8) == "1.0e9"
    assert bench_common._verdict(5e8, 4e8, bench_common._e).startswith("PASS")
    assert bench_common._verdict(3e8, 4e8, bench_common._e).startswith("MISS")


@pytest.mark.mpi
def test_quick_bench_runs_and_saves_json(tmp_path):
    r = mcwave(["bench", "--quick", "--json", "bench.json"], cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr
    out = r.stdout
    for case in bench_common.MODELS:
        assert bench_common.CASES[case][0] in out
    for word in ("numba", "numpy", "numba/numpy", "efficiency", "target", "| model |"):
        assert word in out
    with open(tmp_path / "bench.json") as f:
        report = json.load(f)
    assert {"kernels", "limits", "only_what_is_asked", "ranks", "startup", "ensemble", "targets", "sizes",
            "machine"} <= set(report)
    for case in bench_common.MODELS:
        k = report["kernels"][case]
        for name in ("per_s", "numpy_per_s", "ratio"):
            assert _positive(k[name]), (case, name)
        assert math.isfinite(k["first_call_s"]) and k["first_call_s"] >= 0
    assert _positive(report["limits"]["rng_per_s"])
    for r in report["ranks"].values():
        for name in ("rank1_per_s", "rank2_per_s", "efficiency"):
            assert _positive(r[name]), name
    for v in report["only_what_is_asked"]["disorder"].values():
        assert _positive(v["s_per_realisation"])
    assert _positive(report["startup"]["second_start_s"])
    e = report["ensemble"]
    for name in ("block_s", "merge_s", "probe_s", "part_bytes", "checkpoint_s", "file_bytes", "rank1_per_s",
                 "rank2_per_s", "rank8_per_s", "efficiency"):
        assert _positive(e[name]), name
    assert e["merge_s"] < e["block_s"] and "6. Ensemble" in out
    assert report["targets"] and all(isinstance(t["pass"], bool) and _positive(t["measured"])
                                     for t in report["targets"])


@pytest.mark.mpi
def test_bench_refuses_to_run_under_mpirun(tmp_path):
    r = mcwave(["bench", "--quick"], cwd=tmp_path, np_=2)
    assert r.returncode == 2
    assert "not under mpirun" in r.stderr
