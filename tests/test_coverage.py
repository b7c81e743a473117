"""`mcwave check --coverage`: the statistics on synthetic estimates with known errors, a
small run end to end, and (slow) the full coverage table."""
import math

import h5py
import numpy as np
import pytest
from conftest import mcwave

from mcwave import plot
from mcwave.check import coverage


def synthetic(sigma, quoted, S=64, seed=0, mean=1.0):
    rs = np.random.default_rng(seed)
    return mean + sigma * rs.standard_normal(S), np.full(S, quoted)


def test_honest_error_bars_pass_and_wrong_ones_fail():
    # honest: ratio near 1 within its own uncertainty, over many synthetic experiments
    ratios = [coverage.summarise(*synthetic(0.1, 0.1, seed=k))["ratio"] for k in range(200)]
    se = coverage.summarise(*synthetic(0.1, 0.1, seed=0))["ratio_se"]
    assert abs(np.mean(ratios) - 1.0) < 0.02 and abs(np.std(ratios) / se - 1.0) < 0.25
    assert coverage.summarise(*synthetic(0.1, 0.1))["verdict"] == coverage.PASS
    # errors quoted 1.6x too small (what a window held fixed did to c_R) or 2x too large: fail
    assert coverage.summarise(*synthetic(0.16, 0.1))["verdict"] == coverage.FAIL
    assert coverage.summarise(*synthetic(0.05, 0.1))["verdict"] == coverage.FAIL


def test_bias_against_an_exact_value():
    v, e = synthetic(0.1, 0.1, mean=1.0)
    assert coverage.summarise(v, e, exact=1.0)["verdict"] == coverage.PASS
    r = coverage.summarise(v + 0.06, e, exact=1.0)            # 0.06 = 4.8 stderr of the mean
    assert r["verdict"] == coverage.FAIL and r["bias_z"] > 3
    assert "bias" in r["reason"]


def test_quantities_without_error_are_untested():
    assert coverage.summarise(np.zeros(8), np.zeros(8))["verdict"] == coverage.UNTESTED
    v, e = synthetic(0.1, 0.1, S=8)
    v[3] = math.nan
    assert coverage.summarise(v, e)["verdict"] == coverage.UNTESTED


def test_pooled_coverage_is_the_rms_ratio_over_the_elements_that_vary():
    rng = np.random.default_rng(3)
    S, m = 64, 50
    true = np.linspace(0.5, 2.0, m)
    v = 1.0 + true * rng.standard_normal((S, m))
    e = np.tile(true, (S, 1))
    r = coverage.summarise_pooled(v, e)
    assert r["verdict"] == coverage.PASS and r["elements"] == m and abs(r["ratio"] - 1) < 0.05
    assert coverage.summarise_pooled(v, 0.5 * e)["verdict"] == coverage.FAIL          # errors half the scatter
    # an element zero in one seed (an empty bin: the one-count floor) stays out of the pool,
    # as do constant elements and elements without an error
    v[5, 0], v[:, 1], e[:, 2] = 0.0, 1.0, np.nan
    r = coverage.summarise_pooled(v, e)
    assert r["elements"] == m - 3 and "47 of 50" in r["reason"]
    assert coverage.summarise_pooled(np.zeros((8, 3)), np.ones((8, 3)))["verdict"] == coverage.UNTESTED


def test_dominated_flags_elements_whose_variance_one_group_holds():
    """stats.dominated: one realisation far out in one group (a heavy tail) is flagged;
    Gaussian scatter over 64 groups is not; the groups' parts add up to the whole."""
    from mcwave.stats import Moments, dominated, merge_all

    rng = np.random.default_rng(4)
    x = rng.standard_normal((3, 64 * 32))
    x[1, 100] = 1e3                       # element 1: one huge realisation in group 3
    x[2] = np.exp(4.0 * rng.standard_normal(x.shape[1]))      # element 2: lognormal, sigma 4
    groups = []
    for g in range(64):
        t = Moments.empty(3)
        t.add(x[:, g * 32:(g + 1) * 32])
        groups.append(t)
    whole = merge_all(groups)
    assert whole.m2[0] == pytest.approx(((x[0] - x[0].mean()) ** 2).sum(), rel=1e-12)
    assert dominated(whole, groups).tolist() == [False, True, True]
    assert not dominated(groups[0], groups[:1]).any()      # one group: nothing to compare


def test_every_model_has_a_coverage_scene():
    kinds = {coverage.coverage_scene(n, 1).kind for n in coverage.scene_names()}
    assert kinds == {"threeleg", "qmodel", "wave", "pile"}


@pytest.mark.mpi
def test_small_coverage_run_end_to_end(tmp_path):
    """Four seeds of two scenes: the file holds every seed's estimate and quoted error, and
    the ratio is their scatter over their mean error."""
    r = mcwave(["check", "--coverage", "--seeds", "4", "--only", "qmodel_correlation,wave_white",
                "--scale", "0.25", "--force", "--progress", "--output", str(tmp_path / "cov.h5")], cwd=tmp_path,
               np_=2, timeout=300)
    assert r.returncode in (0, 4), r.stderr
    assert "ratio" in r.stdout and "wave_white" in r.stdout
    assert r.stderr.splitlines()[-1].startswith("coverage (8/8) 100% "), r.stderr      # --progress: the last line
    with h5py.File(tmp_path / "cov.h5") as f:
        assert f.attrs["seeds"] == 4
        g = f["wave_white"]["response.c_R"]
        v, e = g["values"][()], g["stderr"][()]
        assert v.shape == (4,) and (e > 0).all()
        assert g.attrs["ratio"] == pytest.approx(v.std(ddof=1) / e.mean())
        assert g.attrs["exact"] == 1.0
        assert "response.c_R" in f["wave_white"] and "correlation.central_height" in f["qmodel_correlation"]
        # every other quoted error: the response G(x) pooled over the sites it reaches in every seed
        g = f["wave_white"]["response.G[*]"]
        v, e = g["values"][()], g["stderr"][()]
        pool = (e > 0).all(axis=0) & (v != 0).all(axis=0)
        assert v.shape == (4, 3 * 512) and g.attrs["elements"] == pool.sum() > 100
        r = v[:, pool].std(axis=0, ddof=1) / e[:, pool].mean(axis=0)
        assert g.attrs["ratio"] == pytest.approx(np.sqrt(np.mean(r * r)))
        rows = [(q.endswith("[*]"), d.attrs["ratio"]) for scene in f.values() for q, d in scene.items()
                if isinstance(d, h5py.Group)]
    # mcwave plot draws each estimate's ratio, in the file's order: headline, then pooled
    (name, _, data), (name2, _, data2) = plot.figures(str(tmp_path / "cov.h5"))
    assert (name, name2) == ("coverage", "coverage_pooled")
    np.testing.assert_array_equal(data["ratio"][0], [r for p, r in rows if not p])
    np.testing.assert_array_equal(data2["ratio"][0], [r for p, r in rows if p])     # nan: untested


@pytest.mark.slow
@pytest.mark.mpi
def test_full_coverage_every_error_bar_is_honest(tmp_path):
    """The README's coverage table: 64 seeds of every coverage scene, each headline scalar's
    scatter/stderr in [0.75, 1.3] and each known bias within 3 standard errors."""
    r = mcwave(["check", "--coverage", "--force", "--output", str(tmp_path / "cov.h5")], cwd=tmp_path, np_=2,
               timeout=3000)
    assert r.returncode == 0, r.stdout + r.stderr
    assert " 0 fail" in r.stdout
