"""Output files that nothing can damage: resolved paths, up-front checks, one job per
output, and writes through a temporary file of our own renamed over the target.

* Every output path is resolved (`os.path.realpath` of its directory: symlinks, `..`) once,
  before a run, and the run writes to the resolved path only; two scenes of a queue that
  resolve to the same file are refused before anything runs.
* `check_target` refuses, up front and without leaving anything on disk, a target that is a
  symlink (neither followed nor replaced), one that exists and is not a regular file, an
  existing file unless it may be overwritten, and a directory where files cannot be created
  (read-only, /proc, /sys, no permission): it creates and removes a probe file there (O_EXCL).
* `Lock` is an advisory `fcntl.flock` on `PATH.lock` next to the resolved output, held by
  root for the whole run of a scene; the file says which host and pid hold it. A second
  job on the same output is refused at once (`--force` never overrides a live lock); a
  lock file nobody holds (its job was killed) is reused. The holder removes it at the end.
* `write_h5` writes an HDF5 file to `PATH.<pid>.<random>.tmp`, created with
  O_CREAT | O_EXCL | O_NOFOLLOW (so it never follows a symlink or reuses a file it did not
  create), fsyncs it and renames it over PATH. On failure it removes only that file of its
  own; the previous PATH is untouched.

Every refusal is a RunError of one line naming the path. Root only: other ranks never
touch files.
"""
import errno
import os
import platform
import re
import secrets
import stat

from .errors import RunError

LOCK_SUFFIX = ".lock"
_LOCK_TEXT = re.compile(r"^mcwave host=(\S*) pid=(\d+)")
_EXCL = os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)


def reason(exc):
    """The OS's reason of an exception, one line: the errno text of the first OSError in
    its chain that has one (h5py wraps the writer's own), else its first line."""
    seen, e = set(), exc
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        if isinstance(e, OSError) and e.errno:
            return os.strerror(e.errno)
        e = e.__cause__ or e.__context__
    text = str(exc).strip().splitlines()
    return (text[0] if text else type(exc).__name__)[:300]


def resolve(path):
    """The absolute path of the file a run writes: its directory with every symlink and
    `..` resolved, and its own name (a symlink there is refused by check_target, never
    followed)."""
    try:
        head, tail = os.path.split(path)
        if tail in ("", ".", ".."):
            return os.path.realpath(path)
        return os.path.join(os.path.realpath(head or "."), tail)
    except (OSError, ValueError) as e:
        raise RunError(f"output.path: {path}: cannot resolve it ({reason(e)})") from None


def _token():
    return secrets.token_hex(4)


def _existing_dir(path):
    """The nearest existing ancestor directory of `path` (resolved)."""
    d = os.path.dirname(path)
    while not os.path.lexists(d):
        d = os.path.dirname(d)
    return d


def probe(directory, shown):
    """Create and remove a file in `directory` (exclusively, never following a link):
    refuses read-only and special filesystems (/proc, /sys) and missing permission."""
    for _ in range(100):
        name = os.path.join(directory, f".mcwave-probe.{os.getpid()}.{_token()}")
        try:
            fd = os.open(name, _EXCL | os.O_WRONLY, 0o600)
        except FileExistsError:
            continue
        except OSError as e:
            raise RunError(f"output.path: cannot write to {directory} ({reason(e)}), the directory of "
                           f"{shown}") from None
        os.close(fd)
        os.unlink(name)
        return
    raise RunError(f"output.path: cannot create a file in {directory}, the directory of {shown}")


def check_target(shown, path, overwrite=False, existing_ok=False):
    """Refuse up front, touching nothing, an output at `path` (resolved; `shown` as the
    user gave it) that cannot be written: an existing non-regular file, an existing file
    unless `overwrite` (or `existing_ok`, for a resume), a parent that is not a
    directory, or a directory where no file can be created (probed)."""
    if os.path.islink(path):
        raise RunError(f"output.path: {shown} is a symbolic link; refusing to write through it or replace it "
                       f"(give the path of the file itself)")
    try:
        st = os.stat(path)
    except FileNotFoundError:
        st = None
    except NotADirectoryError:
        raise RunError(f"output.path: cannot write to {os.path.dirname(path)} (not a directory), "
                       f"the directory of {shown}") from None
    except (OSError, ValueError) as e:
        raise RunError(f"output.path: {shown}: {reason(e)}") from None
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            raise RunError(f"output.path: {shown} is a directory")
        if not stat.S_ISREG(st.st_mode):
            raise RunError(f"output.path: {shown} exists and is not a regular file; refusing to replace it")
        if not (overwrite or existing_ok):
            raise RunError(f"output.path: {shown} exists; pass --force to overwrite it or --resume to continue it")
    d = _existing_dir(path)
    if not os.path.isdir(d):
        raise RunError(f"output.path: cannot write to {d} (not a directory), the directory of {shown}")
    probe(d, shown)


def makedirs(path, shown):
    """Create the directory of `path`; returns the directories created (to remove again)."""
    d, made = os.path.dirname(path), []
    while not os.path.lexists(d):
        made.append(d)
        d = os.path.dirname(d)
    try:
        for m in reversed(made):
            os.mkdir(m)
    except OSError as e:
        remove_dirs(made)
        raise RunError(f"output.path: cannot create the directory of {shown} ({reason(e)})") from None
    return made


def remove_dirs(made):
    for m in made:                      # deepest first; only if still empty
        try:
            os.rmdir(m)
        except OSError:
            pass


# ------------------------------------------------------------------ one job per output


