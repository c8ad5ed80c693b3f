"""OP(φ) and τ(φ) over runs at several φ (Fig. 10): :class:`OrderParameterScan`.

A module of its own: the scan reads the stored ``/analysis`` results or computes them with the
pipeline, and the pipeline builds on :class:`~taichi_gran.analysis.order.OrderParameter`, so a scan
in ``order.py`` made the two modules import each other.
"""
from __future__ import annotations

import math
import os
from typing import Sequence

import numpy as np

from ..errors import AnalysisError
from ._compute import Compute, computed_property, read_only
from .msd import resolve_window
from .pipeline import compute_analysis, load_analysis

__all__ = ["OrderParameterScan"]


class OrderParameterScan(Compute):
    """OP(φ) and τ(φ) over a set of runs (Fig. 10), φ = Σ πR²/(L_x L_y) read from each file.

    Uses the values stored in a file's ``/analysis`` group when they were computed with the
    same threshold and component (and the same window, if ``transient``/``window`` are given);
    otherwise computes them from the frames (without writing).

    Args:
        transient: See :class:`OrderParameter`.
        window: See :class:`OrderParameter`.
        threshold: Δ² value defining τ.
        component: 'x', 'y' or 'xy'.
        use_stored: Use matching ``/analysis`` results.
    """

    def __init__(self, transient: int | None = None, window: int | None = None, threshold: float = 0.1,
                 component: str = "x", use_stored: bool = True):
        self._transient, self._window_len = transient, window
        self._thr, self._component, self._use_stored = float(threshold), component, use_stored

    def _stored(self, path: str) -> dict | None:
        """The file's stored results, if they were computed as this scan asks; else None."""
        if not self._use_stored:
            return None
        try:
            a = load_analysis(path)["attrs"]
        except AnalysisError:
            return None
        if not (math.isclose(float(a.get("threshold", -1)), self._thr) and a.get("component") == self._component
                and int(a.get("cycles_per_frame", 0)) == 1):
            return None
        if self._transient is not None or self._window_len is not None:
            try:
                want = resolve_window(int(a["n_frames_used"]), self._transient, self._window_len)
            except (AnalysisError, KeyError):
                return None
            if want != (int(a["n_min"]), int(a["n_max"])):
                return None
        return a

    def compute(self, paths: Sequence[str | os.PathLike]) -> "OrderParameterScan":
        """Read/compute OP and τ for each run; results sorted by φ.

        Args:
            paths: Run files.

        Returns:
            self
        """
        rows = []
        for p in paths:
            p = os.fspath(p)
            a = self._stored(p)
            if a is None:
                res = compute_analysis(p, transient=self._transient, window=self._window_len,
                                       threshold=self._thr, component=self._component, k_max=1,
                                       sq_frames=[])
                a = res["attrs"]
            rows.append((float(a["phi"]), float(a["op"]), float(a["tau"]), str(a["tau_status"]),
                         float(a.get("tau_lower_bound", np.nan)), p))
        rows.sort(key=lambda r: r[0])
        self._phi = read_only(np.array([r[0] for r in rows]))
        self._op = read_only(np.array([r[1] for r in rows]))
        self._tau = read_only(np.array([r[2] for r in rows]))
        self._status = tuple(r[3] for r in rows)
        self._lower = read_only(np.array([r[4] for r in rows]))
        self._paths = tuple(r[5] for r in rows)
        return self

    @computed_property
    def phi(self) -> np.ndarray:
        """(R,) packing fractions φ, increasing."""
        return self._phi

    @computed_property
    def op(self) -> np.ndarray:
        """(R,) OP = Δ_s²(1)."""
        return self._op

    @computed_property
    def tau(self) -> np.ndarray:
        """(R,) τ (NaN where not crossed)."""
        return self._tau

    @computed_property
    def tau_status(self) -> tuple:
        """Per run: 'crossed', 'not_crossed', 'never_above' (see :class:`RelaxationTime`)."""
        return self._status

    @computed_property
    def tau_lower_bound(self) -> np.ndarray:
        """(R,) run length in cycles where τ was 'not_crossed' (τ exceeds it), else NaN."""
        return self._lower

    @computed_property
    def paths(self) -> tuple:
        """The run files, in the order of :attr:`phi`."""
        return self._paths
