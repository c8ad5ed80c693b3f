"""One writer per run file: an advisory lock of our own beside the run, ``RUN.h5.lock``.

HDF5's own file locking is often switched off (``HDF5_USE_FILE_LOCKING=FALSE`` is the usual
setting on NFS and Lustre, where it fails), and it does not stop a second ``--overwrite`` run
from replacing a file another process writes. So every writer of a run file (a new run, an
``--overwrite`` run, a resume) first takes an exclusive ``flock`` on ``RUN.h5.lock`` and holds
it until it closes the file; the operating system drops it when the process ends, however it
ends (crash, SIGKILL), so a lock file left behind by a dead process blocks nobody: the lock is
the flock, not the file's existence. The holder writes its pid, host and start time into the
file, so that a refused writer (and ``taichi-gran info``) can say who holds it.

``flock`` (not ``lockf``) because its locks belong to the open file, not to the process: a
second writer in the same process is refused too, and reading the lock file never drops it.
On NFS, Linux maps ``flock`` onto byte-range locks that the server sees from every client.

Reading a run while it is written (``docs/run-files.md``, *Reading a run being written*): the
writer opens its HDF5 file without HDF5's own lock (ours keeps other writers out) and brackets
every change of the file, up to its flush, with an exclusive ``flock`` on the run file itself
(:class:`WriteSections`); a reader takes that lock shared from opening the file to closing it
(:func:`read_lock`). So a reader only ever opens a file whose last write is complete, its view
does not change under it, and it uses only the frames the writer had recorded. HDF5's readers
(h5py with its default locking) take the same lock, shared, so they are kept consistent too.
"""
from __future__ import annotations

import contextlib
import errno
import fcntl
import logging
import os
import socket
import time
from pathlib import Path

from ..errors import RunFileError

__all__ = ["RunLockedError", "WriterLock", "WriteSections", "lock_path", "holder", "read_lock", "writes_in_sections"]

log = logging.getLogger(__name__)

#: how long a writer retries before it is refused: a reader that probes the lock
#: (:func:`holder`) holds it for microseconds, and must not make a new run fail
RETRY_SECONDS = 0.5
#: how long a reader waits for a writer's section (a frame or a checkpoint: milliseconds)
READ_WAIT_SECONDS = 60.0
#: how long a writer waits for the readers that have the file open before it writes anyway (with
#: a warning): a reader left open (a notebook) must not stop a campaign
WRITE_WAIT_SECONDS = 60.0
#: what a writer of this protocol adds to its lock file (readers then wait for its sections)
SECTIONS_MARK = "sections=1"


class RunLockedError(RunFileError):
    """Another process writes this run file (it holds the run's lock); nothing was written."""


def lock_path(run_path) -> Path:
    """The lock file of a run file: ``RUN.h5.lock`` beside it."""
    p = Path(run_path)
    return p.with_name(p.name + ".lock")


def _describe(text: str) -> str:
    """'pid 123 on host x (since ...)' from the lock file's ``key=value`` line."""
    fields = dict(item.split("=", 1) for item in text.split() if "=" in item)
    if "pid" not in fields:
        return "another process (it has not written its pid yet)"
    where = f" on host {fields['host']}" if "host" in fields else ""
    since = f" since {fields['started']}" if "started" in fields else ""
    return f"pid {fields['pid']}{where}{since}"


def holder(run_path) -> str | None:
    """Who writes ``run_path`` now ('pid 123 on host x since ...'), or None if no process holds its lock.

    Only probes: takes the lock shared for an instant, never creates the lock file.
    """
    path = lock_path(run_path)
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None  # no lock file (or unreadable): no writer of ours
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError as e:
            if e.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                return None  # a file system without flock: we cannot tell
            return _describe(os.pread(fd, 4096, 0).decode("utf-8", "replace"))
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


