"""How much the system still moves from one cycle to the next: the activity A(n), Eq. (2), and the
relaxation time τ where Δ²(τ, 1) falls to a threshold (:class:`Activity`, :class:`RelaxationTime`)."""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import AnalysisError
from ._compute import Compute, computed_property, read_only
from ._frames import Frames, component_axes
from .msd import StroboscopicMSD


class Activity(Compute):
    """Activity, Eq. (2): A(n) = Δ²(n, 1) / Δ²(0, 1).

    A(n) measures the inter-cycle motion at simulation time t_n relative to the first cycle;
    it decays to 0 when the system falls into an absorbing state (periodic motion).

    Args:
        component: 'x' (default), 'y' or 'xy' (see :class:`StroboscopicMSD`).
        lag: The lag in frames (1: one cycle for stroboscopic frames).
    """

    def __init__(self, component: str = "x", lag: int = 1):
        self._axes = component_axes(component)
        if int(lag) < 1:
            raise ValueError(f"lag must be >= 1, got {lag}")
        self._component = component
        self._lag = int(lag)

    def compute(self, frames: Any, mask: np.ndarray | None = None, species: np.ndarray | None = None,
                which: int | None = None) -> "Activity":
        """Compute A(n) for n = 0..F−1−lag.

        Args:
            frames: (F, N, 2) unwrapped stroboscopic positions, or a computed
                :class:`StroboscopicMSD` (its frames and selection are reused).
            mask: (N,) bool, particles to include (ignored for a StroboscopicMSD).
            species: (N,) species indices (with ``which``).
            which: Restrict to this species index.

        Returns:
            self
        """
        if isinstance(frames, StroboscopicMSD):
            d = np.array(frames.aging(self._lag, which))
        else:
            # A needs only Δ²(n, lag): set up the frames and selection, no MSD pass over the frames
            msd = StroboscopicMSD(self._component)
            fr = Frames(frames, self._axes)
            if fr.shape[0] <= self._lag:
                raise AnalysisError(f"need more than {self._lag} frames for the activity, have {fr.shape[0]}")
            msd._select(fr, species=species, mask=mask)
            d = np.array(msd._aging(self._lag, which))
        ref = float(d[0]) if d.size else float("nan")
        self._defined = bool(np.isfinite(ref) and ref > 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            a = d / ref if self._defined else np.full_like(d, np.nan)
        self._delta2 = read_only(d)
        self._a = read_only(a)
        self._n = read_only(np.arange(d.size))
        self._ref = ref
        return self

    @computed_property
    def n(self) -> np.ndarray:
        """(F − lag,) origins n (frames = cycles)."""
        return self._n

    @computed_property
    def delta2(self) -> np.ndarray:
        """(F − lag,) Δ²(n, lag)."""
        return self._delta2

    @computed_property
    def reference(self) -> float:
        """Δ²(0, lag)."""
        return self._ref

    @computed_property
    def activity(self) -> np.ndarray:
        """(F − lag,) A(n); all NaN if Δ²(0, lag) = 0 (see :attr:`defined`)."""
        return self._a

    @computed_property
    def defined(self) -> bool:
        """False when Δ²(0, lag) = 0 (no motion in the first cycle), which makes A undefined."""
        return self._defined


class RelaxationTime(Compute):
    """Relaxation time τ defined by Δ²(τ, 1) = threshold (paper: 10⁻¹).

    τ is the first downward crossing of the threshold by the series Δ²(n, 1): between the
    bracketing cycles n_a < n_b (Δ²(n_a, 1) > threshold >= Δ²(n_b, 1)) log Δ² is interpolated
    linearly in n, so τ is exact for an exponential decay Δ²(n, 1) = c e^{−n/τ₀}. If
    Δ²(n_b, 1) = 0 exactly (absorbing), the interpolation is linear in Δ² instead.

    Results carry a status flag: 'crossed'; 'not_crossed' (Δ² stays above the threshold up
    to the end of the run: τ = NaN, τ > :attr:`lower_bound`); 'never_above' (Δ² is below the
    threshold everywhere: τ = NaN); 'empty' (no finite data).

    Args:
        threshold: The value of Δ²(τ, 1) that defines τ (> 0).
    """

    def __init__(self, threshold: float = 0.1):
        if not threshold > 0:
            raise ValueError(f"threshold must be > 0, got {threshold}")
        self._thr = float(threshold)

    @property
    def threshold(self) -> float:
        """The threshold value of Δ²(τ, 1)."""
        return self._thr

    def compute(self, delta2: Any, n: Any = None) -> "RelaxationTime":
        """Find τ from Δ²(n, 1).

        Args:
            delta2: (K,) Δ²(n, 1) (or an :class:`Activity`, whose ``delta2`` is used).
            n: (K,) increasing cycle numbers (default 0..K−1).

        Returns:
            self
        """
        if isinstance(delta2, Activity):
            n = delta2.n if n is None else n
            delta2 = delta2.delta2
        y = np.asarray(delta2, dtype=float).ravel()
        nn = np.arange(y.size, dtype=float) if n is None else np.asarray(n, dtype=float).ravel()
        if nn.shape != y.shape:
            raise AnalysisError(f"n and delta2 differ in length ({nn.size} vs {y.size})")
        ok = np.isfinite(y) & np.isfinite(nn)
        y, nn = y[ok], nn[ok]
        thr = self._thr
        self._tau, self._bracket, self._lower = float("nan"), None, float("nan")
        above = y > thr
        down = np.nonzero(above[:-1] & ~above[1:])[0]
        if y.size == 0:
            self._status = "empty"
        elif down.size:
            j = int(down[0])
            ya, yb, na, nb = y[j], y[j + 1], nn[j], nn[j + 1]
            if yb > 0:
                frac = (math.log(ya) - math.log(thr)) / (math.log(ya) - math.log(yb))
            else:
                frac = (ya - thr) / (ya - yb)
            self._tau = float(na + frac * (nb - na))
            self._bracket = (float(na), float(nb))
            self._status = "crossed"
        elif np.any(above):
            self._status = "not_crossed"
            self._lower = float(nn[-1])
        else:
            self._status = "never_above"
        return self

    @computed_property
    def tau(self) -> float:
        """τ in cycles (NaN unless :attr:`crossed`)."""
        return self._tau

    @computed_property
    def crossed(self) -> bool:
        """Whether Δ²(n, 1) crossed the threshold."""
        return self._status == "crossed"

    @computed_property
    def status(self) -> str:
        """'crossed', 'not_crossed', 'never_above' or 'empty'."""
        return self._status

    @computed_property
    def bracket(self) -> tuple | None:
        """(n_a, n_b) cycles bracketing the crossing, or None."""
        return self._bracket

    @computed_property
    def lower_bound(self) -> float:
        """For 'not_crossed': the last cycle observed (τ exceeds it); NaN otherwise."""
        return self._lower
