"""Composition order and the stripe classifier on synthetic configurations with known answers.

The paper's size throughout unless said otherwise: N = 2500 disks (50:50, radii 0.5/0.7) at φ = 0.775,
a square box of L = 61.23 d. Disk centres sit on a jittered 50 x 50 lattice or uniformly at random;
overlaps do not matter to these measures. The drive is along y: bands ⊥ drive are modulated along y.
"""
import numpy as np
import pytest

from taichi_gran.analysis import (CompositionStructureFactor, DemixingOrder, classify, classify_seeds,
                                  mixed_peak_threshold)
from taichi_gran.analysis.demixing import Q2_THRESHOLD, SLAB_THRESHOLD
from taichi_gran.errors import AnalysisError

N = 2500
L = float(np.sqrt(N / 2 * np.pi * (0.5**2 + 0.7**2) / 0.775))  # 61.23 d
BOX = (L, L)
ACTIVE = 1.0  # A_end of a run that still moves


def jittered_lattice(seed, nx=50, ny=50, box=BOX):
    """nx x ny lattice sites, each shifted by up to ±30 % of the spacing."""
    rng = np.random.default_rng(seed)
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    spacing = np.array([box[0] / nx, box[1] / ny])
    sites = (np.column_stack([i.ravel(), j.ravel()]) + 0.5) * spacing
    return sites + rng.uniform(-0.3, 0.3, sites.shape) * spacing


