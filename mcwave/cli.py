"""Command line: `mcwave [run] [SCENE ...]`, `mcwave show FILE`, and the tools
`mcwave bench | check | cost | mlmc`, each in a module of its own with `configure(parser)`
and `main(args, comm) -> exit code`.

Only rank 0 prints. Every McwaveError becomes one line on stderr and exit code 2;
anything else is a bug: its traceback is printed and, under MPI, the job is aborted
so that no rank hangs.
"""
import argparse
import os
import sys

from . import progress
from .errors import McwaveError, RunError, one_line

TOOLS = {"bench": "throughput of every kernel against plain numpy, and on 2 ranks",
         "check": "simulation against theory, side by side, with verdicts",
         "cost": "how the error of a scene's estimates falls with computing time",
         "mlmc": "multilevel Monte Carlo over grids (wave equation): c_R to a target at the least cost",
         "plot": "figures (PNG) of result, sweep, check and cost files"}
COMMANDS = ("run", "show") + tuple(TOOLS)
EXIT_STOPPED = 3   # stopped cleanly before the end (signal, --max-time): resume later
EXIT_BROKEN_PIPE = 141   # stdout closed by its reader: what a shell reports for SIGPIPE


def _launcher_root():
    """Whether this process is rank 0 (or runs without an MPI launcher), judged from the
    launcher's variables: for what is printed before MPI starts."""
    rank = next((os.environ[k] for k in ("PMI_RANK", "OMPI_COMM_WORLD_RANK", "PMIX_RANK")
                 if k in os.environ), "0")
    return rank.strip() in ("", "0")


class _Parser(argparse.ArgumentParser):
    """argparse with its errors as one line `mcwave: error: ...` and exit code 2 (no usage
    block), printed by rank 0 only when run under an MPI launcher."""

    def error(self, message):
        if _launcher_root():
            print(f"mcwave: error: {one_line(f'{message} (see {self.prog} --help)')}", file=sys.stderr)
        self.exit(2)


class _Version(argparse.Action):
    """--version: `mcwave X.Y.Z` on stdout (rank 0 only under a launcher), exit code 0."""

    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest, nargs=0, help="print the version of mcwave and exit")

    def __call__(self, parser, namespace, values, option_string=None):
        from . import __version__

        if _launcher_root():
            print(f"mcwave {__version__}")
        parser.exit(0)


def _parser():
    p = _Parser(prog="mcwave", description="Monte Carlo of stress propagation "
                "in granular media (q-model, three-leg lattice, stochastic wave equation).")
    p.add_argument("--version", action=_Version)
    sub = p.add_subparsers(dest="command")
    r = sub.add_parser("run", help="run scenes in turn (default: the built-in default scene)")
    r.add_argument("scenes", nargs="*", metavar="SCENE.toml")
    r.add_argument("--force", action="store_true", help="overwrite existing result files")
    r.add_argument("--resume", action="store_true",
                   help="continue from the checkpoint in each scene's result file (same scene and code)")
    r.add_argument("--target", metavar="OBS.NAME=SE",
                   help="stop when that estimate's standard error is below SE (or below P%% of its value)")
    r.add_argument("--quiet", action="store_true", help="no progress line and no summary")
    progress.add_option(r)
    r.add_argument("--max-time", type=float, metavar="S", help="stop cleanly after S seconds")
    r.add_argument("--checkpoint-every", type=float, metavar="S",
                   help="write the result file every S seconds while running (default: the scene's "
                        "run.checkpoint_every, 60 s)")
    s = sub.add_parser("show", help="print a readable summary of a file mcwave wrote (run, check, coverage, cost)")
    s.add_argument("file")
    for name, text in TOOLS.items():
        sub.add_parser(name, help=text, add_help=False)
    return p


def _tool_parser(name):
    """The module and argument parser of a tool command (imported only when used)."""
    import importlib

    module = importlib.import_module(f"mcwave.{name}")
    p = _Parser(prog=f"mcwave {name}", description=TOOLS[name])
    module.configure(p)
    return module, p


def _normalise(argv):
    """`mcwave` alone runs the default scene; `mcwave a.toml` means `mcwave run a.toml`."""
    if not argv or (argv[0] not in COMMANDS and argv[0] not in ("-h", "--help", "--version")):
        return ["run"] + list(argv)
    return list(argv)


def main(argv=None):
    """Entry point of the `mcwave` console script; returns the exit code.

    Stop signals are noted from the first line on (mcwave.signals); a caller that passes
    `argv` (a script, a test) gets its own handlers back afterwards."""
    from . import signals

    previous = signals.install()
    try:
        return _main(argv)
    finally:
        if argv is not None:
            signals.restore(previous)


