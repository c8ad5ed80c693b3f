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
"""
from __future__ import annotations

import errno
import fcntl
import os
import socket
import time
from pathlib import Path

from ..errors import RunFileError

__all__ = ["RunLockedError", "WriterLock", "lock_path", "holder"]

#: how long a writer retries before it is refused: a reader that probes the lock
#: (:func:`holder`) holds it for microseconds, and must not make a new run fail
RETRY_SECONDS = 0.5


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
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid={os.getpid()} host={socket.gethostname()} started={started}\n".encode(), 0)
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
