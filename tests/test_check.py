"""`mcwave check`: verdict logic, the built-in check scenes, estimators against theory on
synthetic tallies, and small end-to-end runs (the quick suite itself is marked slow)."""
import math
import os
import sys

import h5py
import numpy as np
import pytest

from mcwave import check as C
from mcwave import theory as T
from mcwave.errors import RunError
from mcwave.scene import load_scene, parse_scene

from conftest import mcwave

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


# ---- verdicts


def test_z_score():
    assert C.z_score(1.3, 0.1, 1.0) == pytest.approx(3.0)
    assert C.z_score(1.0, 0.3, 1.4, 0.4) == pytest.approx(-0.8)
    assert C.z_score(1.0, 0.0, 1.0) == 0.0
    assert C.z_score(1.0, 0.0, 2.0) == -math.inf
    assert math.isnan(C.z_score(math.nan, 0.1, 1.0))
    assert math.isnan(C.z_score(1.0, math.nan, 1.0))


def test_verdicts():
    assert C.verdict(2.99) == C.AGREES and C.verdict(-2.99) == C.AGREES
    assert C.verdict(3.0) == C.DISAGREES and C.verdict(-7.0) == C.DISAGREES
    assert C.verdict(math.inf) == C.DISAGREES
    assert C.verdict(math.nan) == C.DISAGREES           # an estimate that could not be formed
    assert C.verdict(0.1, valid=False) == C.OUTSIDE
    assert C.verdict(50.0, valid=False) == C.OUTSIDE
    assert C.verdict(0.0, has_theory=False) == C.MEASURED


def test_row_verdicts():
    r = C.Row("c", "q", 1.05, 0.01, 1.0)
    assert r.zscore == pytest.approx(5.0) and r.verdict == C.DISAGREES
    assert C.Row("c", "q", 1.02, 0.01, 1.0).verdict == C.AGREES
    assert C.Row("c", "q", 1.05, 0.01, 1.0, valid=False).verdict == C.OUTSIDE
    assert C.Row("c", "q", 0.3, 0.01, role="measurement").verdict == C.MEASURED
    assert C.Row("c", "q", 9.0, math.nan, 0.0, z=0.5).verdict == C.AGREES


def test_look_elsewhere_z():
    # the typical maximum of m values is no evidence; a max that beats m-fold odds is
    assert C.look_elsewhere_z(1.0, 200) == 0.0
    assert C.look_elsewhere_z(3.0, 1) == pytest.approx(3.0, rel=1e-6)
    assert 0 < C.look_elsewhere_z(3.5, 100) < 3.0
    assert C.look_elsewhere_z(6.0, 100) > 5.0
    rs = np.random.default_rng(1)
    z = [C.look_elsewhere_z(np.abs(rs.standard_normal(150)).max(), 150) for _ in range(400)]
    assert np.mean(np.array(z) >= 3) < 0.02       # calibrated: ~0.3% false alarms


# ---- scenes


@pytest.mark.parametrize("name", C.template_names())
def test_check_scenes_parse(name):
    s = load_scene(os.path.join(ROOT, "jobs", "checks", name))       # through the jobs/checks link
    assert s.ensemble.realisations >= 1


def test_templates_roundtrip_through_the_writer():
    for name in C.template_names():
        d = C.load_template(name)
        text = C.dump_scene(d)
        a = parse_scene(text)
        b = load_scene(os.path.join(C.templates_dir(), name))
        assert (a.model, a.lattice, a.load, a.observables, a.ensemble) == (b.model, b.lattice, b.load, b.observables, b.ensemble)


@pytest.mark.parametrize("mode", ["quick", "full"])
def test_every_check_builds_valid_scenes(mode, tmp_path):
    labels = []
    for c in C.SUITE:
        for lab, template, changes in c.scenes(mode):
            s = C.make_scene(template, lab, str(tmp_path), changes, 1.0 if mode == "quick" else C.FULL_FACTOR)
            assert s.output == os.path.join(str(tmp_path), lab + ".h5")
            labels.append(lab)
    assert len(labels) == len(set(labels))


def test_clean_baseline_has_no_noise(tmp_path):
    s = C.make_scene("wave_peaks.toml", "x", str(tmp_path), C.clean_changes("wave_peaks.toml"))
    assert s.model.noise == 0.0 and s.ensemble.realisations == 1
    assert s.load.point_width == 4.0 and s.observables.depths == (100, 200, 300, 400)


def test_scale_rounds_to_whole_blocks(tmp_path):
    s = C.make_scene("wave_cR_block.toml", "x", str(tmp_path), {}, 0.1)
    assert s.ensemble.realisations % s.ensemble.block == 0 and s.ensemble.realisations >= s.ensemble.block


# ---- estimators on synthetic tallies (a theory's profiles stand in for a measurement)


