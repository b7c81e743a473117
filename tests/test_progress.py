"""Progress lines (mcwave.progress): durations past a day, percentage, elapsed and ETA; the
ETA to a target from how its error falls; a line rewritten in place on a terminal, plain
lines every N seconds elsewhere (a fake clock and a StringIO); and a run under mpirun with
--progress into a file."""
import io
import math

import pytest
from conftest import mcwave, scene_text

from mcwave import progress
from mcwave.ensemble import _Progress
from mcwave.groups import GroupTallies
from mcwave.scene import Ensemble
from mcwave.stopping import schedule


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def plain(every=60.0):
    """A display into a StringIO as into a batch log, on a fake clock."""
    clock, out = Clock(), io.StringIO()
    return progress.Display(False, out, every=every, clock=clock), clock, out


def test_durations_past_a_day_keep_their_days_and_hours():
    assert progress.interval(75 * 3600 + 48 * 60 + 31) == "3d 03:48:31"      # was 03:48:31
    assert progress.interval(75 * 3600) == "3d 03:00:00"
    assert progress.interval(86400) == "1d 00:00:00"
    assert progress.interval(23 * 3600 + 5) == "23:00:05"
    assert progress.interval(65) == "01:05"
    assert progress.interval(math.inf) == progress.interval(math.nan) == progress.interval(None) == "?"


def test_run_line_has_percentage_elapsed_rate_and_an_eta_of_days():
    display, clock, out = plain()
    run = progress.RunProgress("a.toml", display)
    run.start(0, 7600, since=-10.0)           # compilation started 10 s before the computing
    clock.t = 3600.0
    run.update(100)                           # 100 an hour: 7500 left is 75 h
    assert out.getvalue() == "a.toml   1% 100/7600 realisations, ETA 3d 03:00:00, 1:00:10 elapsed, 100/h\n"


def test_a_resumed_run_counts_its_rate_from_what_it_computes():
    display, clock, out = plain()
    run = progress.RunProgress("a.toml", display)
    run.start(5000, 10000)
    clock.t = 10.0
    run.update(6000)
    assert out.getvalue() == "a.toml  60% 6000/10000 realisations, ETA 00:40, 00:10 elapsed, 100/s\n"


def test_target_needs_from_an_error_falling_like_one_over_sqrt_n():
    """err(k) = 1/sqrt(k): every judgement says the same: 400 blocks for an error of 0.05,
    rounded up to the next judged prefix; never more than all blocks; None without an error."""
    points = schedule(1000)[:-1]
    first = next(k for k in points if k >= 400)
    for k in points[:10]:
        assert progress.needed(k, 1 / math.sqrt(k), 0.05, points, 1000) == first == 444
    assert progress.needed(8, 1 / math.sqrt(8), 0.01, points, 1000) == 1000
    assert progress.needed(8, math.nan, 0.05, points, 1000) is None
    assert progress.needed(8, 0.1, 0.05) == 32


def test_eta_to_the_target_once_judged_and_the_full_one_before():
    display, clock, out = plain()
    run = progress.RunProgress("a.toml", display)
    run.start(0, 10000, target=True)
    clock.t = 10.0
    run.update(1000)
    clock.t = 20.0
    run.update(2000, needed=4000)
    clock.t = 30.0
    run.update(3000, needed=20000)
    clock.t = 40.0
    run.close(4000)
    assert out.getvalue().splitlines() == [
        "a.toml  10% 1000/10000 realisations, ETA 01:30 (all; target not judged yet), 00:10 elapsed, 100/s",
        "a.toml  20% 2000/10000 realisations, ETA ~00:20 to the target (estimated; all: 01:20), 00:20 elapsed, 100/s",
        "a.toml  30% 3000/10000 realisations, ETA 01:10 (all; target likely not sooner), 00:30 elapsed, 100/s",
        "a.toml  40% 4000/10000 realisations, 00:40 elapsed, 100/s"]


