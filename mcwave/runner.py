"""Run a validated scene end to end: plan, ensemble over MPI, estimates, result file,
checkpoints and resume."""
import os

from .ensemble import EnsembleResult, RunOptions, collective, run_ensemble
from .errors import RunError
from .plan import Plan
from .stopping import TargetRule
from .store import check_writable, code_fingerprint, open_result, read_blocks, write_result


FINISHED = ("complete", "target_reached")   # statuses a resume has nothing to add to


def finalize(plan, result):
    """Sections of estimates from the done blocks of an EnsembleResult (root)."""
    blocks = result.ordered()
    if not blocks:
        return []
    total = result.merged()
    return [o.finalize(total[o.name], [b[o.name] for b in blocks]) for o in plan.observables]


def load_checkpoint(path, scene):
    """Block tallies, earlier timings and status of a checkpoint, refused unless it was
    written for the same scene text (hence seed) by the same code."""
    with open_result(path) as f:
        if f["scene"][()].decode() != scene.text:
            raise RunError(f"--resume: {path} was written for a different scene (or seed); "
                           f"refusing to mix them (use --force to start again)")
        if f.attrs.get("code_fingerprint") != code_fingerprint():
            raise RunError(f"--resume: {path} was written by another version of mcwave "
                           f"({f.attrs.get('mcwave_version')}, code {f.attrs.get('code_fingerprint', '?')[:12]}); "
                           f"its blocks would not match this code's (use --force to start again)")
        return read_blocks(f), dict(f["timing"].attrs), str(f.attrs["status"])


def run_options(scene, base):
    """RunOptions for `scene`: the scene's [run] table, overridden by the command line."""
    r = scene.run
    opts = RunOptions(**vars(base)) if base else RunOptions()
    if opts.checkpoint_every is None:
        opts.checkpoint_every = r.checkpoint_every
    limits = [t for t in (opts.max_time, r.max_time) if t is not None]
    opts.max_time = min(limits) if limits else None
    return opts


def run_scene(scene, comm, opts=None, force=False, resume=False):
    """Simulate `scene` on every rank of `comm`; root writes the result file (and
    checkpoints). With resume, continue from the blocks in an existing file.

    Returns (plan, result, sections) on root and (plan, None, None) elsewhere."""
    plan = collective(comm, lambda: Plan(scene))
    root = comm.Get_rank() == 0
    opts = run_options(scene, opts)
    if scene.run.target is not None and root:
        opts.stop_rule = TargetRule(plan, scene.run.target)

    def prepare():
        if not root:
            return {}, {}, ""
        if resume and os.path.exists(scene.output) and not os.path.isdir(scene.output):
            return load_checkpoint(scene.output, scene)
        check_writable(scene.output, overwrite=force)
        return {}, {}, ""

    done, prior, status = collective(comm, prepare)
    ids, finished = comm.bcast((sorted(done), status in FINISHED) if root else None, root=0)
    if not root:
        done = {b: None for b in ids}

    written = {}      # the sections of the last file written; the final one is the result's

    def save(res):
        res.timings["wall_s_all_sessions"] = res.timings["wall_s"] + prior.get("wall_s_all_sessions", 0.0)
        res.timings["sessions"] = int(prior.get("sessions", 0)) + 1
        status = "complete" if res.complete else "partial"
        if opts.stop_rule is not None and opts.stop_rule.reached:
            res.timings["target_reached_after_s"] = res.timings["wall_s_all_sessions"]
            status = "target_reached"
        written["sections"] = finalize(plan, res)
        write_result(scene.output, scene, res, written["sections"], status)

    if finished:       # a resume of a finished run: nothing left to do
        if not root:
            return plan, None, None
        result = EnsembleResult(done, scene.ensemble.n_blocks, True, f"{status} (already)",
                                comm.Get_size(), dict(prior), set(ids))
        return plan, result, finalize(plan, result)
    result = run_ensemble(plan, comm, opts, done=done, on_checkpoint=save if root else None)
    if not root:
        return plan, None, None
    # run_ensemble saved the final result last (nothing, if stopped before any block)
    return plan, result, written["sections"] if "sections" in written else finalize(plan, result)
