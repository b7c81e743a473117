"""Run a validated scene end to end: plan, ensemble over MPI, estimates, result file,
checkpoints and resume."""
import os

from .ensemble import EnsembleResult, RunOptions, collective, run_ensemble
from .errors import McwaveError, RunError
from .outputs import Lock, check_target, remove_dirs, resolve
from .stopping import TargetRule
from .store import check_format, code_fingerprint, open_result, read_groups, write_result

FINISHED = ("complete", "target_reached")   # statuses a resume has nothing to add to


def finalize(plan, result):
    """Sections of estimates from the group tallies of an EnsembleResult (root)."""
    return finalize_groups(plan, result.ordered())


def finalize_groups(plan, groups):
    """Sections of estimates from group tallies (non-empty, in group order)."""
    if not groups:
        return []
    from .stats import merge_all

    total = merge_all(groups)
    return [o.finalize(total[o.name], [g[o.name] for g in groups]) for o in plan.observables]


def _check_header(f, path, scene):
    check_format(f, path)
    try:
        text = f["scene"][()].decode()
    except (KeyError, AttributeError, UnicodeDecodeError):
        raise RunError(f"--resume: {path} has no readable scene text; refusing to touch it") from None
    if text != scene.text:
        raise RunError(f"--resume: {path} was written for a different scene (or seed); "
                       f"refusing to mix them (use --force to start again)")
    if f.attrs.get("code_fingerprint") != code_fingerprint():
        raise RunError(f"--resume: {path} was written by another version of mcwave "
                       f"({f.attrs.get('mcwave_version')}, code {str(f.attrs.get('code_fingerprint', '?'))[:12]}); "
                       f"its blocks would not match this code's (use --force to start again)")


def check_resumable(path, scene):
    """Refuse, reading only its header, a checkpoint that `scene` cannot resume: another
    format, an unknown or newer format version, another scene text or code."""
    with open_result(path) as f:
        _check_header(f, path, scene)


def load_checkpoint(path, scene):
    """Group tallies, earlier timings and status of a checkpoint, refused unless it is a
    result file of this format version written for the same scene text (hence seed) by
    the same code."""
    with open_result(path) as f:
        _check_header(f, path, scene)
        try:
            return read_groups(f, scene.ensemble), dict(f["timing"].attrs), str(f.attrs["status"])
        except (KeyError, ValueError, IndexError, TypeError):
            raise RunError(f"--resume: {path} is incomplete (no group tallies, timing or status); "
                           f"refusing to resume it (use --force to start again)") from None


def claim_outputs(scenes, force=False, resume=False):
    """Root, before a queue runs anything: resolve every output path, refuse two scenes
    that write one file, check every target (regular file, not there unless --force or
    --resume, a resumable checkpoint, a directory that takes files), then lock them all.
    All or nothing: returns one outputs.Lock per scene, or raises with none held."""
    real = [resolve(s.output) for s in scenes]
    keys = [_file_key(r) for r in real]
    for i, k in enumerate(keys):
        if k in keys[:i]:
            j = keys.index(k)
            plain = os.path.abspath(scenes[i].output) == os.path.abspath(scenes[j].output)
            same = "" if plain else f" (both are {real[i]})"
            raise RunError(f"{scenes[i].source}: output.path {scenes[i].output} is also the output of "
                           f"{scenes[j].source}{same}")
    for s, r in zip(scenes, real):
        _check_target(s, r, force, resume)
    locks = []
    try:
        for s, r in zip(scenes, real):
            locks.append(Lock.acquire(s.output, r))
        for s, r in zip(scenes, real):      # again, now that no other job can write them
            _check_target(s, r, force, resume)
    except BaseException:
        for lock in locks:
            lock.release()
            remove_dirs(lock.made)
        raise
    return locks


