"""Stop requests: SIGTERM, SIGINT, SIGHUP and SIGXCPU at any moment of a process's life.

A batch system's SIGTERM (or a Ctrl-C) can land during start-up, between blocks, while
root writes a checkpoint or the final result. `install()` runs first thing in `mcwave`'s
main, before MPI starts, and the handlers stay until the process exits: they only note
the signal. The ensemble looks at the note at every block boundary (a rank that noted one
tells root, which stops every rank, so a signal to any one process of the job stops all of
it), a write in progress always finishes (it is short, and writes go to a temporary file
renamed over the result), and the tools stop their queues after the scene in hand. Only
the first few milliseconds of the interpreter's own start-up, before any mcwave code
runs, are out of reach (there the default action applies and nothing has been written).
"""
import signal

STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGTERM", "SIGINT", "SIGHUP", "SIGXCPU") if hasattr(signal, n))
_caught = []


def _note(signum, frame):
    if not _caught:
        _caught.append(signal.Signals(signum).name)


def install():
    """Note stop signals instead of dying of them (main thread only; elsewhere a no-op).
    Returns the previous handlers, for `restore`."""
    previous = {}
    for s in STOP_SIGNALS:
        try:
            previous[s] = signal.signal(s, _note)
        except (ValueError, OSError):    # not the main thread, or not allowed
            pass
    return previous


def restore(previous):
    """Put back the handlers `install` replaced and forget any noted signal."""
    for s, h in previous.items():
        signal.signal(s, h)
    _caught.clear()


def caught():
    """The name of the first stop signal this process received, or None."""
    return _caught[0] if _caught else None


def caught_anywhere(comm):
    """The first stop signal received by any rank of `comm` (collective), or None."""
    names = [n for n in comm.allgather(caught()) if n]
    return names[0] if names else None



class Stopped(Exception):
    """A tool (check, cost, coverage) stops its queue on a stop signal; the CLI prints the
    message as one line and exits 3."""


def stop_if_caught(comm, what):
    """Raise Stopped on every rank if any rank of `comm` noted a stop signal (collective);
    `what` says what is left undone."""
    name = caught_anywhere(comm)
    if name:
        raise Stopped(f"stopped by {name}; {what}")
