"""Overnight jobs lose nothing: checkpoints survive kill -9 at any moment, --resume
continues to the same bits, clean stops (--max-time, SIGTERM, target accuracy)."""
import os
import random
import signal
import subprocess
import time

import h5py
import numpy as np
import pytest

from conftest import BIN, MPIRUN, assert_files_identical, mcwave, scene_text

pytestmark = pytest.mark.mpi

SLOW_SCENE = scene_text('kind = "threeleg"\np = {dist = "uniform", lo = 0.0, hi = 1.0}',
                        lattice="width = 512\ndepth = 200", load="point = 1.0\ngravity = 1.0",
                        observables="depths = [100, 200]\nresponse = true\nnegative = true\nhistogram = true",
                        ensemble="realisations = 24000\nblock = 500\nbatch = 50\nseed = 4",
                        output="out.h5", extra="")


def reference_file(tmp_path, text=SLOW_SCENE):
    d = tmp_path / "reference"
    d.mkdir()
    (d / "scene.toml").write_text(text)
    r = mcwave(["run", "--quiet", "scene.toml"], cwd=d, np_=2)
    assert r.returncode == 0, r.stderr
    return d / "out.h5"


def start(d, *extra, np_=2):
    cmd = [MPIRUN, "-n", str(np_), os.path.join(BIN, "mcwave"), "run", "--quiet", *extra, "scene.toml"]
    return subprocess.Popen(cmd, cwd=d, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def wait_for(path, timeout=30, poll=0.005):
    """Wait until `path` exists; False on timeout."""
    t_end = time.time() + timeout
    while not path.exists():
        if time.time() > t_end:
            return False
        time.sleep(poll)
    return True


def kill9(proc):
    os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=30)


def status(path):
    with h5py.File(path, "r") as f:
        return str(f.attrs["status"]), int(f["ensemble"].attrs["blocks_done"])


def test_kill9_at_random_moments_then_resume(tmp_path):
    ref = reference_file(tmp_path)
    rs = random.Random(2026)
    kinds = ["random", "random", "during-write", "during-write"]
    partials = 0
    for trial, kind in enumerate(kinds):
        d = tmp_path / f"trial{trial}"
        d.mkdir()
        (d / "scene.toml").write_text(SLOW_SCENE)
        proc = start(d, "--checkpoint-every", "0.05")
        assert wait_for(d / "out.h5"), "no first checkpoint"
        if kind == "random":
            time.sleep(rs.uniform(0.0, 1.5))
        else:   # kill while root is writing a later checkpoint: its .tmp file exists
            wait_for(d / "out.h5.tmp", poll=0.0005)
            time.sleep(rs.uniform(0.0, 0.004))
        kill9(proc)
        out = d / "out.h5"
        if out.exists():
            st, done = status(out)           # readable: the last checkpoint survived
            partials += st == "partial"
        r = mcwave(["run", "--quiet", "--resume", "scene.toml"], cwd=d, np_=3 if trial % 2 else 2)
        assert r.returncode == 0, r.stderr
        assert status(out)[0] == "complete"
        assert_files_identical(ref, out)
    assert partials >= 3    # the kills did interrupt runs that had checkpointed


