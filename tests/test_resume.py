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

MEAN_FIELD_SCENE = scene_text('kind = "qmodel"\nq = {dist = "uniform", lo = 0.2, hi = 0.8}\nmean_field = true',
                              lattice="width = 256\ndepth = 200", load="gravity = 1.0",
                              observables="depths = [100, 200]\nnegative = true\nhistogram = true",
                              ensemble="realisations = 4000\nblock = 100\nbatch = 20\nseed = 5",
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


def job_pids(root):
    """The pid of `root` and of every process below it (mpich's hydra starts each rank in
    a session of its own, so killing mpirun's process group does not reach the ranks)."""
    children = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
            children.setdefault(ppid, []).append(int(entry))
    out, todo = [], [root]
    while todo:
        p = todo.pop()
        out.append(p)
        todo += children.get(p, [])
    return out


def ranks_of(proc):
    """The mcwave rank processes of a job started by `start`."""
    out = []
    for p in job_pids(proc.pid)[1:]:
        try:
            with open(f"/proc/{p}/cmdline", "rb") as f:
                cmd = f.read()
        except OSError:
            continue
        if b"mcwave" in cmd and b"mpirun" not in cmd and b"hydra" not in cmd:
            out.append(p)
    return out


def temporary_exists(d):
    """Whether root is writing: a file beside out.h5 other than the scene, the result and a lock."""
    return any(p.name not in ("scene.toml", "out.h5") and not p.name.endswith(".lock") for p in d.iterdir())


def wait_for(path, timeout=30, poll=0.005):
    """Wait until `path` exists; False on timeout."""
    t_end = time.time() + timeout
    while not path.exists():
        if time.time() > t_end:
            return False
        time.sleep(poll)
    return True


def kill9(proc):
    """kill -9 every process of the job at once (mpirun, its proxy, every rank)."""
    for p in job_pids(proc.pid):
        try:
            os.kill(p, signal.SIGKILL)
        except ProcessLookupError:
            pass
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
        else:   # kill while root is writing a later checkpoint: its temporary file exists
            t_end = time.time() + 30
            while not temporary_exists(d) and time.time() < t_end:
                time.sleep(0.0005)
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


@pytest.mark.parametrize("to", ["mpirun", "one rank"])
def test_sigterm_stops_cleanly_with_a_checkpoint(tmp_path, to):
    """SIGTERM to mpirun's group (what a batch system sends), or to a single rank only:
    every rank stops at the next block boundary, exit 3 with one line and no hydra banner,
    and the checkpoint resumes to the same bits."""
    ref = reference_file(tmp_path)
    d = tmp_path / "term"
    d.mkdir()
    (d / "scene.toml").write_text(SLOW_SCENE)
    proc = start(d, "--checkpoint-every", "0.2")
    assert wait_for(d / "out.h5")
    if to == "mpirun":
        os.killpg(proc.pid, signal.SIGTERM)
    else:
        ranks = ranks_of(proc)
        assert len(ranks) == 2, ranks
        os.kill(ranks[-1], signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 3, err
    assert "stopped by SIGTERM" in err and "--resume" in err and "BAD TERMINATION" not in out + err
    st, done = status(d / "out.h5")
    assert st == "partial" and 0 < done < 48
    r = mcwave(["run", "--quiet", "--resume", "scene.toml"], cwd=d, np_=2)
    assert r.returncode == 0, r.stderr
    assert_files_identical(ref, d / "out.h5")


# the full correlation C_total (body channel) beside C (fluct), with gravity and an overload
CORRELATION_SCENE = scene_text('kind = "threeleg"\np = {dist = "uniform", lo = 0.0, hi = 0.5}',
                               lattice="width = 384\ndepth = 80",
                               load="gravity = 1.0\noverload = {dist = \"uniform\", lo = 0.0, hi = 2.0}",
                               observables="depths = [40, 80]\ncorrelation = {channels = [\"fluct\", \"body\"]}",
                               ensemble="realisations = 12000\nblock = 250\nbatch = 50\nseed = 5",
                               output="out.h5")


# the rearrangement rule, on a quarter of the ensemble: still stopped part-way at 0.5 s, and a shorter test
SLOW_DROP_SCENE = SLOW_SCENE.replace('hi = 1.0}\n', 'hi = 1.0}\nrearrange = "drop_tensile"\n', 1).replace(
    "realisations = 24000", "realisations = 6000", 1)
# the leaning middle leg (model.mu), likewise
SLOW_OSL_SCENE = SLOW_SCENE.replace('hi = 1.0}\n', 'hi = 1.0}\nmu = 0.3\n', 1).replace(
    "realisations = 24000", "realisations = 6000", 1)


# its differential response on top of gravity (response.background = "body"), and C_total under the rule (on
# four times the realisations: with one channel it must still be stopped part-way at 0.5 s)
SLOW_DIFF_SCENE = SLOW_DROP_SCENE.replace("response = true", 'response = {background = "body"}', 1)
CORRELATION_DROP_SCENE = CORRELATION_SCENE.replace('hi = 0.5}\n', 'hi = 0.5}\nrearrange = "drop_tensile"\n', 1).replace(
    '["fluct", "body"]', '["body"]', 1).replace("realisations = 12000", "realisations = 48000", 1)  # one channel


# the quantile-table draws (docs/physics.md 9.5): discrete and beta p, truncated gaussian wave noise
SLOW_WAVE = scene_text('kind = "wave"\ncourant = 0.5\nnoise = {dist = "gaussian", sigma = 0.2, margin = 0.3, '
                       'ell = 2, tau = 4}', lattice="width = 512\ndepth = 200",
                       load="point = 1.0\npoint_width = 4.0\ngravity = 1.0",
                       observables="depths = [100, 200]\nresponse = true\nnegative = true\nhistogram = true",
                       ensemble="realisations = 12000\nblock = 500\nbatch = 50\nseed = 4", output="out.h5")
SLOW_PILE_POINT = scene_text('kind = "pile"\nphi = 30.0\nclosure = "osl"\nmu = -0.5\nslip_plane = true\n'
                             'courant = 0.8\nnoise = {amplitude = 0.3, ell = 3, tau = "frozen"}',
                             lattice="width = 300\ndepth = 100", load="gravity = 1.0\npoint = 1.0",
                             observables="depths = [50, 100]\nresponse = true\nprofile = true",
                             ensemble="realisations = 4000\nblock = 100\nbatch = 20\nseed = 4", output="out.h5")
SLOW_SCENES = {
    "uniform": SLOW_SCENE,
    "discrete": SLOW_SCENE.replace('p = {dist = "uniform", lo = 0.0, hi = 1.0}',
                                   'p = {dist = "discrete", values = [0.0, 0.4, 1.0], '
                                   'probabilities = [0.25, 0.5, 0.25]}'),
    "beta": SLOW_SCENE.replace('p = {dist = "uniform", lo = 0.0, hi = 1.0}',
                               'p = {dist = "beta", a = 2.0, b = 5.0, lo = 0.0, hi = 1.0}'),
    "wave_gaussian": SLOW_WAVE,
    "threeleg-drop_tensile": SLOW_DROP_SCENE,
    "threeleg-mu": SLOW_OSL_SCENE,
    "correlation": CORRELATION_SCENE,
    "qmodel_mean_field": MEAN_FIELD_SCENE,
    "threeleg-drop_tensile-differential": SLOW_DIFF_SCENE,
    "correlation-drop_tensile": CORRELATION_DROP_SCENE,
    "pile_point": SLOW_PILE_POINT,
    "pile_flank": SLOW_PILE_POINT.replace("point = 1.0", "point = 1.0\npoint_x = 40.0", 1).replace(
        "depths = [50, 100]", "depths = [64, 71]", 1),
}


# in the slow target (make test-slow): the tabled p kinds (they draw a layer at a time, 20-25 s each
# here) and the variants whose kernel path another default case resumes: drop_tensile's and mu's
# _layer_middle runs in the differential case, which also resumes C_total under the rule
SLOW_ONLY = ("discrete", "beta", "threeleg-drop_tensile", "threeleg-mu", "correlation-drop_tensile")


@pytest.mark.parametrize("kind", [pytest.param(k, marks=pytest.mark.slow) if k in SLOW_ONLY else k
                                  for k in SLOW_SCENES])
def test_max_time_then_resume(tmp_path, kind):
    text = SLOW_SCENES[kind]
    ref = reference_file(tmp_path, text)
    d = tmp_path / "maxtime"
    d.mkdir()
    (d / "scene.toml").write_text(text)
    # 0.02 s: far below any of these scenes' run time (0.3 s and up), so the stop is part-way on a
    # fast machine too (at 0.5 s a quiet machine once finished the correlation scene: exit 0)
    r = mcwave(["run", "--quiet", "--max-time", "0.02", "scene.toml"], cwd=d, np_=2)
    assert r.returncode == 3 and "max_time" in r.stderr
    assert status(d / "out.h5")[0] == "partial"
    r = mcwave(["run", "--quiet", "--resume", "scene.toml"], cwd=d, np_=1)
    assert r.returncode == 0, r.stderr
    assert_files_identical(ref, d / "out.h5")
    again = mcwave(["run", "--resume", "scene.toml"], cwd=d)      # nothing left to do
    assert again.returncode == 0 and "complete (already)" in again.stdout


HUGE_SCENE = scene_text('kind = "wave"\ncourant = 0.5\nnoise = {amplitude = 0.3, ell = 2, tau = "frozen"}',
                        lattice="width = 256\ndepth = 64", load="point = 1.0\npoint_width = 2.0",
                        observables="depths = [16, 32, 48, 64]\nresponse = true\nnegative = true",
                        ensemble="realisations = 10000000000\nblock = 16\nbatch = 16\nseed = 8",
                        output="out.h5")


def test_ten_billion_realisations_in_small_blocks_start_and_stay_small(tmp_path):
    """1e10 realisations in blocks of 16 (6e8 blocks): accepted, because root holds one
    tally per jackknife group (128), not per block. After --max-time the file is a few MB
    whatever the plan, root's peak memory stays far below 1 GB, and --resume on another
    number of ranks continues from it."""
    d = tmp_path / "huge"
    d.mkdir()
    (d / "scene.toml").write_text(HUGE_SCENE)
    r = mcwave(["run", "--quiet", "--max-time", "3", "--checkpoint-every", "0.5", "scene.toml"], cwd=d, np_=2)
    assert r.returncode == 3 and "max_time" in r.stderr, r.stderr
    out = d / "out.h5"
    with h5py.File(out) as f:
        assert f.attrs["status"] == "partial"
        e = f["ensemble"].attrs
        assert e["n_blocks"] == 625_000_000 and e["groups"] == 128
        first = int(e["blocks_done"])
        assert first > 128                      # every group holds data: the jackknife has 128 groups
        assert f["timing"].attrs["root_peak_rss_bytes"] < 1e9
        assert f["groups/response/G@3/mean"].compression == "gzip"
        assert np.isfinite(f["response/c_R_stderr"][()]).all()
    assert out.stat().st_size < 20e6
    r = mcwave(["run", "--quiet", "--resume", "--max-time", "2", "scene.toml"], cwd=d, np_=3)
    assert r.returncode == 3, r.stderr
    with h5py.File(out) as f:
        assert f["ensemble"].attrs["blocks_done"] > first
        assert f["timing"].attrs["sessions"] == 2


def test_target_run_stopped_and_resumed_stops_on_the_same_prefix(tmp_path):
    """A target run is judged on fixed prefixes of blocks; a stop in between (a SIGTERM as
    block 30 starts, before the prefix the straight run stops on: not a race against the
    clock) and a resume on another number of ranks judge the same prefixes: the same file."""
    files = []
    for name, n, fault in (("straight", 2, None), ("stopped", 2, "signal:30")):
        d = tmp_path / name
        d.mkdir()
        (d / "scene.toml").write_text(TARGET_SCENE)
        args = ["run", "--quiet", "--target", "response.c_R=6e-5", "scene.toml"]
        if fault:
            r = mcwave(args, cwd=d, np_=n, env=dict(os.environ, MCWAVE_INJECT_FAULT=fault))
            assert r.returncode == 3, r.stderr
            st, done = status(d / "out.h5")
            assert st == "partial" and 0 < done < status(files[0])[1]
            r = mcwave(args[:1] + ["--resume"] + args[1:], cwd=d, np_=3)
        else:
            r = mcwave(args, cwd=d, np_=n)
        assert r.returncode == 0, r.stderr
        files.append(d / "out.h5")
    assert status(files[0])[0] == "target_reached"
    assert_files_identical(*files)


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
        err = f["response/c_R_stderr"][()]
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
        assert f["ensemble"].attrs["blocks_done"] > done and f["response/c_R_stderr"][()] < 6e-5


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
    # a rank that dies without a word: mpirun's exit code is the MPI library's (mpich 4.1's
    # hydra sometimes reports 0); what mcwave controls is that the file says "partial"
    assert r.returncode != 0 or how == "exit"
    if how == "raise":
        assert r.returncode == 2 and f"injected fault in block {block}" in r.stderr
        assert "block 21" in r.stderr and r.stderr.count("mcwave: error") == 1
    st, done = status(d / "out.h5")
    # 48 blocks, one per group, the groups alternating over the 2 ranks: the failing rank computes none
    # of its blocks from `block` on; how far the other rank got depends on the MPI library (mpich 4 lags)
    assert st == "partial" and 0 < done <= 48 - len(range(block, 48, 2))
    r = mcwave(["run", "--quiet", "--resume", "scene.toml"], cwd=d, np_=2)
    assert r.returncode == 0, r.stderr
    assert_files_identical(ref, d / "out.h5")


# ---- stop signals at every moment (mcwave.signals)

@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_during_start_up_exits_3_with_one_line(tmp_path, sig):
    """Before the first block (imports, MPI start-up, numba's cache): exit 3, one line, no
    traceback, no hang, nothing written."""
    d = tmp_path / "early"
    d.mkdir()
    (d / "scene.toml").write_text(SLOW_SCENE)
    proc = start(d)
    time.sleep(0.3)
    os.kill(proc.pid, sig)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 3, err
    lines = [x for x in err.splitlines() if x.startswith("mcwave")]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert f"stopped by {signal.Signals(sig).name}" in lines[0]
    assert "before it started; nothing written" in lines[0] or "not started: scene.toml" in lines[0]
    assert not (d / "out.h5").exists()


def test_signal_during_the_final_write_finishes_it(tmp_path):
    """A SIGTERM landing as root starts the final write: the write completes (the result is
    whole and equal to an uninterrupted run) and the job exits 0; in a queue the next scene
    does not start and the job exits 3, naming it."""
    ref = reference_file(tmp_path)
    d = tmp_path / "final"
    d.mkdir()
    (d / "scene.toml").write_text(SLOW_SCENE)
    (d / "second.toml").write_text(SLOW_SCENE.replace("out.h5", "second.h5"))
    env = dict(os.environ, MCWAVE_INJECT_FAULT="signal:final")
    r = subprocess.run([MPIRUN, "-n", "2", os.path.join(BIN, "mcwave"), "run", "--quiet", "scene.toml"],
                       cwd=d, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert_files_identical(ref, d / "out.h5")
    assert status(d / "out.h5")[0] == "complete"
    (d / "out.h5").unlink()
    r = subprocess.run([MPIRUN, "-n", "2", os.path.join(BIN, "mcwave"), "run", "--quiet", "scene.toml",
                        "second.toml"], cwd=d, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 3, r.stderr
    assert_files_identical(ref, d / "out.h5")
    assert not (d / "second.h5").exists() and "second.toml" in r.stderr


@pytest.mark.slow
def test_sigterm_at_random_moments_always_leaves_a_result_or_a_resumable_checkpoint(tmp_path):
    """20 SIGTERMs to mpirun at random moments of a run (start-up, the block loop,
    checkpoints, the final write): the job exits 0 with the complete result, or 3 with a
    checkpoint (or, before the first block, nothing) that resumes bitwise equal."""
    ref = reference_file(tmp_path)
    t0 = time.time()
    r = mcwave(["run", "--quiet", "--force", "scene.toml"], cwd=ref.parent, np_=2)
    assert r.returncode == 0
    wall = time.time() - t0
    rs = random.Random(12)
    codes = []
    for trial in range(20):
        d = tmp_path / f"t{trial}"
        d.mkdir()
        (d / "scene.toml").write_text(SLOW_SCENE)
        proc = start(d, "--checkpoint-every", "0.1")
        # from 0.1 s: the first ~50 ms are the interpreter's own start-up, before mcwave runs
        time.sleep(rs.uniform(0.1, wall + 0.3))
        os.kill(proc.pid, signal.SIGTERM)
        out, err = proc.communicate(timeout=120)
        assert proc.returncode in (0, 3), (trial, proc.returncode, err)
        assert "Traceback" not in err and "BAD TERMINATION" not in out + err, err
        codes.append(proc.returncode)
        if proc.returncode == 3:
            r = mcwave(["run", "--quiet", "--resume", "scene.toml"], cwd=d, np_=2)
            assert r.returncode == 0, r.stderr
        assert_files_identical(ref, d / "out.h5")
    assert codes.count(3) >= 5


def test_a_stop_signal_stops_the_tools_queue_too(tmp_path):
    """mcwave check stops after the scene in hand: exit 3, one line, no check file."""
    env = dict(os.environ, MCWAVE_INJECT_FAULT="signal:final")
    r = subprocess.run([MPIRUN, "-n", "2", os.path.join(BIN, "mcwave"), "check", "--quick", "--only", "negative",
                        "--output", str(tmp_path / "c.h5")], cwd=tmp_path, env=env, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 3, r.stderr
    assert r.stderr.count("mcwave:") == 1 and "stopped by SIGTERM" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "c.h5").exists()
