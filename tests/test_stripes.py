"""The stripe order parameter on synthetic patterns whose answers are known exactly or by symmetry."""
import numpy as np
import pytest

from taichi_gran.analysis.stripes import StripeOrder, StructureFactor2D

M = 48  # a 48 x 48 square lattice of unit spacing in a 48 x 48 box


@pytest.fixture(scope="module")
def lattice():
    i, j = np.meshgrid(np.arange(M), np.arange(M), indexing="ij")
    return np.column_stack([i.ravel() + 0.5, j.ravel() + 0.5]), (float(M), float(M))


def test_stripes_perpendicular_to_the_drive_give_a_large_ratio(lattice):
    pos, box = lattice
    mask = np.sin(2 * np.pi * 3 * pos[:, 1] / M) > 0  # three stripes along x, modulated along y
    so = StripeOrder().compute(pos, box, mask)
    # a square wave of 3 periods: all weight at k_y = 3 (and odd harmonics); S(q_x, 0) vanishes on the lattice
    # exactly, up to the round-off of a sum of ~10³ unit phasors (|Σ| ~ N ε ~ 1e-13: S ~ 1e-26)
    assert so.s_x.max() < 1e-20 * so.s_y.max()
    assert so.anisotropy == pytest.approx(1.0, abs=1e-12)
    assert so.peak_qy == pytest.approx(2 * np.pi * 3 / M)
    ns = mask.sum()  # the k_y = 3 mode equals the direct sum over the stripe particles
    expected = abs(np.sum(np.exp(2j * np.pi * 3 * pos[mask, 1] / M))) ** 2 / ns
    assert so.s_y[2] == pytest.approx(expected, rel=1e-12)


def test_lanes_along_the_drive_give_the_inverse(lattice):
    pos, box = lattice
    mask = np.sin(2 * np.pi * 3 * pos[:, 0] / M) > 0
    so = StripeOrder().compute(pos, box, mask)
    assert so.s_y.max() < 1e-20 * so.s_x.max()  # the same lattice identity, along the other axis
    assert so.ratio < 1e-20
    assert so.anisotropy == pytest.approx(-1.0, abs=1e-12)


def test_a_round_blob_is_isotropic(lattice):
    """A disk-shaped domain centred in a square box is symmetric under x <-> y: ratio 1 and anisotropy 0."""
    pos, box = lattice
    mask = np.hypot(pos[:, 0] - M / 2, pos[:, 1] - M / 2) < 0.3 * M
    so = StripeOrder().compute(pos, box, mask)
    assert so.s_y.max() > 50  # a strong low-q peak, as for the compact domains seen in runs ...
    assert so.ratio == pytest.approx(1.0, abs=1e-9)  # ... but no direction
    assert so.anisotropy == pytest.approx(0.0, abs=1e-9)


def test_swapping_x_and_y_inverts_the_ratio_and_flips_the_anisotropy():
    rng = np.random.default_rng(7)
    pos = rng.uniform(0, 40, (1600, 2))
    mask = rng.random(1600) < 0.5
    a = StripeOrder().compute(pos, (40.0, 40.0), mask)
    b = StripeOrder().compute(pos[:, ::-1], (40.0, 40.0), mask)
    assert b.ratio == pytest.approx(1 / a.ratio, rel=1e-9)
    assert b.anisotropy == pytest.approx(-a.anisotropy, abs=1e-12)


def test_structure_factor_map_matches_the_direct_sum():
    rng = np.random.default_rng(3)
    pos, box = rng.uniform(0, 10, (50, 2)) * [1.0, 1.5], (10.0, 15.0)
    sf = StructureFactor2D(4).compute(pos, box)
    for kx, ky in [(0, 0), (2, 1), (-3, 4), (4, 0)]:
        q = 2 * np.pi * np.array([kx / box[0], ky / box[1]])
        direct = abs(np.sum(np.exp(1j * pos @ q))) ** 2 / len(pos)
        assert sf.S[kx + 4, ky] == pytest.approx(direct, rel=1e-10)
    full = sf.full_map  # rows k_y = -4..4, columns k_x = -4..4, S(-q) = S(q)
    assert full.shape == (9, 9)
    assert full[4 - 1, 4 - 2] == pytest.approx(sf.S[4 + 2, 1], rel=1e-12)  # (k_x, k_y) = (-2, -1) = (2, 1)
    assert sf.S[4, 0] == pytest.approx(len(pos))  # q = 0: S = N


def test_patternless_mixtures_stay_below_the_stripe_threshold():
    """Random labels on random points (the paper's N and box): Psi scatters about 1 but never reaches the
    documented stripe threshold Psi > 10, and |a| stays small (200 seeds gave Psi <= 5.4, |a| < 0.08)."""
    rng = np.random.default_rng(11)
    for _ in range(20):
        pos = rng.uniform(0, 60, (2500, 2))
        so = StripeOrder().compute(pos, (60.0, 60.0), rng.random(2500) < 0.5)
        assert 0.1 < so.ratio < 10
        assert abs(so.anisotropy) < 0.2