def test_root_estimates_the_stop_from_the_rules_last_judgement():
    """ensemble._Progress: root's share of the blocks scaled to the run, and the target's
    estimated stop from the rule's history, as realisations of the judged prefix."""
    ens = Ensemble(realisations=1000 * 16 - 8, block=16, batch=16, seed=1, groups=4)
    state = GroupTallies(ens)

    class Rule:
        schedule = schedule(ens.n_blocks)[:-1]
        history = []

    calls = []

    class Task:
        def start(self, done, total, since=None, target=False):
            calls.append(("start", done, total, target))

        def due(self):
            return True

        def update(self, done, needed=None):
            calls.append(("update", done, needed))

    p = _Progress(Task(), state, [0, 2], Rule, since=0.0)     # root: groups 0 and 2, 500 of 1000 blocks
    for b in (0, 2, 4, 6):
        state.add(b, {})
    p.update()
    Rule.history.append((8, 1 / math.sqrt(8), 0.05))
    p.update()
    share = 4 / 500 * ens.realisations
    assert calls == [("start", 0, ens.realisations, True), ("update", int(share), None),
                     ("update", int(share), 444 * 16)]


def test_plain_lines_every_n_seconds_when_not_a_terminal():
    display, clock, out = plain(every=60.0)
    run = progress.RunProgress("a.toml", display)
    run.start(0, 1000)
    shown = 0
    for second in range(1, 200):           # the ensemble asks every pass of root's loop
        clock.t = float(second)
        if run.due():
            shown += 1
            run.update(5 * second)
    run.close(1000)
    text = out.getvalue()
    assert shown == 3 and "\r" not in text and text.endswith("\n")
    lines = text.splitlines()
    assert [line.split(" realisations")[0] for line in lines] == [
        "a.toml  30% 300/1000", "a.toml  60% 600/1000", "a.toml  90% 900/1000", "a.toml 100% 1000/1000"]
    assert "ETA" not in lines[-1]


def test_a_terminal_line_is_rewritten_in_place_at_most_four_times_a_second():
    clock, out = Clock(), io.StringIO()
    run = progress.RunProgress("a.toml", progress.Display(True, out, clock=clock))
    run.start(0, 1000)
    for tick in range(1, 41):              # 4 s in steps of 0.1 s
        clock.t = tick / 10
        if run.due():
            run.update(25 * tick)
    run.close(1000)
    text = out.getvalue()
    assert 4 * 3 <= text.count("\r") <= 4 * 4 + 1       # 0.25 s apart in 4 s, and the last
    assert text.count("\n") == 1 and text.endswith("\n")
    assert "| 1000/1000 realisations, 00:04 elapsed" in text.split("\r")[-1]
    assert "%|" in text


def test_stages_weigh_by_work_and_estimate_the_rest():
    display, clock, out = plain(every=1.0)
    with progress.Stages("check", [("a: x", 1.0), ("a: y", 3.0)], display) as stages:
        task = stages.begin(0)
        task.start(0, 100)
        clock.t = 2.0
        task.update(50)                  # half of a quarter of the work in 2 s: 14 s left
        task.close(100)
        task = stages.begin(1)
        task.start(0, 10)
        clock.t = 6.0
        task.update(5)
    assert out.getvalue().splitlines() == [
        "check a: x (1/2)  12% 00:02 elapsed, ETA ~00:14",
        "check a: y (2/2)  62% 00:06 elapsed, ETA ~00:03",
        "check (2/2)  62% 00:06 elapsed"]
    assert progress.Stages("check", [("x", 1.0)], None).begin(0) is None    # other ranks: nothing


@pytest.mark.mpi
def test_progress_into_a_batch_log_is_plain_lines(tmp_path, monkeypatch):
    """mpirun -n 2 with --progress and stderr a file: newline-terminated lines, no \\r, from
    rank 0 only."""
    monkeypatch.setenv("MCWAVE_PROGRESS_EVERY", "0.05")
    (tmp_path / "a.toml").write_text(scene_text('kind = "threeleg"\np = {dist = "uniform", lo = 0.0, hi = 1.0}',
                                                ensemble="realisations = 40000\nblock = 16\nseed = 1",
                                                output="a.h5"))
    r = mcwave(["run", "--progress", "a.toml"], cwd=tmp_path, np_=2)
    assert r.returncode == 0, r.stderr
    assert "\r" not in r.stderr and r.stderr.endswith("\n")
    lines = r.stderr.splitlines()
    assert len(lines) >= 2 and all(line.startswith("a.toml ") and "% " in line for line in lines), r.stderr
    assert lines[-1].startswith("a.toml 100% 40000/40000 realisations, ") and "ETA" in lines[0]
