"""Block scheduling and reduction: results independent of batch size, errors reach
every rank, stops happen at block boundaries."""
import h5py
import numpy as np
import pytest
from conftest import assert_files_identical, run_in_process, scene_text
from mpi4py import MPI

from mcwave.ensemble import RunOptions, run_ensemble
from mcwave.errors import RunError
from mcwave.plan import Plan
from mcwave.scene import parse_scene
from mcwave.stats import Moments, merge_all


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


def test_correlation_does_not_depend_on_batch_size(tmp_path):
    """The correlation observable FFTs a whole batch at once: its tallies, and every number in
    the file, are the same bits with 64, 7 or 1 realisations per batch (q-model, width 128:
    even width; wave equation, odd width 97: the other branch of the real FFT)."""
    cases = (('kind = "qmodel"', "width = 128\ndepth = 20"),
             ('kind = "wave"\ncourant = 0.5\nnoise = { amplitude = 0.3, ell = 1, tau = 1 }', "width = 97\ndepth = 12"))
    for model, lattice in cases:
        files = []
        for batch in (64, 7, 1):
            s = parse_scene(scene_text(
                model, lattice=lattice, load='overload = { dist = "uniform", lo = 0.0, hi = 2.0 }',
                observables="depths = [6, 12]\ncorrelation = true",
                ensemble=f"realisations = 128\nblock = 64\nbatch = {batch}\nseed = 5",
                output=str(tmp_path / f"c{len(files)}.h5")))
            run_in_process(s)
            files.append(s.output)
        with h5py.File(files[0]) as f:
            assert "groups/correlation" in f and f["correlation/C"].shape[0] == 2
        assert_files_identical(files[0], files[1], skip=("scene",))
        assert_files_identical(files[0], files[2], skip=("scene",))


