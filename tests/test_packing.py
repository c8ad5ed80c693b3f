"""Tests of taichi_gran.packing against a brute-force O(N^2) minimum-image oracle."""
import math

import numpy as np
import pytest

from taichi_gran.packing import (
    PackingError,
    bidisperse_radii,
    box_for_phi,
    make_packing,
    max_overlap,
    packing_fraction,
)

TOL = 1e-3


def oracle_max_overlap(x, radius, box):
    """max over pairs i != j of (R_i + R_j - r_ij) / min(R_i, R_j), minimum image, O(N^2)."""
    x = np.asarray(x, float)
    r = np.asarray(radius, float)
    box = np.asarray(box, float)
    n = len(r)
    worst = -np.inf
    for a in range(0, n, 256):  # chunks of rows keep the memory small
        b = min(n, a + 256)
        d = x[None, :, :] - x[a:b, None, :]
        d -= box * np.round(d / box)
        dist = np.sqrt((d * d).sum(axis=-1))
        rel = (r[a:b, None] + r[None, :] - dist) / np.minimum(r[a:b, None], r[None, :])
        rel[np.arange(b - a), np.arange(a, b)] = -np.inf  # no self pairs
        worst = max(worst, float(rel.max()))
    return max(worst, 0.0)


def check_packing(x, radius, box, tol=TOL):
    box = np.asarray(box, float)
    assert x.shape == (len(radius), 2) and x.dtype == np.float64
    assert np.all(np.isfinite(x))
    assert np.all(x >= 0.0) and np.all(x < box), "positions must lie in [0, Lx) x [0, Ly)"
    worst = oracle_max_overlap(x, radius, box)
    assert worst <= tol, f"max overlap {worst:.3g} R_small > tol {tol:g}"
    assert max_overlap(x, radius, box) == pytest.approx(worst, rel=1e-9, abs=1e-15)
    return worst


# --------------------------------------------------------------------------- helpers
def test_bidisperse_radii_blocks_and_fractions():
    radius, species = bidisperse_radii(2500)
    assert radius.shape == species.shape == (2500,)
    assert radius.dtype == np.float64 and species.dtype == np.int32
    assert np.all(species[:1250] == 0) and np.all(species[1250:] == 1)
    assert np.all(radius[:1250] == 0.5) and np.all(radius[1250:] == 0.7)

    radius, species = bidisperse_radii(7)  # 3.5 / 3.5: the tie goes to species 0
    assert list(species) == [0, 0, 0, 0, 1, 1, 1]
    radius, species = bidisperse_radii(10, radii=(1.0, 2.0, 3.0), fractions=(0.2, 0.3, 0.5))
    assert np.bincount(species).tolist() == [2, 3, 5]
    assert np.all(np.diff(species) >= 0)
    assert np.all(radius == np.array([1.0, 2.0, 3.0])[species])


@pytest.mark.parametrize(
    "kwargs",
    [dict(n=0), dict(n=2.5), dict(n=10, fractions=(0.5, 0.6)), dict(n=10, radii=(0.5, -0.7)),
     dict(n=10, radii=(0.5,), fractions=(0.5, 0.5)), dict(n=10, fractions=(1.2, -0.2))],
)
def test_bidisperse_radii_bad_input(kwargs):
    with pytest.raises(PackingError):
        bidisperse_radii(**kwargs)


def test_box_for_phi():
    radius, _ = bidisperse_radii(2500)
    lx, ly = box_for_phi(radius, 0.82)
    assert lx == ly == pytest.approx(math.sqrt(np.sum(np.pi * radius**2) / 0.82), rel=1e-14)
    assert packing_fraction(radius, (lx, ly)) == pytest.approx(0.82, rel=1e-14)
    lx, ly = box_for_phi(radius, 0.80, aspect=0.25)
    assert ly / lx == pytest.approx(0.25) and packing_fraction(radius, (lx, ly)) == pytest.approx(0.80)
    for phi in (0.0, -0.1, 1.0, 1.5, float("nan")):
        with pytest.raises(PackingError, match="phi"):
            box_for_phi(radius, phi)
    with pytest.raises(PackingError, match="aspect"):
        box_for_phi(radius, 0.8, aspect=0.0)


# --------------------------------------------------------------------------- packings
@pytest.mark.parametrize(
    "n, phi",
    [(2500, 0.70), (2500, 0.84), (400, 0.70), (400, 0.82), (400, 0.84)],
)
def test_packing_is_overlap_free(n, phi):
    radius, _ = bidisperse_radii(n)
    box = box_for_phi(radius, phi)
    x = make_packing(radius, box, seed=11)
    check_packing(x, radius, box)


def test_deterministic_for_a_seed():
    radius, _ = bidisperse_radii(400)
    box = box_for_phi(radius, 0.82)
    a = make_packing(radius, box, seed=3)
    b = make_packing(radius, box, seed=3)
    c = make_packing(radius, box, seed=4)
    assert np.array_equal(a, b)
    assert a.tobytes() == b.tobytes()
    assert not np.allclose(a, c)


