"""`mcwave bench`: it runs, prints every model with its numba and numpy rates, and saves
its numbers as JSON. Speed itself is never asserted (it depends on the machine)."""
import json
import math

import numpy as np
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


def test_candidate_generators_are_the_published_designs():
    """Philox4x32-10 and Threefry2x64-20 as measured give Random123's known answers (zero,
    all-ones and pi counters and keys), so the bench times the real designs."""
    from mcwave.bench import candidates as c

    u = np.uint64
    assert [int(x) for x in c.philox_kat(0, 0, 0, 0, 0, 0)] == [0x6627E8D5, 0xE169C58D, 0xBC57AC4C, 0x9B00DBD8]
    assert [int(x) for x in c.philox_kat(*[0xFFFFFFFF] * 6)] == [0x408F276D, 0x41C83B0E, 0xA20BC7C6, 0x6D5451FD]
    assert [int(x) for x in c.philox_kat(0x243F6A88, 0x85A308D3, 0x13198A2E, 0x03707344, 0xA4093822,
                                          0x299F31D0)] == [0xD16CFE09, 0x94FDCCEB, 0x5001E420, 0x24126EA1]
    assert [int(x) for x in c.threefry_kat(u(0), u(0), u(0), u(0))] == [0xC2B6E3A8C2C69865, 0x6F81ED42F350084D]
    assert [int(x) for x in c.threefry_kat(*[u(2**64 - 1)] * 4)] == [0xE02CB7C4D95D277A, 0xD06633D0893B8B68]
    assert [int(x) for x in c.threefry_kat(u(0x243F6A8885A308D3), u(0x13198A2E03707344), u(0xA4093822299F31D0),
                                            u(0x082EFA98EC4E6C89))] == [0x263C7D30BB0F0AF1, 0x56BE8361D3311526]


def test_candidates_fill_uniforms_and_pair_is_mcwaves():
    from mcwave import rng
    from mcwave.bench import candidates as c

    key = rng.stream_key(3, 0)
    for name, (fill, *_) in c.CANDIDATES.items():
        out = np.empty((64, 32))
        fill(out, key, 5, 0, 0.25, 0.5)
        assert 0.25 <= out.min() and out.max() <= 0.75 and abs(out.mean() - 0.5) < 0.01, name
        assert np.unique(out).size > 0.99 * out.size, name
    out = np.empty((64, 32))
    c.pair(out, key, 5, 0, 0.0, 1.0)
    assert np.array_equal(out, rng.uniform_block(key, 5, 64, 0, 32))


def test_user_numpy_baselines_are_the_kernels_update():
    """With the disorder fixed, what a user would write (baselines.py) is the same update as
    mcwave's numpy twins, to round-off: the baseline does the kernel's work."""
    from mcwave import reference
    from mcwave.bench import baselines
    from mcwave.models import qmodel, threeleg, wave

    L, B, n = 48, 5, 13
    rs = np.random.default_rng(2)
    top = 1.0 + rs.random((L, B))
    gen = np.random.default_rng(0)
    # wave: the twin's first step uses r^2 / 2, so start both after it
    P, S = top[None].copy(), rs.normal(0.0, 0.1, (1, L, B))
    P2, S2 = P[0].copy(), S[0].copy()
    reference.wave.advance((P, S, np.ones((L, B)), None, None), np.ones(1), wave.Medium(0, 0.25, 0.0, 1, 1), 0, 1,
                           1 + n)
    baselines.wave(P2, S2, gen, n, 0.0, 0.25)
    np.testing.assert_allclose(P2, P[0], rtol=1e-13)
    F, X = top[None].copy(), rs.normal(0.0, 0.3, (1, L, B))
    F2, X2 = F[0].copy(), X[0].copy()
    reference.threeleg.advance((F, X, np.empty((L, B)), None), np.ones(1), threeleg.Medium(0, 0.3, 0.3), 0, 0, n)
    baselines.threeleg(F2, X2, gen, n, 0.3, 0.3)
    np.testing.assert_allclose(F2, F[0], rtol=1e-13)
    np.testing.assert_allclose(X2, X[0], rtol=1e-12, atol=1e-12)
    W = top[None].copy()
    W2 = W[0].copy()
    reference.qmodel.advance((W, np.empty((L, B)), None), np.ones(1), qmodel.Medium(0, 0.4, 0.4), 0, 0, n)
    baselines.qmodel(W2, gen, n, 0.4, 0.4)
    np.testing.assert_allclose(W2, W[0], rtol=1e-13)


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
    for word in ("numba", "numpy (user)", "numba/user", "numpy twin", "efficiency", "target", "| model |",
                 "philox4x32-10", "roofline", "py-pde"):
        assert word in out
    with open(tmp_path / "bench.json") as f:
        report = json.load(f)
    assert {"kernels", "limits", "only_what_is_asked", "ranks", "startup", "ensemble", "targets", "sizes",
            "machine"} <= set(report)
    for case in bench_common.MODELS:
        k = report["kernels"][case]
        for name in ("per_s", "numpy_per_s", "ratio", "user_numpy_per_s", "user_ratio"):
            assert _positive(k[name]), (case, name)
        assert math.isfinite(k["first_call_s"]) and k["first_call_s"] >= 0
    lim = report["limits"]
    assert _positive(lim["rng_per_s"]) and _positive(lim["copy"]["l2_stream_per_s"])
    for name in ("splitmix64", "pair", "philox4x32-10", "threefry2x64-20", "numpy Generator.random"):
        assert _positive(lim["generators"][name]["per_s"]), name
    for case in ("wave_noise", "threeleg", "qmodel"):
        assert _positive(lim["generators"]["pair"][case]) and _positive(lim[case]["of_bound"])
    assert "per_s" in report["kernels"]["py_pde"] or "note" in report["kernels"]["py_pde"]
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