def _main(argv):
    from . import signals

    argv = _normalise(sys.argv[1:] if argv is None else argv)
    tool = None
    if argv[0] in TOOLS:
        tool, parser = _tool_parser(argv[0])
        args = parser.parse_args(argv[1:])
    else:
        args = _parser().parse_args(argv)
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    root = comm.Get_rank() == 0
    try:
        if tool is not None:
            return tool.main(args, comm)
        if args.command == "show":
            if root:
                _show(args.file)
            return 0
        return _run(args, comm)
    except signals.Stopped as e:
        if root:
            _say(str(e))
        return EXIT_STOPPED
    except McwaveError as e:
        if root:
            print(f"mcwave: error: {one_line(e)}", file=sys.stderr)
        return 2
    except BrokenPipeError:      # the reader of stdout went away (`mcwave run ... | head`)
        _discard_stdout()
        if comm.Get_size() > 1:  # the other ranks may wait in the next scene: end them too
            comm.Abort(EXIT_BROKEN_PIPE)
        return EXIT_BROKEN_PIPE
    except Exception:
        import traceback

        traceback.print_exc()
        sys.stderr.flush()
        if comm.Get_size() > 1:
            comm.Abort(1)
        return 1


def _say(message):
    """A notice on stderr (not an error): one bounded line, control characters escaped."""
    print(f"mcwave: {one_line(message)}", file=sys.stderr)


def _show(path):
    """Print the summary of a file mcwave wrote (a run's result, a check, coverage or cost
    file). Only a readable regular file is opened (a directory, FIFO or device is refused
    unopened); a reader that closes the pipe early (`mcwave show FILE | head`) ends it
    quietly."""
    import stat

    from .store import FILE_FORMATS, file_format, open_result
    from .summary import describe_file

    try:
        st = os.stat(path)
    except (OSError, ValueError) as e:
        raise RunError(f"{path}: cannot read result file ({getattr(e, 'strerror', None) or e})") from None
    if not stat.S_ISREG(st.st_mode):
        what = "a directory" if stat.S_ISDIR(st.st_mode) else "not a regular file"
        raise RunError(f"{path}: not a result file ({what})")
    if not os.access(path, os.R_OK):
        raise RunError(f"{path}: cannot read result file (permission denied)")
    from .sweep import FORMAT as SWEEP
    from .sweep import describe_index

    if file_format(path) == SWEEP:
        text = describe_index(path)
    else:
        with open_result(path, FILE_FORMATS) as f:
            text = describe_file(f)
    try:
        print(text)
        sys.stdout.flush()
    except BrokenPipeError:
        _discard_stdout()


def _discard_stdout():
    """After the reader of stdout went away: send what is still buffered to /dev/null, so
    that flushing at exit raises nothing."""
    try:
        fd = os.open(os.devnull, os.O_WRONLY)
        os.dup2(fd, sys.stdout.fileno())
        os.close(fd)
    except (OSError, ValueError):
        pass


def parse_target(text):
    """--target OBS.NAME=SE (absolute) or OBS.NAME=P% (relative)."""
    from .errors import shorten
    from .scene import Target

    quantity, sep, bound = text.partition("=")
    name = quantity.partition(".")[2]
    try:
        if not sep or quantity.count(".") != 1 or not quantity.split(".")[0] or not name:
            raise ValueError
        if bound.endswith("%"):
            value = float(bound[:-1]) / 100.0
            target = Target(quantity, relative=value, key="--target")
        else:
            value = float(bound)
            target = Target(quantity, stderr=value, key="--target")
        if not value > 0 or value != value or value == float("inf"):
            raise ValueError
    except ValueError:
        raise RunError(f"--target: expected OBSERVABLE.NAME=STDERR or OBSERVABLE.NAME=PERCENT%, "
                       f"got {shorten(repr(text))}") from None
    return target


def _with_cli_target(scene, target):
    """The scene with its run.target replaced by --target, checked like the scene's own."""
    from .errors import SceneError
    from .scene import Run, check_target

    try:
        check_target(target, scene.observables)
    except SceneError as e:
        raise SceneError(f"{scene.source}: {e}") from None
    return scene.replace(run=Run(scene.run.checkpoint_every, scene.run.max_time, target))


def _run(args, comm):
    from .scene import default_scene_path
    from .sweep import load_job

    _check_times(args)
    paths = args.scenes or [default_scene_path()]
    return run_jobs([load_job(p) for p in paths], args, comm)