def test_e10_estimator_recovers_the_grid_theory(tmp_path):
    s = C.make_scene("wave_cR_block.toml", "x", str(tmp_path), {"model.noise.amplitude": 0.3})
    from mcwave.plan import Plan

    plan = Plan(s)
    est, windows = C.e10_estimator(plan)
    assert windows == [(50, 200), (200, 400), (50, 400)]
    load = plan.point_profile()
    vb = T.vbar2_uniform(0.3)
    G = T.bourret_mean_response(0.5, load, plan.depths, vb, 4, 4)
    got = est(C._fake("G", G))
    shift = T.e10_shift_lattice(vb, 0.5, 4, 4, 401)
    assert np.allclose(got, [T.e10_window(shift, a, b) for a, b in windows], atol=1e-9)
    G0 = T.bourret_mean_response(0.5, load, plan.depths)
    assert np.allclose(est(C._fake("G", G0)), 0.0, atol=1e-9)       # no noise: c_R = c0 (E10)


def test_block_truncation_estimate():
    # zero at zero noise, growing like eps^4, smaller for short-lived noise
    assert C.block_truncation(0.0, 0.5, 4, 4) == 0.0
    a, b = C.block_truncation(0.1, 0.5, 4, 4), C.block_truncation(0.2, 0.5, 4, 4)
    assert b / a == pytest.approx(16, rel=0.05)
    assert C.block_truncation(0.3, 0.5, 4, 2) < C.block_truncation(0.3, 0.5, 4, 4) < C.block_truncation(0.3, 0.5, 4, 16)


def test_beta_fit_and_binned_limit():
    v = np.linspace(0.025, 7.975, 160)
    P = 4 * v * np.exp(-2 * v)
    counts = np.round(P * 0.05 * 1e9)
    assert C.beta_fit(v, counts, 1e9, 0.05, 1.5, 7.0, prefactor=1) == pytest.approx(1.0, abs=1e-3)
    assert C.beta_fit(v, counts, 1e9, 0.05, 1.5, 7.0, prefactor=0) > 1.2     # the v prefactor biases it
    edges = np.linspace(0, 8, 161)
    assert np.allclose(C._binned_E1(edges) * 0.05, np.diff(1 - (1 + 2 * edges) * np.exp(-2 * edges)))


# ---- end to end


def _run_check(tmp_path, only, scale, extra=()):
    import argparse

    from mpi4py import MPI

    p = argparse.ArgumentParser()
    C.configure(p)
    out = str(tmp_path / "check.h5")
    args = p.parse_args(["--quick", "--only", only, "--scale", str(scale), "--output", out] + list(extra))
    return C.main(args, MPI.COMM_WORLD), out


def test_end_to_end_small_check_and_plots(tmp_path, capsys):
    code, out = _run_check(tmp_path, "threeleg,correlation", 1 / 16)
    text = capsys.readouterr().out
    assert "mcwave check (quick suite" in text and "threeleg" in text and "side peak" in text
    rows = C.read_table(out)
    assert {r["check"] for r in rows} == {"threeleg", "correlation"}
    for r in rows:
        assert r["verdict"] in (C.AGREES, C.DISAGREES, C.OUTSIDE, C.MEASURED)
    # exact theories at 1/16 of the quick statistics: these must agree
    exact = [r for r in rows if r["theory"].startswith(("E5", "E6", "exact"))]
    assert exact and all(r["verdict"] == C.AGREES for r in exact), exact
    assert code == (1 if any(r["verdict"] == C.DISAGREES and r["role"] == "check" for r in rows) else 0)
    with h5py.File(out) as f:
        assert f.attrs["format"] == C.FORMAT and f.attrs["mode"] == "quick"
        assert "threeleg" in f["checks"] and "corr_qmodel" in f["checks/correlation"]
        assert os.path.exists(f["scenes/threeleg_cR"].attrs["result"])
    sys.path.insert(0, os.path.join(ROOT, "analysis"))
    try:
        import plot_check
    finally:
        sys.path.pop(0)
    written = plot_check.make_plots(out, str(tmp_path / "plots"))
    assert [os.path.basename(w) for w in written] == ["correlation.png"]
    assert os.path.getsize(written[0]) > 1000
    # a second run refuses to overwrite the check file without --force
    with pytest.raises(RunError, match="exists"):
        _run_check(tmp_path, "threeleg", 1 / 16)


def test_unknown_check_is_refused(tmp_path):
    with pytest.raises(RunError, match="unknown check"):
        _run_check(tmp_path, "nonsense", 1.0)
    with pytest.raises(RunError, match="--scale"):
        _run_check(tmp_path, "threeleg", -1.0)


def test_cli_list(tmp_path):
    r = mcwave(["check", "--quick", "--list"], cwd=str(tmp_path))
    assert r.returncode == 0, r.stderr
    assert "cR_frozen" in r.stdout and "cR_frozen_eps0p9" in r.stdout and "negative" in r.stdout
    r = mcwave(["check", "--only", "bogus"], cwd=str(tmp_path))
    assert r.returncode == 2 and "unknown check" in r.stderr


@pytest.mark.slow
@pytest.mark.mpi
def test_quick_suite_under_mpirun_agrees(tmp_path):
    r = mcwave(["check", "--quick", "--output", str(tmp_path / "check.h5")], cwd=str(tmp_path), np_=2, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    rows = C.read_table(str(tmp_path / "check.h5"))
    assert not [r for r in rows if r["role"] == "check" and r["verdict"] == C.DISAGREES]
    assert sum(r["verdict"] == C.AGREES for r in rows) >= 20
