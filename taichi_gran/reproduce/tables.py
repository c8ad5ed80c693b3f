"""The figures' CSV tables, and the log-spaced indices and log-log slopes their values are chosen and quoted with.

A table is a dict of equal-length columns; :func:`write_table` writes it with 10 significant digits and
:func:`read_table` reads it back as float arrays, so that a figure drawn from the CSVs (``--replot``) is the
figure drawn after the analysis.
"""
from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np

from ..log_spacing import log_indices  # noqa: F401 (the tables' rows; reproduce exports it)


def write_table(path: Path, columns: dict[str, Any]) -> Path:
    """Write equal-length columns as CSV (numbers with 10 significant digits, NaN as 'nan')."""
    names = list(columns)
    cols = [np.asarray(columns[k]).ravel() for k in names]
    n = len(cols[0]) if cols else 0
    if any(len(c) != n for c in cols):
        raise ValueError(f"{path.name}: columns of unequal length {[len(c) for c in cols]}")
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for i in range(n):
            w.writerow([_fmt(c[i]) for c in cols])
    return path


def _fmt(v) -> str:
    if isinstance(v, (str, np.str_)):
        return str(v)
    if isinstance(v, (bool, np.bool_)):
        return str(int(v))
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return f"{float(v):.10g}"


def read_table(path: Path) -> dict[str, np.ndarray]:
    """Read a CSV written by :func:`write_table` (numeric columns as float arrays)."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise ValueError(f"{path}: empty table")
    out = {}
    for j, name in enumerate(rows[0]):
        vals = [r[j] for r in rows[1:]]
        try:
            out[name] = np.array([float(v) for v in vals])
        except ValueError:
            out[name] = np.array(vals)
    return out


def local_slope(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """d log y / d log x by centred differences on the log-log points (NaN where undefined)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        lx, ly = np.log(x), np.log(y)
        s = np.full(x.size, np.nan)
        if x.size >= 3:
            s[1:-1] = (ly[2:] - ly[:-2]) / (lx[2:] - lx[:-2])
    return s


def fit_slope(x, y, lo: float, hi: float) -> float:
    """Least-squares log-log slope of y(x) over lo ≤ x ≤ hi (NaN with fewer than 3 points)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    sel = (x >= lo) & (x <= hi) & (y > 0) & np.isfinite(y)
    if sel.sum() < 3:
        return float("nan")
    return float(np.polyfit(np.log(x[sel]), np.log(y[sel]), 1)[0])