def test_sigterm_stops_cleanly_with_a_checkpoint(tmp_path):
    ref = reference_file(tmp_path)
    d = tmp_path / "term"
    d.mkdir()
    (d / "scene.toml").write_text(SLOW_SCENE)
    proc = start(d, "--checkpoint-every", "0.2")
    assert wait_for(d / "out.h5")
    os.killpg(proc.pid, signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 3, err
    assert "stopped by SIGTERM" in err and "--resume" in err
    st, done = status(d / "out.h5")
    assert st == "partial" and 0 < done < 48
    r = mcwave(["run", "--quiet", "--resume", "scene.toml"], cwd=d, np_=2)
    assert r.returncode == 0, r.stderr
    assert_files_identical(ref, d / "out.h5")


def test_max_time_then_resume(tmp_path):
    ref = reference_file(tmp_path)
    d = tmp_path / "maxtime"
    d.mkdir()
    (d / "scene.toml").write_text(SLOW_SCENE)
    r = mcwave(["run", "--quiet", "--max-time", "0.5", "scene.toml"], cwd=d, np_=2)
    assert r.returncode == 3 and "max_time" in r.stderr
    assert status(d / "out.h5")[0] == "partial"
    r = mcwave(["run", "--quiet", "--resume", "scene.toml"], cwd=d, np_=1)
    assert r.returncode == 0, r.stderr
    assert_files_identical(ref, d / "out.h5")
    again = mcwave(["run", "--resume", "scene.toml"], cwd=d)      # nothing left to do
    assert again.returncode == 0 and "complete (already)" in again.stdout


def test_resume_refuses_other_scene_or_code(tmp_path):
    d = tmp_path / "refuse"
    d.mkdir()
    small = SLOW_SCENE.replace("realisations = 24000", "realisations = 1000")
    (d / "scene.toml").write_text(small)
    assert mcwave(["run", "--quiet", "--max-time", "0.01", "scene.toml"], cwd=d).returncode in (0, 3)
    before = (d / "out.h5").read_bytes()
    (d / "scene.toml").write_text(small.replace("seed = 4", "seed = 5"))
    r = mcwave(["run", "--resume", "scene.toml"], cwd=d)
    assert r.returncode == 2 and "different scene" in r.stderr
    (d / "scene.toml").write_text(small)
    with h5py.File(d / "out.h5", "r+") as f:
        f.attrs["code_fingerprint"] = "0" * 64
    edited = (d / "out.h5").read_bytes()
    r = mcwave(["run", "--resume", "scene.toml"], cwd=d)
    assert r.returncode == 2 and "another version of mcwave" in r.stderr
    assert (d / "out.h5").read_bytes() == edited and len(before) > 0


TARGET_SCENE = scene_text('kind = "threeleg"\np = {dist = "uniform", lo = 0.0, hi = 1.0}',
                          lattice="width = 192\ndepth = 80",
                          observables="depths = [40, 80]\nresponse = true",
                          ensemble="realisations = 20000\nblock = 100\nseed = 6",
                          output="out.h5")


def test_target_accuracy_stops_reproducibly(tmp_path):
    """--target stops at the first scheduled prefix of blocks whose c_R error is below the
    bound: the same prefix, hence the same file, on 1 and 3 ranks."""
    files = []
    for n in (1, 3):
        d = tmp_path / f"t{n}"
        d.mkdir()
        (d / "scene.toml").write_text(TARGET_SCENE)
        r = mcwave(["run", "--quiet", "--target", "response.c_R=1.5e-4", "scene.toml"], cwd=d, np_=n)
        assert r.returncode == 0, r.stderr
        files.append(d / "out.h5")
    assert_files_identical(*files)
    with h5py.File(files[0]) as f:
        assert f.attrs["status"] == "target_reached"
        err = f["response/c_R_stderr"][0]
        done = f["ensemble"].attrs["blocks_done"]
        assert err < 1.5e-4 and 8 < done < 200
        assert f["timing"].attrs["target_reached_after_s"] > 0
    # a bound that needs more blocks stops later, with a smaller error
    d = tmp_path / "tighter"
    d.mkdir()
    (d / "scene.toml").write_text(TARGET_SCENE)
    r = mcwave(["run", "--quiet", "--target", "response.c_R=6e-5", "scene.toml"], cwd=d, np_=2)
    assert r.returncode == 0, r.stderr
    with h5py.File(d / "out.h5") as f:
        assert f["ensemble"].attrs["blocks_done"] > done and f["response/c_R_stderr"][0] < 6e-5


@pytest.mark.parametrize("how,block", [("raise", 21), ("exit", 30)])
def test_failing_rank_aborts_the_job_and_keeps_the_checkpoint(tmp_path, how, block):
    """An exception (or a silent death) on one rank stops every rank with the error shown,
    promptly; the last checkpoint stays readable and resumes to the uninterrupted result."""
    ref = reference_file(tmp_path)
    d = tmp_path / how
    d.mkdir()
    (d / "scene.toml").write_text(SLOW_SCENE)
    env = dict(os.environ, MCWAVE_INJECT_FAULT=f"{how}:{block}")
    t0 = time.time()
    r = subprocess.run([MPIRUN, "-n", "2", os.path.join(BIN, "mcwave"), "run", "--quiet",
                        "--checkpoint-every", "0.05", "scene.toml"],
                       cwd=d, env=env, capture_output=True, text=True, timeout=120)
    assert time.time() - t0 < 60
    assert r.returncode != 0
    if how == "raise":
        assert r.returncode == 2 and f"injected fault in block {block}" in r.stderr
        assert "block 21" in r.stderr and r.stderr.count("mcwave: error") == 1
    st, done = status(d / "out.h5")
    assert st == "partial" and 0 < done <= block
    r = mcwave(["run", "--quiet", "--resume", "scene.toml"], cwd=d, np_=2)
    assert r.returncode == 0, r.stderr
    assert_files_identical(ref, d / "out.h5")
