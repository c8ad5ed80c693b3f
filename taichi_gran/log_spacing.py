"""Log-spaced indices: the frames, lags or cycles an analysis or a table samples over decades.

One rule for all of them: integers from ``first`` to ``last``, both included, in geometric steps,
rounded (those that round alike given once), so that a long run is sampled as evenly per decade
as a short one.
"""
from __future__ import annotations

import numpy as np

__all__ = ["log_spaced", "log_indices"]


def log_spaced(first: int, last: int, count: int) -> np.ndarray:
    """Up to ``count`` integers from ``first`` to ``last`` (>= first >= 1), log-spaced, increasing
    (fewer where they round alike)."""
    if count <= 0:
        return np.zeros(0, int)
    return np.unique(np.round(np.geomspace(first, last, num=count)).astype(int))


def log_indices(n: int, per_decade: int = 20) -> np.ndarray:
    """Indices 0..n−1: all up to 10, then ~``per_decade`` per decade, and n−1 (the rows of a table)."""
    if n <= 0:
        return np.zeros(0, int)
    dense = np.arange(min(n, 11))
    if n <= 11:
        return dense
    logs = log_spaced(10, n - 1, int(per_decade * np.log10(n - 1)))
    return np.unique(np.concatenate([dense, logs, [n - 1]]))
