"""The ensemble over real mpirun: any number of ranks gives bitwise identical files."""
import os

import h5py
import numpy as np
import pytest
from conftest import assert_files_identical, mcwave, scene_text

pytestmark = pytest.mark.mpi

THREELEG = scene_text('kind = "threeleg"\np = {dist = "uniform", lo = 0.0, hi = 1.0}',
                      lattice="width = 160\ndepth = 60",
                      load="point = 1.0\ngravity = 1.0",
                      observables="depths = [20, 40, 60]\nresponse = true\nnegative = true\n"
                                  "histogram = {bins = 40, range = [-2.0, 6.0]}",
                      ensemble="realisations = 350\nblock = 25\nbatch = 10\nseed = 77",
                      output="result.h5")


QMODEL = scene_text('kind = "qmodel"\nq = {dist = "uniform", lo = 0.1, hi = 0.9}',
                    lattice="width = 128\ndepth = 50",
                    load="point = 1.0\ngravity = 1.0\noverload = {dist = \"exponential\", mean = 1.0}",
                    observables="depths = [25, 50]\nresponse = true\nnegative = true\n"
                                "correlation = {channels = [\"fluct\", \"body\"]}\n"
                                "histogram = {bins = 30, range = [0.0, 6.0]}",
                    ensemble="realisations = 200\nblock = 20\nbatch = 8\nseed = 78",
                    output="result.h5")

MEAN_FIELD = scene_text('kind = "qmodel"\nq = {dist = "uniform", lo = 0.2, hi = 0.8}\nmean_field = true',
                        lattice="width = 96\ndepth = 40",
                        load="gravity = 1.0\noverload = {dist = \"exponential\", mean = 1.0}",
                        observables="depths = [20, 40]\nnegative = true\n"
                                    "histogram = {bins = 30, range = [0.0, 4.0], tail = [1.2, 4.0]}",
                        ensemble="realisations = 200\nblock = 20\nbatch = 8\nseed = 80",
                        output="result.h5")

WAVE = scene_text('kind = "wave"\ncourant = 0.6\nnoise = {amplitude = 0.4, ell = 2, tau = 3}',
                  lattice="width = 260\ndepth = 60",
                  load="point = 1.0\npoint_width = 1.5\ngravity = 0.5\n"
                       "overload = {dist = \"uniform\", lo = 0.0, hi = 2.0}",
                  observables="depths = [30, 60]\nresponse = true\nnegative = true\n"
                              "correlation = {channels = [\"fluct\", \"body\"]}\n"
                              "histogram = {bins = 30, range = [-2.0, 6.0]}",
                  ensemble="realisations = 130\nblock = 10\nbatch = 4\nseed = 79",
                  output="result.h5")

# the quantile-table draws (docs/physics.md 9.5): bimodal p, U-shaped beta q+
THREELEG_BIMODAL = THREELEG.replace('p = {dist = "uniform", lo = 0.0, hi = 1.0}',
                                    'p = {dist = "bimodal", values = [0.0, 1.0], weights = [0.3, 0.7]}')
WAVE_GAUSSIAN = WAVE.replace("noise = {amplitude = 0.4, ell = 2, tau = 3}",
                             'noise = {dist = "gaussian", sigma = 0.25, margin = 0.4, ell = 2, tau = 3}')
WAVE_TELEGRAPH = WAVE.replace("noise = {amplitude = 0.4, ell = 2, tau = 3}",       # white, single sites
                              'noise = {dist = "discrete", values = [-0.3, 0.0, 0.3], '
                              'probabilities = [0.25, 0.5, 0.25], ell = 1, tau = 1}')
QMODEL_BETA = QMODEL.replace('q = {dist = "uniform", lo = 0.1, hi = 0.9}',
                             'q = {dist = "beta", a = 0.5, b = 0.5, lo = 0.1, hi = 0.9}')


def run_on(tmp_path, text, nps):
    scene = tmp_path / "scene.toml"
    scene.write_text(text)
    files = []
    for n in nps:
        d = tmp_path / f"np{n}"
        d.mkdir()
        r = mcwave(["run", "--quiet", str(scene)], cwd=d, np_=n)
        assert r.returncode == 0, r.stderr
        files.append(str(d / "result.h5"))
    return files


THREELEG_DROP = THREELEG.replace('hi = 1.0}\n', 'hi = 1.0}\nrearrange = "drop_tensile"\n', 1)
THREELEG_OSL = THREELEG.replace('hi = 1.0}\n', 'hi = 1.0}\nmu = 0.3\n', 1)
# the rule's differential response on top of gravity and its C_total (channels body, perturbed, point)
THREELEG_DROP_DIFF = THREELEG_DROP.replace("width = 160", "width = 260", 1).replace(
    "response = true", 'response = {background = "body"}\ncorrelation = {channels = ["body"]}', 1)

