"""Gaussian radii (polydisperse species): the distribution, its seed, validation, and a run end to end."""
import math

import numpy as np
import pytest

from taichi_gran import Scene
from taichi_gran.initial import species_radii
from taichi_gran.packing import gaussian_radii
from taichi_gran.scene import SceneError


def test_gaussian_radii_follow_the_truncated_gaussian():
    r = gaussian_radii(200_000, 0.6, 0.06, 2.0, np.random.default_rng(5))
    assert r.min() >= 0.6 - 0.12 and r.max() <= 0.6 + 0.12
    # moments of N(0, 1) cut at +-2: variance 1 - 2*2*phi(2)/(2*Phi(2) - 1)
    pdf2 = math.exp(-2.0) / math.sqrt(2 * math.pi)
    var = 1 - 4 * pdf2 / math.erf(2 / math.sqrt(2))
    se_mean = 0.06 * math.sqrt(var / r.size)
    assert abs(r.mean() - 0.6) < 5 * se_mean
    assert r.std() == pytest.approx(0.06 * math.sqrt(var), rel=0.01)  # ~4 standard errors of the s.d.


def test_radii_are_seeded_and_leave_monodisperse_species_alone():
    sp = [{"radius": 0.5, "radius_sd": 0.0, "radius_cut": 3.0}, {"radius": 0.7, "radius_sd": 0.05, "radius_cut": 3.0}]
    a, b, c = (species_radii(sp, [10, 10], s) for s in (1, 1, 2))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a[10:], c[10:])
    np.testing.assert_array_equal(a[:10], 0.5)


def test_a_cut_reaching_zero_radius_is_refused_with_the_key():
    with pytest.raises(SceneError, match=r"species\[0\]\.radius_sd = 0\.2.*must stay > 0"):
        Scene.from_dict({"species": [{"name": "a", "radius": 0.5, "radius_sd": 0.2, "fraction": 1.0}]})
    with pytest.raises(SceneError, match=r"species\[0\]\.radius_cut = 0\.0"):
        Scene.from_dict({"species": [{"name": "a", "radius": 0.5, "radius_sd": 0.01, "radius_cut": 0.0,
                                      "fraction": 1.0}]})


def test_polydisperse_run_stores_the_drawn_radii_at_the_asked_phi(tmp_path):
    from taichi_gran import Simulation
    from taichi_gran.analysis import read_run

    scene = Scene.from_dict({
        "name": "poly", "system": {"n": 120, "phi": 0.775, "seed": 4},
        "species": [{"name": "driven", "radius": 0.6, "radius_sd": 0.06, "radius_cut": 2.0, "fraction": 0.5,
                     "driven": True, "drag": 50.0},
                    {"name": "passive", "radius": 0.6, "radius_sd": 0.06, "radius_cut": 2.0, "fraction": 0.5,
                     "drag": 50.0}],
        "contact": {"mu": 1.0}, "drive": {"F0": 100.0}, "output": {"cycles": 2}})
    sim = Simulation(scene)
    sim.run(out=tmp_path / "p.h5")
    run = read_run(tmp_path / "p.h5")
    assert run.status == "complete"
    assert np.unique(run.radius).size == 120  # every disk its own radius
    assert run.radius.min() >= 0.48 and run.radius.max() <= 0.72
    assert run.phi == pytest.approx(0.775, rel=1e-12)
    np.testing.assert_array_equal(run.radius, species_radii(scene["species"], [60, 60], 4))
