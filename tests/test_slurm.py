"""jobs/slurm.sh without a scheduler: slots that end in --max-time are requeued until the
scene is complete (bitwise equal to an uninterrupted run), a bad scene is not requeued, a
SIGTERM to the batch shell reaches mcwave and requeues, and the exit codes map as documented."""
import os
import signal
import subprocess
import time

import pytest
from conftest import BIN, MPIRUN, assert_files_identical, mcwave, scene_text
from test_resume import kill9, status, wait_for

pytestmark = pytest.mark.mpi

SCRIPT = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "jobs", "slurm.sh")

# three-leg, like test_resume's SLOW_SCENE but smaller: ~3 s of blocks on 2 ranks
BLOCKS = 60
SCENE = scene_text('kind = "threeleg"\np = {dist = "uniform", lo = 0.0, hi = 1.0}',
                   lattice="width = 512\ndepth = 200", load="point = 1.0\ngravity = 1.0",
                   observables="depths = [100, 200]\nresponse = true\nnegative = true\nhistogram = true",
                   ensemble="realisations = 15000\nblock = 250\nbatch = 50\nseed = 4", output="out.h5")

OURS = ("MCWAVE", "MCWAVE_LAUNCH", "MCWAVE_SLOT_SECONDS", "MCWAVE_MARGIN_SECONDS", "MCWAVE_REQUEUE",
        "MCWAVE_MAX_REQUEUES")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The result of an uninterrupted `mpirun -n 2 mcwave run` of SCENE."""
    d = tmp_path_factory.mktemp("reference")
    (d / "scene.toml").write_text(SCENE)
    r = mcwave(["run", "--quiet", "scene.toml"], cwd=d, np_=2)
    assert r.returncode == 0, r.stderr
    return d / "out.h5"


def job_dir(tmp_path, text=SCENE):
    """A job directory holding scene.toml and a requeue stub that appends its arguments to
    requeued.log; returns (directory, environment for the script)."""
    d = tmp_path / "job"
    d.mkdir()
    (d / "scene.toml").write_text(text)
    stub = d / "requeue.sh"
    stub.write_text('#!/bin/sh\necho "requeue $*" >> requeued.log\n')
    stub.chmod(0o755)
    env = {k: v for k, v in os.environ.items() if not k.startswith("SLURM_") and k not in OURS}
    env.update(SLURM_JOB_ID="4242", MCWAVE=os.path.join(BIN, "mcwave"), MCWAVE_LAUNCH=f"{MPIRUN} -n 2",
               MCWAVE_REQUEUE=str(stub), MCWAVE_SLOT_SECONDS="600", MCWAVE_MARGIN_SECONDS="60")
    return d, env


def requeues(d):
    log = d / "requeued.log"
    return log.read_text().splitlines() if log.exists() else []


def script(d, env, *args, timeout=60):
    return subprocess.run(["bash", SCRIPT, *args], cwd=d, env=env, capture_output=True, text=True,
                          timeout=timeout)


def test_the_script_is_executable_and_parses():
    assert os.access(SCRIPT, os.X_OK)
    assert subprocess.run(["bash", "-n", SCRIPT], capture_output=True, timeout=10).returncode == 0


def test_slots_are_requeued_until_complete(tmp_path, reference):
    """A scheduler's loop: a slot giving --max-time 1 s, rerun while the stub was called."""
    d, env = job_dir(tmp_path)
    env.update(MCWAVE_SLOT_SECONDS="3", MCWAVE_MARGIN_SECONDS="2")
    done = []           # (status, blocks_done) after each requeued slot
    for restart in range(12):
        before = len(requeues(d))
        r = script(d, dict(env, SLURM_RESTART_COUNT=str(restart)), "--quiet", "scene.toml")
        assert r.returncode == 0, r.stderr
        assert "--resume --max-time 1 " in r.stderr, r.stderr
        if len(requeues(d)) == before:
            break
        assert len(requeues(d)) == before + 1 and "max_time" in r.stderr, r.stderr
        done.append(status(d / "out.h5"))
    else:
        pytest.fail(f"not complete after 12 slots: {done}")
    assert "slurm.sh: complete" in r.stderr
    assert len(requeues(d)) >= 1 and set(requeues(d)) == {"requeue 4242"}
    assert all(st == "partial" for st, _ in done)
    blocks = [n for _, n in done]
    assert blocks == sorted(set(blocks)) and 0 < blocks[0] < BLOCKS, blocks   # progress every slot
    assert status(d / "out.h5")[0] == "complete"
    assert_files_identical(reference, d / "out.h5")
    # a finished job submitted once more does nothing
    r = script(d, env, "--quiet", "scene.toml")
    assert r.returncode == 0 and len(requeues(d)) == len(done), r.stderr