def half_driven(seed, n=N):
    """Exactly n/2 driven disks, chosen at random."""
    mask = np.zeros(n, bool)
    mask[np.random.default_rng(seed + 10_000).permutation(n)[: n // 2]] = True
    return mask


def stripes(pos, k, axis, box=BOX):
    """Square-wave composition: driven where sin(2πk r_axis / L_axis) > 0 (axis 1: bands, 0: lanes)."""
    return np.sin(2 * np.pi * k * pos[:, axis] / box[axis]) > 0


def droplets(pos, centres, radius, box=BOX):
    """Driven inside discs of ``radius`` about ``centres`` (minimum image)."""
    d = (pos[:, None, :] - np.asarray(centres)[None] + np.asarray(box) / 2) % box - np.asarray(box) / 2
    return np.any(np.hypot(d[..., 0], d[..., 1]) < radius, axis=1)


def test_structure_factor_matches_the_direct_sum_in_a_rectangular_box():
    rng = np.random.default_rng(3)
    box = (12.0, 18.0)
    pos = rng.uniform(0, 1, (300, 2)) * box
    driven = rng.random(300) < 0.3  # unequal numbers: σ̄ ≠ 0
    sf = CompositionStructureFactor((4, 5)).compute(pos + [[24.0, -18.0]], box, driven)  # unwrapped copies
    sigma = np.where(driven, 1.0, -1.0)
    mean = sigma.mean()
    assert sf.mean_label == pytest.approx(mean)
    assert sf.S.shape == (9, 11)
    for kx, ky in [(0, 1), (2, -3), (-4, 5), (3, 0)]:
        q = 2 * np.pi * np.array([kx / box[0], ky / box[1]])
        direct = abs(np.sum((sigma - mean) * np.exp(1j * pos @ q))) ** 2 / (300 * (1 - mean**2))
        assert sf.S[kx + 4, ky + 5] == pytest.approx(direct, rel=1e-10)
        assert sf.S[-kx + 4, -ky + 5] == pytest.approx(direct, rel=1e-10)  # S(−q) = S(q)
    assert sf.S[4, 5] == pytest.approx(0.0, abs=1e-20)  # the mean is subtracted: nothing at q = 0
    assert sf.qx[5] == pytest.approx(2 * np.pi / 12) and sf.qy[6] == pytest.approx(2 * np.pi / 18)


@pytest.mark.parametrize("k", [2, 3])
def test_bands_perpendicular_to_the_drive(k):
    pos = jittered_lattice(k)
    order = DemixingOrder().compute(pos, BOX, stripes(pos, k, axis=1))
    assert classify(order, ACTIVE) == "bands"
    # a square wave along y puts S_cc on the q_y axis; S(q_x, 0) is the jitter's noise, O(1) against ~10³
    assert order.a1 > 0.99 and order.Q2 > 0.9
    assert order.q1 == pytest.approx(2 * np.pi * k / L)
    assert order.wavelength_ratio == pytest.approx(1 / k)
    assert order.phi_band > 0.9  # a rectangle along x stays inside one band ...
    assert order.slab_anisotropy > 0.15  # ... one along y crosses the interfaces
    assert order.peak > 900  # ≈ N (2/π)² = 1013, the square wave's fundamental


@pytest.mark.parametrize("k", [2, 3])
def test_lanes_along_the_drive(k):
    pos = jittered_lattice(k)
    order = DemixingOrder().compute(pos, BOX, stripes(pos, k, axis=0))
    assert classify(order, ACTIVE) == "lanes"
    assert order.a1 < -0.99 and order.Q2 < -0.9
    assert order.phi_lane > 0.9 and order.slab_anisotropy < -0.15
    assert order.wavelength_ratio == pytest.approx(1 / k)  # along x now


# a few non-touching discs, centres in separate cells of a 3 x 3 grid (cell 20.4 d), radii below 9 d
DROPLETS = [
    ([(30.0, 31.0)], 14.0),
    ([(10.0, 12.0), (33.0, 50.0), (52.0, 25.0)], 8.5),
    ([(8.0, 9.0), (29.0, 33.0), (50.0, 10.0), (11.0, 51.0)], 8.0),
    ([(12.0, 11.0), (51.0, 12.0), (31.0, 30.0), (9.0, 49.0), (52.0, 50.0)], 7.0),
]


@pytest.mark.parametrize("reverse", [False, True], ids=["driven-drops", "passive-drops"])
@pytest.mark.parametrize("case", range(len(DROPLETS)))
def test_droplets_are_isotropic_domains(case, reverse):
    centres, radius = DROPLETS[case]
    pos = jittered_lattice(100 + case)
    inside = droplets(pos, centres, radius)
    order = DemixingOrder().compute(pos, BOX, ~inside if reverse else inside)
    assert order.peak > 5 * mixed_peak_threshold(order.n_modes)  # clearly segregated ...
    assert classify(order, ACTIVE) == "isotropic domains"  # ... but without an orientation
    assert abs(order.Q2) < Q2_THRESHOLD and abs(order.slab_anisotropy) < SLAB_THRESHOLD
    # S_cc is the same for a pattern and its complement (σ − σ̄ only changes sign)
    other = DemixingOrder().compute(pos, BOX, inside if reverse else ~inside)
    assert other.Q2 == pytest.approx(order.Q2, abs=1e-12) and other.a1 == pytest.approx(order.a1, abs=1e-12)


def test_one_round_droplet_is_exactly_isotropic_on_a_symmetric_lattice():
    """A disc at the centre of an unjittered lattice is symmetric under x <-> y: a1 = Q2 = 0 and Φ_band = Φ_lane."""
    i, j = np.meshgrid(np.arange(50), np.arange(50), indexing="ij")
    pos = (np.column_stack([i.ravel(), j.ravel()]) + 0.5) * L / 50
    order = DemixingOrder().compute(pos, BOX, droplets(pos, [(L / 2, L / 2)], 0.3 * L))
    assert order.a1 == pytest.approx(0.0, abs=1e-9) and order.Q2 == pytest.approx(0.0, abs=1e-9)
    assert order.slab_anisotropy == pytest.approx(0.0, abs=1e-12)
    assert classify(order, ACTIVE) == "isotropic domains"


@pytest.mark.parametrize("axis, single", [(1, "bands"), (0, "lanes")])
def test_one_box_spanning_slab_is_not_drive_selected_stripes(axis, single):
    """k = 1: one slab of each species, the end state isotropic coarsening reaches in a small periodic box.

    One snapshot is perfectly oriented, so classify says bands (lanes); λ*/L = 1, so the seed rule does not
    count it as drive-selected stripes, while k = 2 bands in every seed do count.
    """
    pos = jittered_lattice(7)
    order = DemixingOrder().compute(pos, BOX, stripes(pos, 1, axis))
    assert classify(order, ACTIVE) == single
    assert order.wavelength_ratio == pytest.approx(1.0)
    assert classify_seeds([single] * 5, [order.wavelength_ratio] * 5) == "isotropic domains"
    two = DemixingOrder().compute(pos, BOX, stripes(pos, 2, axis))
    assert classify_seeds([classify(two, ACTIVE)] * 5, [two.wavelength_ratio] * 5) == single


def test_random_mixtures_are_mixed():
    """24 seeds (half on a jittered lattice, half uniform): ≥ 95 % mixed, and every measure inside its band.

    The bounds asserted are the extremes of the 400 sampled seeds in docs/physics.md (these 24 are among
    them): peak ≤ 16.5, |Q2| ≤ 0.114, |Φ_band − Φ_lane| ≤ 0.063, ℓ = 5.7–6.3 d (the flat spectrum's
    3λ_min/2 = 6 d). A change of the measures that widened the random band would fail here.
    """
    peaks, q2, slab, s_mean, classes = [], [], [], [], []
    for seed in range(24):
        pos = jittered_lattice(seed) if seed % 2 else np.random.default_rng(seed).uniform(0, L, (N, 2))
        order = DemixingOrder().compute(pos, BOX, half_driven(seed))
        classes.append(classify(order, ACTIVE))
        peaks.append(order.peak)
        q2.append(order.Q2)
        slab.append(order.slab_anisotropy)
        assert 5.5 < order.domain_size < 6.5
        s_mean.append(np.mean(order.s_y) + np.mean(order.s_x))
    assert classes.count("mixed") >= 23  # ≥ 95 % of 24
    assert max(peaks) < 16.5 and max(np.abs(q2)) < 0.115 and max(np.abs(slab)) < 0.065
    # the peak is the largest of n_modes ≈ 374 independent Exp(1) values: median −ln(1 − 2^(−1/n)) = 6.28;
    # the median of 24 samples scatters by ≈ 5 % (Gumbel width 1.28), so 15 % is a 3σ tolerance
    median = -np.log(1 - 0.5 ** (1 / order.n_modes))
    assert np.median(peaks) == pytest.approx(median, rel=0.15)
    # ⟨S_cc⟩ = 1 for a random relabelling: 24 seeds x 2 x 15 axial modes, std 1/sqrt(720) = 0.037 of the mean
    assert np.mean(s_mean) / 2 == pytest.approx(1.0, abs=0.15)


def test_slab_baseline_is_the_random_relabelling_mean_at_unequal_composition():
    """One third driven: random relabellings give ⟨(n_like − n_unlike)/n⟩ = σ̄² ≈ 1/9; Φ subtracts it to ≈ 0."""
    pos = jittered_lattice(5)
    rng = np.random.default_rng(5)
    phi = []
    for _ in range(20):
        driven = np.zeros(N, bool)
        driven[rng.permutation(N)[: N // 3]] = True
        order = DemixingOrder().compute(pos, BOX, driven)
        phi += [order.phi_band, order.phi_lane]
    assert order.slab_baseline == pytest.approx(order.mean_label**2, abs=1e-3)  # 1/9 up to O(1/N)
    assert order.slab_baseline > 0.1
    # each Φ of one relabelling scatters by ≈ 0.02 (the random band), so the mean of 40 by ≈ 0.003
    assert abs(np.mean(phi)) < 0.012


@pytest.mark.parametrize("tall", [False, True], ids=["wide-2to1", "tall-1to2"])
def test_a_rectangular_box(tall):
    """A 2:1 box of the paper's area: bands along x (modulated along y) and lanes along y, either orientation."""
    box = (L / np.sqrt(2), L * np.sqrt(2)) if tall else (L * np.sqrt(2), L / np.sqrt(2))
    nx, ny = (35, 70) if tall else (70, 35)
    pos = jittered_lattice(11, nx, ny, box)
    # bands along x with two periods over L_y; lanes along y with the same wavelength
    k_y, k_x = (4, 2) if tall else (2, 4)
    bands = DemixingOrder().compute(pos, box, stripes(pos, k_y, 1, box))
    lanes = DemixingOrder().compute(pos, box, stripes(pos, k_x, 0, box))
    assert classify(bands, ACTIVE) == "bands" and bands.a1 > 0.99 and bands.Q2 > 0.9
    assert classify(lanes, ACTIVE) == "lanes" and lanes.a1 < -0.99 and lanes.Q2 < -0.9
    assert bands.q1 == pytest.approx(lanes.q1)  # the same wavelength is compared on both axes
    assert bands.q1 == pytest.approx(2 * np.pi * 2 / min(box))
    assert bands.wavelength_ratio == pytest.approx(1 / k_y) and lanes.wavelength_ratio == pytest.approx(1 / k_x)
    mixed = DemixingOrder().compute(pos, box, half_driven(3, len(pos)))
    assert classify(mixed, ACTIVE) == "mixed"


def test_absorbing_when_the_activity_has_died_out():
    pos = jittered_lattice(2)
    order = DemixingOrder().compute(pos, BOX, stripes(pos, 2, axis=1))
    assert classify(order, 0.99e-4) == "absorbing"
    assert classify(order, float("nan")) == "absorbing"
    assert classify(order, 1e-4) == "bands"  # the threshold itself still moves
    assert classify(order, 1e-3, activity_threshold=1e-2) == "absorbing"
    assert classify(order.summary(), 1.0) == "bands"  # the numbers work as well as the object


def test_swapping_x_and_y_flips_the_anisotropies_and_swaps_band_and_lane():
    pos = jittered_lattice(9)
    mask = droplets(pos, [(12.0, 20.0), (28.0, 22.0)], 9.0) ^ (np.random.default_rng(9).random(N) < 0.1)
    a = DemixingOrder().compute(pos, BOX, mask)
    b = DemixingOrder().compute(pos[:, ::-1], BOX, mask)
    assert abs(a.a1) > 0.3 and abs(a.Q2) > 0.2  # an elongated pair of drops: not trivially zero
    assert b.a1 == pytest.approx(-a.a1, abs=1e-12) and b.a2 == pytest.approx(-a.a2, abs=1e-12)
    assert b.Q2 == pytest.approx(-a.Q2, abs=1e-12)
    assert b.phi_band == a.phi_lane and b.phi_lane == a.phi_band  # the same neighbour sets, exactly
    assert b.peak == pytest.approx(a.peak, rel=1e-12) and b.domain_size == pytest.approx(a.domain_size, rel=1e-12)


def test_classify_seeds_needs_every_seed_and_a_short_wavelength():
    assert classify_seeds(["bands"] * 4, [0.5, 0.33, 0.5, 0.25]) == "bands"
    assert classify_seeds(["lanes"] * 3, [0.5] * 3) == "lanes"
    assert classify_seeds(["bands", "bands", "lanes"], [0.5] * 3) == "isotropic domains"
    assert classify_seeds(["bands", "bands", "isotropic domains"], [0.5] * 3) == "isotropic domains"
    assert classify_seeds(["bands", "bands", "bands"], [0.5, 1.0, 0.5]) == "isotropic domains"
    assert classify_seeds(["mixed", "mixed", "bands"], [0.2] * 3) == "mixed"
    assert classify_seeds(["absorbing"] * 3, [1.0] * 3) == "absorbing"
    with pytest.raises(AnalysisError, match="one per seed"):
        classify_seeds(["bands"] * 2, [0.5])
    with pytest.raises(AnalysisError, match="unknown"):
        classify_seeds(["stripes"], [0.5])


def test_mixed_peak_threshold_is_the_extreme_value_quantile():
    n = 374
    t = mixed_peak_threshold(n, 0.99)
    assert (1 - np.exp(-t)) ** n == pytest.approx(0.99, rel=1e-12)
    assert mixed_peak_threshold(n, 0.95) < t


def test_inputs_are_checked():
    pos = jittered_lattice(1)
    with pytest.raises(AnalysisError, match="both species"):
        DemixingOrder().compute(pos, BOX, np.ones(N, bool))
    with pytest.raises(AnalysisError, match="bool"):
        DemixingOrder().compute(pos, BOX, np.ones(N))
    with pytest.raises(AnalysisError, match="compute"):
        DemixingOrder().a1
    with pytest.raises(AnalysisError, match="lack"):
        classify({"peak": 100.0, "n_modes": 374}, ACTIVE)
