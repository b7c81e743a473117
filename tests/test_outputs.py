"""Nothing lost, nothing overwritten (issue 12, items 1, 2, 3 and 8): temporary files that
never follow a link, resolved output paths, up-front refusals of targets that cannot be
written, one job per output (the lock), format versions, a full disk."""
import errno
import fcntl
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest
from conftest import BIN, MPIRUN, mcwave, run_in_process, scene_text

from mcwave import outputs, store
from mcwave.errors import RunError
from mcwave.scene import parse_scene

B = scene_text('kind = "threeleg"\np = {dist = "uniform", lo = 0.0, hi = 1.0}',
               ensemble="realisations = 64\nblock = 16\nseed = 5", output="out.h5")


def scene_at(path, text=B):
    return text.replace('path = "out.h5"', f'path = "{path}"')


def one_line(err):
    assert err.count("\n") == 1 and err.startswith("mcwave: error: "), err
    return err


def leftovers(d):
    """Temporary, probe and lock files left in a directory."""
    return sorted(n for n in os.listdir(d) if n.endswith((".tmp", ".lock")) or n.startswith(".mcwave-probe"))


def is_result(path, status="complete"):
    with h5py.File(path, "r") as f:
        return f.attrs["format"] == store.FORMAT and f.attrs["status"] == status


# ------------------------------------------------------------------ 1. safe output


