"""The skin chosen for a run (taichi_gran/skin.py): the excursion it is built on, the rebuild count it predicts,
and that a scene's own skin wins."""
import math

import numpy as np
import pytest

from taichi_gran import Scene
from taichi_gran.skin import SKIN_MAX, SKIN_MIN, chosen_skin, drive_excursion

PAPER = {"species": [{"name": "small", "radius": 0.5, "fraction": 0.5, "driven": True, "drag": 50.0},
                     {"name": "large", "radius": 0.7, "fraction": 0.5, "drag": 50.0}],
         "system": {"n": 100, "phi": 0.775}, "contact": {"mu": 1.0}}


def _scene(**sections):
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in PAPER.items()}
    for k, v in sections.items():
        data.setdefault(k, {}).update(v)
    return Scene.from_dict(data)


def test_a_scenes_own_skin_wins_and_null_is_chosen():
    assert _scene(integration={"skin": 0.25})["integration"]["skin"] == 0.25
    sc = _scene(drive={"F0": 100.0}, integration={"dt": 0.004})
    assert sc["integration"]["skin"] == chosen_skin(sc.data)
    assert sc.as_written.get("integration", {}).get("skin") is None  # written scenes keep the choice open


def test_chosen_skin_grows_with_dt_and_excursion_within_bounds():
    s = {(f0, dt): _scene(drive={"F0": f0}, integration={"dt": dt})["integration"]["skin"]
         for f0 in (0.0, 50.0, 100.0, 200.0) for dt in (0.001, 0.004)}
    assert s[(0.0, 0.001)] == s[(0.0, 0.004)] == SKIN_MIN  # no drive: the old fixed skin
    assert s[(100.0, 0.001)] < s[(100.0, 0.004)] and s[(50.0, 0.004)] < s[(100.0, 0.004)]
    assert s[(200.0, 0.004)] == SKIN_MAX
    # the documented rule, s = 18 sqrt(X dt / T) inside the bounds
    x = drive_excursion(_scene(drive={"F0": 100.0}).data)
    assert s[(100.0, 0.004)] == pytest.approx(18 * math.sqrt(x * 0.004), abs=1e-3)


def _lone_driven_disk(scene_factory, sim_factory, skin):
    scene = scene_factory(box=(20.0, 20.0), drive={"F0": 100.0},
                          species=[{"name": "small", "radius": 0.5, "driven": True, "drag": 50.0},
                                   {"name": "large", "radius": 0.7, "drag": 50.0}],
                          integration={"dt": 0.001, "skin": skin})
    return scene, sim_factory([[5.0, 5.0], [15.0, 15.0]], np.zeros((2, 2)), [0, 1], scene)


def test_excursion_is_the_free_disks_peak_to_peak_motion(scene_factory, sim_factory):
    """X = 2 F0/(ω √(γ_v² + m² ω²)): the steady peak-to-peak y excursion of a lone driven disk with Stokes drag
    (the analytic response of m ÿ = F0 sin ωt − γ_v ẏ), to 0.5 % (time sampling of the extremes at 1000 steps
    per period and the decaying transient, m/γ_v = 0.01 T)."""
    scene, sim = _lone_driven_disk(scene_factory, sim_factory, 0.3)
    sim.advance(3 * scene.steps_per_cycle)  # transient
    ys = []
    for _ in range(scene.steps_per_cycle // 10):
        sim.advance(10)
        ys.append(sim.state.unwrapped_positions()[0, 1])
    assert np.ptp(ys) == pytest.approx(drive_excursion(scene.data), rel=5e-3)


@pytest.mark.parametrize("skin", [0.3, 0.6])
def test_rebuilds_per_cycle_follow_four_x_over_s(scene_factory, sim_factory, skin):
    """The skin's model: a disk travelling X each half-cycle triggers a rebuild every skin/2 of travel, after first
    making up the distance d₀ < s/2 by which its turn lay behind the last build: ⌊2X/s⌋ − 1 to ⌊2X/s⌋ rebuilds per
    half-cycle, ≈ 4X/s per cycle. Here 2X/s = 4.2 (6 to 8 a cycle) and 2.1 (2 to 4)."""
    scene, sim = _lone_driven_disk(scene_factory, sim_factory, skin)
    sim.advance(3 * scene.steps_per_cycle)
    r0 = sim.rebuilds
    sim.advance(10 * scene.steps_per_cycle)
    per_cycle = (sim.rebuilds - r0) / 10
    ratio = 2 * drive_excursion(scene.data) / skin
    assert 2 * (math.floor(ratio) - 1) <= per_cycle <= 2 * math.floor(ratio)
