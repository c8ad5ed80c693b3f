"""Progress of a run: a live bar on a terminal, a few log lines anywhere else.

On a terminal (stderr is a TTY) the run shows a tqdm bar with cycles done, cycles/s and the
time left. Redirected to a file or a pipe, carriage-return updates would fill the log, so the
run logs one line instead each time another :data:`LOG_EVERY` of the cycles is done (logger
``taichi_gran.progress``, level INFO). Where no logging handler is configured (a script, a
Jupyter notebook: ``Simulation.run(progress=True)`` asked for progress, and Python would drop
INFO records), those lines are printed to stderr instead.
"""
from __future__ import annotations

import logging
import math
import sys
import time
from typing import IO

log = logging.getLogger(__name__)

#: Fraction of the run between two log lines when stderr is not a terminal.
LOG_EVERY = 0.05

_BAR_FORMAT = "{l_bar}{bar}| {n:.0f}/{total:.0f} cycles [{elapsed}<{remaining}, {rate_fmt}]"


def _is_terminal(stream: IO) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False


class Progress:
    """Reports the cycles done of a run of ``total`` cycles.

    Args:
        total: cycles the run will do.
        stream: where a bar would go (default ``sys.stderr``); a bar only if it is a terminal.
        label: what the log lines name (e.g. the run file).
    """

    def __init__(self, total: float, stream: IO | None = None, label: str = "run"):
        self.total = float(total)
        self.done = 0.0
        self.label = label
        self._start = time.perf_counter()
        self._first: tuple[float, float] | None = None  # (time, cycles done) at the first update
        self._next_log = LOG_EVERY
        stream = sys.stderr if stream is None else stream
        self._bar = None
        self._stream = stream
        if _is_terminal(stream):
            from tqdm import tqdm

            self._bar = tqdm(total=self.total, unit="cycle", file=stream, dynamic_ncols=True,
                             bar_format=_BAR_FORMAT)

    @property
    def uses_bar(self) -> bool:
        """bool: whether a live tqdm bar is shown (stderr is a terminal)."""
        return self._bar is not None

    def update(self, cycles: float) -> None:
        """Count ``cycles`` more done."""
        self.done += cycles
        if self._bar is not None:
            self._bar.update(cycles)
            return
        if self.total <= 0:
            return
        now = time.perf_counter()
        fraction = self.done / self.total
        if fraction + 1e-12 >= self._next_log:
            rate = self._rate(now)
            left = (self.total - self.done) / rate if rate > 0 else math.inf
            args = (self.label, 100 * fraction, self.done, self.total, rate, _duration(left))
            text = "%s: %3.0f%%, %.0f/%.0f cycles, %.3g cycles/s, %s left"
            if log.isEnabledFor(logging.INFO) and log.hasHandlers():
                log.info(text, *args)
            else:  # nobody configured logging: progress was asked for, so show it anyway
                print("taichi-gran: " + text % args, file=self._stream, flush=True)
            self._next_log = (math.floor(fraction / LOG_EVERY + 1e-9) + 1) * LOG_EVERY
        if self._first is None:
            self._first = (now, self.done)

    def _rate(self, now: float) -> float:
        """Cycles/s since the first update (the first one includes compiling the kernels), or overall."""
        if self._first is not None and now > self._first[0] and self.done > self._first[1]:
            return (self.done - self._first[1]) / (now - self._first[0])
        elapsed = now - self._start
        return self.done / elapsed if elapsed > 0 else math.inf

    def close(self) -> None:
        """End the bar (a no-op for log lines)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def _duration(seconds: float) -> str:
    """'1:02:03', '2:03' or '?' for an unknown time."""
    if not math.isfinite(seconds):
        return "?"
    s = int(round(seconds))
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"
