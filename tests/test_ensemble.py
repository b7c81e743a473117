"""Block scheduling and reduction: results independent of batch size, errors reach
every rank, stops happen at block boundaries."""
import h5py
import numpy as np
import pytest
from mpi4py import MPI

from mcwave.ensemble import RunOptions, run_ensemble
from mcwave.errors import RunError
from mcwave.plan import Plan
from mcwave.scene import parse_scene
from mcwave.stats import Moments, merge_all

from conftest import assert_files_identical, run_in_process, scene_text


def threeleg_scene(tmp_path, name, batch, block=24, realisations=120):
    return parse_scene(scene_text(
        'kind = "threeleg"\np = {dist = "uniform", lo = 0.1, hi = 0.9}',
        lattice="width = 96\ndepth = 30", load="point = 2.0\ngravity = 0.5",
        observables="depths = [10, 30]\nresponse = true\nnegative = true\nhistogram = {bins = 30}",
        ensemble=f"realisations = {realisations}\nblock = {block}\nbatch = {batch}\nseed = 9",
        output=str(tmp_path / f"{name}.h5")))


def test_results_do_not_depend_on_batch_size(tmp_path):
    files = []
    for batch in (24, 7, 1):
        s = threeleg_scene(tmp_path, f"b{batch}", batch)
        run_in_process(s)
        files.append(s.output)
    assert_files_identical(files[0], files[1], skip=("scene",))
    assert_files_identical(files[0], files[2], skip=("scene",))


def test_welford_merge_matches_numpy():
    rs = np.random.default_rng(0)
    x = rs.normal(3.0, 2.0, size=(5, 1000))
    parts = []
    for a, b in [(0, 10), (10, 11), (11, 500), (500, 1000)]:
        m = Moments.empty(5)
        m.add(x[:, a:b])
        parts.append(m)
    m = merge_all(parts)
    np.testing.assert_allclose(m.mean, x.mean(axis=1), rtol=1e-13)
    np.testing.assert_allclose(m.variance, x.var(axis=1, ddof=1), rtol=1e-12)
    np.testing.assert_allclose(m.stderr, x.std(axis=1, ddof=1) / np.sqrt(1000), rtol=1e-12)


def test_partial_last_block(tmp_path):
    s = threeleg_scene(tmp_path, "partial", batch=8, block=50, realisations=120)
    _, result, sections = run_in_process(s)
    assert sorted(result.blocks) == [0, 1, 2]
    assert [result.blocks[b]["response"]["G@0"].n for b in range(3)] == [50, 50, 20]
    with h5py.File(s.output) as f:
        assert f["response/G"].attrs["n_samples"] == 120
        assert f.attrs["status"] == "complete"


def test_error_in_a_block_stops_the_run(tmp_path, monkeypatch):
    s = threeleg_scene(tmp_path, "err", batch=24)
    plan = Plan(s)
    calls = []

    def broken(block_id):
        calls.append(block_id)
        if block_id == 2:
            raise ValueError("boom in block 2")
        return Plan.compute_block(plan, block_id)

    monkeypatch.setattr(plan, "compute_block", broken)
    with pytest.raises(RunError, match="block 2.*boom"):
        run_ensemble(plan, MPI.COMM_WORLD)
    assert calls == [0, 1, 2]


def test_stop_rule_stops_at_block_boundary(tmp_path):
    s = threeleg_scene(tmp_path, "stop", batch=24)
    plan = Plan(s)
    res = run_ensemble(plan, MPI.COMM_WORLD, RunOptions(stop_rule=lambda blocks: len(blocks) >= 2))
    assert sorted(res.blocks) == [0, 1] and not res.complete
    assert res.stop_reason == "target accuracy reached"
    assert res.timings["realisations"] == 48
