"""The Python API: mcwave.Scene (read, change, write, check), mcwave.run in this process and
mcwave.load, against what the command line writes and h5py reads."""

import h5py
import numpy as np
import pytest
from conftest import mcwave, scene_text

import mcwave as api
from mcwave.errors import RunError, SceneError

TEXT = "# a comment the file keeps\n" + scene_text(
    'kind = "threeleg"\np = {dist = "uniform", lo = 0.2, hi = 0.8}', lattice="width = 96\ndepth = 24",
    observables="depths = [12, 24]\nresponse = true", ensemble="realisations = 256\nblock = 32\nseed = 3",
    output="out/api.h5")


@pytest.fixture
def scene_file(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(TEXT)
    return p


def test_scene_read_change_write(scene_file, tmp_path):
    s = api.Scene.read(scene_file)
    assert s["model.p.hi"] == 0.8 and "model.p" in s and "model.q" not in s
    assert s.text == TEXT                       # unchanged: the file's own text, comments and all
    t = s.replace({"model.p.hi": 0.6}, ensemble__seed=9, load__point_width=None)
    assert t["model.p.hi"] == 0.6 and t["ensemble.seed"] == 9 and s["model.p.hi"] == 0.8
    assert "# a comment" not in t.text
    job = t.check()
    assert job.model.p.b == 0.6 and job.ensemble.seed == 9
    out = t.write(tmp_path / "t.toml")
    assert api.Scene.read(out).check() == job.replace(text=out_text(out), source=str(out))
    with pytest.raises(RunError, match="exists; pass overwrite=True"):
        t.write(out)
    with pytest.raises(KeyError):
        s["model.nosuch"]
    with pytest.raises(SceneError, match=r"model.p.hi: must be <= 1"):
        s.replace({"model.p.hi": 1.5}).check()
    with pytest.raises(SceneError, match=r"lattice.width: 16 is too narrow"):   # the plan's checks too
        s.replace({"lattice.width": 16}).check()


def test_run_in_process_equals_the_command_line(scene_file, tmp_path):
    """mcwave.run gives the file `mcwave run` writes (every dataset), and load() its values."""
    tree = api.run(scene_file, output__path=str(tmp_path / "api.h5"))
    r = mcwave(["run", "--quiet", str(scene_file)], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    with h5py.File(tmp_path / "api.h5", "r") as a, h5py.File(tmp_path / "out" / "api.h5", "r") as b:
        for name in ("response/G", "response/c_R", "response/c_R_stderr", "groups/response/G@0/mean"):
            assert np.array_equal(a[name][()], b[name][()], equal_nan=True)
            np.testing.assert_array_equal(np.asarray(tree[name]), a[name][()])
    assert tree.attrs["model_kind"] == "threeleg" and tree.attrs["status"] == "complete"
    with pytest.raises(RunError, match="exists; pass --force"):
        api.run(scene_file, output__path=str(tmp_path / "api.h5"))
    with pytest.raises(SceneError, match=r"model.p.lo: must be >= 0"):
        api.run(scene_file, {"model.p.lo": -1.0})
    assert not (tmp_path / "out" / "api.p000.h5").exists()


def test_load_refuses_what_is_not_a_result(tmp_path):
    with pytest.raises(RunError, match="no such file"):
        api.load(tmp_path / "none.h5")
    (tmp_path / "x.h5").write_text("not hdf5")
    with pytest.raises(RunError, match="not a readable HDF5 file"):
        api.load(tmp_path / "x.h5")


def out_text(path):
    with open(path, encoding="utf-8") as f:
        return f.read()
