"""The stroboscopic mean-square displacement, Eq. (1) of Möbius & Heussinger: :class:`StroboscopicMSD`.

Δ²(n, m) = (1/N) Σ_i [x_i(t_n + t_m) − x_i(t_n)]² at time origin t_n = nT and lag t_m = mT, and
the stationary Δ_s²(m) over a window of origins after a transient (:func:`resolve_window`).
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np
import scipy.fft as _sfft

from ..errors import AnalysisError
from ._compute import Compute, computed_property, read_only
from ._frames import DEFAULT_CHUNK_BYTES, DEFAULT_LOAD_BYTES, Frames, component_axes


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


def _selection(n: int, species: np.ndarray | None, mask: np.ndarray | None) -> tuple[np.ndarray, list, dict]:
    """(labels, groups, counts): per-particle group labels (see :func:`_labels_from`), the groups
    present, and the number of selected particles in each."""
    labels = _labels_from(n, species, mask)
    groups = [int(g) for g in np.unique(labels[labels >= 0])]
    return labels, groups, {g: int(np.sum(labels == g)) for g in groups}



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


class StroboscopicMSD(Compute):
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

    def __init__(self, component: str = "x", method: str = "fft", chunk_bytes: int = DEFAULT_CHUNK_BYTES,
                 load_bytes: int = None):
        self._comps = component_axes(component)
        if method not in ("fft", "direct"):
            raise ValueError(f"method must be 'fft' or 'direct', got {method!r}")
        self._component = component
        self._method = method
        self._chunk_bytes = int(chunk_bytes)
        self._load_bytes = DEFAULT_LOAD_BYTES if load_bytes is None else int(load_bytes)
        self._frames: Frames | None = None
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
        fr = Frames(frames, self._comps, load_bytes=self._load_bytes)
        nf, n, _ = fr.shape
        if nf < 1:
            raise AnalysisError("frames are empty")
        n_max = nf - 1 if n_max is None else int(n_max)
        n_min = int(n_min)
        if not 0 <= n_min <= n_max <= nf - 1:
            raise AnalysisError(f"window [{n_min}, {n_max}] outside frames 0..{nf - 1}")
        labels, groups, counts = _selection(n, species, mask)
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
        pos = np.searchsorted(comp_lags, lags_arr)
        n_orig = (L - lags_arr).astype(np.int64)
        per = {g: sums[g][pos] / (counts[g] * n_orig) for g in groups}
        ntot = sum(counts.values())
        self._msd = read_only(sum(sums[g][pos] for g in groups) / (ntot * n_orig))
        self._species_msd = {g: read_only(v) for g, v in per.items()} if species is not None else {}
        self._lags = read_only(lags_arr)
        self._n_origins = read_only(n_orig)
        self._use_selection(fr, species, labels, groups, counts)
        self._window = (n_min, n_max)
        return self

    def _use_selection(self, fr: Frames, species, labels: np.ndarray, groups: list, counts: dict) -> None:
        """Keep the frames and particle selection that :meth:`aging` and :meth:`delta2` read."""
        self._frames = fr
        self._labels = labels
        self._groups = groups
        self._counts = counts
        self._has_species = species is not None
        self._aging_cache = {}

    def _select(self, frames: Any, species: np.ndarray | None = None, mask: np.ndarray | None = None) -> None:
        """Only set up the frames and the particle selection (no pass over the frames), for
        :meth:`_aging` without a :meth:`compute` (what :class:`~taichi_gran.analysis.Activity` needs)."""
        fr = Frames(frames, self._comps, load_bytes=self._load_bytes)
        labels, groups, counts = _selection(fr.shape[1], species, mask)
        self._use_selection(fr, species, labels, groups, counts)

    # -- results -----------------------------------------------------------------------------
    @computed_property
    def lags(self) -> np.ndarray:
        """(M,) lags m (in frames = cycles) of :attr:`msd`."""
        return self._lags

    @computed_property
    def msd(self) -> np.ndarray:
        """(M,) Δ_s²(m), all selected particles."""
        return self._msd

    @computed_property
    def species_msd(self) -> dict:
        """{species index: (M,) Δ_s²(m) of that species} (empty without ``species``)."""
        return dict(self._species_msd)

    @computed_property
    def n_origins(self) -> np.ndarray:
        """(M,) number of time origins L − m averaged at each lag."""
        return self._n_origins

    @computed_property
    def window(self) -> tuple[int, int]:
        """(n_min, n_max) of the stationary average."""
        return self._window

    @computed_property
    def n_frames(self) -> int:
        """F."""
        return self._frames.shape[0]

    @computed_property
    def counts(self) -> dict:
        """{species index (0 without species): number of selected particles}."""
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
        _ = self.n_frames  # (refuses before compute())
        return self._aging(m, species)

    def _aging(self, m: int, species: int | None) -> np.ndarray:
        """:meth:`aging` on the frames and selection set up (by :meth:`compute` or :meth:`_select`)."""
        nf = self._frames.shape[0]
        key = self._group_key(species)
        m = int(m)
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
        return read_only(self._combine(self._aging_cache[m], key))

    def delta2(self, n: Any, m: Any, species: int | None = None) -> np.ndarray:
        """Δ²(n, m) for arbitrary (broadcast) origins n and lags m; NaN where n + m >= F.

        Args:
            n: Origin(s) (frame index).
            m: Lag(s).
            species: Restrict to one species index.

        Returns:
            Array of the broadcast shape of n and m.
        """
        nf = self.n_frames
        key = self._group_key(species)
        n_arr, m_arr = np.broadcast_arrays(np.asarray(n, dtype=np.int64), np.asarray(m, dtype=np.int64))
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
        nf = self.n_frames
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