def test_a_remembered_packing_has_the_bits_of_a_new_one_and_is_made_once(monkeypatch):
    """A sweep's runs at one φ and seed share the packing: same bits as make_packing, made once, handed out as a
    copy (a caller that moves its disks does not move the next run's), and the least recently used forgotten beyond
    the limit."""
    import taichi_gran.packing as P

    radius, _ = bidisperse_radii(60)
    box = box_for_phi(radius, 0.80)
    calls = []
    monkeypatch.setattr(P, "make_packing", lambda *a, **k: calls.append(k["seed"]) or make_packing(*a, **k))
    monkeypatch.setattr(P, "_remembered", {})
    monkeypatch.setattr(P, "REMEMBERED_PACKINGS", 2)
    a = P.remembered_packing(radius, box, seed=7)
    a[:] = 0.0
    b = P.remembered_packing(radius, box, seed=7)
    assert calls == [7] and b.tobytes() == make_packing(radius, box, seed=7).tobytes()
    P.remembered_packing(radius, box, seed=8)
    P.remembered_packing(radius, box, seed=7)  # used last: kept when the next one comes
    P.remembered_packing(radius, box, seed=9)  # forgets 8, the least recently used
    P.remembered_packing(radius, box, seed=7)
    P.remembered_packing(radius, box, seed=8)  # forgotten: made again
    assert calls == [7, 8, 9, 8] and len(P._remembered) == P.REMEMBERED_PACKINGS


@pytest.mark.parametrize("aspect", [0.25, 3.0])
def test_rectangular_box(aspect):
    radius, _ = bidisperse_radii(400)
    box = box_for_phi(radius, 0.82, aspect=aspect)
    assert box[1] / box[0] == pytest.approx(aspect)
    x = make_packing(radius, box, seed=5)
    check_packing(x, radius, box)


def test_positions_follow_the_given_radius_order_and_tolerance():
    radius, _ = bidisperse_radii(300)
    radius = np.random.default_rng(0).permutation(radius)  # species interleaved
    box = box_for_phi(radius, 0.80)
    x = make_packing(radius, box, seed=2, overlap_tol=1e-6)
    check_packing(x, radius, box, tol=1e-6)


@pytest.mark.parametrize("n, phi", [(1, 0.05), (2, 0.1), (3, 0.3), (10, 0.8), (64, 0.8), (65, 0.8), (200, 0.84)])
def test_small_systems(n, phi):
    radius, _ = bidisperse_radii(n)
    box = box_for_phi(radius, phi)
    x = make_packing(radius, box, seed=1)
    check_packing(x, radius, box)


# --------------------------------------------------------------------------- errors
@pytest.mark.parametrize("n, max_seconds", [(400, 10.0), (2500, 1.5)])
def test_above_jamming_raises_quickly(n, max_seconds):
    radius, _ = bidisperse_radii(n)
    box = box_for_phi(radius, 0.86)
    with pytest.raises(PackingError) as info:  # returns (max_seconds bounds the search) instead of hanging
        make_packing(radius, box, seed=1, max_seconds=max_seconds)
    msg = str(info.value)
    names_the_limit = "phi_J ~ 0.843" in msg
    names_what_was_reached = "max overlap" in msg or "max_seconds" in msg
    assert "phi = 0.8600" in msg and names_the_limit and names_what_was_reached


def _bad_calls():
    radius, _ = bidisperse_radii(100)
    box = box_for_phi(radius, 0.8)
    side = math.sqrt(np.sum(np.pi * radius**2) / 1.2)  # phi = 1.2
    return [
        (dict(radius=-radius), "radius"),
        (dict(radius=np.where(np.arange(100) == 7, 0.0, radius)), r"radius\[7\]"),
        (dict(radius=np.full(100, np.nan)), "radius"),
        (dict(radius=radius.reshape(10, 10)), "1-D"),
        (dict(box=(side, side)), "phi = 1.2"),
        (dict(radius=np.array([0.5, 0.7]), box=(2.7, 10.0)), "too small"),
        (dict(box=(box[0],)), "box"),
        (dict(box=(box[0], -1.0)), "box"),
        (dict(overlap_tol=0.0), "overlap_tol"),
        (dict(overlap_tol=1.0), "overlap_tol"),
        (dict(seed=-1), "seed"),
        (dict(seed=None), "seed"),
        (dict(max_seconds=0.0), "max_seconds"),
    ]


@pytest.mark.parametrize("change, match", _bad_calls())
def test_bad_input(change, match):
    radius, _ = bidisperse_radii(100)
    kwargs = dict(radius=radius, box=box_for_phi(radius, 0.8), seed=1)
    kwargs.update(change)
    with pytest.raises(PackingError, match=match):
        make_packing(**kwargs)
    assert issubclass(PackingError, ValueError)
