"""The order parameter OP = Δ_s²(1) and the relaxation time τ of Fig. 10, for one run
(:class:`OrderParameter`; over runs at several φ: :class:`~taichi_gran.analysis.scan.OrderParameterScan`)."""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import AnalysisError
from ._compute import Compute, computed_property
from ._frames import component_axes
from .activity import Activity, RelaxationTime
from .msd import resolve_window


class OrderParameter(Compute):
    """Order parameter OP = Δ_s²(1) and relaxation time τ (Δ²(τ, 1) = threshold), Fig. 10.

    OP is the stationary one-cycle MSD: the mean of Δ²(n, 1) over origins n_min..n_max−1 of
    the stationary window (identical to Δ_s²(1) of :class:`StroboscopicMSD` on that window).

    Args:
        transient: n_min, frames skipped (default: first half of the run, see :func:`resolve_window`).
        window: n_max − n_min (default: to the end).
        threshold: Δ² value defining τ (default 10⁻¹).
        component: 'x' (default), 'y' or 'xy'.
    """

    def __init__(self, transient: int | None = None, window: int | None = None, threshold: float = 0.1,
                 component: str = "x"):
        component_axes(component)  # (refuses an unknown one)
        self._transient, self._window_len = transient, window
        self._rt = RelaxationTime(threshold)
        self._component = component

    def compute(self, frames: Any, mask: np.ndarray | None = None, cycles: Any = None,
                window: tuple[int, int] | None = None) -> "OrderParameter":
        """Compute OP and τ from stroboscopic frames.

        Args:
            frames: (F, N, 2) unwrapped positions at t_n = nT, or a computed :class:`Activity`
                (lag 1) whose Δ²(n, 1) is used.
            mask: (N,) bool, particles to include.
            cycles: (F − 1,) the cycle number n of each Δ²(n, 1), in which τ is counted (default
                0..F−2: one frame per cycle; frames k cycles apart give 0, k, 2k, ...).
            window: An already resolved window (n_min, n_max) (see :func:`resolve_window`), used
                instead of the constructor's ``transient`` and ``window``.

        Returns:
            self
        """
        act = frames if isinstance(frames, Activity) else Activity(self._component, 1).compute(frames, mask=mask)
        d = np.asarray(act.delta2)
        if window is None:
            n_min, n_max = resolve_window(d.size + 1, self._transient, self._window_len)
        else:
            n_min, n_max = (int(w) for w in window)
            if not 0 <= n_min < n_max <= d.size:
                raise AnalysisError(f"window [{n_min}, {n_max}] outside frames 0..{d.size}")
        seg = d[n_min:n_max]
        self._op = float(seg.mean())
        self._op_sem = float(seg.std(ddof=1) / math.sqrt(seg.size)) if seg.size > 1 else float("nan")
        self._rt.compute(d, cycles)
        self._delta2 = act.delta2
        self._win = (n_min, n_max)
        return self

    @computed_property
    def op(self) -> float:
        """OP = Δ_s²(1)."""
        return self._op

    @computed_property
    def op_sem(self) -> float:
        """Standard error of OP from the spread of Δ²(n, 1) over origins (ignores correlations)."""
        return self._op_sem

    @computed_property
    def tau(self) -> float:
        """τ in cycles (NaN unless crossed, see :attr:`tau_status`)."""
        return self._rt.tau

    @computed_property
    def tau_status(self) -> str:
        """See :class:`RelaxationTime`."""
        return self._rt.status

    @computed_property
    def crossed(self) -> bool:
        """Whether Δ²(n, 1) reached the threshold."""
        return self._rt.crossed

    @computed_property
    def tau_lower_bound(self) -> float:
        """Where τ was 'not_crossed': the last cycle observed (τ exceeds it); NaN otherwise."""
        return self._rt.lower_bound

    @computed_property
    def delta2(self) -> np.ndarray:
        """(F − 1,) Δ²(n, 1)."""
        return self._delta2

    @computed_property
    def window(self) -> tuple[int, int]:
        """(n_min, n_max)."""
        return self._win
