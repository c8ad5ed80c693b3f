"""Chunked access to the coordinates of (F, N, 2) frames: numpy arrays or (large) run-file datasets."""
from __future__ import annotations

from typing import Any, Sequence

import h5py
import numpy as np

from ..errors import AnalysisError
from ..runfile import CheckedDataset

#: the coordinate(s) each MSD ``component`` uses
COMPONENTS = {"x": (0,), "y": (1,), "xy": (0, 1)}
#: default working-memory bound of a particle chunk
DEFAULT_CHUNK_BYTES = 64 * 2**20
#: default size up to which a dataset's selected coordinates are read into memory in one pass
DEFAULT_LOAD_BYTES = 2**30
#: the HDF5 sources (read on demand, in slabs); anything else is made a numpy array
_DATASETS = (h5py.Dataset, CheckedDataset)


def component_axes(component: str) -> tuple[int, ...]:
    """The coordinate indices of an MSD component: 'x' (perpendicular to the driving), 'y' or 'xy'.

    Raises:
        ValueError: any other component.
    """
    if component not in COMPONENTS:
        raise ValueError(f"component must be one of {sorted(COMPONENTS)}, got {component!r}")
    return COMPONENTS[component]


class Frames:
    """Chunked access to the coordinate(s) ``comps`` of (F, N, 2) frames.

    The frames may be a numpy array or an open h5py dataset (or a run file's
    :class:`~taichi_gran.runfile.CheckedDataset`, whose reads name damage). The engine stores one HDF5
    chunk per frame, (1, N, 2), so reading a few particles over all frames touches the whole
    dataset: an HDF5 source is therefore read once, in a single pass, into memory when the
    selected coordinates take at most ``load_bytes``; larger sources are read in particle
    slabs of ``load_bytes`` (one pass over the file per slab).
    """

    def __init__(self, frames: Any, comps: Sequence[int] = (0, 1), frame_index: np.ndarray | None = None,
                 load_bytes: int | None = None):
        if isinstance(frames, Frames):
            src, index = frames.src, frames.index
            if frame_index is not None:
                fi = np.asarray(frame_index, dtype=np.int64)
                index = fi if index is None else index[fi]
            load = frames.load_bytes if load_bytes is None else load_bytes
            if frames._mem is None:  # src is still the original (F, N, 2) data
                comps_src = tuple(comps)
            else:  # reuse the other view's in-memory copy of its coordinates
                have = dict(zip(frames.comps, frames._csrc))
                if not set(comps) <= set(have):
                    raise AnalysisError(f"coordinates {comps} not among the loaded {frames.comps}")
                comps_src = tuple(have[c] for c in comps)
        else:
            src = frames if isinstance(frames, _DATASETS) else np.asarray(frames, dtype=float)
            if len(src.shape) != 3 or src.shape[2] != 2:
                raise AnalysisError(f"frames must have shape (F, N, 2), got {tuple(src.shape)}")
            index = None if frame_index is None else np.asarray(frame_index, dtype=np.int64)
            load = DEFAULT_LOAD_BYTES if load_bytes is None else load_bytes
            comps_src = tuple(comps)
        self.src, self.index, self.comps, self._csrc = src, index, tuple(comps), comps_src
        self.load_bytes = int(load)
        self._mem = None
        nf = src.shape[0] if index is None else len(index)
        self.shape = (int(nf), int(src.shape[1]), len(self.comps))
        if isinstance(src, _DATASETS) and nf * src.shape[1] * len(self.comps) * 8 <= self.load_bytes:
            self._mem = self._read_src(slice(None))
            self.src, self.index, self._csrc = self._mem, None, tuple(range(len(self.comps)))

    def _read_src(self, psl: slice) -> np.ndarray:
        c0, c1 = min(self._csrc), max(self._csrc) + 1
        if self.index is None:
            a = self.src[:, psl, c0:c1]
        elif isinstance(self.src, _DATASETS) and np.all(np.diff(self.index) > 0):
            a = self.src[self.index, psl, c0:c1]
        else:
            a = np.asarray(self.src[:, psl, c0:c1])[self.index]
        a = np.asarray(a, dtype=float)
        pick = [c - c0 for c in self._csrc]
        return a if pick == list(range(c1 - c0)) else a[:, :, pick]

    def blocks(self, work_bytes: int, fsl: slice = slice(None), per_frame_factor: float = 6.0):
        """Yield (particle slice, (f, n, c) array of frames ``fsl``) in particle chunks whose
        working memory (``per_frame_factor`` × the block) stays below ``work_bytes``."""
        nf, n, c = self.shape
        per_particle = max(1.0, per_frame_factor * 8.0 * c * max(nf, 1))
        size = int(max(1, min(n, work_bytes // per_particle)))
        if isinstance(self.src, _DATASETS):
            slab = int(max(size, min(n, self.load_bytes // max(1, 8 * c * nf))))
        else:
            slab = n
        for s0 in range(0, n, slab):
            s1 = min(n, s0 + slab)
            data = self._read_src(slice(s0, s1)) if isinstance(self.src, _DATASETS) else None
            for i0 in range(s0, s1, size):
                i1 = min(s1, i0 + size)
                if data is not None:
                    yield slice(i0, i1), data[fsl, i0 - s0 : i1 - s0]
                elif self.index is None:
                    a = self.src[fsl, i0:i1]
                    yield slice(i0, i1), np.asarray(a[:, :, list(self._csrc)], dtype=float)
                else:
                    a = self.src[self.index[fsl], i0:i1]
                    yield slice(i0, i1), np.asarray(a[:, :, list(self._csrc)], dtype=float)
