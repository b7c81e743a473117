"""Progress on stderr for `mcwave run`, `mcwave check` and `mcwave cost` (rank 0 only).

Where a person watches (summary.stderr_is_terminal: stderr, or under an MPI launcher the
launcher's stderr, is a terminal) progress is one line rewritten in place (`\\r`) at most
REFRESH_S apart; elsewhere (a batch log, with --progress) it is a plain line every
config.progress_every() seconds (MCWAVE_PROGRESS_EVERY, default 60) and one at the end, so
the log reads line by line. The text is laid out by tqdm's formatter (`tqdm.format_meter`,
`format_interval`, `format_sizeof`); nothing here runs per realisation, and an update costs
one clock reading until the next line is due.

A Display is where the lines go. Two kinds of task report into it:

* RunProgress: one run's realisations: percentage, elapsed time (compilation included), the
  rate since the computing started (compilation excluded) and the ETA. With a target
  accuracy the run will likely stop before its last realisation: once the target has been
  judged, the ETA is to the estimated stop (`needed`, from stderr ~ 1/sqrt(n)) and says so;
  before that it is the full ensemble's.
* Stages: a sequence of runs (the scenes of `mcwave check`, the grids of `mcwave cost`),
  weighted by their work (site updates): which stage, the share of the work done, elapsed,
  and an ETA once some work is done (an estimate: the stages' speeds differ).

Every task takes the same calls from the ensemble (ensemble._Progress): start(done, total,
since, target), due(), update(done, needed), close(done).
"""
import math
import os
import shutil
import sys
import time

from tqdm import tqdm

from . import config

REFRESH_S = 0.25            # a terminal line is rewritten at most four times a second
DAY_S = 86400


def interval(seconds):
    """A duration as tqdm writes it (`M:SS`, `H:MM:SS`, hours never wrapping), with whole
    days in front from 24 h on (`3d 03:00:00`); `?` when unknown."""
    if seconds is None or not math.isfinite(seconds):
        return "?"
    days, rest = divmod(int(max(seconds, 0.0)), DAY_S)
    if not days:
        return tqdm.format_interval(rest)
    hours, rest = divmod(rest, 3600)
    return f"{days}d {hours:02d}:{tqdm.format_interval(rest)}"


def rate_text(rate):
    """`1.23k/s`; per hour below one a second; `?/s` when unknown."""
    if not (rate > 0 and math.isfinite(rate)):
        return "?/s"
    if rate >= 1:
        return f"{tqdm.format_sizeof(rate)}/s"
    return f"{tqdm.format_sizeof(rate * 3600)}/h"


def needed(n_judged, err, bound, schedule=(), last=math.inf):
    """How many blocks a target needs, from its error `err` judged on the first `n_judged`
    (stderr ~ 1/sqrt(n): n_judged (err / bound)^2), at most `last` (all blocks). With the
    `schedule` of prefixes the rule judges (increasing, all blocks left out), rounded up to
    the next of them, or to `last` past them. None when the error is not a positive finite
    number."""
    if not (math.isfinite(err) and math.isfinite(bound) and err > 0 and bound > 0 and n_judged > 0):
        return None
    n = n_judged * (err / bound) ** 2
    if schedule:
        n = next((k for k in schedule if k >= n), last)
    return min(n, last)


def meter(desc, fraction, stats, bar, ascii, width=None):
    """`desc  37%|###7      | stats` (the bar only where `bar`) by tqdm's formatter, cut to
    `width` columns (None: whole)."""
    fmt = "{desc} {percentage:3.0f}%|{bar:10}| {stats}" if bar else "{desc} {percentage:3.0f}% {stats}"
    # rate=1: tqdm's own rate and ETA are not shown (and tqdm 4.66.0, given none, calls the
    # deprecated datetime.utcfromtimestamp)
    return tqdm.format_meter(min(max(fraction, 0.0), 1.0), 1.0, 0.0, ncols=width, prefix=desc, ascii=ascii,
                             rate=1.0, bar_format=fmt, stats=stats)


class Display:
    """Where progress lines go: on a terminal, one line rewritten in place at most REFRESH_S
    apart; elsewhere a plain line every `every` seconds (config.progress_every())."""

    def __init__(self, terminal, stream=None, every=None, clock=time.perf_counter):
        self.stream = sys.stderr if stream is None else stream
        self.terminal = terminal
        self.every = REFRESH_S if terminal else (config.progress_every() if every is None else every)
        self.clock = clock
        self.next = -math.inf if terminal else clock() + self.every
        self.width = 0               # of the line on the terminal now (0: none)
        encoding = (getattr(self.stream, "encoding", None) or "").lower().replace("-", "")
        self.ascii = not encoding.startswith("utf")

    def due(self):
        return self.clock() >= self.next

    def line(self, desc, fraction, stats):
        """A progress line; on the terminal cut to its width, so that rewriting it in place
        never wraps (under a launcher, which hands the ranks a pipe, to 80 columns)."""
        return meter(desc, fraction, stats, self.terminal, self.ascii, self.columns() - 1 if self.terminal else None)

    def columns(self):
        try:
            return os.get_terminal_size(self.stream.fileno()).columns
        except (AttributeError, ValueError, OSError):       # not a terminal itself (a pipe, a StringIO)
            return shutil.get_terminal_size().columns

    def show(self, line):
        self.next = self.clock() + self.every
        if self.terminal:
            self.stream.write("\r" + line + " " * max(0, self.width - len(line)))
            self.width = len(line)
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def end(self, line):
        """The last state: on the terminal the line is finished with a newline, in a log it
        is written once more (however recent the last one)."""
        self.show(line)
        if self.terminal:
            self.stream.write("\n")
            self.stream.flush()
            self.width, self.next = 0, -math.inf


