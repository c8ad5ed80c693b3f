"""Stroboscopic analysis of taichi_gran run files (Möbius & Heussinger, §3).

The paper looks at the particles once per driving period T ("stroboscopic imaging"),
t_n = n T, which masks the intra-cycle loops and keeps only the inter-cycle motion.
Everything here works on such frames, as written by the engine (``docs/file-layout.md``):
unwrapped positions, particles in id order, one frame per period, frame 0 = step 0.

Quantities (x_i is the coordinate of particle i perpendicular to the driving, by default):

* Eq. (1), the aging MSD  Δ²(n, m) = (1/N) Σ_i [x_i(t_n + t_m) − x_i(t_n)]²,
  and the stationary MSD Δ_s²(m), Δ²(n, m) averaged over time origins n in a window
  after a transient (:class:`StroboscopicMSD`);
* Eq. (2), the activity A(n) = Δ²(n, 1) / Δ²(0, 1) (:class:`Activity`);
* the order parameter OP = Δ_s²(1) and the relaxation time τ, Δ²(τ, 1) = 10⁻¹
  (:class:`RelaxationTime`, :class:`OrderParameter`, :class:`OrderParameterScan` for OP(φ), τ(φ));
* the directional structure factor S(q_x = 0, q_y) of Fig. 7 (:class:`StructureFactor`).

The classes follow freud's style: parameters go to the constructor, ``compute(...)`` returns
``self``, results are read-only properties. Why not freud itself (measured against freud 3.4):
its windowed MSD (``freud.msd.MSD``, ``mode="window"``, the FFT form of Δ_s²(m)) converts the
positions to float32 and does not centre them before the S1 − 2 S2 subtraction, so the
cancellation error scales with the positions (up to the box size, tens of d) while the
inter-cycle displacements are a small fraction of d. On x of float64 run frames its Δ_s²(1)
was 16–19 % off on the quickstart run (N = 400, L = 24, 50 cycles) and 5 % (all 31 frames)
to 490 % (the default window, frames 15–30) off on 30 cycles of ``viscous_phi082_mu1``
(N = 2500, L = 60); the median over all lags was 0.4–11 % off. Given centred positions it
agrees to its float32 precision (≤ 3·10⁻⁶; ``tests/test_analysis_freud.py`` checks that
where freud is installed). Its ``mode="direct"`` on ``frames[n:]`` does give the aging Δ²(n, m) (≤ 10⁻⁵).
Its structure factors are isotropic |k| averages (``StaticStructureFactorDebye`` takes 2D
boxes, ``StaticStructureFactorDirect`` refuses them) and its directional
``DiffractionPattern`` takes cubic boxes only, so none gives the directional S(0, q_y) on
the box's reciprocal lattice of Fig. 7. So the few lines needed here (in float64, centred)
are kept instead of the dependency.

:func:`read_run` reads a run file, :func:`analyze_file` computes everything and stores it in
the file's ``/analysis`` group (:func:`load_analysis` reads it back).
"""
from __future__ import annotations

import datetime as _dt
import math
import os
import warnings
from dataclasses import dataclass
from typing import Any, Sequence

import h5py
import numpy as np
import scipy.fft as _sfft

from .storage import RunFileError, free_bytes, read_tracers, recorded_frames

__all__ = [
    "AnalysisError",
    "RunData",
    "read_run",
    "packing_fraction",
    "StroboscopicMSD",
    "Activity",
    "RelaxationTime",
    "OrderParameter",
    "OrderParameterScan",
    "StructureFactor",
    "resolve_window",
    "compute_analysis",
    "write_analysis",
    "load_analysis",
    "analyze_file",
]

#: Version of the layout of the ``/analysis`` group written by :func:`write_analysis`.
ANALYSIS_FORMAT = 1

_COMPONENTS = {"x": (0,), "y": (1,), "xy": (0, 1)}
_DEFAULT_CHUNK_BYTES = 64 * 2**20
_DEFAULT_LOAD_BYTES = 2**30


class AnalysisError(ValueError):
    """A run file cannot be analysed (not a run, missing data) or an analysis is ill-posed."""


# --------------------------------------------------------------------------------------------
# reading run files
# --------------------------------------------------------------------------------------------


