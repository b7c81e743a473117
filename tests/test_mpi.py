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


def test_rank_invariance_threeleg(tmp_path):
    """n = 1, 2, 3 ranks (14 blocks: uneven rounds) give identical datasets, bit for bit."""
    f1, f2, f3 = run_on(tmp_path, THREELEG, (1, 2, 3))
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