# a point force at the apex of a disordered OSL wedge, on top of its weight (channels body, perturbed)
PILE_POINT = scene_text('kind = "pile"\nphi = 30.0\nclosure = "osl"\nmu = -0.5\nslip_plane = true\ncourant = 0.8\n'
                        'noise = {amplitude = 0.3, ell = 3, tau = 5}', lattice="width = 300\ndepth = 100",
                        load="gravity = 1.0\npoint = 1.0",
                        observables='depths = [50, 100]\nresponse = {background = "body"}\nprofile = true\n'
                                    'negative = true',
                        ensemble="realisations = 90\nblock = 10\nbatch = 4\nseed = 77", output="result.h5")

# the force on the flank instead, entering at layer 29 below the surface (width 300 covers depth 100);
# c_R's window starts past the block noise's transient, layer 56
PILE_FLANK = PILE_POINT.replace("point = 1.0", "point = 1.0\npoint_x = 40.0", 1).replace(
    'response = {background = "body"}\nprofile = true\nnegative = true', "response = true\nprofile = true", 1).replace(
    "depths = [50, 100]", "depths = [60, 70]", 1)


@pytest.mark.parametrize("text", [THREELEG, THREELEG_DROP, THREELEG_DROP_DIFF, THREELEG_OSL, QMODEL, MEAN_FIELD, WAVE,
                                  THREELEG_BIMODAL, QMODEL_BETA, WAVE_GAUSSIAN, WAVE_TELEGRAPH, PILE_POINT, PILE_FLANK],
                         ids=["threeleg", "threeleg-drop_tensile", "threeleg-drop_tensile-differential", "threeleg-mu",
                              "qmodel", "mean_field", "wave", "threeleg_bimodal", "qmodel_beta", "wave_gaussian",
                              "wave_telegraph", "pile_point", "pile_flank"])
def test_rank_invariance(tmp_path, text):
    """n = 1, 2, 3 ranks (uneven last rounds) give identical datasets, bit for bit, for
    every model with every observable and all three load channels (the correlation of
    both the fluct and the body channel for the q-model and the wave)."""
    f1, f2, f3 = run_on(tmp_path, text, (1, 2, 3))
    assert_files_identical(f1, f2)
    assert_files_identical(f1, f3)


def test_more_ranks_than_groups(tmp_path):
    """With ensemble.groups = 2, a third rank has no group to compute: it idles, and the
    file is still bitwise the one-rank file; groups = 2 and groups = 5 are different
    jackknifes of the same realisations (same means, other error bars)."""
    for name in ("two", "five"):
        (tmp_path / name).mkdir()
    f1, f3 = run_on(tmp_path / "two", THREELEG.replace("seed = 77", "seed = 77\ngroups = 2"), (1, 3))
    assert_files_identical(f1, f3)
    (g5,) = run_on(tmp_path / "five", THREELEG.replace("seed = 77", "seed = 77\ngroups = 5"), (2,))
    with h5py.File(f1) as a, h5py.File(g5) as b:
        assert a["ensemble"].attrs["groups"] == 2 and b["ensemble"].attrs["groups"] == 5
        assert a["ensemble/group_blocks"][()].tolist() == [7, 7]            # 14 blocks
        assert b["ensemble/group_blocks"][()].tolist() == [3, 3, 3, 3, 2]
        np.testing.assert_allclose(a["response/G"][()], b["response/G"][()], rtol=1e-12, atol=1e-15)
        assert not np.array_equal(a["response/c_R_stderr"][()], b["response/c_R_stderr"][()])


def test_default_scene_under_mpirun(tmp_path):
    """`mpirun -n 2 mcwave` runs the built-in default scene and `mcwave show` reads it."""
    r = mcwave([], cwd=tmp_path, np_=2)
    assert r.returncode == 0, r.stderr
    assert "c_R" in r.stdout
    out = tmp_path / "results" / "default.h5"
    assert out.exists()
    s = mcwave(["show", str(out)], cwd=tmp_path)
    assert s.returncode == 0, s.stderr
    assert "status complete" in s.stdout and "on 2 rank(s)" in s.stdout
    # a second plain run refuses to overwrite the result
    again = mcwave([], cwd=tmp_path, np_=2)
    assert again.returncode == 2
    assert again.stderr.count("\n") == 1 and "exists" in again.stderr
    assert os.path.getsize(out) > 0
