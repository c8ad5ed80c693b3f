"""Scene files: validation messages name the key path, the value and what is allowed."""
import subprocess
import sys

import pytest
import yaml

from taichi_gran import Scene, SceneError


def errors_of(data):
    with pytest.raises(SceneError) as exc:
        Scene.from_dict(data)
    return str(exc.value)


@pytest.mark.parametrize("data, expected", [
    ({"sytem": {}}, "sytem: unknown key"),
    ({"system": {"phi": 1.0}}, "system.phi = 1.0: allowed is 0 < phi < 1"),
    ({"system": {"n": 0}}, "system.n = 0: allowed is a positive integer"),
    ({"system": {"n": "many"}}, "system.n = 'many': must be an integer"),
    ({"contact": {"mu": -0.1}}, "contact.mu = -0.1: allowed is 0 <= mu <= 1e4"),
    ({"contact": {"kn": True}}, "contact.kn = True: must be a number"),
    ({"contact": {"fricton": 1}}, "contact.fricton: unknown key; allowed keys are kn, kt"),
    ({"integration": {"dt": 0}}, "integration.dt = 0.0: allowed is > 0"),
    ({"integration": {"dt": -1e-3}}, "integration.dt = -0.001: allowed is > 0"),
    ({"integration": {"integrator": "rk4"}}, "integration.integrator = 'rk4': allowed is 'velocity_verlet'"),
    ({"species": [{"name": "a", "radius": -0.5, "fraction": 1.0}]}, "species[0].radius = -0.5: allowed is > 0"),
    ({"species": [{"radius": 0.5, "fraction": 1.0}]}, "species[0].name: missing (required)"),
    ({"species": [{"name": "a", "radius": 0.5, "fraction": 0.4}, {"name": "b", "radius": 0.7, "fraction": 0.4}]},
     "must add up to 1"),
    ({"drive": {"omega": 1.0}}, "must be an integer number of time steps"),
    ({"initial": {"source": "lammps"}}, "initial.path = null: required"),
    ({"output": {"tracers": [-1]}}, "output.tracers = [-1]: allowed is a list of particle ids"),
    ({"engine": {"structure": "split", "threads": 1}}, "engine.structure = 'split': needs engine.threads >= 2"),
    ({"engine": {"structure": "split", "arch": "gpu"}}, "engine.structure = 'split': runs on the cpu only"),
    ({"engine": {"structure": "omp"}}, "engine.structure = 'omp': allowed is 'auto'"),
])
def test_bad_values_give_one_clear_message(data, expected):
    assert expected in errors_of(data)


def test_all_problems_reported_together():
    msg = errors_of({"system": {"phi": 2.0, "n": -3}, "contact": {"mu": -1}})
    assert "system.phi" in msg and "system.n" in msg and "contact.mu" in msg


def test_defaults_are_filled_and_round_trip():
    s = Scene.from_dict({})
    assert s["contact"]["kt"] == pytest.approx(2 / 7 * 1000.0)
    assert s.steps_per_cycle == 1000
    again = Scene.from_dict(yaml.safe_load(s.to_yaml()))
    assert again.data == s.data


def test_cli_reports_bad_scene_without_traceback(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("system: {phi: 1.2}\ncontact: {mu: -1}\n")
    p = subprocess.run([sys.executable, "-m", "taichi_gran.cli", "run", str(bad), "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert "system.phi = 1.2" in p.stderr and "contact.mu = -1" in p.stderr
    assert "Traceback" not in p.stderr
    assert not list(tmp_path.glob("*.h5"))
    notyaml = tmp_path / "x.yaml"
    notyaml.write_text("system: [unclosed\n")
    p = subprocess.run([sys.executable, "-m", "taichi_gran.cli", "run", str(notyaml)], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 2 and "not valid YAML" in p.stderr and "Traceback" not in p.stderr


def test_shipped_scenes_are_valid():
    from pathlib import Path

    scenes = sorted((Path(__file__).parent.parent / "scenes").glob("*.yaml"))
    assert scenes
    for path in scenes:
        Scene.from_yaml(path)


def test_replace_re_derives_defaults_but_keeps_given_values():
    """kt left to its default follows a changed kn (2/7 kn); a kt given explicitly stays."""
    assert Scene.from_dict({}).replace(contact={"kn": 2000.0})["contact"]["kt"] == pytest.approx(2 / 7 * 2000.0)
    given = Scene.from_dict({"contact": {"kt": 100.0}})
    assert given.replace(contact={"kn": 2000.0})["contact"]["kt"] == 100.0
