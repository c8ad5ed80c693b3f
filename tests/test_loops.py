"""Loop areas, closure and persistent contacts on paths with known answers, and a real continuation."""
import numpy as np
import pytest

from taichi_gran.analysis.loops import CycleLoops, contact_pairs

FPC = 64


def _paths(n_frames, shapes):
    t = np.arange(n_frames + 1) / FPC * 2 * np.pi
    return np.stack([np.column_stack(s(t)) for s in shapes], axis=1)  # (F, N, 2)


def test_circle_line_and_open_loop():
    a = 0.1
    pos = _paths(FPC, [
        lambda t: (5 + a * np.cos(t), 5 + a * np.sin(t)),  # anticlockwise circle: area pi a^2
        lambda t: (10 + 0 * t, 5 + a * np.sin(t)),  # straight back-and-forth line: area 0
        lambda t: (15 + a * np.cos(t) + 0.01 * t / (2 * np.pi), 5 - a * np.sin(t)),  # clockwise, drifting
    ])
    radius = np.full(3, 0.5)
    loops = CycleLoops().compute(pos, FPC, radius, (20.0, 20.0))
    polygon = FPC / 2 * a * a * np.sin(2 * np.pi / FPC)  # the sampled circle is a regular 64-gon
    assert loops.area[0] == pytest.approx(polygon, rel=1e-12)
    assert loops.area[1] == pytest.approx(0.0, abs=1e-15)
    assert loops.area[2] == pytest.approx(-polygon, rel=1e-12)  # clockwise; the uniform drift adds no area
    assert loops.closure[:2] == pytest.approx([0, 0], abs=1e-15)
    assert loops.closure[2] == pytest.approx(0.01, rel=1e-9)
    assert loops.contacts_persistent == 0


def test_persistent_contacts_across_the_periodic_boundary():
    # particles 0 and 1 overlap through the x boundary all cycle; 2 touches 3 only in the first half
    pos = _paths(FPC, [
        lambda t: (0.2 + 0 * t, 5 + 0 * t),
        lambda t: (19.4 + 0 * t, 5 + 0 * t),
        lambda t: (10 + 0 * t, 5 + 0 * t),
        lambda t: (10.9 + 0.3 * (t > np.pi), 5 + 0 * t),
    ])
    radius = np.full(4, 0.5)
    assert contact_pairs(pos[0], radius, (20.0, 20.0)) == {(0, 1), (2, 3)}
    loops = CycleLoops().compute(pos, FPC, radius, (20.0, 20.0))
    assert loops.contacts_start == 2
    assert loops.contacts_persistent == 1
    assert loops.particles_in_persistent_contact == pytest.approx(0.5)


def test_sample_cycles_continues_the_run(tmp_path):
    """The finely sampled continuation starts where the run ended and its stroboscopic end matches an
    uninterrupted run (same dynamics, frames only more often)."""
    from taichi_gran import Scene, Simulation
    from taichi_gran.analysis import read_run
    from taichi_gran.analysis.loops import sample_cycles

    scene = Scene.from_dict({"name": "loops", "system": {"n": 60, "phi": 0.8, "seed": 2},
                             "contact": {"mu": 1.0}, "output": {"cycles": 2}})
    Simulation(scene).run(out=tmp_path / "a.h5")
    fine = sample_cycles(tmp_path / "a.h5", tmp_path / "fine.h5", cycles=1, frames_per_cycle=10)
    ref = Simulation(scene.replace(output={"cycles": 3}))
    ref.run(out=tmp_path / "ref.h5")
    f, r = read_run(fine), read_run(tmp_path / "ref.h5")
    assert f.frames.shape[0] == 11
    np.testing.assert_array_equal(f.frames[0], r.frames[2])
    np.testing.assert_array_equal(f.frames[-1], r.frames[3])


@pytest.mark.parametrize("n_far", [0, 80])  # small N: packing's full pair list; N > 64: its tree
def test_contact_pairs_position_a_hair_below_zero(n_far):
    # np.mod(-1e-17, 20) rounds up to exactly 20.0, outside the tree's [0, L): must still be wrapped
    far = np.column_stack([2.0 + 2.0 * (np.arange(n_far) % 8), 4.0 + 2.0 * (np.arange(n_far) // 8)])
    pos = np.vstack([[[-1e-17, 0.5], [0.9, 0.5], [19.5, -1e-17]], far])
    radius = np.full(len(pos), 0.5)
    assert contact_pairs(pos, radius, (20.0, 20.0)) == {(0, 1), (0, 2)}
