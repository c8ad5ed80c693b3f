"""Run control: stopping cleanly on a signal, and when to write a checkpoint.

:class:`StopSignals` turns SIGINT, SIGTERM and SIGHUP into a request the time loop reads after
each chunk (a kernel launch cannot be cut short); :class:`CheckpointSchedule` decides when the
loop writes the complete state; :class:`RunInterrupted` is what a run stopped by a signal raises.
"""
from __future__ import annotations

import signal
import threading
import time
from typing import Callable


class RunInterrupted(KeyboardInterrupt):
    """A run stopped on SIGINT, SIGTERM or SIGHUP after writing a checkpoint (status ``interrupted``).

    Attributes:
        signum: the signal; ``exit_code`` = 128 + signum, the shell's convention.
        step: the step the run stopped at (and, where checkpoints are on, its checkpoint's step).
    """

    def __init__(self, signum: int, step: int, path=None, checkpointed: bool = True):
        self.signum, self.step, self.path = signum, step, path
        self.exit_code = 128 + signum
        name = signal.Signals(signum).name
        if path is None:
            what = "no run file"
        elif checkpointed:
            what = f"checkpoint written; continue with: taichi-gran resume {path}"
        else:
            what = "no checkpoint (output.checkpoint is false)"
        super().__init__(f"{name} at step {step}: {what}")


class StopSignals:
    """While a run goes on, SIGINT, SIGTERM and SIGHUP only note that the run should stop.

    The run looks at :attr:`signum` after every chunk (a kernel launch cannot be cut short
    anyway) and stops cleanly with a checkpoint; a second SIGINT while it finishes the chunk
    stops at once (status ``failed: KeyboardInterrupt``, the previous checkpoint intact), other
    repeats are ignored. Handlers can only be set in the main thread; elsewhere (a Dask worker
    thread) the signals keep their usual effect.
    """

    NAMES = ("SIGINT", "SIGTERM", "SIGHUP")

    def __init__(self, poll: Callable[[], int | None] | None = None):
        #: another source of stop requests (a sweep's stop file, read in a worker thread)
        self._poll = poll
        self.signum = None

    def poll(self) -> int | None:
        """The signal the run should stop on, if any: one that arrived, or one ``poll`` reports."""
        if self.signum is None and self._poll is not None:
            self.signum = self._poll()
        return self.signum

    def __enter__(self):
        self.signum = None
        self._previous = {}
        if threading.current_thread() is threading.main_thread():
            for name in self.NAMES:
                sig = getattr(signal, name, None)
                if sig is not None:
                    self._previous[sig] = signal.signal(sig, self._note)
        return self

    def _note(self, signum, frame):
        if self.signum is None:  # the first signal decides
            self.signum = signum
        elif signum == signal.SIGINT:  # a second Ctrl-C: stop now (the last checkpoint stays intact)
            raise KeyboardInterrupt

    def __exit__(self, *exc):
        for sig, previous in self._previous.items():
            # (None: the handler was not set from Python; the default is the closest there is)
            signal.signal(sig, previous if previous is not None else signal.SIG_DFL)
        return False


class CheckpointSchedule:
    """When the run loop writes a checkpoint: after frame 0, then every ``checkpoint_every`` frames
    or ``checkpoint_seconds`` of wall time, whichever comes first (``output.checkpoint: false``: never)."""

    def __init__(self, writer, output: dict):
        self.writer = writer
        self.enabled = writer is not None and bool(output["checkpoint"])
        self.every = output["checkpoint_every"]
        self.seconds = output["checkpoint_seconds"]
        self.frames = 0  # frames written since the last checkpoint
        self.last = time.monotonic()

    def due(self) -> bool:
        return self.enabled and (self.frames >= self.every or time.monotonic() - self.last >= self.seconds)

    def write(self, state) -> None:
        if self.enabled:
            self.writer.write_checkpoint(state)
            self.frames, self.last = 0, time.monotonic()


class SweepInterrupted(RunInterrupted):
    """A sweep stopped on SIGINT, SIGTERM or SIGHUP: its running points checkpointed and are marked
    ``interrupted`` in ``sweep.json``; a rerun of the same sweep continues them.

    Attributes:
        signum, exit_code: as :class:`RunInterrupted` (128 + signum).
    """

    def __init__(self, signum: int, message: str):
        self.signum, self.step, self.path = signum, None, None
        self.exit_code = 128 + signum
        KeyboardInterrupt.__init__(self, f"{signal.Signals(signum).name}: {message}")
