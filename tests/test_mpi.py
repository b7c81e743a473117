"""The ensemble over real mpirun: any number of ranks gives bitwise identical files."""
import os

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
                    observables="depths = [25, 50]\nresponse = true\nnegative = true\ncorrelation = true\n"
                                "histogram = {bins = 30, range = [0.0, 6.0]}",
                    ensemble="realisations = 200\nblock = 20\nbatch = 8\nseed = 78",
                    output="result.h5")

WAVE = scene_text('kind = "wave"\ncourant = 0.6\nnoise = {amplitude = 0.4, ell = 2, tau = 3}',
                  lattice="width = 260\ndepth = 60",
                  load="point = 1.0\npoint_width = 1.5\ngravity = 0.5\noverload = {dist = \"uniform\", lo = 0.0, hi = 2.0}",
                  observables="depths = [30, 60]\nresponse = true\nnegative = true\ncorrelation = true\n"
                              "histogram = {bins = 30, range = [-2.0, 6.0]}",
                  ensemble="realisations = 130\nblock = 10\nbatch = 4\nseed = 79",
                  output="result.h5")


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


@pytest.mark.parametrize("text", [THREELEG, QMODEL, WAVE], ids=["threeleg", "qmodel", "wave"])
def test_rank_invariance(tmp_path, text):
    """n = 1, 2, 3 ranks (uneven last rounds) give identical datasets, bit for bit, for
    every model with every observable and all three load channels."""
    f1, f2, f3 = run_on(tmp_path, text, (1, 2, 3))
    assert_files_identical(f1, f2)
    assert_files_identical(f1, f3)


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
