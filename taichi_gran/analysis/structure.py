"""The directional structure factor S(q_x = 0, q_y) of Fig. 7 (:class:`StructureFactor`)."""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from ..errors import AnalysisError
from ._compute import Compute, computed_property, read_only


class StructureFactor(Compute):
    """Directional structure factor S(q_x = 0, q_y) (Fig. 7).

        S(0, q_y) = |Σ_j exp(i q_y y_j)|² / N_s,   q_y = 2πk / L_y,  k = 1..k_max,

    summed over the N_s selected particles (a species, or all). The q_y are reciprocal
    vectors of the periodic box, so unwrapped and wrapped positions give the same S.
    Uncorrelated (ideal-gas) positions give S = 1 on average; stripes of period λ
    perpendicular to the driving give a peak at q_y = 2π/λ.

    Args:
        k_max: Largest k (q_y = 2πk/L_y).
        axis: 'y' (default, S(0, q_y)) or 'x' (S(q_x, 0)).
    """

    def __init__(self, k_max: int = 20, axis: str = "y"):
        if int(k_max) < 1:
            raise ValueError(f"k_max must be >= 1, got {k_max}")
        if axis not in ("x", "y"):
            raise ValueError(f"axis must be 'x' or 'y', got {axis!r}")
        self._k = np.arange(1, int(k_max) + 1)
        self._axis = 0 if axis == "x" else 1

    def compute(self, positions: Any, box: Sequence[float], mask: np.ndarray | None = None) -> "StructureFactor":
        """Compute S at each frame.

        Args:
            positions: (N, 2) or (F, N, 2) positions (wrapped or unwrapped).
            box: (L_x, L_y).
            mask: (N,) bool, the particles j included (e.g. ``species == s``).

        Returns:
            self
        """
        pos = np.asarray(positions, dtype=float)
        single = pos.ndim == 2
        if single:
            pos = pos[None]
        if pos.ndim != 3 or pos.shape[2] != 2:
            raise AnalysisError(f"positions must be (N, 2) or (F, N, 2), got {np.shape(positions)}")
        coord = pos[:, :, self._axis]
        if mask is not None:
            mask = np.asarray(mask, dtype=bool)
            if mask.shape != (pos.shape[1],):
                raise AnalysisError(f"mask must have shape ({pos.shape[1]},), got {mask.shape}")
            coord = coord[:, mask]
        ns = coord.shape[1]
        if ns == 0:
            raise AnalysisError("no particles selected for the structure factor")
        length = float(box[self._axis])
        q = 2.0 * np.pi * self._k / length
        S = np.empty((pos.shape[0], q.size))
        step = max(1, 2**22 // max(q.size, 1))
        for f in range(pos.shape[0]):
            # reduce modulo L first: exact for reciprocal vectors, and keeps the phases accurate
            y = np.mod(coord[f], length)
            rho = np.zeros(q.size, dtype=complex)
            for i0 in range(0, ns, step):
                rho += np.exp(1j * np.outer(y[i0 : i0 + step], q)).sum(axis=0)
            S[f] = (rho.real**2 + rho.imag**2) / ns
        self._q, self._n = read_only(q), ns
        self._S = read_only(S[0] if single else S)
        return self

    @property
    def k(self) -> np.ndarray:
        """(K,) integers k = 1..k_max."""
        return read_only(self._k.copy())

    @computed_property
    def q(self) -> np.ndarray:
        """(K,) wave numbers q = 2πk/L."""
        return self._q

    @computed_property
    def S(self) -> np.ndarray:
        """(K,) or (F, K) S(0, q_y)."""
        return self._S

    @computed_property
    def n_particles(self) -> int:
        """N_s."""
        return self._n

    @computed_property
    def peak_q(self) -> np.ndarray | float:
        """q of the maximum of S (per frame)."""
        return self._q[np.argmax(self._S, axis=-1)]

    @computed_property
    def peak_S(self) -> np.ndarray | float:
        """Maximum of S (per frame)."""
        return np.max(self._S, axis=-1)