@pytest.mark.parametrize("bad", ["missing", "bad key"])
def test_a_bad_scene_exits_2_without_requeue(tmp_path, bad):
    d, env = job_dir(tmp_path, SCENE.replace("seed = 4", "seed = 4\nsede = 5"))
    r = script(d, env, "--quiet", "nothere.toml" if bad == "missing" else "scene.toml")
    assert r.returncode == 2, r.stderr
    assert "mcwave: error" in r.stderr and ("nothere.toml" if bad == "missing" else "sede") in r.stderr
    assert "not requeued" in r.stderr and requeues(d) == []
    assert not (d / "out.h5").exists()


def test_sigterm_to_the_batch_shell_is_forwarded_then_requeued(tmp_path, reference):
    d, env = job_dir(tmp_path)
    proc = subprocess.Popen(["bash", SCRIPT, "--quiet", "--checkpoint-every", "0.2", "scene.toml"], cwd=d,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        assert wait_for(d / "out.h5"), "no first checkpoint"     # mcwave is in its block loop
        os.kill(proc.pid, signal.SIGTERM)                        # the batch shell only
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            kill9(proc)
    assert proc.returncode == 0, err
    assert "received SIGTERM; forwarding" in err and "stopped by SIGTERM" in err, err
    assert requeues(d) == ["requeue 4242"]
    st, blocks = status(d / "out.h5")
    assert st == "partial" and 0 < blocks < BLOCKS
    r = script(d, env, "--quiet", "scene.toml")              # the requeued job's next slot
    assert r.returncode == 0, r.stderr
    assert requeues(d) == ["requeue 4242"]
    assert_files_identical(reference, d / "out.h5")


# ---- the exit codes and arguments, with a stand-in for mcwave (no MPI: milliseconds)

@pytest.mark.parametrize("code,expect,requeued", [(0, 0, False), (3, 0, True), (2, 2, False),
                                                   (1, 1, False), (137, 137, False)])
def test_exit_codes(tmp_path, code, expect, requeued):
    d, env = job_dir(tmp_path)
    env.update(MCWAVE=fake_mcwave(d, 'echo "$*" > args.txt\nexit "$FAKE_RC"\n'), MCWAVE_LAUNCH="none",
               FAKE_RC=str(code), MCWAVE_SLOT_SECONDS="7200",
               MCWAVE_MARGIN_SECONDS="900")
    r = script(d, env, "a.toml", "b.toml", timeout=20)
    assert r.returncode == expect, r.stderr
    assert (d / "args.txt").read_text() == "run --resume --max-time 6300 a.toml b.toml\n"
    assert requeues(d) == (["requeue 4242"] if requeued else [])
    # the requeue failing, or the restart limit reached: exit 3, so that it shows
    if code == 3:
        r = script(d, dict(env, MCWAVE_REQUEUE="false"), "a.toml", timeout=20)
        assert r.returncode == 3 and "requeue failed" in r.stderr
        r = script(d, dict(env, SLURM_RESTART_COUNT="5", MCWAVE_MAX_REQUEUES="5"), "a.toml", timeout=20)
        assert r.returncode == 3 and "MCWAVE_MAX_REQUEUES" in r.stderr and len(requeues(d)) == 1


@pytest.mark.parametrize("var,value", [("MCWAVE_SLOT_SECONDS", "1h"), ("MCWAVE_MARGIN_SECONDS", "-5"),
                                       ("MCWAVE_SLOT_SECONDS", "60"), ("MCWAVE", "/no/such/mcwave"),
                                       ("MCWAVE_LAUNCH", "no-such-launcher -n 2")])
def test_bad_settings_exit_2_before_running(tmp_path, var, value):
    d, env = job_dir(tmp_path)
    env[var] = value                  # a 60 s slot leaves nothing after the 60 s margin
    r = script(d, env, "scene.toml", timeout=20)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "slurm.sh: error" in r.stderr, r.stderr
    assert requeues(d) == [] and not (d / "out.h5").exists()


def test_no_scene_is_a_usage_error(tmp_path):
    d, env = job_dir(tmp_path)
    r = script(d, env, timeout=20)
    assert r.returncode == 2 and "usage" in r.stderr


def test_slot_from_slurm_time_left(tmp_path):
    """Without MCWAVE_SLOT_SECONDS: SLURM_JOB_END_TIME, else squeue's %L, else the header."""
    d, env = job_dir(tmp_path)
    squeue = d / "bin" / "squeue"
    squeue.parent.mkdir()
    squeue.write_text('#!/bin/sh\necho "1-02:03:04"\n')
    squeue.chmod(0o755)
    env.update(MCWAVE=fake_mcwave(d, 'echo "$*" > args.txt\n'), MCWAVE_LAUNCH="none", MCWAVE_MARGIN_SECONDS="100")
    del env["MCWAVE_SLOT_SECONDS"]

    def max_time(**more):
        r = script(d, dict(env, **more), "s.toml", timeout=20)
        assert r.returncode == 0, r.stderr
        return int((d / "args.txt").read_text().split()[3])

    assert 3400 <= max_time(SLURM_JOB_END_TIME=str(int(time.time()) + 3600)) <= 3500
    assert max_time(PATH=f"{squeue.parent}:{env['PATH']}") == 93784 - 100
    assert max_time(SLURM_JOB_ID="") == 8 * 3600 - 100      # the #SBATCH --time=08:00:00 line


def stop_group(proc):
    """Kill whatever is left of a script started in a session of its own (no MPI in it)."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.communicate(timeout=10)


def fake_mcwave(d, body):
    """An executable stand-in for mcwave in d running the bash `body`."""
    fake = d / "fake-mcwave"
    fake.write_text("#!/bin/bash\n" + body)
    fake.chmod(0o755)
    return str(fake)


def test_a_second_signal_still_waits_for_the_step(tmp_path):
    """Two SIGTERMs to the batch shell while the step writes its checkpoint: the script
    waits for the step's own exit code (3) and requeues, it does not leave it running."""
    d, env = job_dir(tmp_path)
    env.update(MCWAVE_LAUNCH="none", MCWAVE=fake_mcwave(d, "trap 'kill $!; sleep 1; touch ended; exit 3' TERM\n"
                                                           "touch started\nsleep 30 >/dev/null 2>&1 &\nwait\n"))
    proc = subprocess.Popen(["bash", SCRIPT, "scene.toml"], cwd=d, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        assert wait_for(d / "started", timeout=10)
        t0 = time.time()
        os.kill(proc.pid, signal.SIGTERM)
        time.sleep(0.3)
        os.kill(proc.pid, signal.SIGTERM)
        out, err = proc.communicate(timeout=20)
    finally:
        stop_group(proc)
    assert time.time() - t0 >= 0.9 and (d / "ended").exists(), err
    assert proc.returncode == 0 and err.count("forwarding SIGTERM") == 2, err
    assert requeues(d) == ["requeue 4242"]


def test_a_signal_before_the_step_starts_requeues_without_running(tmp_path):
    """SIGTERM while the script is still working out the slot (a slow squeue): no step is
    started, the job is requeued."""
    d, env = job_dir(tmp_path)
    (d / "bin").mkdir()
    squeue = d / "bin" / "squeue"
    squeue.write_text('#!/bin/sh\ntouch asked\nsleep 1\necho "10:00"\n')
    squeue.chmod(0o755)
    env.update(MCWAVE_LAUNCH="none", MCWAVE=fake_mcwave(d, "touch ran\n"), PATH=f"{d / 'bin'}:{env['PATH']}")
    del env["MCWAVE_SLOT_SECONDS"]
    proc = subprocess.Popen(["bash", SCRIPT, "scene.toml"], cwd=d, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        assert wait_for(d / "asked", timeout=10)
        os.kill(proc.pid, signal.SIGTERM)
        out, err = proc.communicate(timeout=20)
    finally:
        stop_group(proc)
    assert proc.returncode == 0 and "before the job step started" in err, err
    assert requeues(d) == ["requeue 4242"] and not (d / "ran").exists()