def test_symlink_at_the_old_temporary_name_is_left_alone(tmp_path):
    """Reproduction (a): `ln -s important.txt out.h5.tmp; mcwave run B` overwrote important.txt."""
    (tmp_path / "B.toml").write_text(B)
    (tmp_path / "important.txt").write_text("important\n")
    os.symlink("important.txt", tmp_path / "out.h5.tmp")
    r = mcwave(["run", "--quiet", "B.toml"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "important.txt").read_text() == "important\n"
    assert os.readlink(tmp_path / "out.h5.tmp") == "important.txt"
    assert is_result(tmp_path / "out.h5")
    assert leftovers(tmp_path) == ["out.h5.tmp"]          # the user's link, nothing of ours


def test_temporary_file_is_created_exclusively_without_following_links(tmp_path, monkeypatch):
    """Whatever sits at a temporary name (a link to a precious file, a directory, a file) is
    neither followed, nor reused, nor removed: the writer takes the next free name."""
    target = tmp_path / "out.h5"
    names = iter(["aaaa", "bbbb", "cccc", "dddd"])
    monkeypatch.setattr(outputs, "_token", lambda: next(names))
    pid = os.getpid()
    (tmp_path / "precious").write_text("precious\n")
    os.symlink(tmp_path / "precious", f"{target}.{pid}.aaaa.tmp")
    os.mkdir(f"{target}.{pid}.bbbb.tmp")
    (tmp_path / f"out.h5.{pid}.cccc.tmp").write_text("someone's\n")
    outputs.write_h5(str(target), lambda f: f.create_dataset("x", data=np.arange(3)))
    with h5py.File(target, "r") as f:
        assert list(f["x"][()]) == [0, 1, 2]
    assert (tmp_path / "precious").read_text() == "precious\n"
    assert os.path.islink(f"{target}.{pid}.aaaa.tmp") and os.path.isdir(f"{target}.{pid}.bbbb.tmp")
    assert (tmp_path / f"out.h5.{pid}.cccc.tmp").read_text() == "someone's\n"
    assert not os.path.exists(f"{target}.{pid}.dddd.tmp")  # renamed over the target


def test_directory_at_the_old_temporary_name(tmp_path):
    """Reproduction (b): a directory at out.h5.tmp gave an IsADirectoryError traceback after the run."""
    (tmp_path / "B.toml").write_text(B)
    (tmp_path / "out.h5.tmp").mkdir()
    r = mcwave(["run", "--quiet", "B.toml"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert is_result(tmp_path / "out.h5") and (tmp_path / "out.h5.tmp").is_dir()


def test_symlinked_output_writes_the_file_it_resolves_to(tmp_path):
    """An output path through a link is resolved once, before the run: the result lands in
    the real directory, and the link itself stays a link."""
    (tmp_path / "real").mkdir()
    os.symlink("real", tmp_path / "link")
    (tmp_path / "B.toml").write_text(scene_at("link/x.h5"))
    r = mcwave(["run", "--quiet", "B.toml"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert is_result(tmp_path / "real" / "x.h5") and os.path.islink(tmp_path / "link")
    assert leftovers(tmp_path / "real") == []


def test_output_that_is_a_symlink_is_refused(tmp_path):
    """`out.h5 -> important.txt` planted in a shared directory: neither written through
    (even with --force) nor replaced; a dangling link likewise."""
    (tmp_path / "B.toml").write_text(B)
    (tmp_path / "important.txt").write_text("important\n")
    os.symlink("important.txt", tmp_path / "out.h5")
    for flags in ([], ["--force"], ["--resume"]):
        r = mcwave(["run", "--quiet", *flags, "B.toml"], cwd=tmp_path)
        assert r.returncode == 2 and "output.path: out.h5 is a symbolic link" in one_line(r.stderr)
    assert (tmp_path / "important.txt").read_text() == "important\n"
    os.unlink(tmp_path / "important.txt")
    r = mcwave(["run", "--quiet", "B.toml"], cwd=tmp_path)
    assert r.returncode == 2 and "is a symbolic link" in one_line(r.stderr)
    assert sorted(os.listdir(tmp_path)) == ["B.toml", "out.h5"] and os.path.islink(tmp_path / "out.h5")


@pytest.mark.parametrize("force", [False, True], ids=["plain", "force"])
def test_queue_with_one_file_under_two_names_is_refused_before_anything_runs(tmp_path, force):
    """Reproduction (d): `real/x.h5` and `link/x.h5` are one file; so are `x.h5` and `sub/../x.h5`."""
    (tmp_path / "real").mkdir()
    (tmp_path / "sub").mkdir()
    os.symlink("real", tmp_path / "link")
    (tmp_path / "real" / "x.h5").write_bytes(b"first result")
    (tmp_path / "a.toml").write_text(scene_at("real/x.h5"))
    (tmp_path / "b.toml").write_text(scene_at("link/x.h5"))
    (tmp_path / "c.toml").write_text(scene_at("y.h5"))
    (tmp_path / "d.toml").write_text(scene_at("sub/../y.h5"))
    flags = ["--force"] if force else []
    r = mcwave(["run", "--quiet", *flags, "c.toml", "a.toml", "b.toml"], cwd=tmp_path)
    assert r.returncode == 2
    err = one_line(r.stderr)
    assert "b.toml: output.path link/x.h5 is also the output of a.toml" in err and "real/x.h5" in err
    assert (tmp_path / "real" / "x.h5").read_bytes() == b"first result"
    assert not (tmp_path / "y.h5").exists()               # c.toml, first in the queue, did not run
    r = mcwave(["run", "--quiet", *flags, "c.toml", "d.toml"], cwd=tmp_path)
    assert r.returncode == 2 and "d.toml: output.path sub/../y.h5 is also the output of c.toml" in one_line(r.stderr)
    assert not (tmp_path / "y.h5").exists() and leftovers(tmp_path) == []


@pytest.mark.parametrize("where", ["/proc/mcwave-test/out.h5", "/proc/self/out.h5", "/sys/out.h5",
                                   "/sys/kernel/mcwave-test/out.h5"])
def test_special_filesystems_are_refused_before_anything_runs(tmp_path, where):
    """Reproduction (e): an output under /proc or /sys passed the up-front check and failed
    after the simulation, once earlier scenes of the queue had written theirs."""
    if not os.path.isdir("/" + where.split("/")[1]):
        pytest.skip("no such filesystem here")
    (tmp_path / "a.toml").write_text(scene_at("a.h5"))
    (tmp_path / "b.toml").write_text(scene_at(where))
    r = mcwave(["run", "--quiet", "--force", "a.toml", "b.toml"], cwd=tmp_path)
    assert r.returncode == 2
    assert f"the directory of {where}" in one_line(r.stderr) and "cannot write to" in r.stderr
    assert sorted(os.listdir(tmp_path)) == ["a.toml", "b.toml"]


def test_existing_target_that_is_not_a_regular_file(tmp_path):
    """A device, a FIFO or a socket at the output path is refused up front, even with --force."""
    os.mkfifo(tmp_path / "fifo.h5")
    for path in ("/dev/null", str(tmp_path / "fifo.h5")):
        (tmp_path / "a.toml").write_text(scene_at(path))
        for flags in ([], ["--force"], ["--resume"]):
            r = mcwave(["run", "--quiet", *flags, "a.toml"], cwd=tmp_path, timeout=60)
            assert r.returncode == 2, (path, flags, r.stderr)
            assert f"output.path: {path} exists and is not a regular file" in one_line(r.stderr)
    assert sorted(os.listdir(tmp_path)) == ["a.toml", "fifo.h5"]


def test_probe_leaves_nothing_and_reports_the_reason(tmp_path):
    """The up-front check creates and removes a probe file; where it cannot, the one line
    says why."""
    store.check_writable(str(tmp_path / "new" / "deeper" / "x.h5"))
    assert os.listdir(tmp_path) == []                    # not even the directories
    (tmp_path / "afile").write_text("")
    with pytest.raises(RunError, match=r"cannot write to .*afile \(not a directory\)"):
        store.check_writable(str(tmp_path / "afile" / "x.h5"))
    if os.path.isdir("/proc/self"):
        match = r"cannot write to /proc/\d+ \(No such file or directory\), the directory of /proc/self/x.h5"
        with pytest.raises(RunError, match=match):
            store.check_writable("/proc/self/x.h5", overwrite=True)


# ------------------------------------------------------------------ 2. one job per output


def hold_lock(path, text="mcwave host=otherhost pid=4242\n"):
    """Hold the advisory lock of the output `path` from this process, as a running job would."""
    fd = os.open(str(path) + ".lock", os.O_CREAT | os.O_RDWR, 0o644)
    os.write(fd, text.encode())
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    return fd


@pytest.mark.mpi
def test_live_lock_refuses_a_second_job_at_once(tmp_path):
    """Reproduction (c), made deterministic: while another job holds the output's lock, a
    run is refused before any simulation, with or without --force, naming the path and
    the other job's host and pid; the holder's lock file is untouched. Once it is let go,
    the stale lock file is reused and removed at the end."""
    (tmp_path / "B.toml").write_text(B)
    fd = hold_lock(tmp_path / "out.h5")
    try:
        for flags in ([], ["--force"], ["--resume"]):
            t0 = time.perf_counter()
            r = mcwave(["run", "--quiet", *flags, "B.toml"], cwd=tmp_path, np_=2)
            assert r.returncode == 2, r.stderr
            err = one_line(r.stderr)
            assert "output.path: out.h5 is in use by another mcwave job (host otherhost, pid 4242" in err
            assert "--force does not override it" in err
            assert time.perf_counter() - t0 < 30
            assert not (tmp_path / "out.h5").exists()
        assert (tmp_path / "out.h5.lock").read_text() == "mcwave host=otherhost pid=4242\n"
    finally:
        os.close(fd)                                   # the other job is gone: a stale lock file
    r = mcwave(["run", "--quiet", "B.toml"], cwd=tmp_path, np_=2)
    assert r.returncode == 0, r.stderr
    assert is_result(tmp_path / "out.h5") and leftovers(tmp_path) == []


def test_queue_takes_every_lock_before_anything_runs(tmp_path):
    """The second scene's output is in use: the first scene does not run either, and the
    lock it had taken is let go and removed."""
    (tmp_path / "a.toml").write_text(scene_at("a.h5"))
    (tmp_path / "b.toml").write_text(scene_at("sub/b.h5"))
    (tmp_path / "sub").mkdir()
    fd = hold_lock(tmp_path / "sub" / "b.h5")
    try:
        r = mcwave(["run", "--quiet", "a.toml", "b.toml"], cwd=tmp_path)
    finally:
        os.close(fd)
    assert r.returncode == 2 and "output.path: sub/b.h5 is in use" in one_line(r.stderr)
    assert sorted(os.listdir(tmp_path)) == ["a.toml", "b.toml", "sub"]


def test_a_real_second_job_is_refused_and_the_first_goes_on(tmp_path):
    """Reproduction (c) with two real jobs: the second, started while the first runs, is
    refused at once naming the first's pid; the first is untouched and, stopped by
    SIGTERM, leaves a readable checkpoint and no lock file. (The second job waits until
    the first holds the lock, so this does not race.)"""
    slow = B.replace("realisations = 64", "realisations = 400000").replace("block = 16", "block = 64")
    (tmp_path / "slow.toml").write_text(slow)
    (tmp_path / "B.toml").write_text(B)                    # another scene, same output
    first = subprocess.Popen([os.path.join(BIN, "mcwave"), "run", "--quiet", "slow.toml"], cwd=tmp_path,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        lock = tmp_path / "out.h5.lock"
        t_end = time.time() + 60
        while not (lock.exists() and f"pid={first.pid}" in lock.read_text()):
            assert first.poll() is None and time.time() < t_end, first.stderr.read() if first.poll() else "timeout"
            time.sleep(0.01)
        for args in (["slow.toml"], ["--force", "B.toml"]):
            r = mcwave(["run", "--quiet", *args], cwd=tmp_path)
            assert r.returncode == 2, r.stderr
            assert "out.h5 is in use by another mcwave job (host " in one_line(r.stderr)
            assert f"pid {first.pid};" in r.stderr
        assert first.poll() is None, "the first job was disturbed"
        assert f"pid={first.pid}" in lock.read_text()
        first.send_signal(signal.SIGTERM)
        _, err = first.communicate(timeout=60)
    finally:
        if first.poll() is None:
            first.kill()
            first.communicate()
    assert first.returncode == 3, err
    if (tmp_path / "out.h5").exists():                 # stopped after its first block: a checkpoint
        assert is_result(tmp_path / "out.h5", "partial")
    assert leftovers(tmp_path) == []


def test_different_scenes_one_output_without_force(tmp_path):
    """Reproduction (c), second half: the second scene no longer replaces the first's result."""
    (tmp_path / "a.toml").write_text(B)
    (tmp_path / "b.toml").write_text(B.replace("seed = 5", "seed = 6"))
    assert mcwave(["run", "--quiet", "a.toml"], cwd=tmp_path).returncode == 0
    before = (tmp_path / "out.h5").read_bytes()
    r = mcwave(["run", "--quiet", "b.toml"], cwd=tmp_path)
    assert r.returncode == 2 and "output.path: out.h5 exists" in one_line(r.stderr)
    assert (tmp_path / "out.h5").read_bytes() == before


def test_target_that_appears_while_waiting_for_the_lock(tmp_path, monkeypatch):
    """The checks are made again once the lock is held: a result another job finished
    between the first check and the lock is not overwritten, and nothing is left."""
    from mcwave.runner import claim_outputs

    s = parse_scene(scene_at(str(tmp_path / "x.h5")))
    acquire = outputs.Lock.acquire.__func__

    def late(cls, shown, path):
        (tmp_path / "x.h5").write_bytes(b"the other job's result")
        return acquire(cls, shown, path)
    monkeypatch.setattr(outputs.Lock, "acquire", classmethod(late))
    with pytest.raises(RunError, match="x.h5 exists; pass --force"):
        claim_outputs([s])
    assert (tmp_path / "x.h5").read_bytes() == b"the other job's result"
    assert sorted(os.listdir(tmp_path)) == ["x.h5"]


def test_lock_file_that_is_not_ours_is_never_touched(tmp_path):
    """A link, a hard link, a directory or someone's file at PATH.lock: refused, untouched."""
    target = str(tmp_path / "out.h5")
    (tmp_path / "precious").write_text("precious\n")
    cases = {"symlink": lambda p: os.symlink(tmp_path / "precious", p),
             "hardlink": lambda p: os.link(tmp_path / "precious", p),
             "directory": os.mkdir,
             "text": lambda p: (tmp_path / "out.h5.lock").write_text("my notes\n")}
    for name, make in cases.items():
        make(target + ".lock")
        with pytest.raises(RunError, match="lock") as e:
            outputs.Lock.acquire("out.h5", target).release()
        assert "out.h5" in str(e.value) and "\n" not in str(e.value), name
        assert (tmp_path / "precious").read_text() == "precious\n", name
        assert os.path.lexists(target + ".lock"), name
        (os.rmdir if name == "directory" else os.unlink)(target + ".lock")
    assert sorted(os.listdir(tmp_path)) == ["precious"]


def test_check_and_cost_scenes_take_the_lock(tmp_path):
    """`mcwave check` and `mcwave cost` write their scenes' files through run_scene, which
    takes the lock itself when no queue did."""
    s = parse_scene(scene_at(str(tmp_path / "x.h5")))
    fd = hold_lock(tmp_path / "x.h5")
    try:
        with pytest.raises(RunError, match="in use by another mcwave job"):
            run_in_process(s)
    finally:
        os.close(fd)
    run_in_process(s)
    assert is_result(tmp_path / "x.h5") and leftovers(tmp_path) == []


# ------------------------------------------------------------------ 3. format versions


@pytest.mark.parametrize("attr,value,words", [("format_version", 99, "format_version 99, newer than"),
                                              ("format_version", "x", "format_version 'x', unknown to"),
                                              ("format", "mcwave-cost", "not an mcwave result file")])
def test_resume_refuses_other_formats(tmp_path, attr, value, words):
    """Reproduction (item 3): `--resume` accepted a file of format_version 99 and rewrote it."""
    (tmp_path / "B.toml").write_text(B)
    assert mcwave(["run", "--quiet", "B.toml"], cwd=tmp_path).returncode == 0
    with h5py.File(tmp_path / "out.h5", "r+") as f:
        f.attrs[attr] = value
    before = (tmp_path / "out.h5").read_bytes()
    r = mcwave(["run", "--quiet", "--resume", "B.toml"], cwd=tmp_path)
    assert r.returncode == 2 and "out.h5" in one_line(r.stderr) and words in r.stderr, r.stderr
    r = mcwave(["run", "--quiet", "B.toml"], cwd=tmp_path)
    assert r.returncode == 2 and "exists; pass --force" in one_line(r.stderr)
    assert (tmp_path / "out.h5").read_bytes() == before and leftovers(tmp_path) == []
    r = mcwave(["run", "--quiet", "--force", "B.toml"], cwd=tmp_path)
    assert r.returncode == 0 and is_result(tmp_path / "out.h5")


# ------------------------------------------------------------------ 8. full disk


def test_full_disk_keeps_the_last_checkpoint_and_says_why(tmp_path, monkeypatch):
    """Item 8: the third write fails with ENOSPC half-way: the message is one line naming
    the path and 'No space left on device', the second checkpoint is intact, and no
    temporary (or lock) file is left."""
    from mpi4py import MPI

    from mcwave.ensemble import RunOptions
    from mcwave.plan import prepare
    from mcwave.runner import run_scene

    s = parse_scene(scene_at(str(tmp_path / "out.h5"), B.replace("block = 16", "block = 4")))
    real = store._write
    calls, before = [], {}

    def writer(f, *args):
        calls.append(1)
        if len(calls) == 3:
            before["bytes"] = (tmp_path / "out.h5").read_bytes()
            f.create_dataset("half", data=np.zeros(1000))
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(f, *args)
    monkeypatch.setattr(store, "_write", writer)
    with pytest.raises(RunError) as e:
        run_scene(prepare(s), MPI.COMM_WORLD, RunOptions(checkpoint_every=1e-9), force=True)
    msg = str(e.value)
    assert msg == f"output.path: cannot write {tmp_path / 'out.h5'}: No space left on device"
    assert (tmp_path / "out.h5").read_bytes() == before["bytes"]
    assert is_result(tmp_path / "out.h5", "partial")
    assert leftovers(tmp_path) == []


@pytest.mark.mpi
def test_full_disk_at_the_final_write_under_mpi(tmp_path):
    """The final write fails on root alone, after the other rank has left the block loop:
    every rank hears of it (no hang), one line, exit 2, nothing left behind."""
    (tmp_path / "B.toml").write_text(B)
    code = ("import errno, os, sys\n"
            "import mcwave.store as st\n"
            "def full(f, *a):\n"
            "    f.create_group('half')\n"
            "    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))\n"
            "st._write = full\n"
            "from mcwave import cli\n"
            "sys.exit(cli.main(['run', '--quiet', 'B.toml']))\n")
    r = subprocess.run([MPIRUN, "-n", "2", sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert f"cannot write {tmp_path / 'out.h5'}: No space left on device" in one_line(r.stderr)
    assert sorted(os.listdir(tmp_path)) == ["B.toml"]
