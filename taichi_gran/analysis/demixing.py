"""Composition order of the binary mixture: bands ⊥ drive, lanes ∥ drive, isotropic domains or mixed.

The drive F0 sin(ωt) acts along **y** on the driven (small) disks. The paper's stripes are
**bands perpendicular to the drive**: they run along x, so the composition is modulated along y and
the composition structure factor peaks on the q_y axis. **Lanes parallel to the drive** run along
y: the composition is modulated along x and the peak lies on the q_x axis. Isotropic domains
(droplets, a labyrinth) raise S_cc at low q in every direction. Sign convention of every
anisotropy below: **positive = modulated along y = bands ⊥ drive; negative = lanes ∥ drive.**

Labels σ_j = +1 (driven), −1 (passive), σ̄ their mean. Measures (``docs/physics.md``, "Demixing
measures and the stripe classifier"):

* S_cc(q) = |Σ_j (σ_j − σ̄) exp(i q·r_j)|² / [N (1 − σ̄²)] on the periodic box's reciprocal
  lattice q = 2π (k_x/L_x, k_y/L_y) (:class:`CompositionStructureFactor`). At equal numbers
  (σ̄ = 0) this is |Σ_j σ_j exp(i q·r_j)|² / N. The mean is subtracted so that the positions' own
  density structure does not leak in when σ̄ ≠ 0, and the normalisation makes a random
  relabelling give ⟨S_cc(q)⟩ = 1 at every q ≠ 0, whatever the composition. S_cc(0) = 0.
* a1 = [S_cc(0, q1) − S_cc(q1, 0)] / [S_cc(0, q1) + S_cc(q1, 0)] and a2, the same at 2 q1. q1 is
  the pattern's dominant axial wavenumber (the rule is in :class:`DemixingOrder`).
* Q2 = Σ S_cc(q) cos 2θ_q / Σ S_cc(q) over 0 < |q| ≤ q_c = 2π/λ_min. θ_q is the angle of q from
  the drive axis y, so cos 2θ_q = (q_y² − q_x²)/|q|².
* ℓ = 2π / ⟨|q|⟩_S, the S_cc-weighted mean |q| over the same disk: the domain size.
* Φ_band, Φ_lane: the slab-counting (Dzubiella–Löwen) like-minus-unlike fraction of the neighbours
  inside a thin rectangle along x (band) or along y (lane), minus its random-relabelling value.
* peak = max S_cc over the low-q disk, compared with the maximum random mixtures reach.

:func:`classify` turns these into one of :data:`CLASSES`; :func:`classify_seeds` combines seeds.
"""
from __future__ import annotations

import math
from collections import Counter
from typing import Any, Mapping, Sequence

import numpy as np
from scipy.spatial import cKDTree

from ..errors import AnalysisError
from ._compute import Compute, computed_property, read_only
from .stripes import fourier_modes

__all__ = [
    "CompositionStructureFactor",
    "DemixingOrder",
    "classify",
    "classify_seeds",
    "mixed_peak_threshold",
    "CLASSES",
    "A1_THRESHOLD",
    "Q2_THRESHOLD",
    "SLAB_THRESHOLD",
    "MIXED_QUANTILE",
    "ACTIVITY_THRESHOLD",
    "MAX_WAVELENGTH_RATIO",
]

#: The classes :func:`classify` returns.
CLASSES = ("absorbing", "mixed", "isotropic domains", "bands", "lanes")

#: A run is absorbing when its activity at the end, A_end, is below this.
ACTIVITY_THRESHOLD = 1e-4
#: The random-mixture quantile of the low-q peak below which a configuration counts as mixed.
MIXED_QUANTILE = 0.99
#: |a1| above which the dominant axial mode counts as oriented (docs/physics.md gives the measurements).
A1_THRESHOLD = 0.9
#: |Q2| above which the low-q ring counts as oriented (docs/physics.md gives the measurements).
Q2_THRESHOLD = 0.5
#: |Φ_band − Φ_lane| above which the slab counts agree with an orientation (docs/physics.md).
SLAB_THRESHOLD = 0.05
#: Stripes count as drive-selected only when λ*/L ≤ this (at least two periods; a single slab has 1).
MAX_WAVELENGTH_RATIO = 0.75


