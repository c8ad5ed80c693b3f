"""What a launch reports: typed slots of the kernels' ``stats`` array, error codes and a message.

The kernels write plain integers into an ``int64`` array (``stats``): the steps done, the list
rebuilds, and the first error with its step and particle. :class:`Slot` names those slots and
:class:`Err` the error codes; :meth:`Status.from_stats` turns the array into a typed record whose
:meth:`Status.describe` says what went wrong, as JAX-MD's ``PartitionError`` does for its codes.
The split structure keeps one such block per thread (``stats[p·N_SLOTS + slot]``), merged by
:meth:`Status.merge_threads`.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np


class Slot(IntEnum):
    """Slots of one stats block."""

    STEPS = 0  #: steps completed in the launch
    REBUILDS = 1  #: neighbour-list rebuilds in the launch
    ERROR = 2  #: an :class:`Err` code (serial, split: the first error wins; see :func:`parallel._fail`)
    ERR_STEP = 3  #: the step of the error
    ERR_PARTICLE = 4  #: the internal index of the particle (the lowest, where several fail at once)
    NEEDED = 5  #: on ``OVERFLOW``: the list capacity the build needed
    REBUILD_PENDING = 6  #: parallel structure: some particle moved > skin/2 this step


class Err(IntEnum):
    """Error codes of :attr:`Slot.ERROR`."""

    NONE = 0
    OVERFLOW = 1  #: the contact-history table is too small (the caller grows it and reruns)
    NONFINITE = 2  #: a velocity became NaN or infinite
    OVERLAP = 3  #: an overlap above ``max_overlap`` × the smaller radius
    SPEED = 4  #: a speed above 0.1 R_min per step


#: int64 slots per stats block (one block per thread in the split structure)
N_SLOTS = 8
# plain ints for the kernels (Taichi reads module globals at compile time)
ST_STEPS, ST_REBUILDS, ST_ERROR, ST_ERR_STEP, ST_ERR_PARTICLE, ST_NEEDED, ST_REBUILD_PENDING = (int(s) for s in Slot)
ERR_NONE, ERR_OVERFLOW, ERR_NONFINITE, ERR_OVERLAP, ERR_SPEED = (int(e) for e in Err)


def fresh_stats(parts: int = 1) -> np.ndarray:
    """np.ndarray: ``parts`` zeroed stats blocks, error step and particle at their "none yet" maximum
    (the parallel structure keeps the minimum over threads)."""
    stats = np.zeros(parts * N_SLOTS, np.int64)
    stats[ST_ERR_STEP::N_SLOTS] = stats[ST_ERR_PARTICLE::N_SLOTS] = np.iinfo(np.int64).max
    return stats


def reset_stats(stats: np.ndarray) -> None:
    """Zero ``stats`` in place as :func:`fresh_stats` makes it."""
    stats[...] = fresh_stats(len(stats) // N_SLOTS)


@dataclass(frozen=True)
class Status:
    """The outcome of one launch.

    Attributes:
        steps: steps completed.
        rebuilds: neighbour-list rebuilds.
        error: the first error (:attr:`Err.NONE` if none).
        error_step, error_particle: where it happened (internal particle index).
        needed: on :attr:`Err.OVERFLOW`, the list capacity the build needed.
    """

    steps: int
    rebuilds: int
    error: Err
    error_step: int
    error_particle: int
    needed: int

    @classmethod
    def from_stats(cls, stats: np.ndarray) -> "Status":
        """Status: the record of one stats block."""
        return cls(int(stats[ST_STEPS]), int(stats[ST_REBUILDS]), Err(int(stats[ST_ERROR])),
                   int(stats[ST_ERR_STEP]), int(stats[ST_ERR_PARTICLE]), int(stats[ST_NEEDED]))

    @classmethod
    def merge_threads(cls, stats: np.ndarray, parts: int) -> "Status":
        """Status: the split structure's per-thread blocks as the serial order would report them.

        Steps and rebuilds are thread 0's (it rebuilds and counts for all). Of several errors, an
        overlap (found in the pair loop) comes before a blow-up (found in the second kick); then
        the thread with the lowest particle range.
        """
        blocks = stats.reshape(parts, N_SLOTS)
        codes = blocks[:, ST_ERROR]
        first = 0
        if np.any(codes != ERR_NONE):
            first = int(np.argmax(codes == ERR_OVERLAP)) if np.any(codes == ERR_OVERLAP) else \
                int(np.argmax(codes != ERR_NONE))
        b = blocks[first]
        return cls(int(blocks[0, ST_STEPS]), int(blocks[0, ST_REBUILDS]), Err(int(b[ST_ERROR])),
                   int(b[ST_ERR_STEP]), int(b[ST_ERR_PARTICLE]), int(b[ST_NEEDED]))

    @property
    def ok(self) -> bool:
        """bool: no error."""
        return self.error == Err.NONE

    @property
    def did_buffer_overflow(self) -> bool:
        """bool: the contact-history table was too small (grow it to :attr:`needed` and rerun)."""
        return self.error == Err.OVERFLOW

    def describe(self, v_max: float, max_overlap: float) -> str:
        """str: what went wrong, for an error message (``v_max``, ``max_overlap``: the limits)."""
        return {Err.NONE: "no error",
                Err.OVERFLOW: f"contact-history table too small (needs {self.needed} entries per particle)",
                Err.NONFINITE: "non-finite velocity (NaN/inf)",
                Err.SPEED: f"speed above {v_max:.4g} (0.1 R_min per step)",
                Err.OVERLAP: f"overlap above {max_overlap:g} x the smaller radius"}[self.error]