class WriterLock:
    """The exclusive writer lock of one run file (see the module docstring).

    Args:
        run_path: the run file (the lock is ``RUN.h5.lock`` beside it).

    :meth:`acquire` raises :class:`RunLockedError` naming the holder when another process (or
    another writer in this one) holds it; :meth:`release` removes the lock file and drops the lock.
    """

    def __init__(self, run_path):
        self.run_path = Path(run_path)
        self.path = lock_path(run_path)
        self._fd = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self) -> "WriterLock":
        deadline = time.monotonic() + RETRY_SECONDS
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as e:
                raise RunFileError(f"{self.run_path}: cannot create its writer lock {self.path}: "
                                   f"{os.strerror(e.errno)} (errno {e.errno})") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as e:
                text = os.pread(fd, 4096, 0).decode("utf-8", "replace")
                os.close(fd)
                if e.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                    raise RunFileError(f"{self.run_path}: cannot lock {self.path} for writing: "
                                       f"{os.strerror(e.errno)} (errno {e.errno})") from None
                if time.monotonic() < deadline:
                    time.sleep(0.02)
                    continue
                raise RunLockedError(f"{self.run_path}: being written by {_describe(text)} (it holds "
                                     f"{self.path.name}); wait for it to finish, or stop that process "
                                     f"first") from None
            # the previous holder may have removed the file between our open and our lock: then we
            # hold a lock on a file nobody else will open, so start again on the file at the path
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if not same:
                os.close(fd)
                continue
            break
        self._fd = fd
        started = time.strftime("%Y-%m-%dT%H:%M:%S")
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"pid={os.getpid()} host={socket.gethostname()} started={started} {SECTIONS_MARK}\n"
                      .encode(), 0)
        except OSError:
            pass  # a full disk: the flock is the lock, the holder's description is best effort (and no fd leaks)
        return self

    def release(self) -> None:
        """Remove the lock file, then drop the lock (in that order: see :meth:`acquire`); never raises."""
        if self._fd is None:
            return
        try:
            os.unlink(self.path)
        except OSError:
            pass
        try:
            os.close(self._fd)
        except OSError:
            pass
        self._fd = None

    def __enter__(self) -> "WriterLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def writes_in_sections(run_path) -> bool:
    """Whether the process that writes ``run_path`` now follows the section protocol (a reader then
    waits for its section to end; a writer of an older version holds HDF5's lock for its life)."""
    try:
        with open(lock_path(run_path), "rb") as f:
            return SECTIONS_MARK in f.read(4096).decode("utf-8", "replace")
    except OSError:
        return False


def _flock(fd: int, op: int, wait: float) -> bool:
    """Take ``op`` (LOCK_SH or LOCK_EX) on ``fd``, retrying for up to ``wait`` seconds; False if
    another process holds it all that time. Raises OSError where the file system has no flock."""
    deadline = time.monotonic() + wait
    delay = 0.001
    while True:
        try:
            fcntl.flock(fd, op | fcntl.LOCK_NB)
            return True
        except OSError as e:
            if e.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise
        if time.monotonic() >= deadline:
            return False
        time.sleep(delay)
        delay = min(2 * delay, 0.05)


def read_lock(run_path) -> int | None:
    """A descriptor of ``run_path`` holding its read lock (shared), or None where it cannot be had.

    Waits for a writer of this protocol to end its section (:data:`READ_WAIT_SECONDS` at most);
    does not wait where another holds the file exclusively for longer (HDF5's lock of a writer of an
    older version, ``analyze`` storing its results): the caller then opens the file as before.
    The lock ends when the descriptor is closed.
    """
    try:
        fd = os.open(run_path, os.O_RDONLY)
    except OSError:
        return None
    try:
        wait = READ_WAIT_SECONDS if holder(run_path) is not None and writes_in_sections(run_path) else 0.0
        if _flock(fd, fcntl.LOCK_SH, wait):
            return fd
    except OSError:
        pass  # no flock on this file system
    os.close(fd)
    return None


class WriteSections:
    """The writer's side of reading while writing: :meth:`section` holds the run file's lock
    exclusively while the writer changes the file and flushes it (see the module docstring).

    Args:
        path: the file the writer writes (its inode is kept: an ``--overwrite`` run's file is
            renamed over the old one while open).
    """

    def __init__(self, path):
        self.path = path
        try:
            self._fd = os.open(path, os.O_RDONLY)
        except OSError:
            self._fd = None  # (the writes themselves then say what is wrong)
        self._warned = False

    @contextlib.contextmanager
    def section(self):
        locked = False
        if self._fd is not None:
            try:
                locked = _flock(self._fd, fcntl.LOCK_EX, WRITE_WAIT_SECONDS)
            except OSError:
                locked = True  # no flock here: nobody can take it either
            else:
                if not locked and not self._warned:
                    self._warned = True
                    log.warning("%s: a reader has kept the file open for %.0f s; writing on (a reader open "
                                "that long may see the file change under it: open it again)", self.path,
                                WRITE_WAIT_SECONDS)
        try:
            yield
        finally:
            if locked and self._fd is not None:
                with contextlib.suppress(OSError):
                    fcntl.flock(self._fd, fcntl.LOCK_UN)

    def close(self) -> None:
        if self._fd is not None:
            with contextlib.suppress(OSError):
                os.close(self._fd)
            self._fd = None