def _labels(driven: Any, n: int) -> np.ndarray:
    mask = np.asarray(driven)
    if mask.shape != (n,):
        raise AnalysisError(f"driven must have shape ({n},), got {mask.shape}")
    if mask.dtype != bool:
        raise AnalysisError(f"driven must be a bool mask, got dtype {mask.dtype}")
    if mask.all() or not mask.any():
        raise AnalysisError("composition order needs both species (the driven mask is all True or all False)")
    return np.where(mask, 1.0, -1.0)


def _positions_and_box(positions: Any, box: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    pos = np.asarray(positions, dtype=float)
    if pos.ndim != 2 or pos.shape[1] != 2:
        raise AnalysisError(f"positions must be (N, 2), got {pos.shape}")
    L = np.asarray(box, dtype=float)
    if L.shape != (2,) or not np.all(L > 0):
        raise AnalysisError(f"box must be (L_x, L_y) > 0, got {box}")
    return pos, L


def _wrap(x: np.ndarray, L: np.ndarray) -> np.ndarray:
    """x in [0, L) (np.mod can round up to exactly L)."""
    x = np.mod(x, L)
    return np.where(x >= L, x - L, x)


def _normalised_amplitude(sigma: np.ndarray) -> tuple[np.ndarray, float]:
    """(σ_j − σ̄) and the normaliser N (1 − σ̄²) of S_cc."""
    mean = float(sigma.mean())
    return sigma - mean, len(sigma) * (1.0 - mean * mean)


class CompositionStructureFactor(Compute):
    """S_cc(q) = |Σ_j (σ_j − σ̄) exp(i q·r_j)|² / [N (1 − σ̄²)] on the full reciprocal lattice.

    k_x = −K_x..K_x, k_y = −K_y..K_y, q = 2π (k_x/L_x, k_y/L_y) (rectangular boxes work). σ_j = +1
    for driven, −1 for passive disks; a random relabelling gives ⟨S_cc⟩ = 1 at q ≠ 0 and S_cc(0) = 0.

    Args:
        k_max: K, the largest |k| on both axes, or (K_x, K_y).
    """

    def __init__(self, k_max: int | Sequence[int] = 20):
        k = np.broadcast_to(np.asarray(k_max, dtype=int), (2,))
        if np.any(k < 1):
            raise AnalysisError(f"k_max must be >= 1, got {k_max}")
        self._K = (int(k[0]), int(k[1]))

    def compute(self, positions: Any, box: Sequence[float], driven: Any) -> "CompositionStructureFactor":
        """Compute S_cc of one configuration.

        Args:
            positions: (N, 2) positions (wrapped or unwrapped).
            box: (L_x, L_y).
            driven: (N,) bool, True for the driven species.

        Returns:
            self
        """
        pos, L = _positions_and_box(positions, box)
        amp, norm = _normalised_amplitude(_labels(driven, len(pos)))
        kx, ky = np.arange(-self._K[0], self._K[0] + 1), np.arange(-self._K[1], self._K[1] + 1)
        rho = fourier_modes(pos, L, kx, ky, weights=amp)  # Σ_j (σ_j − σ̄) exp(i q·r_j)
        self._S = read_only((rho.real**2 + rho.imag**2) / norm)
        self._qx, self._qy = read_only(2 * np.pi * kx / L[0]), read_only(2 * np.pi * ky / L[1])
        self._sigma_mean, self._n = float(np.mean(np.where(np.asarray(driven), 1.0, -1.0))), len(pos)
        return self

    @computed_property
    def S(self) -> np.ndarray:
        """(2K_x+1, 2K_y+1) S_cc(q_x, q_y): rows k_x = −K_x..K_x, columns k_y = −K_y..K_y."""
        return self._S

    @computed_property
    def qx(self) -> np.ndarray:
        """(2K_x+1,) q_x = 2πk_x/L_x."""
        return self._qx

    @computed_property
    def qy(self) -> np.ndarray:
        """(2K_y+1,) q_y = 2πk_y/L_y."""
        return self._qy

    @computed_property
    def mean_label(self) -> float:
        """σ̄ = (N_driven − N_passive)/N."""
        return self._sigma_mean

    @computed_property
    def n_particles(self) -> int:
        """N."""
        return self._n


def _axial_modes(coord: np.ndarray, length: float, amp: np.ndarray, norm: float, k: np.ndarray) -> np.ndarray:
    """S_cc at q = 2πk/length along one axis (coord: that axis's coordinate of every disk)."""
    phase = np.exp(1j * np.outer(np.mod(coord, length), 2 * np.pi * k / length))  # (N, len(k))
    rho = amp @ phase
    return (rho.real**2 + rho.imag**2) / norm


def _slab_counts(pos: np.ndarray, L: np.ndarray, sigma: np.ndarray, long_axis: int,
                 half_length: float, half_width: float) -> float:
    """⟨(n_like − n_unlike)/(n_like + n_unlike)⟩ over the disks with a neighbour in the rectangle.

    The rectangle |Δ_long| ≤ half_length, |Δ_other| ≤ half_width (minimum image) becomes the square
    Chebyshev ball of radius half_width once the long axis is scaled by half_width/half_length, which
    is what the periodic cKDTree searches.
    """
    scale = np.ones(2)
    scale[long_axis] = half_width / half_length
    box = L * scale
    tree = cKDTree(_wrap(pos * scale, box), boxsize=box)
    pairs = tree.query_pairs(half_width, p=np.inf, output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    like = (sigma[i] == sigma[j]).astype(float)
    n = len(pos)
    n_all = np.bincount(i, minlength=n) + np.bincount(j, minlength=n)
    n_like = np.bincount(i, like, minlength=n) + np.bincount(j, like, minlength=n)
    has = n_all > 0
    if not has.any():
        raise AnalysisError("no disk has a neighbour inside the slab rectangle: make it larger")
    return float(np.mean((2 * n_like[has] - n_all[has]) / n_all[has]))


def _slab_baseline(sigma: np.ndarray) -> float:
    """The exact random-relabelling mean of (n_like − n_unlike)/n for one disk.

    Relabelling at random (a permutation of the labels), a disk of species s has each of its n
    neighbours like with probability (N_s − 1)/(N − 1), whatever n: the mean is
    Σ_s (N_s/N) (2 N_s − N − 1)/(N − 1) (σ̄² for large N, 0 at equal numbers up to −1/(N − 1)).
    """
    n = len(sigma)
    counts = np.array([np.sum(sigma > 0), np.sum(sigma < 0)], dtype=float)
    return float(np.sum(counts / n * (2 * counts - n - 1) / (n - 1)))


class DemixingOrder(Compute):
    """Composition order of one configuration: a1, a2, Q2, ℓ, slab band/lane parameters, low-q peak.

    Signs (all of them): **> 0 = composition modulated along y = bands ⊥ drive** (the paper's
    stripes); **< 0 = modulated along x = lanes ∥ drive**. The drive is along y.

    * **q1 and a1.** The axial modes compared are matched in |q|: along the box's shorter side L_s
      (reciprocal spacing 2π/L_s, the coarser one) q_k = 2πk/L_s, k = 1..⌊L_s/λ_min⌋; along the
      longer side L_l the mode k' = round(k L_l/L_s) nearest to q_k (exact when L_l/L_s is an
      integer, as for 2:1; the mismatch is at most π/L_l). q1 is the q_k of the largest
      S_cc(0, q_k) + S_cc(q_k, 0), the dominant axial wavenumber, and
      a1 = [S_cc(0, q1) − S_cc(q1, 0)] / [S_cc(0, q1) + S_cc(q1, 0)] ∈ [−1, 1]. Choosing q1 by the
      sum does not bias the ratio: for a random mixture the two S_cc are independent and
      exponential, their sum is independent of their ratio, and a1 is uniform on [−1, 1].
      a2 is the same at k → 2k (the second harmonic; a 50:50 square wave has none).
    * **Q2** = Σ S_cc(q) (q_y² − q_x²)/|q|² / Σ S_cc(q) over 0 < |q| ≤ q_c = 2π/λ_min: +1 for pure
      y-modulation, −1 for pure x-modulation, 0 for a pattern symmetric under x ↔ y.
    * **ℓ** = 2π / ⟨|q|⟩, the S_cc-weighted mean over the same disk (a random mixture's flat S_cc
      gives ℓ ≈ 3λ_min/2, the floor).
    * **λ*** = 2π/q1 and λ*/L, L the box side along the modulation (y when a1 ≥ 0, else x): a
      single box-spanning slab has λ*/L = 1.
    * **Φ_band, Φ_lane**: for each disk, n_like and n_unlike neighbours within the rectangle
      |Δx| ≤ slab_length/2, |Δy| ≤ slab_half_width (band: elongated along x, ⊥ drive) or with x and y
      exchanged (lane); Φ = ⟨(n_like − n_unlike)/(n_like + n_unlike)⟩ minus its exact random-relabelling
      value (:func:`_slab_baseline`). slab_anisotropy = Φ_band − Φ_lane.
    * **peak** = max S_cc over the low-q disk; n_modes = the number of independent low-q modes
      (half the disk: S_cc(−q) = S_cc(q)), which sets the random-mixture band of the peak
      (:func:`mixed_peak_threshold`).

    Args:
        wavelength_min: λ_min, the shortest wavelength counted as a pattern (default 4 d, beyond the
            first neighbour shells, so local packing does not count).
        slab_length: the rectangle's length ℓ_long (default 6 d).
        slab_half_width: the rectangle's half-width across (default 0.6 d: about one disk row).
    """

    def __init__(self, wavelength_min: float = 4.0, slab_length: float = 6.0, slab_half_width: float = 0.6):
        if not wavelength_min > 0:
            raise AnalysisError(f"wavelength_min must be > 0, got {wavelength_min}")
        if not (slab_length > 0 and slab_half_width > 0):
            raise AnalysisError(f"slab_length and slab_half_width must be > 0, got {slab_length}, {slab_half_width}")
        self._lam = float(wavelength_min)
        self._slab = (float(slab_length), float(slab_half_width))

    def compute(self, positions: Any, box: Sequence[float], driven: Any) -> "DemixingOrder":
        """Compute every measure of one configuration.

        Args:
            positions: (N, 2) positions (wrapped or unwrapped).
            box: (L_x, L_y).
            driven: (N,) bool, True for the driven species.

        Returns:
            self
        """
        pos, L = _positions_and_box(positions, box)
        sigma = _labels(driven, len(pos))
        if not self._slab[0] < L.min():
            raise AnalysisError(f"slab_length {self._slab[0]} must be shorter than the box {tuple(L)}")
        k_low = np.floor(L / self._lam).astype(int)
        if np.any(k_low < 1):
            raise AnalysisError(f"box {tuple(L)} is shorter than wavelength_min = {self._lam}: no low-q mode")

        # the low-q disk of the full map
        sf = CompositionStructureFactor(tuple(k_low)).compute(pos, L, driven)
        qx, qy = np.meshgrid(sf.qx, sf.qy, indexing="ij")
        q2 = qx**2 + qy**2
        qc = 2 * np.pi / self._lam
        disk = (q2 > 0) & (q2 <= qc**2 * (1 + 1e-12))
        w, qd = sf.S[disk], np.sqrt(q2[disk])
        total = float(np.sum(w))
        self._Q2 = float(np.sum(w * (qy[disk] ** 2 - qx[disk] ** 2) / q2[disk]) / total)
        self._ell = float(2 * np.pi * total / np.sum(w * qd))
        i_peak = int(np.argmax(w))
        self._peak, self._peak_q = float(w[i_peak]), float(qd[i_peak])
        self._n_modes = int(disk.sum()) // 2

        # matched axial modes: k on the shorter side, k' nearest in |q| on the longer side, up to 2 k_low
        short = int(np.argmin(L))  # 0 = x, 1 = y; a square box takes x (either gives the same k)
        long_ = 1 - short
        k_short = np.arange(1, 2 * k_low[short] + 1)
        k_long = np.maximum(1, np.rint(k_short * L[long_] / L[short]).astype(int))
        k_axis = np.empty((2, k_short.size), dtype=int)
        k_axis[short], k_axis[long_] = k_short, k_long
        amp, norm = _normalised_amplitude(sigma)
        s_y = _axial_modes(pos[:, 1], L[1], amp, norm, k_axis[1])  # S_cc(0, q_y)
        s_x = _axial_modes(pos[:, 0], L[0], amp, norm, k_axis[0])  # S_cc(q_x, 0)
        n_low = int(k_low[short])
        i1 = int(np.argmax(s_y[:n_low] + s_x[:n_low]))  # the dominant wavenumber's index; 2 q1 is 2 i1 + 1
        self._a1 = self._contrast(s_y[i1], s_x[i1])
        self._a2 = self._contrast(s_y[2 * i1 + 1], s_x[2 * i1 + 1])
        self._q1 = float(2 * np.pi * k_short[i1] / L[short])
        self._q_axis = read_only(2 * np.pi * k_short[:n_low] / L[short])
        self._s_y, self._s_x = read_only(s_y[:n_low].copy()), read_only(s_x[:n_low].copy())
        along = 1 if self._a1 >= 0 else 0  # the modulation axis
        self._wavelength = 2 * np.pi / self._q1
        self._wavelength_ratio = float(self._wavelength / L[along])

        half_length, half_width = self._slab[0] / 2, self._slab[1]
        baseline = _slab_baseline(sigma)
        self._phi_band = _slab_counts(pos, L, sigma, 0, half_length, half_width) - baseline
        self._phi_lane = _slab_counts(pos, L, sigma, 1, half_length, half_width) - baseline
        self._baseline = baseline
        self._box = (float(L[0]), float(L[1]))
        self._sigma_mean = float(sigma.mean())
        return self

    @staticmethod
    def _contrast(s_along_y: float, s_along_x: float) -> float:
        total = s_along_y + s_along_x
        return float((s_along_y - s_along_x) / total) if total > 0 else 0.0

    @computed_property
    def a1(self) -> float:
        """a1 ∈ [−1, 1] at the dominant axial wavenumber q1 (> 0: modulated along y, bands ⊥ drive)."""
        return self._a1

    @computed_property
    def a2(self) -> float:
        """a2 ∈ [−1, 1], the same contrast at 2 q1."""
        return self._a2

    @computed_property
    def q1(self) -> float:
        """q1, the dominant axial wavenumber (on the shorter side's reciprocal spacing)."""
        return self._q1

    @computed_property
    def wavelength(self) -> float:
        """λ* = 2π/q1."""
        return self._wavelength

    @computed_property
    def wavelength_ratio(self) -> float:
        """λ*/L with L the box side along the modulation (y if a1 ≥ 0, else x); 1 for a single slab."""
        return self._wavelength_ratio

    @computed_property
    def q_axis(self) -> np.ndarray:
        """(K,) the matched axial wavenumbers q_k = 2πk/L_s, k = 1..⌊L_s/λ_min⌋."""
        return self._q_axis

    @computed_property
    def s_y(self) -> np.ndarray:
        """(K,) S_cc(0, q_k) (modulation along y, bands ⊥ drive)."""
        return self._s_y

    @computed_property
    def s_x(self) -> np.ndarray:
        """(K,) S_cc(q_k, 0) at the matched modes (modulation along x, lanes ∥ drive)."""
        return self._s_x

    @computed_property
    def Q2(self) -> float:
        """Q2 ∈ [−1, 1] = Σ S_cc cos 2θ_q / Σ S_cc over 0 < |q| ≤ 2π/λ_min, θ_q from y (> 0: bands)."""
        return self._Q2

    @computed_property
    def domain_size(self) -> float:
        """ℓ = 2π/⟨|q|⟩_S over the low-q disk (d)."""
        return self._ell

    @computed_property
    def peak(self) -> float:
        """max S_cc over the low-q disk (random mixtures: see :func:`mixed_peak_threshold`)."""
        return self._peak

    @computed_property
    def peak_q(self) -> float:
        """|q| of :attr:`peak`."""
        return self._peak_q

    @computed_property
    def n_modes(self) -> int:
        """Independent low-q modes (half of 0 < |q| ≤ 2π/λ_min; S_cc(−q) = S_cc(q))."""
        return self._n_modes

    @computed_property
    def phi_band(self) -> float:
        """Φ_band: slab order in a rectangle along x (⊥ drive), random-relabelling baseline subtracted."""
        return self._phi_band

    @computed_property
    def phi_lane(self) -> float:
        """Φ_lane: the same in a rectangle along y (∥ drive)."""
        return self._phi_lane

    @computed_property
    def slab_anisotropy(self) -> float:
        """Φ_band − Φ_lane (> 0: bands ⊥ drive)."""
        return self._phi_band - self._phi_lane

    @computed_property
    def slab_baseline(self) -> float:
        """The random-relabelling value subtracted from both Φ."""
        return self._baseline

    @computed_property
    def box(self) -> tuple[float, float]:
        """(L_x, L_y)."""
        return self._box

    @computed_property
    def mean_label(self) -> float:
        """σ̄ = (N_driven − N_passive)/N."""
        return self._sigma_mean

    def summary(self) -> dict[str, float]:
        """The scalar measures as a dict (what :func:`classify` and tables take)."""
        names = ("a1", "a2", "q1", "wavelength", "wavelength_ratio", "Q2", "domain_size", "peak", "peak_q",
                 "n_modes", "phi_band", "phi_lane", "slab_anisotropy", "slab_baseline", "mean_label")
        return {name: getattr(self, name) for name in names}


def mixed_peak_threshold(n_modes: int, quantile: float = MIXED_QUANTILE) -> float:
    """The ``quantile`` of the low-q peak of random mixtures with ``n_modes`` independent low-q modes.

    For random labels each S_cc(q) is exponentially distributed with mean 1 (|ρ_q|² of a sum of many
    random phasors), independently for the n_modes independent q, so
    P(max ≤ t) = (1 − e^(−t))^n_modes and t = −ln(1 − quantile^(1/n_modes)). The paper's box
    (61.2 d, λ_min = 4 d) has 380 modes: t = 10.5 at 99 % (``docs/physics.md`` checks this against
    sampled mixtures).
    """
    if not 0 < quantile < 1:
        raise AnalysisError(f"quantile must be in (0, 1), got {quantile}")
    if int(n_modes) < 1:
        raise AnalysisError(f"n_modes must be >= 1, got {n_modes}")
    return float(-math.log(-math.expm1(math.log(quantile) / int(n_modes))))


def _measure(measures: DemixingOrder | Mapping[str, float], name: str) -> float:
    if isinstance(measures, DemixingOrder):
        return getattr(measures, name)
    try:
        return measures[name]
    except KeyError:
        raise AnalysisError(f"classify: the measures lack {name!r} (pass DemixingOrder.summary())") from None


def classify(measures: DemixingOrder | Mapping[str, float], activity_end: float, *,
             activity_threshold: float = ACTIVITY_THRESHOLD, peak_threshold: float | None = None,
             a1_threshold: float = A1_THRESHOLD, q2_threshold: float = Q2_THRESHOLD,
             slab_threshold: float = SLAB_THRESHOLD) -> str:
    """One of :data:`CLASSES` for a run, from its last frame's measures and its final activity.

    Rules, in order:

    1. ``"absorbing"`` when activity_end < activity_threshold (A_end, the caller's Eq. 2 activity at
       the end of the run; default 10⁻⁴).
    2. ``"mixed"`` when the low-q peak of S_cc stays inside the random-mixture band:
       peak ≤ peak_threshold (default :func:`mixed_peak_threshold` of the measures' n_modes, the
       99 % quantile of random mixtures).
    3. ``"bands"`` (⊥ drive, the paper's stripes) when a1 > a1_threshold, Q2 > q2_threshold and the
       slab anisotropy Φ_band − Φ_lane > slab_threshold; ``"lanes"`` (∥ drive) when all three are
       below the negated thresholds. Defaults: 0.9, 0.5, 0.05 (why: ``docs/physics.md``).
    4. ``"isotropic domains"`` otherwise (segregated, but no consistent orientation).

    A single snapshot cannot tell a coarsening end state (one box-spanning slab) from drive-selected
    stripes; :func:`classify_seeds` adds that rule.

    Args:
        measures: a computed :class:`DemixingOrder` or its :meth:`~DemixingOrder.summary` (the box
            enters through n_modes).
        activity_end: A at the end of the run.
    """
    if not activity_end >= activity_threshold:  # NaN activity counts as absorbing: nothing moved
        return "absorbing"
    if peak_threshold is None:
        peak_threshold = mixed_peak_threshold(int(_measure(measures, "n_modes")))
    if not _measure(measures, "peak") > peak_threshold:
        return "mixed"
    a1, q2, slab = (_measure(measures, n) for n in ("a1", "Q2", "slab_anisotropy"))
    if a1 > a1_threshold and q2 > q2_threshold and slab > slab_threshold:
        return "bands"
    if a1 < -a1_threshold and q2 < -q2_threshold and slab < -slab_threshold:
        return "lanes"
    return "isotropic domains"


def classify_seeds(classes: Sequence[str], wavelength_ratios: Sequence[float], *,
                   max_wavelength_ratio: float = MAX_WAVELENGTH_RATIO) -> str:
    """The class of a state point from its seeds' :func:`classify` results.

    ``"bands"`` or ``"lanes"`` only when every seed has that class and every seed's λ*/L
    (:attr:`DemixingOrder.wavelength_ratio`, the dominant wavelength over the box side along the
    modulation) is ≤ max_wavelength_ratio (default 0.75: two or more periods pass, λ*/L ≤ 1/2; the
    single box-spanning slab, λ*/L = 1, does not). The slab is where isotropic coarsening ends in a
    small periodic box (its interface, 2L, is within 3 % of a disk's, 2.06 L, at the paper's
    composition), so slab-only evidence is not drive selection. Otherwise the stripe seeds count as
    ``"isotropic domains"`` and the majority class is returned (ties: isotropic domains, then mixed,
    then absorbing).
    """
    classes = list(classes)
    ratios = np.asarray(wavelength_ratios, dtype=float)
    if not classes or ratios.shape != (len(classes),):
        raise AnalysisError(f"classify_seeds: {len(classes)} classes and {ratios.shape} ratios; need one per seed")
    unknown = set(classes) - set(CLASSES)
    if unknown:
        raise AnalysisError(f"classify_seeds: unknown classes {sorted(unknown)}; expected {CLASSES}")
    if classes[0] in ("bands", "lanes") and all(c == classes[0] for c in classes) \
            and np.all(ratios <= max_wavelength_ratio):
        return classes[0]
    demoted = ["isotropic domains" if c in ("bands", "lanes") else c for c in classes]
    counts = Counter(demoted)
    return max(("isotropic domains", "mixed", "absorbing"), key=lambda c: counts[c])
