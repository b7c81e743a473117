"""`mcwave plot`: a figure for each observable family of a run, for sweeps, check, coverage
and cost files; the arrays each figure draws are the file's (not pixels), and bad input
gets one line."""
import os

import h5py
import numpy as np
import pytest
from conftest import mcwave, run_in_process, scene_text

from mcwave import plot, sweep
from mcwave.scene import parse_scene

pytest.importorskip("matplotlib")
pytest.importorskip("xarray")

LOADS = 'point = 1.0\ngravity = 1.0\noverload = {dist = "uniform", lo = 0.0, hi = 2.0}'
EVERY = "depths = [16, 32]\nresponse = true\nnegative = true\nhistogram = true\ncorrelation = true"
ALL = EVERY.replace("correlation = true", 'correlation = {channels = ["fluct", "body"]}')
PILE = scene_text('kind = "pile"\nphi = 30.0\nclosure = "fpa"\ncourant = 0.8', lattice="width = 96\ndepth = 40",
                  load="gravity = 1.0", observables="depths = [20, 40]\nprofile = true\nnegative = true",
                  ensemble="realisations = 8\nblock = 4\nseed = 45", output="pile.h5")


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("plot")
    s = parse_scene(scene_text('kind = "threeleg"\np = {dist = "uniform", lo = 0.0, hi = 1.0}',
                               lattice="width = 192\ndepth = 32", load=LOADS, observables=ALL,
                               ensemble="realisations = 256\nblock = 16\nseed = 3", output=str(d / "run.h5")))
    run_in_process(s)
    return s.output


def drawn(path):
    return {name: data for name, _, data in plot.figures(path)}


def test_every_family_of_a_run_is_drawn_from_the_file(run_file):
    figs = drawn(run_file)
    assert list(figs) == ["response", "peaks", "histogram", "correlation", "correlation_total", "negative"]
    with h5py.File(run_file, "r") as f:
        r, h, c, n = f["response"], f["histogram"], f["correlation"], f["negative"]
        for di in range(2):
            x, G, err = figs["response"][f"G {di}"]
            assert np.array_equal(x, r["x"][()]) and np.array_equal(G, r["G"][di])
            assert np.array_equal(err, r["G_stderr"][di], equal_nan=True)     # nan: refused (heavy tail)
            assert np.array_equal(figs["response"][f"G_clean {di}"][1], r["G_clean"][di])
            v, P, _ = figs["histogram"][f"P {di}"]
            assert np.array_equal(P, h["P"][di][h["P"][di] > 0])
            # the drawn tail is the estimator's own fit, refitted from the stored counts: the same beta
            # to the optimiser's tolerance (the stored one restarts from it), far inside its error bar
            assert abs(figs["histogram"][f"fit {di}"][2] - h["beta"][di]) < 1e-3 * h["beta_stderr"][di]
            assert np.array_equal(figs["correlation"][f"C {di}"][1], c["C"][di])
            assert np.array_equal(figs["correlation_total"][f"C_total {di}"][1], c["C_total"][di])
            assert np.array_equal(figs["correlation_total"][f"C_total {di}"][2], c["C_total_stderr"][di])
        z, y, e = figs["peaks"]["peak_right"]
        assert np.array_equal(y, r["peak_right"][()]) and np.array_equal(z, r["z"][()])
        zz, line = figs["peaks"]["c_R"]
        np.testing.assert_allclose(line, r["c_R"][()] * zz, rtol=1e-15)
        for name, arrays in figs["negative"].items():
            if not name.endswith("_clean"):
                assert np.array_equal(arrays[1], n[name][()]) and np.array_equal(arrays[2], n[name + "_stderr"][()])
        assert {"point_stress", "body_stress", "point_tensile_legs"} <= set(figs["negative"])


def test_a_pile_profile_against_its_closed_form(tmp_path):
    s = parse_scene(PILE.replace('"pile.h5"', f'"{tmp_path / "pile.h5"}"'))
    run_in_process(s)
    figs = drawn(s.output)
    assert list(figs) == ["negative", "profile"]
    with h5py.File(s.output, "r") as f:
        for di in range(2):
            assert np.array_equal(figs["profile"][f"szz {di}"][1], f["profile/szz"][di])
            assert np.array_equal(figs["profile"][f"szz_exact {di}"][1], f["profile/szz_exact"][di])


def test_a_sweep_against_its_parameter_with_the_theory(tmp_path):
    text = scene_text('kind = "wave"\ncourant = 0.5\nnoise = {amplitude = 0.1, ell = 2, tau = "frozen"}',
                      lattice="width = 192\ndepth = 48", load="point = 1.0\npoint_width = 2.0",
                      observables="depths = [24, 48]\nresponse = true",
                      ensemble="realisations = 128\nblock = 16\nseed = 2", output="sw.h5")
    (tmp_path / "sw.toml").write_text(text + '[sweep]\n"model.noise.amplitude" = [0.1, 0.2, 0.3]\n'
                                             '"model.noise.ell" = [1, 2]\n')
    r = mcwave(["run", "--quiet", "sw.toml"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    figs = drawn(str(tmp_path / "sw.h5"))["sweep"]
    for ell in (1, 2):
        x, y, e = figs[f"response/c_R [model.noise.ell = {ell}]"]
        assert list(x) == [0.1, 0.2, 0.3]
        theory = figs[f"response/c_R theory: homogenised 1/<(1+v)^-1>^1/2 [model.noise.ell = {ell}]"][1]
        for k, eps in enumerate(x):
            i = [0.1, 0.2, 0.3].index(eps) * 2 + (ell - 1)
            with h5py.File(tmp_path / sweep.point_path("sw.h5", i, 6), "r") as f:
                assert y[k] == f["response/c_R"][()] and e[k] == f["response/c_R_stderr"][()]
            np.testing.assert_allclose(theory[k], np.sqrt(2 * eps / np.log((1 + eps) / (1 - eps))), rtol=1e-12)
    r = mcwave(["plot", "sw.h5", "-o", "png"], cwd=tmp_path)
    assert r.returncode == 0 and r.stdout.split() == ["png/sw-sweep.png"], r.stderr
    assert os.path.getsize(tmp_path / "png" / "sw-sweep.png") > 10000


def test_refused_in_one_line(tmp_path, run_file):
    r = mcwave(["plot", str(tmp_path / "none.h5")], cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.strip() == f"mcwave: error: {tmp_path / 'none.h5'}: no such file"
    with h5py.File(tmp_path / "other.h5", "w") as f:
        f["x"] = 1
    r = mcwave(["plot", "other.h5"], cwd=tmp_path)
    assert r.returncode == 2 and "not a file mcwave plots (format '')" in r.stderr and r.stderr.count("\n") == 1
    r = mcwave(["plot", run_file, "-o", "png"], cwd=tmp_path)
    assert r.returncode == 0 and len(r.stdout.split()) == 6