class RunProgress:
    """One run's progress in realisations (see the module doc)."""

    def __init__(self, label, display, unit="realisations"):
        self.label, self.display, self.unit = label, display, unit
        self.done = self.total = 0
        self.needed = None
        self.target = False

    def start(self, done, total, since=None, target=False):
        """The run starts computing with `done` of `total` already there (a resume); `since`:
        when the run started (its compilation), on the display's clock."""
        self.t0 = self.display.clock()
        self.since = self.t0 if since is None else since
        self.done0, self.done, self.total, self.target = done, done, total, target

    def due(self):
        return self.display.due()

    def update(self, done, needed=None):
        """`done` realisations; `needed`: the estimated realisations at which the target will
        stop the run (None: not judged yet)."""
        self.done, self.needed = done, needed
        self.display.show(self.line())

    def close(self, done):
        """The run is over (complete or stopped): its last line, without an ETA."""
        self.done = done
        self.display.end(self.line(final=True))

    def line(self, final=False):
        now = self.display.clock()
        dt = now - self.t0
        rate = (self.done - self.done0) / dt if dt > 0 else math.nan
        stats = f"{self.done}/{self.total} {self.unit}"
        if self.done < self.total and not final:
            stats += f", ETA {self._eta(rate)}"
        stats += f", {interval(now - self.since)} elapsed, {rate_text(rate)}"
        return self.display.line(self.label, self.done / self.total if self.total else 1.0, stats)

    def _eta(self, rate):
        """Of the whole ensemble; with a target, to its estimated stop once it was judged."""
        left = lambda n: (n - self.done) / rate if rate > 0 else math.nan
        full = interval(left(self.total))
        if not self.target:
            return full
        if self.needed is None:
            return f"{full} (all; target not judged yet)"
        if self.needed >= self.total:
            return f"{full} (all; target likely not sooner)"
        return f"~{interval(left(max(self.needed, self.done)))} to the target (estimated; all: {full})"


class Stages:
    """A sequence of runs weighted by their work (see the module doc): `begin(i)` shows that
    run i has started and returns the task it reports into. A context manager, whose exit
    writes the last line however the command ends; with no display (other ranks, no
    terminal) it shows nothing and begin(i) returns None."""

    def __init__(self, title, stages, display):
        self.title, self.display = title, display
        self.labels = [label for label, _ in stages]
        work = [max(float(w), 0.0) for _, w in stages]
        total = sum(work) or 1.0
        self.before = [sum(work[:i]) / total for i in range(len(work))]    # share done when stage i starts
        self.share = [w / total for w in work]
        self.t0 = display.clock() if display else 0.0
        self.current, self.fraction = 0, 0.0

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def begin(self, i):
        if self.display is None:
            return None
        self.current, self.fraction = i, self.before[i]
        if self.display.due():
            self.display.show(self.line())
        return _Stage(self, i)

    def report(self, i, within):
        self.current, self.fraction = i, self.before[i] + self.share[i] * min(max(within, 0.0), 1.0)
        if self.display.due():
            self.display.show(self.line())

    def close(self):
        """The last line, without an ETA (once)."""
        if self.display is not None:
            self.display.end(self.line(final=True))
            self.display = None

    def line(self, final=False):
        elapsed = self.display.clock() - self.t0
        stats = f"{interval(elapsed)} elapsed"
        if not final:
            eta = elapsed * (1.0 - self.fraction) / self.fraction if self.fraction > 0 else math.nan
            stats += f", ETA {'~' + interval(eta) if math.isfinite(eta) else '?'}"
        where = f"({self.current + 1}/{len(self.labels)})"
        if not final:
            where = f"{self.labels[self.current]} {where}"
        return self.display.line(f"{self.title} {where}", self.fraction, stats)


class _Stage:
    """The task one run of Stages reports into (the calls of RunProgress)."""

    def __init__(self, stages, i):
        self.stages, self.i, self.total = stages, i, 0

    def start(self, done, total, since=None, target=False):
        self.total = total

    def due(self):
        return self.stages.display.due()

    def update(self, done, needed=None):
        self.stages.report(self.i, done / self.total if self.total else 1.0)

    def close(self, done):
        self.stages.current, self.stages.fraction = self.i, self.stages.before[self.i] + self.stages.share[self.i]


def work(plan):
    """What a run costs, to weigh the stages of a command: its site updates."""
    return plan.site_updates(plan.scene.ensemble.realisations)


def stages_for(root, forced, title, steps):
    """Stages of (label, work) on the display of a command (display_for; where it shows no
    progress, Stages that show nothing)."""
    return Stages(title, steps, display_for(root, forced))


def display_for(root, forced=False, quiet=False):
    """The Display of a command on rank 0: on a terminal (under an MPI launcher too, see
    summary.stderr_is_terminal) or with `forced` (--progress: plain lines); None on other
    ranks, with `quiet`, or where stderr is not a terminal and progress is not forced."""
    from .summary import stderr_is_terminal

    if not root or quiet:
        return None
    terminal = stderr_is_terminal()
    return Display(terminal) if terminal or forced else None


def add_option(parser):
    """--progress, the same for run, check and cost."""
    parser.add_argument("--progress", action="store_true",
                        help="progress on stderr even when it is not a terminal: a plain line every "
                             "MCWAVE_PROGRESS_EVERY seconds (default 60), for batch logs")
