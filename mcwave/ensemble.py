"""The ensemble over MPI: each rank computes the blocks of the jackknife groups it owns.

The scene fixes G groups (block b belongs to group b mod G, mcwave.groups); rank r of P
owns groups r, r + P, ... and computes their blocks in increasing id order, merging each
block into its group's tally as it finishes. A group's tally is thus the same sequential
merge of the same blocks for any P, and the final estimates, which merge the groups in
group order, are bitwise independent of the number of ranks (ranks beyond G idle).

Ranks never wait for root between blocks. Root (which computes its own groups too) is the
coordinator, and the only messages are small control messages and, rarely, states:

    worker -> root   ("state", c, part)  its groups, in reply to checkpoint request c
                     ("piece", k, part)  its groups at the first k blocks (target rules)
                     ("done", part)      its groups once finished or stopped (last message)
                     ("signal", name)    it caught a stop signal
                     ("error", block, message)
                     ("aborted",)        it heard root's abort (its last message)
    root -> worker   ("checkpoint", c)   send your state; ("go", k): k was judged, go on;
                     ("stop",)           stop at the next block boundary; ("end",); ("abort", message)

Every rank looks at its messages after each block (a probe: microseconds). A checkpoint is
root asking for the states, which arrive as the ranks finish their current block, and
root writing them while the others compute on; a stop (signal on any rank, --max-time,
target) is root telling every rank; an error anywhere makes root tell every rank, which
then raises the same RunError. With a target rule, each rank pauses when its groups reach
the next scheduled prefix until root has judged it (mcwave.stopping).
"""
import enum
import math
import sys
import time
import traceback
from dataclasses import dataclass, field

from . import signals
from .errors import McwaveError, RunError
from .groups import GroupTallies

REPORT, CONTROL = 11, 12     # message tags: to root, from root
IDLE_S = 0.0005              # poll interval of a rank with nothing to compute


class StopReason(enum.Enum):
    """Why a run ended before its last block."""

    SIGNAL = "a stop signal"
    MAX_TIME = "--max-time or run.max_time"
    TARGET = "the target accuracy was reached"
    BEFORE_START = "a stop signal before any block (nothing was computed)"


@dataclass
class RunOptions:
    """How a run is driven (none of this changes the numbers of a complete run)."""

    progress: object = None         # root reports how far the run is to it (a task of mcwave.progress)
    max_time: float | None = None   # seconds; stop at a block boundary after this
    checkpoint_every: float | None = None  # seconds between checkpoints (root)
    stop_rule: object = None        # root: .points(state) -> prefix lengths, (k, state) -> bool (stopping)


@dataclass
class EnsembleResult:
    """Root's view of a run: the group tallies and how the run went.

    `resumed` holds the group counts taken from a checkpoint; timings count only the
    blocks computed in this session."""

    state: GroupTallies
    complete: bool
    stop_reason: str                 # the words, as stored in the file
    n_ranks: int
    timings: dict = field(default_factory=dict)
    resumed: object = None
    stop: StopReason | None = None   # None: not stopped early

    def ordered(self):
        """Tallies of the non-empty groups, in group order."""
        return self.state.ordered()

    def merged(self):
        return self.state.merged()


def _describe(exc):
    if isinstance(exc, McwaveError):
        return str(exc)
    return "".join(traceback.format_exception_only(type(exc), exc)).strip() + "\n" + traceback.format_exc()


def collective(comm, fn):
    """Run fn() on every rank; if it fails anywhere, raise RunError on every rank.

    A McwaveError keeps its message (it is the user's problem, the same on every
    rank); anything else is reported with the rank it happened on."""
    try:
        value, err = fn(), None
    except McwaveError as e:
        value, err = None, (True, str(e))
    except Exception as e:  # noqa: BLE001 - reported on every rank
        value, err = None, (False, _describe(e))
    errors = comm.allgather(err)
    for rank, e in enumerate(errors):
        if e:
            user, msg = e
            raise RunError(msg if user else f"rank {rank}: {msg.splitlines()[0]}") from None
    return value


