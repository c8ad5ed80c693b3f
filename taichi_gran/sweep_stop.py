"""Stopping a sweep's running points cleanly: the worker side of a signal to ``taichi-gran sweep``.

The driver (:func:`taichi_gran.sweep._submit_all`) turns SIGINT, SIGTERM or SIGHUP into a stop
file beside the runs; every running point polls it with :class:`StopPoll` after each chunk
(:meth:`~taichi_gran.simulation.Simulation.run`'s ``stop``), checkpoints and returns
``interrupted``. On the sweep's own local cluster the worker processes receive the signals too
(Ctrl-C and a closed terminal signal the whole process group; a batch system signals every
process of the job): :class:`NoteSignals` makes them only note it, so that no worker dies with a
traceback before its point has checkpointed and returned.
"""
from __future__ import annotations

import signal
import threading
import time
from pathlib import Path

from distributed.diagnostics.plugin import WorkerPlugin

#: the signal this worker process received (NoteSignals), if any
worker_signal: list[int] = []
#: seconds between two looks at the stop file (a stat; on NFS it may take a round trip)
POLL_SECONDS = 0.25


class StopPoll:
    """``stop()`` for :meth:`Simulation.run` in a worker: the signal the sweep was stopped with
    (the number the driver wrote into its stop file), or one this worker process received, else None."""

    def __init__(self, stop_file: str | None):
        self.stop_file = stop_file
        self._next = 0.0

    def __call__(self) -> int | None:
        if worker_signal:
            return worker_signal[0]
        if self.stop_file is None or time.monotonic() < self._next:
            return None
        self._next = time.monotonic() + POLL_SECONDS
        try:
            return int(Path(self.stop_file).read_text().strip() or signal.SIGTERM)
        except FileNotFoundError:
            return None
        except (OSError, ValueError):  # there, but unreadable: stop all the same
            return int(signal.SIGTERM)


class NoteSignals(WorkerPlugin):
    """Worker plugin (the sweep's own local cluster only): SIGINT, SIGTERM and SIGHUP only note
    the signal for :class:`StopPoll`; the driver closes the cluster once every point returned."""

    name = "taichi_gran-note-signals"

    def setup(self, worker=None):
        if threading.current_thread() is not threading.main_thread():
            return  # (handlers can only be set there; the stop file still works)

        def note(signum, frame):
            if not worker_signal:
                worker_signal.append(signum)

        for name in ("SIGINT", "SIGTERM", "SIGHUP"):
            sig = getattr(signal, name, None)
            if sig is not None:
                signal.signal(sig, note)