def _decode(v: Any) -> Any:
    if isinstance(v, bytes):
        return v.decode("utf-8")
    if isinstance(v, np.ndarray) and v.dtype.kind in "OSU":
        return [_decode(x) for x in v.tolist()]
    if isinstance(v, (list, tuple)):
        return [_decode(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    return v


@dataclass(frozen=True)
class RunData:
    """The analysis-relevant content of one run file (see ``docs/file-layout.md``).

    Attributes:
        path: The file.
        frames: (F, N, 2) unwrapped positions r_i(t_n), id order (None with ``load_frames=False``).
        frames_shape: (F, N, 2), also without loading the frames.
        step: (F,) integration step of each frame.
        time: (F,) time of each frame (``step * dt``).
        species: (N,) species index of each particle.
        radius: (N,) disk radii R_i.
        box: (2,) box side lengths (L_x, L_y).
        dt: Integration time step Δt.
        period: Driving period T = 2π/ω.
        steps_per_frame: Steps between frames (None if not stored).
        species_names: Name of each species index.
        driven: (S,) 0/1 per species: feels F0 sin(ωt) ŷ.
        tracers: None, or a dict with ``id`` (K,), ``step`` (S,), ``time`` (S,),
            ``position`` (S, K, 2) (unwrapped) and ``velocity`` (S, K, 2) where stored.
        status: The root ``status`` attribute (``running``, ``complete``, ``failed: ...``).
        scene_yaml: The fully resolved scene (YAML text), '' if absent.
    """

    path: str
    frames: np.ndarray | None
    frames_shape: tuple
    step: np.ndarray
    time: np.ndarray
    species: np.ndarray
    radius: np.ndarray
    box: np.ndarray
    dt: float
    period: float
    steps_per_frame: int | None
    species_names: list
    driven: np.ndarray
    tracers: dict | None
    status: str
    scene_yaml: str

    @property
    def n_frames(self) -> int:
        """F, the number of frames."""
        return int(self.frames_shape[0])

    @property
    def n_particles(self) -> int:
        """N, the number of particles."""
        return int(self.frames_shape[1])

    @property
    def phi(self) -> float:
        """Packing fraction φ = Σ_i π R_i² / (L_x L_y)."""
        return packing_fraction(self.radius, self.box)

    @property
    def cycles(self) -> np.ndarray:
        """t / T of each frame."""
        return self.time / self.period

    def species_index(self, name: str | int) -> int:
        """Index of a species given by name (or index)."""
        if isinstance(name, (int, np.integer)):
            if not 0 <= int(name) < len(self.species_names):
                raise AnalysisError(f"{self.path}: no species index {name} (have {self.species_names})")
            return int(name)
        if name not in self.species_names:
            raise AnalysisError(f"{self.path}: no species {name!r} (have {self.species_names})")
        return self.species_names.index(name)


def packing_fraction(radius: np.ndarray, box: Sequence[float]) -> float:
    """φ = Σ_i π R_i² / (L_x L_y) for disks of radii R_i in a periodic L_x × L_y box."""
    radius = np.asarray(radius, dtype=float)
    return float(np.pi * np.sum(radius**2) / (float(box[0]) * float(box[1])))


def _need(f: h5py.File, path: str, key: str, what: str) -> Any:
    if key not in f:
        raise AnalysisError(f"{path}: not a taichi_gran run file: missing {key} ({what})")
    return f[key]


def _open_read(path: str | os.PathLike) -> h5py.File:
    path = os.fspath(path)
    if not os.path.exists(path):
        raise AnalysisError(f"{path}: no such file")
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        hint = ""
        if "lock" in str(exc).lower():
            hint = ("; the file is locked by a writer (run still going?): wait for it, or read with "
                    "HDF5_USE_FILE_LOCKING=FALSE")
        raise AnalysisError(f"{path}: cannot open as HDF5 run file ({exc}){hint}") from exc


def _read_meta(f: h5py.File, path: str) -> dict:
    pos = _need(f, path, "/particles/all/position/value", "the frames")
    if pos.ndim != 3 or pos.shape[2] != 2:
        raise AnalysisError(f"{path}: /particles/all/position/value has shape {pos.shape}, expected (F, N, 2)")
    if pos.shape[0] == 0:
        raise AnalysisError(
            f"{path}: has no frames yet (/particles/all/position/value is empty; "
            f"run status {_decode(f.attrs.get('status', '?'))!r})"
        )
    n = pos.shape[1]
    step = np.asarray(_need(f, path, "/particles/all/position/step", "frame steps")[()], dtype=np.int64)
    time = np.asarray(_need(f, path, "/particles/all/position/time", "frame times")[()], dtype=float)
    species = np.asarray(_need(f, path, "/particles/all/species", "particle species")[()], dtype=np.int64)
    radius = np.asarray(_need(f, path, "/particles/all/radius", "particle radii")[()], dtype=float)
    box = np.asarray(_need(f, path, "/particles/all/box/edges", "box side lengths")[()], dtype=float)
    params = _need(f, path, "/parameters/taichi_gran", "run parameters")
    for key in ("dt", "period", "species_names", "driven"):
        if key not in params.attrs:
            raise AnalysisError(f"{path}: not a taichi_gran run file: /parameters/taichi_gran lacks attribute {key!r}")
    # A run still being written may have a frame dataset longer than its step/time datasets
    # (or vice versa) for a moment: analyse only complete frames.
    nf = min(pos.shape[0], step.shape[0], time.shape[0])
    try:  # a file that records its frames must hold them (older files are used unverified)
        nf = min(nf, recorded_frames(f, path))
    except RunFileError as exc:
        raise AnalysisError(str(exc)) from None
    if species.shape != (n,) or radius.shape != (n,):
        raise AnalysisError(f"{path}: species/radius shapes {species.shape}/{radius.shape} do not match N = {n}")
    spf = params.attrs.get("steps_per_frame", None)
    return dict(
        n_frames=nf,
        shape=(nf, n, 2),
        step=step[:nf],
        time=time[:nf],
        species=species,
        radius=radius,
        box=box,
        dt=float(params.attrs["dt"]),
        period=float(params.attrs["period"]),
        steps_per_frame=None if spf is None else int(spf),
        species_names=[str(s) for s in _decode(params.attrs["species_names"])],
        driven=np.atleast_1d(np.asarray(params.attrs["driven"], dtype=np.int64)),
        status=str(_decode(f.attrs.get("status", ""))),
        scene_yaml=str(_decode(params.attrs.get("scene_yaml", ""))),
    )


def _read_tracers(f: h5py.File) -> dict | None:
    """The tracer samples, from ``/particles/tracers`` or (older files) ``/observables/tracers``,
    cut to the samples the writer recorded (:func:`taichi_gran.storage.read_tracers`)."""
    return read_tracers(f)


def _names_damage(read):
    """Decorate a reader: an HDF5 read that fails (a Fletcher-32 checksum, a damaged chunk) becomes
    an AnalysisError naming the file, instead of h5py's OSError from deep inside an analysis."""
    import functools

    @functools.wraps(read)
    def checked(path, *args, **kwargs):
        try:
            return read(path, *args, **kwargs)
        except OSError as exc:
            why = "checksum mismatch (the data are damaged)" if "filter" in str(exc) else str(exc).splitlines()[0]
            raise AnalysisError(f"{os.fspath(path)}: cannot read the frames: {why}") from None

    return checked


@_names_damage
def read_run(path: str | os.PathLike, load_frames: bool = True) -> RunData:
    """Read a run file written by ``taichi_gran.storage``.

    Args:
        path: The run file.
        load_frames: Load the (F, N, 2) frames into memory (``False``: only their shape).

    Returns:
        A :class:`RunData`.

    Raises:
        AnalysisError: The file is missing, not HDF5, not a run file (the message names
            what is missing) or has no frames.
    """
    path = os.fspath(path)
    with _open_read(path) as f:
        meta = _read_meta(f, path)
        frames = None
        if load_frames:
            frames = np.asarray(f["/particles/all/position/value"][: meta["n_frames"]], dtype=float)
        tracers = _read_tracers(f)
    return RunData(
        path=path,
        frames=frames,
        frames_shape=meta["shape"],
        step=meta["step"],
        time=meta["time"],
        species=meta["species"],
        radius=meta["radius"],
        box=meta["box"],
        dt=meta["dt"],
        period=meta["period"],
        steps_per_frame=meta["steps_per_frame"],
        species_names=meta["species_names"],
        driven=meta["driven"],
        tracers=tracers,
        status=meta["status"],
        scene_yaml=meta["scene_yaml"],
    )


# --------------------------------------------------------------------------------------------
# frame access (numpy arrays or h5py datasets, read in particle chunks)
# --------------------------------------------------------------------------------------------


class _Frames:
    """Chunked access to the coordinate(s) ``comps`` of (F, N, 2) frames.

    The frames may be a numpy array or an open h5py dataset. The engine stores one HDF5
    chunk per frame, (1, N, 2), so reading a few particles over all frames touches the whole
    dataset: an HDF5 source is therefore read once, in a single pass, into memory when the
    selected coordinates take at most ``load_bytes``; larger sources are read in particle
    slabs of ``load_bytes`` (one pass over the file per slab).
    """

    def __init__(self, frames: Any, comps: Sequence[int] = (0, 1), frame_index: np.ndarray | None = None,
                 load_bytes: int | None = None):
        if isinstance(frames, _Frames):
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
            src = frames if isinstance(frames, h5py.Dataset) else np.asarray(frames, dtype=float)
            if len(src.shape) != 3 or src.shape[2] != 2:
                raise AnalysisError(f"frames must have shape (F, N, 2), got {tuple(src.shape)}")
            index = None if frame_index is None else np.asarray(frame_index, dtype=np.int64)
            load = _DEFAULT_LOAD_BYTES if load_bytes is None else load_bytes
            comps_src = tuple(comps)
        self.src, self.index, self.comps, self._csrc = src, index, tuple(comps), comps_src
        self.load_bytes = int(load)
        self._mem = None
        nf = src.shape[0] if index is None else len(index)
        self.shape = (int(nf), int(src.shape[1]), len(self.comps))
        if isinstance(src, h5py.Dataset) and nf * src.shape[1] * len(self.comps) * 8 <= self.load_bytes:
            self._mem = self._read_src(slice(None))
            self.src, self.index, self._csrc = self._mem, None, tuple(range(len(self.comps)))

    def _read_src(self, psl: slice) -> np.ndarray:
        c0, c1 = min(self._csrc), max(self._csrc) + 1
        if self.index is None:
            a = self.src[:, psl, c0:c1]
        elif isinstance(self.src, h5py.Dataset) and np.all(np.diff(self.index) > 0):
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
        if isinstance(self.src, h5py.Dataset):
            slab = int(max(size, min(n, self.load_bytes // max(1, 8 * c * nf))))
        else:
            slab = n
        for s0 in range(0, n, slab):
            s1 = min(n, s0 + slab)
            data = self._read_src(slice(s0, s1)) if isinstance(self.src, h5py.Dataset) else None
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


def _labels_from(n: int, species: np.ndarray | None, mask: np.ndarray | None) -> np.ndarray:
    """Per-particle group label (species index, or 0), −1 for particles not selected."""
    if species is None:
        labels = np.zeros(n, dtype=np.int64)
    else:
        labels = np.asarray(species, dtype=np.int64).copy()
        if labels.shape != (n,):
            raise AnalysisError(f"species must have shape ({n},), got {labels.shape}")
        if np.any(labels < 0):
            raise AnalysisError("species indices must be >= 0")
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (n,):
            raise AnalysisError(f"mask must have shape ({n},), got {mask.shape}")
        labels[~mask] = -1
    if not np.any(labels >= 0):
        raise AnalysisError("no particles selected")
    return labels


def _ro(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a)
    a.flags.writeable = False
    return a


def _msd_sums_fft(x: np.ndarray) -> np.ndarray:
    """Windowed MSD sums over origins via FFT (the standard O(L log L) algorithm).

    For each column of ``x`` (L, K) returns Σ_{n=0}^{L-1-m} (x_{n+m} − x_n)² for m = 0..L−1,
    as S1(m) − 2 S2(m) with S1(m) = Σ_n (x_n² + x_{n+m}²) from running sums and the
    autocorrelation S2(m) = Σ_n x_n x_{n+m} from a zero-padded FFT (Kneller et al.,
    nMoldyn; Calandrini et al. 2011). Columns are centred first: the MSD does not change,
    and the cancellation error of S1 − 2 S2 scales with the size of x, not of the positions.
    """
    L = x.shape[0]
    x = x - x.mean(axis=0, keepdims=True)
    nfft = _sfft.next_fast_len(2 * L, real=True)
    fx = _sfft.rfft(x, n=nfft, axis=0)
    s2 = _sfft.irfft(fx.real**2 + fx.imag**2, n=nfft, axis=0)[:L]
    d = x * x
    total = d.sum(axis=0)
    s1 = np.empty_like(d)
    s1[0] = 2.0 * total
    if L > 1:
        s1[1:] = 2.0 * total - np.cumsum(d[:-1], axis=0) - np.cumsum(d[::-1][:-1], axis=0)
    out = s1 - 2.0 * s2
    out[0] = 0.0
    return out


def _msd_sums_direct(x: np.ndarray, lags: np.ndarray) -> np.ndarray:
    """Naive Σ_n (x_{n+m} − x_n)² for the given lags; (len(lags), K)."""
    L = x.shape[0]
    out = np.zeros((len(lags), x.shape[1]))
    for j, m in enumerate(lags):
        if 0 < m < L:
            d = x[m:] - x[: L - m]
            out[j] = np.einsum("ij,ij->j", d, d)
    return out


def resolve_window(n_frames: int, transient: int | None = None, window: int | None = None) -> tuple[int, int]:
    """Frame window [n_min, n_max] (inclusive) for stationary averages.

    Args:
        n_frames: F.
        transient: n_min, the frames (cycles) skipped as transient; None: the first half,
            n_min = (F − 1) // 2.
        window: Length n_max − n_min of the window; None: up to the last frame.

    Returns:
        (n_min, n_max) with 0 <= n_min < n_max <= F − 1.
    """
    if n_frames < 2:
        raise AnalysisError(f"need at least 2 frames for a stationary average, have {n_frames}")
    n_min = (n_frames - 1) // 2 if transient is None else int(transient)
    if n_min < 0:
        raise AnalysisError(f"transient must be >= 0, got {transient}")
    n_max = n_frames - 1 if window is None else min(n_frames - 1, n_min + int(window))
    if window is not None and int(window) < 1:
        raise AnalysisError(f"window must be >= 1, got {window}")
    if n_max <= n_min:
        raise AnalysisError(
            f"empty stationary window: transient = {n_min} leaves no lag in {n_frames} frames"
        )
    return n_min, n_max


# --------------------------------------------------------------------------------------------
# MSD, activity, relaxation time, order parameter
# --------------------------------------------------------------------------------------------


class StroboscopicMSD:
    """Stroboscopic mean-square displacement, Eq. (1).

    Aging MSD at time origin t_n = nT and lag t_m = mT:

        Δ²(n, m) = (1/N) Σ_i [x_i(t_n + t_m) − x_i(t_n)]²,

    and the stationary MSD Δ_s²(m): Δ²(n, m) averaged over all origins n with both ends in the
    window [n_min, n_max] (after a transient),

        Δ_s²(m) = 1/(L − m) Σ_{n=n_min}^{n_max−m} Δ²(n, m),   L = n_max − n_min + 1,

    i.e. the standard windowed MSD of the frames n_min..n_max. Frame indices are cycles when
    the frames are stroboscopic (one per period, the default run layout).

    Δ_s² is computed for every lag 0..L−1 by FFT (O(N L log L); ``method="direct"`` is the
    naive O(N L M) sum, used as the test oracle). The (F, F) aging array is never stored:
    :meth:`aging` gives Δ²(n, m) for all n at one lag in a single pass (O(F N)),
    :meth:`delta2` arbitrary (n, m) pairs, :meth:`aging_matrix` chosen lags. Frames are read
    in particle chunks of at most ``chunk_bytes``, so an h5py dataset larger than memory works.

    Args:
        component: 'x' (default, perpendicular to the driving, as in the paper), 'y', or 'xy'
            (the 2D MSD, sum of both).
        method: 'fft' (default) or 'direct'.
        chunk_bytes: Working-memory bound per particle chunk.
        load_bytes: An h5py dataset whose selected coordinates fit in this many bytes is
            read into memory once (default 1 GiB); larger ones are re-read in particle slabs.
    """

    def __init__(self, component: str = "x", method: str = "fft", chunk_bytes: int = _DEFAULT_CHUNK_BYTES,
                 load_bytes: int = None):
        if component not in _COMPONENTS:
            raise ValueError(f"component must be one of {sorted(_COMPONENTS)}, got {component!r}")
        if method not in ("fft", "direct"):
            raise ValueError(f"method must be 'fft' or 'direct', got {method!r}")
        self._component = component
        self._comps = _COMPONENTS[component]
        self._method = method
        self._chunk_bytes = int(chunk_bytes)
        self._load_bytes = _DEFAULT_LOAD_BYTES if load_bytes is None else int(load_bytes)
        self._frames: _Frames | None = None
        self._aging_cache: dict[int, dict[int, np.ndarray]] = {}

    # -- parameters --------------------------------------------------------------------------
    @property
    def component(self) -> str:
        """The coordinate(s) used: 'x', 'y' or 'xy'."""
        return self._component

    @property
    def method(self) -> str:
        """'fft' or 'direct'."""
        return self._method

    # -- compute -----------------------------------------------------------------------------
    def compute(
        self,
        frames: Any,
        species: np.ndarray | None = None,
        mask: np.ndarray | None = None,
        n_min: int = 0,
        n_max: int | None = None,
        lags: Sequence[int] | None = None,
    ) -> "StroboscopicMSD":
        """Compute Δ_s²(m) over the window [n_min, n_max] (all particles and per species).

        Args:
            frames: (F, N, 2) unwrapped positions at t_n = nT (array or open h5py dataset;
                a dataset must stay open while :meth:`aging`/:meth:`delta2` are used).
            species: (N,) species index per particle, for the per-species results.
            mask: (N,) bool, the particles to include (default all).
            n_min: First frame of the stationary window.
            n_max: Last frame of the window (inclusive; default F − 1).
            lags: Lags m to report (default all, 0..L−1). With ``method="direct"`` only these
                are computed.

        Returns:
            self
        """
        fr = _Frames(frames, self._comps, load_bytes=self._load_bytes)
        nf, n, _ = fr.shape
        if nf < 1:
            raise AnalysisError("frames are empty")
        n_max = nf - 1 if n_max is None else int(n_max)
        n_min = int(n_min)
        if not 0 <= n_min <= n_max <= nf - 1:
            raise AnalysisError(f"window [{n_min}, {n_max}] outside frames 0..{nf - 1}")
        labels = _labels_from(n, species, mask)
        groups = [int(g) for g in np.unique(labels[labels >= 0])]
        L = n_max - n_min + 1
        all_lags = np.arange(L)
        lags_arr = all_lags if lags is None else np.asarray(sorted(set(int(m) for m in lags)), dtype=np.int64)
        if lags_arr.size and (lags_arr[0] < 0 or lags_arr[-1] >= L):
            raise AnalysisError(f"lags must lie in 0..{L - 1} for a window of {L} frames")
        comp_lags = lags_arr if self._method == "direct" else all_lags
        sums = {g: np.zeros(len(comp_lags)) for g in groups}
        for psl, block in fr.blocks(self._chunk_bytes, slice(n_min, n_max + 1)):  # block: (L, n, c)
            lab = labels[psl]
            if not np.any(lab >= 0):
                continue
            for g in groups:
                sel = lab == g
                if not np.any(sel):
                    continue
                x = block[:, sel, :].reshape(L, -1)
                if self._method == "fft":
                    s = _msd_sums_fft(x)
                else:
                    s = _msd_sums_direct(x, comp_lags)
                sums[g] += s.sum(axis=1)
        counts = {g: int(np.sum(labels == g)) for g in groups}
        pos = np.searchsorted(comp_lags, lags_arr)
        n_orig = (L - lags_arr).astype(np.int64)
        per = {g: sums[g][pos] / (counts[g] * n_orig) for g in groups}
        ntot = sum(counts.values())
        self._msd = _ro(sum(sums[g][pos] for g in groups) / (ntot * n_orig))
        self._species_msd = {g: _ro(v) for g, v in per.items()} if species is not None else {}
        self._lags = _ro(lags_arr)
        self._n_origins = _ro(n_orig)
        self._frames = fr
        self._labels = labels
        self._groups = groups
        self._counts = counts
        self._window = (n_min, n_max)
        self._has_species = species is not None
        self._aging_cache = {}
        return self

    # -- results -----------------------------------------------------------------------------
    def _check(self):
        if self._frames is None:
            raise AnalysisError("StroboscopicMSD: call compute() first")

    @property
    def lags(self) -> np.ndarray:
        """(M,) lags m (in frames = cycles) of :attr:`msd`."""
        self._check()
        return self._lags

    @property
    def msd(self) -> np.ndarray:
        """(M,) Δ_s²(m), all selected particles."""
        self._check()
        return self._msd

    @property
    def species_msd(self) -> dict:
        """{species index: (M,) Δ_s²(m) of that species} (empty without ``species``)."""
        self._check()
        return dict(self._species_msd)

    @property
    def n_origins(self) -> np.ndarray:
        """(M,) number of time origins L − m averaged at each lag."""
        self._check()
        return self._n_origins

    @property
    def window(self) -> tuple[int, int]:
        """(n_min, n_max) of the stationary average."""
        self._check()
        return self._window

    @property
    def n_frames(self) -> int:
        """F."""
        self._check()
        return self._frames.shape[0]

    @property
    def counts(self) -> dict:
        """{species index (0 without species): number of selected particles}."""
        self._check()
        return dict(self._counts)

    def _group_key(self, species):
        if species is None:
            return None
        if not self._has_species:
            raise AnalysisError("compute() was called without species")
        if int(species) not in self._counts:
            raise AnalysisError(f"no selected particles of species {species}")
        return int(species)

    def _combine(self, per: dict, key) -> np.ndarray:
        if key is not None:
            return per[key] / self._counts[key]
        return sum(per.values()) / sum(self._counts.values())

    def aging(self, m: int = 1, species: int | None = None) -> np.ndarray:
        """Δ²(n, m) for all origins n = 0..F−1−m (one pass over the frames, cached).

        Args:
            m: Lag in frames (cycles), 1 <= m <= F − 1.
            species: Restrict to one species index (default all selected particles).

        Returns:
            (F − m,) array, element n = Δ²(n, m).
        """
        self._check()
        key = self._group_key(species)
        m = int(m)
        nf = self._frames.shape[0]
        if not 0 <= m <= nf - 1:
            raise AnalysisError(f"lag m = {m} outside 0..{nf - 1}")
        if m not in self._aging_cache:
            per = {g: np.zeros(nf - m) for g in self._groups}
            if m > 0:
                for psl, block in self._frames.blocks(self._chunk_bytes, per_frame_factor=2.0):
                    lab = self._labels[psl]
                    if not np.any(lab >= 0):
                        continue
                    d = block[m:] - block[:-m]
                    sq = np.einsum("fnc,fnc->fn", d, d)
                    for g in self._groups:
                        sel = lab == g
                        if np.any(sel):
                            per[g] += sq[:, sel].sum(axis=1)
            self._aging_cache[m] = per
        return _ro(self._combine(self._aging_cache[m], key))

    def delta2(self, n: Any, m: Any, species: int | None = None) -> np.ndarray:
        """Δ²(n, m) for arbitrary (broadcast) origins n and lags m; NaN where n + m >= F.

        Args:
            n: Origin(s) (frame index).
            m: Lag(s).
            species: Restrict to one species index.

        Returns:
            Array of the broadcast shape of n and m.
        """
        self._check()
        key = self._group_key(species)
        n_arr, m_arr = np.broadcast_arrays(np.asarray(n, dtype=np.int64), np.asarray(m, dtype=np.int64))
        nf = self._frames.shape[0]
        flat_n, flat_m = n_arr.ravel(), m_arr.ravel()
        ok = (flat_n >= 0) & (flat_m >= 0) & (flat_n + flat_m < nf)
        per = {g: np.zeros(flat_n.size) for g in self._groups}
        if np.any(ok):
            a, b = flat_n[ok], flat_n[ok] + flat_m[ok]
            for psl, block in self._frames.blocks(self._chunk_bytes, per_frame_factor=2.0):
                lab = self._labels[psl]
                if not np.any(lab >= 0):
                    continue
                d = block[b] - block[a]
                sq = np.einsum("knc,knc->kn", d, d)
                for g in self._groups:
                    sel = lab == g
                    if np.any(sel):
                        per[g][ok] += sq[:, sel].sum(axis=1)
        out = self._combine(per, key)
        out[~ok] = np.nan
        return out.reshape(n_arr.shape)

    def aging_matrix(self, lags: Sequence[int] | None = None, species: int | None = None,
                     max_elements: int = 2**26) -> np.ndarray:
        """Aging MSD as an array D[n, j] = Δ²(n, lags[j]), NaN where n + m >= F.

        With ``lags=None`` this is the full (F, F) array (upper-left triangle filled); its size
        is checked against ``max_elements`` (default 2²⁶ ≈ 0.5 GiB) — for long runs pass the
        lags you need.

        Args:
            lags: Lags m (default 0..F−1).
            species: Restrict to one species index.
            max_elements: Refuse larger outputs.

        Returns:
            (F, M) array.
        """
        self._check()
        nf = self._frames.shape[0]
        lags_arr = np.arange(nf) if lags is None else np.asarray(lags, dtype=np.int64)
        if nf * len(lags_arr) > max_elements:
            raise AnalysisError(
                f"aging matrix of {nf} x {len(lags_arr)} exceeds max_elements = {max_elements}; pass fewer lags"
            )
        out = np.full((nf, len(lags_arr)), np.nan)
        for j, m in enumerate(lags_arr):
            if 0 <= m < nf:
                out[: nf - m, j] = self.aging(int(m), species)
        return out

    def __repr__(self) -> str:
        return f"StroboscopicMSD(component={self._component!r}, method={self._method!r})"


class Activity:
    """Activity, Eq. (2): A(n) = Δ²(n, 1) / Δ²(0, 1).

    A(n) measures the inter-cycle motion at simulation time t_n relative to the first cycle;
    it decays to 0 when the system falls into an absorbing state (periodic motion).

    Args:
        component: 'x' (default), 'y' or 'xy' (see :class:`StroboscopicMSD`).
        lag: The lag in frames (1: one cycle for stroboscopic frames).
    """

    def __init__(self, component: str = "x", lag: int = 1):
        if component not in _COMPONENTS:
            raise ValueError(f"component must be one of {sorted(_COMPONENTS)}, got {component!r}")
        if int(lag) < 1:
            raise ValueError(f"lag must be >= 1, got {lag}")
        self._component = component
        self._lag = int(lag)
        self._a = None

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
            msd = frames
        else:
            # 'direct' with the single lag 0 only sets up the selection; A needs only aging(1)
            msd = StroboscopicMSD(self._component, method="direct")
            fr = _Frames(frames, _COMPONENTS[self._component])
            if fr.shape[0] <= self._lag:
                raise AnalysisError(f"need more than {self._lag} frames for the activity, have {fr.shape[0]}")
            msd.compute(fr, species=species, mask=mask, n_min=0, n_max=fr.shape[0] - 1, lags=[0])
        d = np.array(msd.aging(self._lag, which))
        ref = float(d[0]) if d.size else float("nan")
        self._defined = bool(np.isfinite(ref) and ref > 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            a = d / ref if self._defined else np.full_like(d, np.nan)
        self._delta2 = _ro(d)
        self._a = _ro(a)
        self._n = _ro(np.arange(d.size))
        self._ref = ref
        return self

    def _check(self):
        if self._a is None:
            raise AnalysisError("Activity: call compute() first")

    @property
    def n(self) -> np.ndarray:
        """(F − lag,) origins n (frames = cycles)."""
        self._check()
        return self._n

    @property
    def delta2(self) -> np.ndarray:
        """(F − lag,) Δ²(n, lag)."""
        self._check()
        return self._delta2

    @property
    def reference(self) -> float:
        """Δ²(0, lag)."""
        self._check()
        return self._ref

    @property
    def activity(self) -> np.ndarray:
        """(F − lag,) A(n); all NaN if Δ²(0, lag) = 0 (see :attr:`defined`)."""
        self._check()
        return self._a

    @property
    def defined(self) -> bool:
        """False when Δ²(0, lag) = 0 (no motion in the first cycle), which makes A undefined."""
        self._check()
        return self._defined


class RelaxationTime:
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
        self._tau = None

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
        if y.size == 0:
            self._status = "empty"
            return self
        above = y > thr
        down = np.nonzero(above[:-1] & ~above[1:])[0]
        if down.size:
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

    def _check(self):
        if self._tau is None:
            raise AnalysisError("RelaxationTime: call compute() first")

    @property
    def tau(self) -> float:
        """τ in cycles (NaN unless :attr:`crossed`)."""
        self._check()
        return self._tau

    @property
    def crossed(self) -> bool:
        """Whether Δ²(n, 1) crossed the threshold."""
        self._check()
        return self._status == "crossed"

    @property
    def status(self) -> str:
        """'crossed', 'not_crossed', 'never_above' or 'empty'."""
        self._check()
        return self._status

    @property
    def bracket(self) -> tuple | None:
        """(n_a, n_b) cycles bracketing the crossing, or None."""
        self._check()
        return self._bracket

    @property
    def lower_bound(self) -> float:
        """For 'not_crossed': the last cycle observed (τ exceeds it); NaN otherwise."""
        self._check()
        return self._lower


class OrderParameter:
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
        if component not in _COMPONENTS:
            raise ValueError(f"component must be one of {sorted(_COMPONENTS)}, got {component!r}")
        self._transient, self._window_len = transient, window
        self._rt = RelaxationTime(threshold)
        self._component = component
        self._op = None

    def compute(self, frames: Any, mask: np.ndarray | None = None) -> "OrderParameter":
        """Compute OP and τ from stroboscopic frames.

        Args:
            frames: (F, N, 2) unwrapped positions at t_n = nT, or a computed :class:`Activity`
                (lag 1) whose Δ²(n, 1) is used.
            mask: (N,) bool, particles to include.

        Returns:
            self
        """
        act = frames if isinstance(frames, Activity) else Activity(self._component, 1).compute(frames, mask=mask)
        d = np.asarray(act.delta2)
        n_min, n_max = resolve_window(d.size + 1, self._transient, self._window_len)
        seg = d[n_min:n_max]
        self._op = float(seg.mean())
        self._op_sem = float(seg.std(ddof=1) / math.sqrt(seg.size)) if seg.size > 1 else float("nan")
        self._rt.compute(d)
        self._delta2 = act.delta2
        self._win = (n_min, n_max)
        return self

    def _check(self):
        if self._op is None:
            raise AnalysisError("OrderParameter: call compute() first")

    @property
    def op(self) -> float:
        """OP = Δ_s²(1)."""
        self._check()
        return self._op

    @property
    def op_sem(self) -> float:
        """Standard error of OP from the spread of Δ²(n, 1) over origins (ignores correlations)."""
        self._check()
        return self._op_sem

    @property
    def tau(self) -> float:
        """τ in cycles (NaN unless crossed, see :attr:`tau_status`)."""
        self._check()
        return self._rt.tau

    @property
    def tau_status(self) -> str:
        """See :class:`RelaxationTime`."""
        self._check()
        return self._rt.status

    @property
    def crossed(self) -> bool:
        """Whether Δ²(n, 1) reached the threshold."""
        self._check()
        return self._rt.crossed

    @property
    def delta2(self) -> np.ndarray:
        """(F − 1,) Δ²(n, 1)."""
        self._check()
        return self._delta2

    @property
    def window(self) -> tuple[int, int]:
        """(n_min, n_max)."""
        self._check()
        return self._win


class OrderParameterScan:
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
        self._phi = None

    def _stored(self, path: str) -> dict | None:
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
        self._phi = _ro(np.array([r[0] for r in rows]))
        self._op = _ro(np.array([r[1] for r in rows]))
        self._tau = _ro(np.array([r[2] for r in rows]))
        self._status = tuple(r[3] for r in rows)
        self._lower = _ro(np.array([r[4] for r in rows]))
        self._paths = tuple(r[5] for r in rows)
        return self

    def _check(self):
        if self._phi is None:
            raise AnalysisError("OrderParameterScan: call compute() first")

    @property
    def phi(self) -> np.ndarray:
        """(R,) packing fractions φ, increasing."""
        self._check()
        return self._phi

    @property
    def op(self) -> np.ndarray:
        """(R,) OP = Δ_s²(1)."""
        self._check()
        return self._op

    @property
    def tau(self) -> np.ndarray:
        """(R,) τ (NaN where not crossed)."""
        self._check()
        return self._tau

    @property
    def tau_status(self) -> tuple:
        """Per run: 'crossed', 'not_crossed', 'never_above' (see :class:`RelaxationTime`)."""
        self._check()
        return self._status

    @property
    def tau_lower_bound(self) -> np.ndarray:
        """(R,) run length in cycles where τ was 'not_crossed' (τ exceeds it), else NaN."""
        self._check()
        return self._lower

    @property
    def paths(self) -> tuple:
        """The run files, in the order of :attr:`phi`."""
        self._check()
        return self._paths


# --------------------------------------------------------------------------------------------
# structure factor
# --------------------------------------------------------------------------------------------


class StructureFactor:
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
        self._S = None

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
        self._q, self._n = _ro(q), ns
        self._S = _ro(S[0] if single else S)
        return self

    def _check(self):
        if self._S is None:
            raise AnalysisError("StructureFactor: call compute() first")

    @property
    def k(self) -> np.ndarray:
        """(K,) integers k = 1..k_max."""
        return _ro(self._k.copy())

    @property
    def q(self) -> np.ndarray:
        """(K,) wave numbers q = 2πk/L."""
        self._check()
        return self._q

    @property
    def S(self) -> np.ndarray:
        """(K,) or (F, K) S(0, q_y)."""
        self._check()
        return self._S

    @property
    def n_particles(self) -> int:
        """N_s."""
        self._check()
        return self._n

    @property
    def peak_q(self) -> np.ndarray | float:
        """q of the maximum of S (per frame)."""
        self._check()
        return self._q[np.argmax(self._S, axis=-1)]

    @property
    def peak_S(self) -> np.ndarray | float:
        """Maximum of S (per frame)."""
        self._check()
        return np.max(self._S, axis=-1)


# --------------------------------------------------------------------------------------------
# whole-file analysis and the /analysis group
# --------------------------------------------------------------------------------------------


def _stroboscopic_index(meta: dict, path: str) -> tuple[np.ndarray, np.ndarray, int]:
    """Frames at integer cycles: (frame indices, cycle numbers, cycles per frame)."""
    sp = meta["period"] / meta["dt"]
    if sp >= 1 and abs(sp - round(sp)) <= 1e-6 * sp:
        # the scene guarantees an integer number of steps per period: use the integer steps
        spp = int(round(sp))
        step = meta["step"]
        idx = np.nonzero(step % spp == 0)[0]
        c = (step // spp).astype(float)
    else:
        c = meta["time"] / meta["period"]
        near = np.abs(c - np.round(c)) < 1e-6 * np.maximum(1.0, np.abs(c))
        idx = np.nonzero(near)[0]
    if idx.size < 2:
        raise AnalysisError(
            f"{path}: fewer than 2 frames at integer driving cycles t = nT "
            f"(T = {meta['period']}); the stroboscopic analysis needs frames every k periods"
        )
    cyc = np.round(c[idx]).astype(np.int64)
    dc = np.diff(cyc)
    if np.any(dc <= 0) or np.any(dc != dc[0]):
        raise AnalysisError(f"{path}: integer-cycle frames are not evenly spaced (cycle steps {np.unique(dc)})")
    return idx, cyc, int(dc[0])


def _log_frames(n: int, count: int) -> list[int]:
    if n <= 0 or count <= 0:
        return []
    g = np.unique(np.round(np.geomspace(1, n, num=min(count, n))).astype(int) - 1)
    return [int(i) for i in g]


@_names_damage
def compute_analysis(
    path: str | os.PathLike,
    transient: int | None = None,
    window: int | None = None,
    k_max: int = 20,
    threshold: float = 0.1,
    component: str = "x",
    sq_frames: Sequence[int] | None = None,
    n_sq_frames: int = 6,
    chunk_bytes: int = _DEFAULT_CHUNK_BYTES,
    load_bytes: int = _DEFAULT_LOAD_BYTES,
) -> dict:
    """Compute the full analysis of one run without writing anything.

    Args:
        path: The run file.
        transient: Frames skipped before the stationary window (default: half the run).
        window: Window length in frames (default: to the end).
        k_max: Largest k of S(0, q_y = 2πk/L_y).
        threshold: Δ² value defining τ.
        component: MSD coordinate, 'x' (default), 'y' or 'xy'.
        sq_frames: Indices (into the stroboscopic frames) where S is computed; default
            ``n_sq_frames`` frames log-spaced from the first to the last.
        n_sq_frames: See ``sq_frames``.
        chunk_bytes: Working-memory bound of the chunked MSD computation.
        load_bytes: Frames (selected coordinates) up to this size are read into memory in
            one pass; larger runs are read in particle slabs (one pass over the file each).

    Returns:
        Nested dict with the layout of the ``/analysis`` group: ``attrs`` (scalars), ``msd``,
        ``activity``, ``structure_factor`` (arrays; per-species arrays under ``species``).
    """
    path = os.fspath(path)
    with _open_read(path) as f:
        meta = _read_meta(f, path)
        idx, cyc, cpf = _stroboscopic_index(meta, path)
        dset = f["/particles/all/position/value"]
        all_frames = idx.size == dset.shape[0] and np.array_equal(idx, np.arange(idx.size))
        fr = _Frames(dset, _COMPONENTS[component], None if all_frames else idx, load_bytes=load_bytes)
        names = meta["species_names"]
        species = meta["species"]
        present = [int(s) for s in np.unique(species)]
        for s in present:
            if s >= len(names):
                raise AnalysisError(f"{path}: species index {s} has no entry in species_names {names}")
        nf = fr.shape[0]
        n_min, n_max = resolve_window(nf, transient, window)

        msd = StroboscopicMSD(component, chunk_bytes=chunk_bytes, load_bytes=load_bytes).compute(
            fr, species=species, n_min=n_min, n_max=n_max)
        act = Activity(component).compute(msd)
        d_all = np.asarray(act.delta2)
        rt = RelaxationTime(threshold).compute(d_all, cyc[: d_all.size] - cyc[0])
        op_seg = d_all[n_min:n_max]
        op = float(op_seg.mean()) if cpf == 1 else float("nan")
        op_sem = float(op_seg.std(ddof=1) / math.sqrt(op_seg.size)) if (cpf == 1 and op_seg.size > 1) else float("nan")

        sq_idx = _log_frames(nf, n_sq_frames) if sq_frames is None else [int(i) for i in sq_frames]
        for i in sq_idx:
            if not 0 <= i < nf:
                raise AnalysisError(f"sq_frames index {i} outside 0..{nf - 1}")
        sf = StructureFactor(k_max)
        sq_all, sq_sp = [], {names[s]: [] for s in present}
        for i in sq_idx:
            p = np.asarray(dset[int(idx[i])], dtype=float)
            sq_all.append(sf.compute(p, meta["box"]).S)
            for s in present:
                sq_sp[names[s]].append(sf.compute(p, meta["box"], species == s).S)
        k = np.arange(1, int(k_max) + 1)
        q = 2.0 * np.pi * k / meta["box"][1]

    empty = np.zeros((0, k.size))
    sq = {
        "k": k,
        "q": q,
        "frame": np.asarray(sq_idx, dtype=np.int64),
        "cycle": (cyc[sq_idx] - cyc[0]).astype(np.int64) if sq_idx else np.zeros(0, np.int64),
        "step": meta["step"][idx[sq_idx]] if sq_idx else np.zeros(0, np.int64),
        "all": np.asarray(sq_all) if sq_all else empty,
        "species": {nm: (np.asarray(v) if v else empty) for nm, v in sq_sp.items()},
    }
    a_all = np.asarray(act.activity)
    final_a = float(a_all[-1]) if a_all.size else float("nan")
    if sq_all:
        last = np.asarray(sq_all[-1])
        sq_peak_q, sq_peak_S = float(q[np.argmax(last)]), float(np.max(last))
    else:
        sq_peak_q = sq_peak_S = float("nan")
    try:
        from . import __version__ as pkg_version
    except Exception:  # pragma: no cover - the package is importable in practice
        pkg_version = "?"
    attrs = {
        "format_version": ANALYSIS_FORMAT,
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "package_version": str(pkg_version),
        "run_status": meta["status"],
        "component": component,
        "threshold": float(threshold),
        "k_max": int(k_max),
        "n_frames_used": int(nf),
        "first_step": int(meta["step"][idx[0]]),
        "last_step": int(meta["step"][idx[-1]]),
        "cycles_per_frame": int(cpf),
        "n_min": int(n_min),
        "n_max": int(n_max),
        "transient_cycles": int((cyc[n_min] - cyc[0])),
        "window_cycles": int(cyc[n_max] - cyc[n_min]),
        "n_particles": int(species.size),
        "phi": packing_fraction(meta["radius"], meta["box"]),
        "op": op,
        "op_sem": op_sem,
        "tau": rt.tau,
        "tau_status": rt.status,
        "tau_lower_bound": rt.lower_bound,
        "activity_defined": bool(act.defined),
        "final_activity": final_a,
        "sq_peak_q": sq_peak_q,
        "sq_peak_S": sq_peak_S,
        "species_names": list(names),
    }
    if cpf != 1:
        attrs["note"] = (f"frames are {cpf} cycles apart: lags and Δ²(n, 1) are per {cpf} cycles; "
                         "OP = Δ_s²(1 cycle) is not available (NaN)")
    return {
        "attrs": attrs,
        "msd": {
            "lag": msd.lags * cpf,
            "n_origins": np.asarray(msd.n_origins),
            "all": np.asarray(msd.msd),
            "species": {names[g]: np.asarray(v) for g, v in msd.species_msd.items()},
        },
        "activity": {
            "n": (cyc[: d_all.size] - cyc[0]).astype(np.int64),
            "delta2": d_all,
            "A": a_all,
            "species": {names[g]: np.asarray(msd.aging(1, g)) for g in msd.counts},
        },
        "structure_factor": sq,
    }


def _write_group(g: h5py.Group, d: dict) -> None:
    for key, val in d.items():
        if key == "attrs":
            for ak, av in val.items():
                if isinstance(av, (list, tuple)):
                    g.attrs[ak] = [str(x) for x in av]
                else:
                    g.attrs[ak] = av
        elif isinstance(val, dict):
            _write_group(g.create_group(key), val)
        else:
            g.create_dataset(key, data=np.asarray(val))


def write_analysis(path: str | os.PathLike, results: dict) -> None:
    """Store ``results`` (from :func:`compute_analysis`) as the file's ``/analysis`` group.

    An existing ``/analysis`` group is replaced; nothing else in the file is touched. The
    file is opened in append mode only for this write.
    """
    path = os.fspath(path)
    need = 2 * _results_bytes(results) + 65536  # raw data plus HDF5 bookkeeping, with room to spare
    free = free_bytes(os.path.dirname(os.path.abspath(path)))
    if free < need:  # a write that fails half-way could damage the run file's metadata
        raise AnalysisError(f"{path}: not enough free space to store the /analysis group (it needs about "
                            f"{need / 2**20:.3g} MiB, {free / 2**20:.3g} MiB free); the file was not changed")
    try:
        # no raw-data chunk cache: a failed write fails here, not later in a destructor
        f = h5py.File(path, "a", rdcc_nbytes=0)
    except OSError as exc:
        raise AnalysisError(
            f"{path}: cannot open for writing the /analysis group ({exc}); is the run still being "
            "written, or the file open elsewhere?"
        ) from exc
    with f:
        if "analysis" in f:
            del f["analysis"]
        try:
            _write_group(f.create_group("analysis"), results)
            f.flush()
        except OSError as exc:
            if "analysis" in f:  # no half-written analysis: the frames stay as they were
                del f["analysis"]
            raise AnalysisError(f"{path}: cannot write the /analysis group: {exc}") from None


def _results_bytes(results: dict) -> int:
    """Bytes of the arrays in a nested results mapping (what :func:`write_analysis` stores)."""
    total = 0
    for key, val in results.items():
        if isinstance(val, dict):
            total += _results_bytes(val)
        elif key != "attrs":
            total += int(np.asarray(val).nbytes)
    return total


def _read_group(g: h5py.Group) -> dict:
    out: dict = {"attrs": {k: _decode(v) for k, v in g.attrs.items()}}
    for key, item in g.items():
        out[key] = _read_group(item) if isinstance(item, h5py.Group) else np.asarray(item[()])
    return out


def load_analysis(path: str | os.PathLike) -> dict:
    """Read the ``/analysis`` group written by :func:`analyze_file` (same layout as
    :func:`compute_analysis` returns).

    Raises:
        AnalysisError: Not a readable file, or no ``/analysis`` group.
    """
    path = os.fspath(path)
    with _open_read(path) as f:
        if "analysis" not in f:
            raise AnalysisError(f"{path}: no /analysis group (run `taichi-gran analyze` first)")
        return _read_group(f["analysis"])


def _summary(path: str, res: dict) -> dict:
    a = res["attrs"]
    keys = ("phi", "op", "op_sem", "tau", "tau_status", "final_activity", "activity_defined",
            "sq_peak_q", "sq_peak_S", "n_frames_used", "n_min", "n_max", "run_status")
    out = {"path": path}
    out.update({k: a[k] for k in keys})
    return out


def analyze_file(
    path: str | os.PathLike,
    transient: int | None = None,
    window: int | None = None,
    k_max: int = 20,
    threshold: float = 0.1,
    component: str = "x",
    sq_frames: Sequence[int] | None = None,
    n_sq_frames: int = 6,
    write: bool = True,
) -> dict:
    """Analyse one run file and store the results in its ``/analysis`` group.

    Computes Δ_s²(m) (all particles and per species) over the stationary window, Δ²(n, 1)
    and A(n), OP = Δ_s²(1), τ (Δ²(τ, 1) = threshold) and S(0, q_y) at a few frames (see
    :func:`compute_analysis` for the arguments). The frames are read with the file open
    read-only; the file is opened for appending only to replace ``/analysis``.

    Args:
        path: The run file.
        transient: Frames skipped before the stationary window (default: half the run).
        window: Window length in frames (default: to the end).
        k_max: Largest k of S(0, q_y = 2πk/L_y).
        threshold: Δ² value defining τ (paper: 10⁻¹).
        component: MSD coordinate ('x', as in the paper).
        sq_frames: Frames where S is computed (default: ``n_sq_frames`` log-spaced).
        n_sq_frames: See ``sq_frames``.
        write: Store the results (False: only return the summary).

    Returns:
        Summary dict: path, phi, op, op_sem, tau, tau_status, final_activity,
        activity_defined, sq_peak_q, sq_peak_S (last S frame, all particles), n_frames_used,
        n_min, n_max, run_status.
    """
    path = os.fspath(path)
    res = compute_analysis(path, transient=transient, window=window, k_max=k_max, threshold=threshold,
                           component=component, sq_frames=sq_frames, n_sq_frames=n_sq_frames)
    if res["attrs"]["run_status"] == "running":
        warnings.warn(f"{path}: run is still 'running'; analysing the frames written so far", stacklevel=2)
    if write:
        write_analysis(path, res)
    return _summary(path, res)