def run_ensemble(plan, comm, opts=None, done=None, on_checkpoint=None):
    """Compute the blocks of `plan` not yet in `done` (a GroupTallies, or None) over `comm`.

    Root returns an EnsembleResult; other ranks return None. `on_checkpoint(result)` is
    called on root every opts.checkpoint_every seconds and at the end."""
    opts = opts or RunOptions()
    rank, size = comm.Get_rank(), comm.Get_size()
    ens = plan.scene.ensemble
    if comm.bcast(done is not None if rank == 0 else None, root=0):    # resumed: each rank its groups
        part = comm.scatter([done.part(ens.groups_of(r, size)) for r in range(size)] if rank == 0 else None, root=0)
        state = done if rank == 0 else GroupTallies.assembled(ens, [part])
    else:
        state = GroupTallies(ens)
    resumed = state.counts.copy()
    t_start = time.perf_counter()
    compile_s = max(comm.allgather(collective(comm, lambda: _timed(plan.warmup))))
    points = comm.bcast(opts.stop_rule.points(state) if rank == 0 and opts.stop_rule else [], root=0)
    early = signals.caught_anywhere(comm)       # during start-up: stop before any block
    t_run = time.perf_counter()
    if rank != 0:
        if not early:
            _Worker(plan, comm, state, points).run()
        return None
    result = EnsembleResult(state, False, "", size, resumed=resumed)
    if early:
        result.stop_reason, result.stop = f"stopped by {early}", StopReason.BEFORE_START
    else:
        coordinator = _Root(plan, comm, opts, state, points, on_checkpoint, result, (compile_s, t_start, t_run))
        result.state = coordinator.run()
    result.complete = result.state.complete
    if result.complete and not result.stop_reason:
        result.stop_reason = "complete"
    _finish_timings(result, plan, compile_s, t_start, t_run)
    if on_checkpoint and not early:      # stopped before any block: nothing to write
        from .plan import inject_fault

        inject_fault("final")
        on_checkpoint(result)
    return result


def _timed(fn):
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def _messages(comm, source, tag):
    """The messages waiting for this rank from `source` with `tag`, in order, as
    (source, message); never blocks."""
    from mpi4py import MPI

    status = MPI.Status()
    while True:
        m = comm.improbe(source=source, tag=tag, status=status)
        if m is None:
            return
        src = status.Get_source()
        yield src, m.recv()


class _Stop(Exception):
    """Root's abort reached a worker."""


class _Worker:
    """A rank other than root: its groups' blocks in id order, messages after each."""

    def __init__(self, plan, comm, state, points):
        self.plan, self.comm, self.state = plan, comm, state
        self.mine = list(state.ensemble.groups_of(comm.Get_rank(), comm.Get_size()))
        self.points = list(points)
        self.sends = []
        self.waiting = None        # a prefix length sent to root and not yet judged
        self.stopping = False
        self.signalled = False

    def send(self, msg):
        self.sends = [r for r in self.sends if not r.Test()]      # keep only those in flight
        self.sends.append(self.comm.isend(msg, dest=0, tag=REPORT))

    def handle(self):
        for _, msg in _messages(self.comm, 0, CONTROL):
            kind = msg[0]
            if kind == "checkpoint":
                self.send(("state", msg[1], self.state.part(self.mine)))
            elif kind == "go":
                self.waiting = None
            elif kind == "stop":
                self.stopping = True
            elif kind == "end":
                return True
            elif kind == "abort":
                self.send(("aborted",))
                raise _Stop(msg[1])
        if not self.signalled and signals.caught():
            self.signalled = True
            self.send(("signal", signals.caught()))
        return False

    def run(self):
        try:
            self._compute()
            self.send(("done", self.state.part(self.mine)))
            while not self.handle():
                time.sleep(IDLE_S)
        except _Stop as e:
            self._complete_sends()
            raise RunError(str(e)) from None
        self._complete_sends()

    def _complete_sends(self):
        from mpi4py import MPI

        MPI.Request.waitall(self.sends)

    def _compute(self):
        blocks = self.state.pending(self.mine)
        b = next(blocks, None)
        while True:
            self.handle()
            if self.stopping:
                return
            if self.waiting is not None:
                time.sleep(IDLE_S)
                continue
            if b is None:
                return                      # "done" stands for every later prefix
            if self.points and b >= self.points[0]:
                self.waiting = self.points.pop(0)
                self.send(("piece", self.waiting, self.state.part(self.mine)))
                continue
            try:
                tally = self.plan.compute_block(b)
            except Exception as e:  # noqa: BLE001 - root tells every rank
                self.send(("error", b, _describe(e)))
                while True:
                    self.handle()
                    time.sleep(IDLE_S)
            self.state.add(b, tally)
            b = next(blocks, None)


