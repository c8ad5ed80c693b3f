"""Cross-check of the stroboscopic MSD against freud, where freud is installed (skipped otherwise).

freud works in float32 and does not centre the coordinates, so it is given centred x
coordinates (per particle, over the frames): then its windowed MSD is Δ_s²(m) and its direct
mode on frames[n:] is the aging Δ²(n, m), to float32 precision (estimated relative error
~1e-6 here: freud sums in float32; the tolerance is 1e-5).
"""
import numpy as np
import pytest

from taichi_gran.analysis import StroboscopicMSD

freud = pytest.importorskip("freud")


@pytest.fixture
def frames(rng):
    """(F, N, 2) unwrapped positions: random walks of small steps far from the origin, as in a run."""
    n_frames, n = 40, 200
    start = rng.uniform(0.0, 25.0, (n, 2))
    steps = rng.normal(0.0, 0.05, (n_frames - 1, n, 2))
    return np.concatenate([start[None], start + np.cumsum(steps, axis=0)])


def centred_x(frames):
    pos = np.zeros(frames.shape[:2] + (3,), dtype=np.float32)
    pos[:, :, 0] = frames[:, :, 0] - frames[:, :, 0].mean(axis=0)
    return pos


def test_stationary_msd_matches_freud_window_mode(frames):
    ours = StroboscopicMSD(component="x").compute(frames).msd
    theirs = freud.msd.MSD(mode="window").compute(centred_x(frames)).msd
    np.testing.assert_allclose(theirs[1:], ours[1:], rtol=1e-5)


def test_aging_msd_matches_freud_direct_mode_on_later_frames(frames):
    n = 10
    ours = StroboscopicMSD(component="x").compute(frames).delta2(n, np.arange(frames.shape[0] - n))
    theirs = freud.msd.MSD(mode="direct").compute(centred_x(frames)[n:]).msd
    np.testing.assert_allclose(theirs[1:], ours[1:], rtol=1e-5)
