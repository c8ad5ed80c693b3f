"""Intra-cycle motion (Figs. 2, 3): the loops particles trace in one driving period, and the contacts
that last through it.

The stroboscopic frames of a run see only r_i(t_n). To tell the paper's *interacting*
loop-reversible state (particles keep touching and trace closed loops) from a trivial
absorbing state (particles that no longer touch oscillate on straight lines along the drive),
this module samples one or more cycles finely and measures

* the **loop area** of each particle, the signed area A_i = ½ ∮ (x dy − y dx) enclosed by its
  path over one cycle (closed by the chord from its end back to its start): zero for a
  straight back-and-forth line, of order (amplitude)² for a loop;
* the **closure** |r_i(t_{n+1}) − r_i(t_n)|: zero when the loop closes (an absorbing state);
* the **persistent contacts**, the pairs that overlap (|r_ij| < R_i + R_j) at every sampled
  instant of the cycle, against the contacts at the cycle's start.

:func:`sample_cycles` makes the finely sampled file from a run's checkpoint (bit-identical
continuation), :class:`CycleLoops` measures it.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ._compute import Compute, computed_property

__all__ = ["sample_cycles", "CycleLoops", "contact_pairs"]


def sample_cycles(run_path: str | os.PathLike, out: str | os.PathLike, cycles: int = 1,
                  frames_per_cycle: int = 100, overwrite: bool = False) -> Path:
    """Continue a run from its last checkpoint for ``cycles`` periods, ``frames_per_cycle`` frames each.

    The continuation is the run's own dynamics (same scene, state and history), written to a
    new file ``out``; the source file is only read.

    Returns:
        Path: ``out``.
    """
    from ..simulation import Simulation

    sim = Simulation.from_checkpoint(run_path)
    spc = sim.scene.steps_per_cycle
    fpc = int(frames_per_cycle)
    if fpc < 1 or spc % fpc:
        raise ValueError(f"frames_per_cycle = {frames_per_cycle}: must divide the {spc} steps per cycle")
    scene = sim.scene.replace(name=f"{sim.scene['name']}__cycle", output={"frames_per_cycle": fpc, "tracers": [],
                                                                          "file": None})
    fine = Simulation(scene, state=sim.state)
    fine.run(cycles=cycles, out=out, overwrite=overwrite)
    return Path(out)


def contact_pairs(positions: np.ndarray, radius: np.ndarray, box) -> set[tuple[int, int]]:
    """Pairs (i < j) with |r_ij| < R_i + R_j under the minimum image (periodic box).

    The pair search is packing's own (:func:`~taichi_gran.packing.pairs_within` on positions
    wrapped by :func:`~taichi_gran.packing.wrap_positions`, which guards np.mod's round-up to L).
    """
    from ..packing import pairs_within, wrap_positions

    L = np.asarray(box, dtype=np.float64)
    r = np.asarray(radius, dtype=np.float64)
    i, j = pairs_within(wrap_positions(np.asarray(positions, dtype=np.float64), L), r, L, 0.0)
    return {(int(a), int(b)) for a, b in zip(i, j)}


class CycleLoops(Compute):
    """Loop areas, closure and persistent contacts over one driving period.

    Args:
        cycle: which sampled cycle of the file to measure (0 = the first).
    """

    def __init__(self, cycle: int = 0):
        self._cycle = int(cycle)
        self._area = None

    def compute(self, positions: np.ndarray, frames_per_cycle: int, radius: np.ndarray, box) -> "CycleLoops":
        """Measure one cycle.

        Args:
            positions: (F, N, 2) unwrapped positions, ``frames_per_cycle`` frames per period,
                frame 0 at the start of a period.
            frames_per_cycle: frames per period.
            radius: (N,) radii.
            box: (L_x, L_y).
        """
        fpc = int(frames_per_cycle)
        a = self._cycle * fpc
        path = np.asarray(positions[a : a + fpc + 1], dtype=float)
        if path.shape[0] != fpc + 1:
            raise ValueError(f"cycle {self._cycle}: needs frames {a}..{a + fpc}, the file has {len(positions)}")
        rel = path - path[0]  # the area does not depend on the origin; this keeps the sums small
        x, y = rel[..., 0], rel[..., 1]
        # shoelace over the sampled path, closed by the chord from r(t_{n+1}) back to r(t_n) = 0
        self._area = 0.5 * np.sum(x[:-1] * y[1:] - x[1:] * y[:-1], axis=0)
        self._closure = np.hypot(x[-1], y[-1])
        self._extent = np.max(np.hypot(x, y), axis=0)
        sets = [contact_pairs(p, radius, box) for p in path[:-1]]
        self._start = sets[0]
        self._persistent = set.intersection(*sets)
        self._n = path.shape[1]
        return self

    @computed_property
    def area(self) -> np.ndarray:
        """(N,) signed loop areas A_i (d²; > 0 anticlockwise)."""
        return self._area

    @computed_property
    def closure(self) -> np.ndarray:
        """(N,) |r_i(t_{n+1}) − r_i(t_n)|."""
        return self._closure

    @computed_property
    def extent(self) -> np.ndarray:
        """(N,) largest distance from the start reached during the cycle (the loop's size)."""
        return self._extent

    @computed_property
    def contacts_start(self) -> int:
        """Contacts at the cycle's start."""
        return len(self._start)

    @computed_property
    def contacts_persistent(self) -> int:
        """Contacts present at every sampled instant of the cycle."""
        return len(self._persistent)

    @computed_property
    def particles_in_persistent_contact(self) -> float:
        """Fraction of the particles with at least one persistent contact."""
        touched = np.zeros(self._n, bool)
        for i, j in self._persistent:
            touched[i] = touched[j] = True
        return float(touched.mean())
