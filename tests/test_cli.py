"""The command line: queues of scenes, one-line errors with exit code 2, nothing
written for a refused scene, `mcwave show`."""
import os
import shutil
import subprocess

import pytest
from conftest import BIN, MPIRUN, mcwave, scene_text

GOOD = scene_text('kind = "threeleg"\np = {dist = "uniform", lo = 0.0, hi = 1.0}',
                  ensemble="realisations = 32\nblock = 16\nseed = 1", output="a.h5")


def test_queue_runs_scenes_in_turn(tmp_path):
    (tmp_path / "a.toml").write_text(GOOD)
    (tmp_path / "b.toml").write_text(GOOD.replace("a.h5", "b.h5"))
    r = mcwave(["run", "a.toml", "b.toml"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "a.h5").exists() and (tmp_path / "b.h5").exists()
    assert r.stdout.count("c_R (second moments") == 2


def test_bare_scene_argument_means_run(tmp_path):
    (tmp_path / "a.toml").write_text(GOOD)
    r = mcwave(["a.toml", "--quiet"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout == ""


def test_bad_scene_in_a_queue_stops_before_any_work(tmp_path):
    """The second scene is bad: nothing runs, nothing is written, one line, exit 2."""
    (tmp_path / "a.toml").write_text(GOOD)
    (tmp_path / "b.toml").write_text(GOOD.replace("a.h5", "b.h5").replace("width = 128", "width = -1"))
    r = mcwave(["run", "a.toml", "b.toml"], cwd=tmp_path, np_=2)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0
    assert "b.toml: lattice.width" in r.stderr
    assert not (tmp_path / "a.h5").exists() and not (tmp_path / "b.h5").exists()


def test_existing_result_is_not_overwritten(tmp_path):
    (tmp_path / "a.toml").write_text(GOOD)
    (tmp_path / "a.h5").write_bytes(b"precious")
    r = mcwave(["run", "a.toml"], cwd=tmp_path)
    assert r.returncode == 2 and "exists" in r.stderr
    assert (tmp_path / "a.h5").read_bytes() == b"precious"


def test_output_is_a_directory(tmp_path):
    (tmp_path / "a.toml").write_text(GOOD)
    os.mkdir(tmp_path / "a.h5")
    r = mcwave(["run", "--force", "a.toml"], cwd=tmp_path)
    assert r.returncode == 2 and "is a directory" in r.stderr


def test_same_output_twice_in_a_queue(tmp_path):
    (tmp_path / "a.toml").write_text(GOOD)
    (tmp_path / "b.toml").write_text(GOOD)
    r = mcwave(["run", "a.toml", "b.toml"], cwd=tmp_path)
    assert r.returncode == 2 and "also the output" in r.stderr


def test_missing_scene_file(tmp_path):
    r = mcwave(["run", "nowhere.toml"], cwd=tmp_path)
    assert r.returncode == 2 and "nowhere.toml: cannot read scene" in r.stderr


def test_show_rejects_non_result(tmp_path):
    (tmp_path / "x.h5").write_bytes(b"not hdf5")
    r = mcwave(["show", "x.h5"], cwd=tmp_path)
    assert r.returncode == 2 and "not a readable HDF5 file" in r.stderr


@pytest.mark.skipif(shutil.which("script") is None, reason="needs script(1) for a pseudo-terminal")
def test_progress_on_a_terminal_only(tmp_path):
    """Under mpirun each rank's stderr is a pipe, yet the person at the terminal sees one line
    rewritten in place: percentage, realisations done, ETA, elapsed and rate; piped or with
    --quiet, nothing."""
    (tmp_path / "a.toml").write_text(GOOD.replace("realisations = 32", "realisations = 4000"))
    cmd = f"{MPIRUN} -n 2 {os.path.join(BIN, 'mcwave')} run --force a.toml"
    tty = subprocess.run(["script", "-qec", cmd, "/dev/null"], cwd=tmp_path, capture_output=True, text=True,
                         timeout=120)
    assert tty.returncode == 0, tty.stdout
    assert "realisations" in tty.stdout and "ETA" in tty.stdout and "/s" in tty.stdout
    assert "%|" in tty.stdout and "elapsed" in tty.stdout
    quiet = subprocess.run(["script", "-qec", cmd + " --quiet", "/dev/null"], cwd=tmp_path, capture_output=True,
                           text=True, timeout=120)
    assert "ETA" not in quiet.stdout
    piped = mcwave(["run", "--force", "a.toml"], cwd=tmp_path, np_=2)
    assert "ETA" not in piped.stderr


def test_version(tmp_path):
    import mcwave as package

    r = mcwave(["--version"], cwd=tmp_path)
    assert r.returncode == 0 and r.stdout == f"mcwave {package.__version__}\n" and r.stderr == ""
