"""The ensemble over MPI: blocks of realisations spread over ranks, merged in block order.

Work proceeds in rounds. In each round every rank (root included) computes one block,
ids taken in increasing order from those not yet done; root gathers the block
tallies, stores them by block id, decides whether to go on, and broadcasts the
decision. An exception on any rank travels with the gather, so every rank stops with
the same error instead of hanging. Because the final estimates merge the block tallies
in block-id order, the result does not depend on the number of ranks.
"""
import math
import sys
import time
import traceback
from dataclasses import dataclass, field

from . import signals
from .errors import McwaveError, RunError
from .stats import merge_all


@dataclass
class RunOptions:
    """How a run is driven (none of this changes the numbers of a complete run)."""

    progress: bool = False          # rank 0 prints progress on stderr
    max_time: float | None = None   # seconds; stop at a block boundary after this
    checkpoint_every: float | None = None  # seconds between checkpoints (root)
    stop_rule: object = None        # callable(blocks dict) -> None | True | prefix length, on root
    label: str = ""


@dataclass
class EnsembleResult:
    """Root's view of a run: block tallies by id and how the run went.

    `resumed` holds the ids of blocks taken from a checkpoint; timings count only the
    blocks computed in this session."""

    blocks: dict
    n_blocks: int
    complete: bool
    stop_reason: str
    n_ranks: int
    timings: dict = field(default_factory=dict)
    resumed: set = field(default_factory=set)

    def ordered(self):
        """Done block tallies in block-id order."""
        return [self.blocks[b] for b in sorted(self.blocks)]

    def merged(self):
        return merge_all(self.ordered())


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
    """Compute the blocks of `plan` not in `done` (dict id -> tally) over `comm`.

    Root returns an EnsembleResult; other ranks return None. `on_checkpoint(result)` is
    called on root every opts.checkpoint_every seconds and at the end."""
    opts = opts or RunOptions()
    rank, size = comm.Get_rank(), comm.Get_size()
    n_blocks = plan.scene.ensemble.n_blocks
    blocks = dict(done or {})
    resumed = set(blocks)
    pending = [b for b in range(n_blocks) if b not in blocks]
    t_start = time.perf_counter()
    compile_s = max(comm.allgather(collective(comm, lambda: _timed(plan.warmup))))
    t_run = time.perf_counter()
    result = EnsembleResult(blocks, n_blocks, False, "", size, resumed=resumed)
    early = signals.caught_anywhere(comm)       # during start-up: stop before any block
    if early:
        result.stop_reason = f"stopped by {early} before any block"
        pending = []
    last_checkpoint = time.perf_counter()
    progress = _Progress(plan, opts, len(blocks)) if rank == 0 and opts.progress else None
    for r0 in range(0, len(pending), size):
        mine = pending[r0 + rank] if r0 + rank < len(pending) else None
        try:
            payload, err = (mine, plan.compute_block(mine) if mine is not None else None), None
        except Exception as e:  # noqa: BLE001 - sent to root, raised everywhere
            payload, err = (mine, None), _describe(e)
        gathered = comm.gather((payload, err, signals.caught()), root=0)
        decision = None
        if rank == 0:
            try:
                decision = _decide(gathered, blocks, opts, t_run, r0 + size >= len(pending))
                if progress:
                    progress.update(len(blocks))
                if decision[0] == "go" and opts.checkpoint_every is not None and on_checkpoint \
                        and time.perf_counter() - last_checkpoint >= opts.checkpoint_every:
                    _finish_timings(result, plan, compile_s, t_start, t_run)
                    on_checkpoint(result)
                    last_checkpoint = time.perf_counter()
            except Exception as e:  # noqa: BLE001 - every rank must hear of it
                decision = ("error", _describe(e).splitlines()[0])
        decision = comm.bcast(decision, root=0)
        if decision[0] == "error":
            if progress:
                progress.close()
            raise RunError(decision[1])
        if decision[0] == "stop":
            result.stop_reason = decision[1]
            break
    if progress:
        progress.close()
    if rank != 0:
        return None
    result.complete = len(blocks) == n_blocks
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


def _decide(gathered, blocks, opts, t_run, last_round):
    """Root: store the round's blocks and decide ('go' | 'stop' | 'error', reason)."""
    for rank, ((bid, tally), err, _) in enumerate(gathered):
        if err:
            where = f"block {bid}" if bid is not None else "idle"
            return ("error", f"rank {rank} ({where}): {err.splitlines()[0]}")
        if bid is not None:
            blocks[bid] = tally
    caught = [s for _, _, s in gathered if s]
    if caught:
        return ("stop", f"stopped by {caught[0]}")
    if last_round:
        return ("go", "")
    if opts.max_time is not None and time.perf_counter() - t_run >= opts.max_time:
        return ("stop", f"max_time {opts.max_time:g} s reached")
    if opts.stop_rule is not None:
        verdict = opts.stop_rule(blocks)
        if verdict is True:
            return ("stop", "target accuracy reached")
        if verdict:
            for b in [b for b in blocks if b >= verdict]:
                del blocks[b]
            return ("stop", f"target accuracy reached after {verdict} blocks")
    return ("go", "")


def _finish_timings(result, plan, compile_s, t_start, t_run):
    count = plan.scene.ensemble.realisations_in
    n_real = count(result.blocks)
    now = time.perf_counter()
    run_s = now - t_run
    updates = plan.site_updates(count(b for b in result.blocks if b not in result.resumed))
    result.timings = {
        "wall_s": now - t_start,
        "compile_s": compile_s,
        "run_s": run_s,
        "realisations": n_real,
        "realisations_resumed": count(result.resumed),
        "site_updates": updates,
        "site_updates_per_s": updates / run_s if run_s > 0 else math.nan,
        "site_updates_per_s_per_rank": updates / run_s / result.n_ranks if run_s > 0 else math.nan,
    }


class _Progress:
    """Realisations done, rate and ETA on stderr (rank 0, terminals only)."""

    def __init__(self, plan, opts, done_blocks):
        self.ens = plan.scene.ensemble
        self.label = opts.label
        self.t0 = time.perf_counter()
        self.start = done_blocks
        self.shown = False
        self.last = 0.0

    def update(self, done_blocks):
        now = time.perf_counter()
        if self.shown and now - self.last < 0.25 and done_blocks * self.ens.block < self.ens.realisations:
            return                       # at most four lines a second
        self.last = now
        done = min(done_blocks * self.ens.block, self.ens.realisations)
        new = (done_blocks - self.start) * self.ens.block
        dt = time.perf_counter() - self.t0
        rate = new / dt if dt > 0 else 0.0
        left = self.ens.realisations - done
        eta = left / rate if rate > 0 else math.inf
        eta_s = time.strftime("%H:%M:%S", time.gmtime(eta)) if math.isfinite(eta) else "--:--:--"
        sys.stderr.write(f"\r{self.label} {done}/{self.ens.realisations} realisations  "
                         f"{rate:,.0f}/s  ETA {eta_s} ")
        sys.stderr.flush()
        self.shown = True

    def close(self):
        if self.shown:
            sys.stderr.write("\n")
            sys.stderr.flush()
