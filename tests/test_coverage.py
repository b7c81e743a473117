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
        ratios = [d.attrs["ratio"] for scene in f.values() for d in scene.values() if isinstance(d, h5py.Group)]
    # mcwave plot draws each estimate's ratio, in the file's order
    (name, _, data), = plot.figures(str(tmp_path / "cov.h5"))
    assert name == "coverage" and list(data["ratio"][0]) == ratios


@pytest.mark.slow
@pytest.mark.mpi
def test_full_coverage_every_error_bar_is_honest(tmp_path):
    """The README's coverage table: 64 seeds of every coverage scene, each headline scalar's
    scatter/stderr in [0.75, 1.3] and each known bias within 3 standard errors."""
    r = mcwave(["check", "--coverage", "--force", "--output", str(tmp_path / "cov.h5")], cwd=tmp_path, np_=2,
               timeout=3000)
    assert r.returncode == 0, r.stdout + r.stderr
    assert " 0 fail" in r.stdout
