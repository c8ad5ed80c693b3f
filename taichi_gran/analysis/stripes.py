"""Segregation patterns: the 2D structure factor S(q) and a stripe order parameter (Figs. 6, 7).

The paper's driven (small) particles segregate from the passive ones into stripes
*perpendicular* to the drive (the drive is along y, so the stripes run along x and the
composition is modulated along y). Its Fig. 7 shows this as a low-q peak of
S(q_x = 0, q_y). A peak there alone does not tell stripes from isotropic domains (compact
blobs or a labyrinth also raise S at low q, in every direction), so the order parameter here
compares the two axes:

* ``ratio`` Ψ = max_k S(0, 2πk/L_y) / max_k S(2πk/L_x, 0) over the low-q modes
  1 ≤ k ≤ L/λ_min (wavelengths ≥ λ_min, default 4 d): ≫ 1 for stripes perpendicular to the
  drive, ≈ 1 for isotropic domains, ≪ 1 for lanes parallel to the drive;
* ``anisotropy`` a = Σ S(q) (q_y² − q_x²)/|q|² / Σ S(q) over every reciprocal vector with
  0 < |q| ≤ 2π/λ_min: +1 for pure y-modulation, 0 for an isotropic pattern (exactly 0 for
  one symmetric under x ↔ y in a square box), −1 for pure x-modulation. It is bounded and
  uses every low-q mode, so it fluctuates less than the ratio of two maxima.

S(q) = |Σ_j exp(i q·r_j)|² / N_s over the N_s particles selected (by default the driven
species), q = 2π (k_x/L_x, k_y/L_y) on the periodic box's reciprocal lattice, so wrapped and
unwrapped positions give the same values.
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from ._compute import Compute, computed_property, read_only  # the analysis classes' pattern

__all__ = ["StructureFactor2D", "StripeOrder", "fourier_modes"]


def fourier_modes(positions: np.ndarray, box: np.ndarray, kx: np.ndarray, ky: np.ndarray,
                  weights: np.ndarray | None = None) -> np.ndarray:
    """ρ[k_x, k_y] = Σ_j w_j exp(i q·r_j), q = 2π (k_x/L_x, k_y/L_y), on the box's reciprocal lattice.

    The positions are wrapped first (exact for reciprocal vectors; keeps the phases accurate), and the sum over
    particles is one matrix product of the x and y phase factors.
    """
    r = np.mod(positions, box)
    ex = np.exp(1j * np.outer(2 * np.pi * kx / box[0], r[:, 0]))  # (len kx, N)
    if weights is not None:
        ex = ex * weights
    ey = np.exp(1j * np.outer(r[:, 1], 2 * np.pi * ky / box[1]))  # (N, len ky)
    return ex @ ey


class StructureFactor2D(Compute):
    """S(q) on the reciprocal lattice, k_x = −K..K, k_y = 0..K (S(−q) = S(q) fills the other half).

    Args:
        k_max: K, the largest |k_x| and k_y.
    """

    def __init__(self, k_max: int = 20):
        if int(k_max) < 1:
            raise ValueError(f"k_max must be >= 1, got {k_max}")
        self._K = int(k_max)
        self._S = None

    def compute(self, positions: Any, box: Sequence[float], mask: np.ndarray | None = None) -> "StructureFactor2D":
        """Compute S(q) of one configuration.

        Args:
            positions: (N, 2) positions (wrapped or unwrapped).
            box: (L_x, L_y).
            mask: (N,) bool, the particles included (e.g. the driven species).

        Returns:
            self
        """
        pos = np.asarray(positions, dtype=float)
        if pos.ndim != 2 or pos.shape[1] != 2:
            raise ValueError(f"positions must be (N, 2), got {pos.shape}")
        if mask is not None:
            pos = pos[np.asarray(mask, dtype=bool)]
        if len(pos) == 0:
            raise ValueError("no particles selected for the structure factor")
        L = np.asarray(box, dtype=float)
        K = self._K
        kx, ky = np.arange(-K, K + 1), np.arange(0, K + 1)
        rho = fourier_modes(pos, L, kx, ky)
        self._S = read_only((rho.real**2 + rho.imag**2) / len(pos))
        self._qx, self._qy = read_only(2 * np.pi * kx / L[0]), read_only(2 * np.pi * ky / L[1])
        self._n = len(pos)
        return self

    @computed_property
    def S(self) -> np.ndarray:
        """(2K+1, K+1) S(q_x, q_y), rows k_x = −K..K, columns k_y = 0..K (S(0, 0) = N_s)."""
        return self._S

    @computed_property
    def qx(self) -> np.ndarray:
        """(2K+1,) q_x = 2πk_x/L_x."""
        return self._qx

    @computed_property
    def qy(self) -> np.ndarray:
        """(K+1,) q_y = 2πk_y/L_y."""
        return self._qy

    @computed_property
    def n_particles(self) -> int:
        """N_s."""
        return self._n

    @computed_property
    def full_map(self) -> np.ndarray:
        """(2K+1, 2K+1) S on k_y = −K..K too (by S(−q) = S(q)), rows k_y, columns k_x: an image."""
        upper = self._S.T  # rows k_y = 0..K, columns k_x = −K..K
        lower = upper[:0:-1, ::-1]  # k_y = −K..−1 from S(−q) = S(q)
        return np.vstack([lower, upper])


class StripeOrder(Compute):
    """Stripe order parameter of the driven species' pattern (module docstring).

    Args:
        wavelength_min: λ_min, the shortest wavelength counted as a pattern (default 4 d, longer
            than the first neighbour shell at ~1.1 d, so local packing does not count).
    """

    def __init__(self, wavelength_min: float = 4.0):
        if not wavelength_min > 0:
            raise ValueError(f"wavelength_min must be > 0, got {wavelength_min}")
        self._lam = float(wavelength_min)
        self._ratio = None

    def compute(self, positions: Any, box: Sequence[float], mask: np.ndarray | None = None) -> "StripeOrder":
        """Compute Ψ and a for one configuration (arguments as :meth:`StructureFactor2D.compute`)."""
        L = np.asarray(box, dtype=float)
        k_low = np.maximum(1, np.floor(L / self._lam).astype(int))  # low-q modes along x and y
        sf = StructureFactor2D(int(k_low.max())).compute(positions, L, mask)
        S, K = sf.S, int(k_low.max())
        s_y = S[K, 1 : k_low[1] + 1]  # k_x = 0, k_y = 1..k_low_y
        s_x = S[K + 1 : K + 1 + k_low[0], 0]  # k_y = 0, k_x = 1..k_low_x
        qx, qy = np.meshgrid(sf.qx, sf.qy, indexing="ij")
        q2 = qx**2 + qy**2
        qc = 2 * np.pi / self._lam
        # the half plane k_y >= 0 without double-counting the k_y = 0 row's ±k_x pair and without q = 0
        keep = (q2 > 0) & (q2 <= qc**2 * (1 + 1e-12)) & ~((qy == 0) & (qx < 0))
        w = S[keep]
        self._anis = float(np.sum(w * (qy[keep] ** 2 - qx[keep] ** 2) / q2[keep]) / np.sum(w))
        self._ratio = float(s_y.max() / s_x.max()) if s_x.max() > 0 else float("inf")
        self._sy, self._sx = read_only(s_y.copy()), read_only(s_x.copy())
        self._peak_y = float(sf.qy[1 + int(np.argmax(s_y))])
        return self

    @computed_property
    def ratio(self) -> float:
        """Ψ = max S(0, q_y) / max S(q_x, 0) over the low-q modes."""
        return self._ratio

    @computed_property
    def anisotropy(self) -> float:
        """a ∈ [−1, 1], the S-weighted mean of (q_y² − q_x²)/|q|² over 0 < |q| ≤ 2π/λ_min."""
        return self._anis

    @computed_property
    def s_y(self) -> np.ndarray:
        """S(0, 2πk/L_y) for the low-q k = 1.. ."""
        return self._sy

    @computed_property
    def s_x(self) -> np.ndarray:
        """S(2πk/L_x, 0) for the low-q k = 1.. ."""
        return self._sx

    @computed_property
    def peak_qy(self) -> float:
        """q_y of the largest low-q S(0, q_y): the stripes' wavelength is 2π/peak_qy."""
        return self._peak_y