def run_jobs(jobs, args, comm):
    """Run a queue of jobs (each a Scene, or a Sweep of point scenes) with the options of
    `mcwave run` (args); returns the exit code. The Python API (mcwave.run) comes in here too."""
    from .ensemble import collective
    from .plan import prepare
    from .sweep import Sweep, write_index

    root = comm.Get_rank() == 0
    _check_times(args)
    target = parse_target(args.target) if args.target else None
    sweeps = [j for j in jobs if isinstance(j, Sweep)]
    queue = [(s, j) if isinstance(j, Sweep) else (j, None) for j in jobs
             for s in (j.points if isinstance(j, Sweep) else (j,))]
    scenes, owners = [s for s, _ in queue], [sw for _, sw in queue]
    if target is not None:
        scenes = [_with_cli_target(s, target) for s in scenes]
    # every scene's physics, target and memory checked on every rank before any work
    plans = collective(comm, lambda: [prepare(s) for s in scenes])
    # every output (and sweep index) resolved, checked and locked (root) before anything runs
    locks, index_locks = collective(comm, lambda: _claim(scenes, sweeps, args) if root else (None, None))

    def after(i):          # root: a sweep's index says how far its points are
        if owners[i] is not None:
            write_index(owners[i], index_locks[next(k for k, sw in enumerate(sweeps) if sw is owners[i])].path)
    try:
        for sw, lock in zip(sweeps, index_locks or ()):
            write_index(sw, lock.path)
        return _run_queue(args, comm, plans, locks, after if root else None)
    finally:
        for lock in (locks or []) + (index_locks or []):
            lock.release()


def _check_times(args):
    for flag, value in (("--max-time", args.max_time), ("--checkpoint-every", args.checkpoint_every)):
        if value is not None and not (value > 0 and value < float("inf")):
            raise RunError(f"{flag}: must be a positive number of seconds, got {value:g}")


def _claim(scenes, sweeps, args):
    """Root: every output and sweep index claimed (runner.claim_outputs, sweep.claim_index),
    all or nothing."""
    from .runner import claim_outputs
    from .sweep import claim_index

    locks = claim_outputs(scenes, args.force, args.resume)
    index_locks = []
    try:
        for sw in sweeps:
            index_locks.append(claim_index(sw, scenes, args.force, args.resume))
    except BaseException:
        from .outputs import remove_dirs

        for lock in locks + index_locks:
            lock.release()
            remove_dirs(lock.made)
        raise
    return locks, index_locks


def balance_note(ensemble, ranks):
    """A line when the groups do not spread evenly over the ranks (each rank computes its
    own groups, so the busiest sets the run's time), else None."""
    import numpy as np

    sizes = ensemble.group_sizes()
    work = np.array([sizes[ensemble.groups_of(r, ranks)].sum() for r in range(ranks)])
    share = work.mean() / work.max()
    if share >= 0.95:
        return None
    idle = int((work == 0).sum())
    return (f"{ensemble.groups} jackknife groups over {ranks} ranks: the busiest rank has "
            f"{work.max()} blocks, the mean {work.mean():.3g}" + (f", {idle} ranks have none" if idle else "")
            + f"; at most {100 * share:.0f}% of the ranks' time is used (set ensemble.groups to a "
            f"multiple of {ranks}, at most the number of blocks)")


def _run_queue(args, comm, plans, locks, after=None):
    """Run the scenes of a queue in turn (their plans), each holding its output's lock (root);
    after(i) once scene i has run (root)."""
    import time

    from . import signals
    from .ensemble import RunOptions, StopReason
    from .runner import run_scene
    from .summary import run_header, section_rows, table

    root = comm.Get_rank() == 0
    display = progress.display_for(root, forced=args.progress, quiet=args.quiet)
    t0 = time.perf_counter()
    scenes = [p.scene for p in plans]
    for i, s in enumerate(scenes):
        # root's clock decides for every rank: a rank that saw the time up while another started
        # the next job would leave that one waiting in the job's first collective for ever
        left = None if args.max_time is None else comm.bcast(args.max_time - (time.perf_counter() - t0), root=0)
        why = signals.caught_anywhere(comm) or ("--max-time used up" if left is not None and left <= 0 else None)
        if why:
            if root:
                why = why if why.startswith("--") else f"stopped by {why}"
                _say(f"{why}; not started: {', '.join(x.source for x in scenes[i:])}")
            return EXIT_STOPPED
        task = progress.RunProgress(os.path.basename(s.source), display) if display else None
        opts = RunOptions(progress=task, max_time=left, checkpoint_every=args.checkpoint_every)
        lock = locks[i] if root else None
        note = balance_note(s.ensemble, comm.Get_size())
        if root and note and not args.quiet:
            _say(f"{s.source}: note: {note}")
        try:
            _, result, sections = run_scene(plans[i], comm, opts, force=args.force, resume=args.resume,
                                            lock=lock)
        finally:
            if lock is not None:
                lock.release()             # the next job on this output may start now
        if after is not None:
            after(i)
        stopped = comm.bcast(root and not result.complete and result.stop is not StopReason.TARGET, root=0)
        if stopped and root and result.stop is StopReason.BEFORE_START:
            rest = "" if i + 1 == len(scenes) else f"; not started: {', '.join(x.source for x in scenes[i + 1:])}"
            _say(f"{s.source}: {result.stop_reason} before it started; "
                 f"nothing written{rest}")
            return EXIT_STOPPED
        if root and not args.quiet:
            print(run_header(s, result))
            print(table(section_rows(sections)))
            print()
        if stopped:
            if root:
                _say(f"{s.source}: {result.stop_reason}; partial result in {s.output}, continue with --resume")
            return EXIT_STOPPED
    return 0