class _Root:
    """Rank 0: computes its own groups and coordinates the others (see the module doc)."""

    def __init__(self, plan, comm, opts, state, points, on_checkpoint, result, clocks):
        self.plan, self.comm, self.opts, self.state = plan, comm, opts, state
        self.ens = plan.scene.ensemble
        self.size = comm.Get_size()
        self.workers = list(range(1, self.size))
        self.live = set(self.workers)        # workers that have not sent "done"
        self.finals = {}                     # worker -> its last part
        self.mine = list(self.ens.groups_of(0, self.size))
        self.points = list(points)
        self.pieces = {}                     # k -> {rank: part}
        self.request = None                  # [c, {rank: part}] of the checkpoint in progress
        self.n_request = 0
        self.on_checkpoint, self.result, self.clocks = on_checkpoint, result, clocks
        self.last_checkpoint = time.perf_counter()
        self.stop_reason = None              # (words, StopReason) once stopping
        self.winner = None                   # the state that met the target
        self.progress = _Progress(opts.progress, state, self.mine, opts.stop_rule, clocks[1]) if opts.progress else None

    def run(self):
        try:
            self._loop()
            final = self._finish()
        except Exception as e:  # noqa: BLE001 - every rank must hear of it
            msg = str(e) if isinstance(e, McwaveError) else _describe(e).splitlines()[0]
            self._abort(msg)
        finally:
            if self.progress:
                self.progress.close()
        return final

    def send(self, rank, msg):
        self.comm.send(msg, dest=rank, tag=CONTROL)      # small: never waits for the receiver

    def stop(self, words, why):
        # a met target ends the run whatever asked it to stop first: the judged prefix is
        # the finished result, and a resume would have nothing left to do
        if self.stop_reason is None or why is StopReason.TARGET:
            self.stop_reason = (words, why)

    def _loop(self):
        blocks = self.state.pending(self.mine)
        b = next(blocks, None)
        waiting = False
        t_run = self.clocks[2]
        while True:
            if self.progress:
                self.progress.update()
            self._handle()
            name = signals.caught()
            if name:
                self.stop(f"stopped by {name}", StopReason.SIGNAL)
            if self.opts.max_time is not None and time.perf_counter() - t_run >= self.opts.max_time:
                self.stop(f"max_time {self.opts.max_time:g} s reached", StopReason.MAX_TIME)
            if self.points and not waiting and (b is None or b >= self.points[0]):
                self.pieces.setdefault(self.points[0], {})[0] = self.state.part(self.mine)
                waiting = True
            if waiting and self._judge():
                waiting = False
                continue                    # the next prefix may be due already
            self._checkpoint()
            if self.stop_reason is not None:
                return
            if b is None and not self.live and not waiting:
                return
            if b is None or waiting:
                time.sleep(IDLE_S)
                continue
            try:
                tally = self.plan.compute_block(b)
            except Exception as e:  # noqa: BLE001
                raise RunError(f"rank 0 (block {b}): {_describe(e).splitlines()[0]}") from None
            self.state.add(b, tally)
            b = next(blocks, None)

    def _handle(self):
        for r, msg in _messages(self.comm, _any_source(), REPORT):
            kind = msg[0]
            if kind == "piece":
                self.pieces.setdefault(msg[1], {})[r] = msg[2]
            elif kind == "state":
                if self.request is not None and self.request[0] == msg[1]:
                    self.request[1][r] = msg[2]
            elif kind == "done":
                self.finals[r] = msg[1]
                self.live.discard(r)
            elif kind == "signal":
                self.stop(f"stopped by {msg[1]}", StopReason.SIGNAL)
            elif kind == "error":
                raise RunError(f"rank {r} (block {msg[1]}): {msg[2].splitlines()[0]}")

    def _judge(self):
        """Judge the next scheduled prefix once every rank's piece of it is in; True when
        judged (the ranks go on, or the run stops on it)."""
        k = self.points[0]
        got = self.pieces.get(k, {})
        if any(r not in got and r not in self.finals for r in self.workers):
            return False
        state = GroupTallies.assembled(self.ens, [*self.finals.values(), *got.values()])
        del self.pieces[k]
        self.points.pop(0)
        if self.opts.stop_rule(k, state):
            self.winner = state
            self.stop(f"target accuracy reached after {k} blocks", StopReason.TARGET)
        else:
            for r in self.live:
                self.send(r, ("go", k))
        return True

    def _checkpoint(self):
        """Ask every live worker for its state every checkpoint_every seconds; write once all
        have answered (or finished: their last part stands for them)."""
        if self.opts.checkpoint_every is None or self.on_checkpoint is None or self.stop_reason is not None:
            return
        if self.request is None:
            if time.perf_counter() - self.last_checkpoint >= self.opts.checkpoint_every:
                self.n_request += 1
                self.request = [self.n_request, {0: self.state.part(self.mine)}]
                for r in self.live:
                    self.send(r, ("checkpoint", self.n_request))
            return
        replies = self.request[1]
        if all(r in replies or r in self.finals for r in self.workers):
            self.request = None
            self._write(self.state_now(list(replies.values())))

    def state_now(self, parts):
        return GroupTallies.assembled(self.ens, [*self.finals.values(), *parts])

    def _write(self, state):
        r = self.result
        r.state, r.stop_reason = state, ""
        compile_s, t_start, t_run = self.clocks
        _finish_timings(r, self.plan, compile_s, t_start, t_run)
        self.on_checkpoint(r)
        self.last_checkpoint = time.perf_counter()

    def _finish(self):
        """Stop every worker (if stopping), collect their last parts, say "end"."""
        if self.stop_reason is not None:
            for r in self.live:
                self.send(r, ("stop",))
        while self.live:
            self._handle()
            time.sleep(IDLE_S)
        for r in self.workers:
            self.send(r, ("end",))
        self.result.stop_reason, self.result.stop = self.stop_reason or ("", None)
        return self.winner if self.winner is not None else self.state_now([self.state.part(self.mine)])

    def _abort(self, msg):
        """Tell every worker, wait until each has heard it (so no message is left in
        flight), and raise the error here too."""
        for r in self.workers:
            self.send(r, ("abort", msg))
        left = set(self.workers)
        while left:
            for r, m in _messages(self.comm, _any_source(), REPORT):
                if m[0] == "aborted":
                    left.discard(r)
            time.sleep(IDLE_S)
        raise RunError(msg)