def _holder(fd):
    """'host H, pid P' from a lock file's text, or None."""
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        m = _LOCK_TEXT.match(os.read(fd, 256).decode("utf-8", "replace"))
    except OSError:
        return None
    return f"host {m.group(1)}, pid {m.group(2)}" if m else None


class Lock:
    """The advisory lock on one output (root only): `Lock.acquire(shown, path)`."""

    def __init__(self, fd, lock_path, path, shown, made=()):
        self.fd, self.lock_path, self.path, self.shown, self.made = fd, lock_path, path, shown, list(made)

    @classmethod
    def acquire(cls, shown, path):
        """Lock the output at `path` (resolved), creating its directory if needed, or
        refuse at once: held by another job (named by host and pid), or a lock file that
        is not one of ours (a link, a directory, someone's file)."""
        import fcntl

        made = makedirs(path, shown)
        lock_path = path + LOCK_SUFFIX
        try:
            for _ in range(20):
                fd, created = cls._open(lock_path, shown)
                st, locked = None, False
                try:
                    st = os.fstat(fd)
                    if not stat.S_ISREG(st.st_mode) or st.st_nlink != 1:
                        raise RunError(f"output.path: {shown}: its lock file {lock_path} is not a regular file "
                                       f"of its own (a FIFO, a device, a hard link); refusing to use it")
                    try:
                        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    except OSError as e:
                        if e.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                            raise RunError(f"output.path: {shown}: cannot lock {lock_path} ({reason(e)})") from None
                        who = _holder(fd) or "host and pid not known yet"
                        raise RunError(f"output.path: {shown} is in use by another mcwave job ({who}; lock "
                                       f"file {lock_path}); --force does not override it") from None
                    locked = True
                    try:
                        now = os.stat(lock_path, follow_symlinks=False)
                    except FileNotFoundError:
                        now = None
                    if now is None or (now.st_dev, now.st_ino) != (st.st_dev, st.st_ino):
                        os.close(fd)        # its holder removed it as we opened it: take the new one
                        continue
                    if not created and st.st_size and _holder(fd) is None:
                        raise RunError(f"output.path: {shown}: {lock_path} exists and is not an mcwave lock "
                                       f"file; refusing to touch it")
                    os.ftruncate(fd, 0)
                    os.pwrite(fd, f"mcwave host={platform.node() or '?'} pid={os.getpid()}\n".encode(), 0)
                    return cls(fd, lock_path, path, shown, made)
                except BaseException:
                    if created and locked:      # still holding it; never one another job may hold
                        _unlink_if(lock_path, st)
                    try:
                        os.close(fd)
                    except OSError:
                        pass
                    raise
            raise RunError(f"output.path: {shown}: cannot lock {lock_path} (it keeps changing)")
        except BaseException:
            remove_dirs(made)
            raise

    @staticmethod
    def _open(lock_path, shown):
        try:
            return os.open(lock_path, _EXCL | os.O_RDWR, 0o644), True
        except FileExistsError:
            pass
        except OSError as e:
            raise RunError(f"output.path: {shown}: cannot create its lock file {lock_path} ({reason(e)})") from None
        flags = os.O_RDWR | os.O_NONBLOCK | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
        try:
            return os.open(lock_path, flags), False
        except FileNotFoundError:
            return Lock._open(lock_path, shown)    # removed meanwhile: create it
        except OSError as e:
            what = "is a symbolic link" if e.errno == errno.ELOOP else f"cannot be opened ({reason(e)})"
            raise RunError(f"output.path: {shown}: its lock file {lock_path} {what}; refusing to use it") from None

    def release(self):
        """Remove the lock file (still holding it) and let go. Idempotent."""
        if self.fd is None:
            return
        try:
            _unlink_if(self.lock_path, os.fstat(self.fd))
        finally:
            os.close(self.fd)
            self.fd = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()


def _unlink_if(path, st):
    """Remove `path` only if it is still the file `st` describes (ours)."""
    try:
        now = os.stat(path, follow_symlinks=False)
        if (now.st_dev, now.st_ino) == (st.st_dev, st.st_ino):
            os.unlink(path)
    except OSError:
        pass


# ------------------------------------------------------------------ writing


def create_temp(path, shown=None):
    """A new file next to `path`, PATH.<pid>.<random>.tmp, created exclusively without
    following links: (fd, name, stat)."""
    for _ in range(100):
        name = f"{path}.{os.getpid()}.{_token()}.tmp"
        try:
            fd = os.open(name, _EXCL | os.O_RDWR, 0o644)
        except FileExistsError:
            continue
        except OSError as e:
            raise RunError(f"output.path: cannot write {shown or path}: {reason(e)}") from None
        return fd, name, os.fstat(fd)
    raise RunError(f"output.path: cannot write {shown or path}: no free temporary name")


def write_h5(path, fill, key="output.path"):
    """Write an HDF5 file at `path` (resolved): fill(h5py.File) into a temporary file of
    our own next to it, fsync, rename over `path`. Raises RunError naming `path` and the
    OS's reason; on any failure the temporary file is removed and `path` is as before."""
    import h5py

    path = os.path.abspath(path)
    d = os.path.dirname(path)
    if not os.path.isdir(d):
        os.makedirs(d, exist_ok=True)
    fd, tmp, st = create_temp(path)
    try:
        with os.fdopen(fd, "w+b") as fo:
            with h5py.File(fo, "w") as f:
                fill(f)
            fo.flush()
            os.fsync(fo.fileno())
        os.replace(tmp, path)
    except BaseException as e:
        _unlink_if(tmp, st)
        if isinstance(e, OSError):
            raise RunError(f"{key}: cannot write {path}: {reason(e)}") from None
        raise
    _sync_dir(d)


def _sync_dir(d):
    try:
        fd = os.open(d, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
