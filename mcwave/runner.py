"""Run a validated scene end to end: plan, ensemble over MPI, estimates, result file."""
from .ensemble import RunOptions, collective, run_ensemble
from .plan import Plan
from .store import check_writable, write_result


def finalize(plan, result):
    """Sections of estimates from the done blocks of an EnsembleResult (root)."""
    blocks = result.ordered()
    if not blocks:
        return []
    total = result.merged()
    return [o.finalize(total[o.name], [b[o.name] for b in blocks]) for o in plan.observables]


def run_scene(scene, comm, opts=None, force=False):
    """Simulate `scene` on every rank of `comm`; root writes the result file.

    Returns (plan, result, sections) on root and (plan, None, None) elsewhere."""
    opts = opts or RunOptions()
    plan = collective(comm, lambda: Plan(scene))
    root = comm.Get_rank() == 0
    collective(comm, lambda: check_writable(scene.output, overwrite=force) if root else None)

    def save(res):
        status = "complete" if res.complete else "partial"
        write_result(scene.output, scene, res, finalize(plan, res), status)

    result = run_ensemble(plan, comm, opts, on_checkpoint=save if root else None)
    if not root:
        return plan, None, None
    return plan, result, finalize(plan, result)