def _file_key(real):
    """What identifies the file at a resolved path: its directory's (device, inode) and
    its name where the directory exists (bind mounts), else the path."""
    try:
        st = os.stat(os.path.dirname(real))
        return (st.st_dev, st.st_ino, os.path.basename(real))
    except OSError:
        return real


def _check_target(scene, real, force, resume):
    check_target(scene.output, real, overwrite=force, existing_ok=resume)
    if resume and os.path.exists(real):
        check_resumable(real, scene)


def run_options(scene, base):
    """RunOptions for `scene`: the scene's [run] table, overridden by the command line."""
    r = scene.run
    opts = RunOptions(**vars(base)) if base else RunOptions()
    if opts.checkpoint_every is None:
        opts.checkpoint_every = r.checkpoint_every
    limits = [t for t in (opts.max_time, r.max_time) if t is not None]
    opts.max_time = min(limits) if limits else None
    return opts


def _everywhere(comm, fn):
    """fn() on every rank; a McwaveError raised on some ranks only (root's final write,
    after the others have left the block loop) is raised on every rank, so none hangs.
    Anything else is a bug and goes on as it is (the CLI aborts the job)."""
    try:
        value, err = fn(), None
    except McwaveError as e:
        value, err = None, str(e)
    for e in comm.allgather(err):
        if e is not None:
            raise RunError(e) from None
    return value


def run_scene(plan, comm, opts=None, force=False, resume=False, lock=None):
    """Simulate the scene of `plan` (plan.prepare) on every rank of `comm`; root writes the result file (and
    checkpoints) at its resolved output path, holding the output's lock for the whole run
    (`lock`, from claim_outputs, or one taken here and let go at the end). With resume,
    continue from the blocks in an existing file.

    Returns (plan, result, sections) on root and (plan, None, None) elsewhere."""
    scene = plan.scene
    own = []
    try:
        return _run_locked(plan, scene, comm, opts, force, resume, lock, own)
    finally:
        for held in own:
            held.release()


def _run_locked(plan, scene, comm, opts, force, resume, lock, own):
    root = comm.Get_rank() == 0
    opts = run_options(scene, opts)
    if scene.run.target is not None and root:
        opts.stop_rule = TargetRule(plan, scene.run.target)
    target = {}

    def prepare():
        if not root:
            return None, {}, ""
        held = lock
        if held is None:
            real = resolve(scene.output)
            _check_target(scene, real, force, resume)
            held = Lock.acquire(scene.output, real)
            own.append(held)
        target["path"] = path = held.path
        check_target(scene.output, path, overwrite=force, existing_ok=resume)
        if resume and os.path.exists(path):
            return load_checkpoint(path, scene)
        return None, {}, ""

    done, prior, status = collective(comm, prepare)
    finished = comm.bcast(status in FINISHED if root else None, root=0)

    written = {}      # the sections of the last file written; the final one is the result's

    def save(res):
        res.timings["wall_s_all_sessions"] = res.timings["wall_s"] + prior.get("wall_s_all_sessions", 0.0)
        res.timings["sessions"] = int(prior.get("sessions", 0)) + 1
        status = "complete" if res.complete else "partial"
        if opts.stop_rule is not None and opts.stop_rule.reached:
            res.timings["target_reached_after_s"] = res.timings["wall_s_all_sessions"]
            status = "target_reached"
        written["sections"] = finalize(plan, res)
        write_result(target["path"], scene, res, written["sections"], status)

    if finished:       # a resume of a finished run: nothing left to do
        if not root:
            return plan, None, None
        result = EnsembleResult(done, True, f"{status} (already)", comm.Get_size(), dict(prior), done.counts)
        return plan, result, finalize(plan, result)
    result = _everywhere(comm, lambda: run_ensemble(plan, comm, opts, done=done,
                                                    on_checkpoint=save if root else None))
    if not root:
        return plan, None, None
    # run_ensemble saved the final result last (nothing, if stopped before any block)
    return plan, result, written["sections"] if "sections" in written else finalize(plan, result)