def _any_source():
    from mpi4py import MPI

    return MPI.ANY_SOURCE


def _finish_timings(result, plan, compile_s, t_start, t_run):
    state = result.state
    n_real = state.realisations()
    n_resumed = state.ensemble.realisations_in(result.resumed) if result.resumed is not None else 0
    now = time.perf_counter()
    run_s = now - t_run
    updates = plan.site_updates(n_real - n_resumed)
    result.timings = {
        "wall_s": now - t_start,
        "compile_s": compile_s,
        "run_s": run_s,
        "realisations": n_real,
        "realisations_resumed": n_resumed,
        "site_updates": updates,
        "site_updates_per_s": updates / run_s if run_s > 0 else math.nan,
        "site_updates_per_s_per_rank": updates / run_s / result.n_ranks if run_s > 0 else math.nan,
        "root_peak_rss_bytes": _peak_rss(),
    }


def _peak_rss():
    """This process's peak resident memory so far, in bytes (Linux reports KiB)."""
    import resource

    kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return float(kib * (1 if sys.platform == "darwin" else 1024))


class _Progress:
    """How far the run is, reported to a task of mcwave.progress (root) once its display is
    due (one clock reading per pass of root's loop until then). Root sees its own groups
    only; every rank owns an equal share of the blocks, so root's fraction stands for the
    run's. With a target rule, the realisations at which it will likely stop are estimated
    from its last judgement (progress.needed)."""

    def __init__(self, task, state, mine, rule, since):
        self.task, self.state, self.mine, self.rule = task, state, mine, rule
        self.ens = state.ensemble
        self.total = int(self.ens.group_sizes()[mine].sum()) if len(mine) else 0
        task.start(self.done(), self.ens.realisations, since=since, target=rule is not None)

    def done(self):
        if not self.total:
            return self.ens.realisations
        blocks = int(self.state.counts[self.mine].sum())
        return min(int(blocks * self.ens.realisations / self.total), self.ens.realisations)

    def needed(self):
        from .progress import needed

        history = getattr(self.rule, "history", None)      # a TargetRule's judgements
        if not history:
            return None
        k, err, bound = history[-1]
        n = self.ens.n_blocks
        blocks = needed(k, err, bound, self.rule.schedule, n)
        return None if blocks is None else self.ens.realisations_in(self.ens.prefix_counts(math.ceil(blocks)))

    def update(self):
        if self.task.due():
            self.task.update(self.done(), self.needed())

    def close(self):
        self.task.close(self.done())