def test_circular_autocorrelation_batched_equals_column_by_column():
    from mcwave.observables.correlation import circular_autocorrelation

    y = np.random.default_rng(3).normal(size=(37, 19))
    one = np.stack([circular_autocorrelation(y[:, [b]])[:, 0] for b in range(y.shape[1])], axis=1)
    assert circular_autocorrelation(y).tobytes() == one.tobytes()
    L = y.shape[0]
    direct = np.array([[np.dot(y[:, b], np.roll(y[:, b], -d)) / L for b in range(y.shape[1])]
                       for d in range(-(L // 2), L - L // 2)])
    np.testing.assert_allclose(circular_autocorrelation(y), direct, rtol=1e-12, atol=1e-13)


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
    assert result.state.counts.tolist() == [1, 1, 1]        # three blocks, one per group
    assert [result.state.tallies[g]["response"]["G@0"].n for g in range(3)] == [50, 50, 20]
    assert result.state.realisations() == 120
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


class FirstPrefix:
    """A stop rule met by the first scheduled prefix it is shown."""

    def __init__(self, k):
        self.k, self.seen = k, []

    def points(self, state):
        return [self.k, self.k + 1]

    def __call__(self, k, state):
        self.seen.append((k, state.counts.tolist()))
        return True


def test_stop_rule_stops_at_block_boundary(tmp_path):
    s = threeleg_scene(tmp_path, "stop", batch=24)
    plan = Plan(s)
    rule = FirstPrefix(2)
    res = run_ensemble(plan, MPI.COMM_WORLD, RunOptions(stop_rule=rule))
    assert rule.seen == [(2, [1, 1, 0, 0, 0])]       # judged on exactly the first two blocks
    assert res.state.counts.tolist() == [1, 1, 0, 0, 0] and not res.complete
    assert res.stop_reason == "target accuracy reached after 2 blocks"
    assert res.timings["realisations"] == 48


def test_target_met_as_the_time_runs_out_is_a_finished_run(tmp_path, monkeypatch):
    """--max-time fires in the same pass as the judged prefix meets the target: the run
    ends on the target (a finished file, exit 0), not as a stop to resume."""
    import types

    import mcwave.ensemble as ensemble
    from mcwave.ensemble import StopReason

    s = threeleg_scene(tmp_path, "race", batch=24)
    plan = Plan(s)
    now = [0.0]
    monkeypatch.setattr(ensemble, "time", types.SimpleNamespace(perf_counter=lambda: now[0], sleep=lambda _: None))

    def block_then_time_up(block_id):
        if block_id == 1:
            now[0] = 1e9                   # the clock runs out with the second block
        return Plan.compute_block(plan, block_id)

    monkeypatch.setattr(plan, "compute_block", block_then_time_up)
    rule = FirstPrefix(2)
    res = run_ensemble(plan, MPI.COMM_WORLD, RunOptions(stop_rule=rule, max_time=10.0))
    assert rule.seen == [(2, [1, 1, 0, 0, 0])]
    assert res.stop is StopReason.TARGET and res.stop_reason == "target accuracy reached after 2 blocks"
    assert res.state.counts.tolist() == [1, 1, 0, 0, 0]


def test_groups_cut_the_blocks_round_robin():
    """Block b is in group b mod G; a group's blocks come in id order; any prefix of the
    blocks is a state with prefix_counts; realisations count the short last block once."""
    from mcwave.groups import GroupTallies
    from mcwave.scene import Ensemble

    ens = Ensemble(realisations=1000, block=64, batch=8, seed=0, groups=5)     # 16 blocks, last of 40
    assert ens.group_sizes().tolist() == [4, 3, 3, 3, 3] and ens.group_sizes().sum() == ens.n_blocks
    st = GroupTallies(ens)
    order = list(st.pending(range(5)))
    assert order == list(range(16))
    assert list(st.pending([1, 3])) == [1, 3, 6, 8, 11, 13]
    assert list(ens.groups_of(1, 2)) == [1, 3]
    for b in range(7):
        st.add(b, {"x": {"m": Moments(1, np.zeros(1), np.zeros(1))}})
    assert st.counts.tolist() == ens.prefix_counts(7).tolist() == [2, 2, 1, 1, 1]
    assert st.at_or_before(7) and st.at_or_before(9) and not st.at_or_before(6)
    with pytest.raises(ValueError, match="not the next block"):
        st.add(13, {})     # group 3 has block 3 only: its next is 8
    assert st.realisations() == 7 * 64
    for b in range(7, 16):
        st.add(b, {"x": {"m": Moments(1, np.zeros(1), np.zeros(1))}})
    assert st.complete and st.realisations() == 1000
    assert ens.realisations_in([4, 0, 0, 0, 0]) == 3 * 64 + 40          # group 0 holds the last block
    assert ens.realisations_in([0, 3, 3, 3, 3]) == 12 * 64 and ens.realisations_in([3, 0, 0, 0, 0]) == 3 * 64


def test_weighted_jackknife_reduces_to_the_textbook_one_and_weights_unequal_groups():
    from mcwave.stats import jackknife

    rs = np.random.default_rng(5)
    loo = rs.normal(size=(10, 3))
    full = loo.mean(axis=0)
    textbook = np.sqrt(9 / 10 * ((loo - loo.mean(axis=0)) ** 2).sum(axis=0))
    np.testing.assert_allclose(jackknife(full, loo), textbook, rtol=1e-12)
    np.testing.assert_allclose(jackknife(full, loo, [7] * 10), textbook, rtol=1e-12)
    # the mean of groups of unequal size: the weighted jackknife gives the usual s / sqrt(n)
    x = [rs.normal(size=n) for n in [200, 100] * 20]
    allx = np.concatenate(x)
    loo = np.array([(allx.sum() - xi.sum()) / (allx.size - xi.size) for xi in x])
    se = jackknife(allx.mean(), loo, [xi.size for xi in x])
    assert abs(se / (allx.std(ddof=1) / np.sqrt(allx.size)) - 1) < 0.35


def test_weighted_jackknife_covers_a_nonlinear_estimate_over_unequal_groups():
    """Coverage over 2000 seeded replications: groups of 3 and 1 blocks alternating (a run
    stopped part-way through a round), a nonlinear estimate (log of a mean ratio); the
    mean jackknife variance matches the true variance of the estimate within 15% (the
    replications measure both to ~3%)."""
    from mcwave.stats import jackknife

    rs = np.random.default_rng(11)
    sizes = np.array([3, 1] * 8) * 10
    est, var = [], []
    for _ in range(2000):
        x = [rs.exponential(size=n) for n in sizes]
        y = [rs.exponential(2.0, size=n) for n in sizes]
        sx, sy = np.array([a.sum() for a in x]), np.array([b.sum() for b in y])
        full = np.log(sy.sum() / sx.sum())
        loo = np.log((sy.sum() - sy) / (sx.sum() - sx))
        est.append(full)
        var.append(jackknife(full, loo, sizes) ** 2)
    ratio = np.mean(var) / np.var(est)
    assert 0.85 < ratio < 1.15, ratio
