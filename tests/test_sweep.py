"""Parameter sweeps: grid expansion, Dask runs (local worker processes), resume, determinism, CLI."""
import json

import h5py
import numpy as np
import pytest
import yaml

from taichi_gran import Scene, SceneError, Simulation
from taichi_gran.sweep import expand_grid, parse_settings, run_sweep

distributed = pytest.importorskip("distributed")

# tiny and short: N = 40, one driving period; allow_unstable_dt lets a sweep value blow up
BASE = {"name": "tiny", "system": {"n": 40, "phi": 0.80, "seed": 3}, "contact": {"mu": 0.5},
        "integration": {"allow_unstable_dt": True}, "output": {"cycles": 1}}
STABLE, UNSTABLE = 0.001, 0.05  # dt = 0.05 is above the contact/drag limit (~0.02): speed runaway
SETTINGS = {"system.phi": [0.78, 0.80], "integration.dt": [STABLE, UNSTABLE]}


def base_scene(**changes):
    data = yaml.safe_load(yaml.safe_dump(BASE))
    for sec, vals in changes.items():
        data.setdefault(sec, {}).update(vals)
    return Scene.from_dict(data)


def frames(path):
    with h5py.File(path, "r") as h:
        return {k: h[f"particles/all/{k}/value"][...] for k in ("position", "velocity", "angular_velocity")}


def file_status(path):
    with h5py.File(path, "r") as h:
        return str(h.attrs["status"])


# --------------------------------------------------------------------------- expand_grid
def test_expand_grid_product_labels_types_seeds():
    settings = parse_settings(["system.phi=0.78,0.8", "contact.mu=0,1,true", "output.checkpoint=true,false"])
    assert settings["system.phi"] == [0.78, 0.8] and all(type(v) is float for v in settings["system.phi"])
    assert [type(v) for v in settings["contact.mu"]] == [int, int, bool]
    assert settings["output.checkpoint"] == [True, False]
    assert parse_settings(["integration.dt=1e-3"]) == {"integration.dt": [0.001]}  # PyYAML reads 1e-3 as str
    assert parse_settings(["system.box=[30,30],[32, 32]"]) == {"system.box": [[30, 30], [32, 32]]}

    base = base_scene()
    settings = {"system.phi": [0.78, 0.8], "species.0.drag": [10, 50.0], "species.large.driven": [True]}
    points = expand_grid(base, settings, seeds=3)
    assert len(points) == 2 * 2 * 1 * 3
    labels = [lb for lb, _ in points]
    assert len(set(labels)) == len(labels)
    assert all(sc["name"] == lb and sc["output"]["file"] == f"{lb}.h5" for lb, sc in points)
    assert all(set(lb) <= set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789._=+-") for lb in labels)
    assert labels[0] == "tiny__system.phi=0.78__species.0.drag=10__species.large.driven=true__seed=3"
    combos = {(sc["system"]["phi"], sc["species"][0]["drag"], sc["system"]["seed"]) for _, sc in points}
    assert len(combos) == len(points)  # every (value, value, seed) once
    assert {sc["system"]["seed"] for _, sc in points} == {3, 4, 5}  # base seed + s
    assert all(sc["species"][1]["driven"] is True for _, sc in points)
    assert all(type(sc["species"][0]["drag"]) is float for _, sc in points)  # Scene typed int 10 as a number
    assert base["system"]["phi"] == 0.80 and base["system"]["seed"] == 3  # the base is not changed


def test_expand_grid_rederives_default_kt():
    points = expand_grid(base_scene(), {"contact.kn": [1000.0, 2000.0]})
    assert [sc["contact"]["kt"] for _, sc in points] == pytest.approx([2 / 7 * 1000, 2 / 7 * 2000])


@pytest.mark.parametrize("settings, words", [
    ({"system.foo": [1]}, ["system.foo", "unknown key", "n, phi, aspect, box, seed"]),
    ({"system.phi": [1.5]}, ["system.phi = 1.5", "0 < phi < 1"]),
    ({"integration.integrator": ["rk4"]}, ["integration.integrator", "'velocity_verlet'", "'euler'"]),
    ({"foo.bar": [1]}, ["foo.bar", "unknown section", "system, contact"]),
    ({"species.5.drag": [1]}, ["species.5.drag", "0 = small, 1 = large"]),
    ({"system.phi.x": [1]}, ["system.phi.x", "allowed keys in system are n, phi"]),
    ({"system.phi": []}, ["system.phi", "non-empty list"]),
    ({"system.phi": [0.8, 0.8]}, ["system.phi", "given twice"]),
])
def test_expand_grid_bad_settings(settings, words):
    with pytest.raises(SceneError) as e:
        expand_grid(base_scene(), settings)
    for w in words:
        assert w in str(e.value)


def test_parse_settings_errors():
    for bad in (["system.phi"], ["=0.8"], ["system.phi="], ["system.phi=0.8", "system.phi=0.9"]):
        with pytest.raises(SceneError, match="--set"):
            parse_settings(bad)


# --------------------------------------------------------------------------- Dask runs
@pytest.fixture(scope="module")
def first_sweep(tmp_path_factory):
    """4 points on run_sweep's own LocalCluster (2 worker processes): 2 stable, 2 blow up."""
    out = tmp_path_factory.mktemp("sweep")
    done_in_json = []  # finished points in sweep.json each time a point finishes

    def record(summary):
        doc = json.loads((out / "sweep.json").read_text())
        done_in_json.append(sum(p["status"] != "pending" for p in doc["points"]))

    results = run_sweep(base_scene(), SETTINGS, seeds=1, out_dir=out, cycles=1, n_workers=2, callback=record)
    return out, results, done_in_json


def test_sweep_runs_every_point(first_sweep):
    out, results, done_in_json = first_sweep
    assert len(results) == 4
    ok = [s for s in results if s["parameters"]["integration.dt"] == STABLE]
    assert [s["status"] for s in ok] == ["complete", "complete"]
    assert sorted(s["parameters"]["system.phi"] for s in ok) == [0.78, 0.80]
    for s in ok:
        path = out / f"{s['label']}.h5"
        assert s["path"] == str(path) and path.exists() and file_status(path) == "complete"
        assert s["parameters"]["system.seed"] == 3 and s["steps"] == 1000 and s["steps_per_s"] > 0
        assert s["wall_s"] > 0 and s["skipped"] is False
        assert s["analysis"]["run_status"] == "complete" and s["analysis"]["op"] >= 0
        with h5py.File(path, "r") as h:
            stored = yaml.safe_load(h["parameters/taichi_gran"].attrs["scene_yaml"])
            assert h["particles/all/position/value"].shape == (2, 40, 2)
        assert stored["system"]["phi"] == s["parameters"]["system.phi"] and stored["name"] == s["label"]
        assert stored["engine"]["threads"] == 1  # one Taichi thread per worker
    doc = json.loads((out / "sweep.json").read_text())
    assert [p["label"] for p in doc["points"]] == [s["label"] for s in results]
    assert [p["status"] for p in doc["points"]] == [s["status"] for s in results]
    assert done_in_json == [1, 2, 3, 4]  # sweep.json was rewritten as each point finished


def test_unstable_point_fails_alone(first_sweep):
    out, results, _ = first_sweep
    bad = [s for s in results if s["parameters"]["integration.dt"] == UNSTABLE]
    assert len(bad) == 2
    for s in bad:
        assert s["status"].startswith("failed: step ") and "unstable" in s["status"]
        assert file_status(out / f"{s['label']}.h5").startswith("failed")  # frames before the blow-up kept


def test_dask_run_bit_identical_to_direct_run(first_sweep, tmp_path):
    out, results, _ = first_sweep
    s = next(s for s in results if s["status"] == "complete")
    scene = dict(expand_grid(base_scene(), SETTINGS))[s["label"]]
    Simulation(scene).run(cycles=1, out=tmp_path / "direct.h5")  # this process, its own Taichi threads
    a, b = frames(out / f"{s['label']}.h5"), frames(tmp_path / "direct.h5")
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    assert not np.array_equal(a["position"][0], a["position"][-1])


@pytest.fixture(scope="module")
def cluster():
    from distributed import LocalCluster

    c = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    yield c
    c.close()


def test_rerun_skips_complete_points(first_sweep, cluster):
    from distributed import Client

    out, first, _ = first_sweep
    mtimes = {s["label"]: (out / f"{s['label']}.h5").stat().st_mtime_ns for s in first}
    with Client(cluster) as client:
        again = run_sweep(base_scene(), SETTINGS, out_dir=out, cycles=1, client=client)
        assert client.status == "running"  # a client passed in is left open
    for s0, s in zip(first, again):
        assert s["label"] == s0["label"]
        if s0["status"] == "complete":
            assert s["status"] == "complete" and s["skipped"] is True
            assert s["analysis"] == s0["analysis"]
            assert (out / f"{s['label']}.h5").stat().st_mtime_ns == mtimes[s["label"]]  # not rewritten
        else:  # failed points are rerun (and fail again)
            assert s["skipped"] is False and s["status"].startswith("failed: step ")
    # a complete file of another scene under the same label is neither skipped nor replaced
    other = run_sweep(base_scene(drive={"F0": 10.0}), {"system.phi": [0.78], "integration.dt": [STABLE]},
                      out_dir=out, cycles=1, client=None, n_workers=1)  # nothing to run: no cluster started
    assert other[0]["status"].startswith("failed:") and "different scene" in other[0]["status"]
    assert (out / f"{other[0]['label']}.h5").stat().st_mtime_ns == mtimes[other[0]["label"]]


def test_cli_sweep(cluster, tmp_path, capsys):
    from taichi_gran.cli import main

    scene = tmp_path / "tiny.yaml"
    scene.write_text(yaml.safe_dump(BASE))
    out = tmp_path / "cli"
    rc = main(["sweep", str(scene), "--set", f"integration.dt={STABLE},{UNSTABLE}", "--out", str(out),
               "--cycles", "1", "--scheduler", cluster.scheduler_address])
    lines = capsys.readouterr().out.splitlines()
    assert rc == 3  # one point failed
    assert len(lines) == 2
    good = next(ln for ln in lines if f"dt={STABLE}" in ln)
    assert "complete" in good and "steps/s" in good and "OP = " in good and "tau = " in good
    assert "failed: step" in next(ln for ln in lines if f"dt={UNSTABLE}" in ln)
    assert len(json.loads((out / "sweep.json").read_text())["points"]) == 2
    # a bad --set is a user error (exit 2) found before any cluster starts
    assert main(["sweep", str(scene), "--set", "system.phi=2", "--out", str(out)]) == 2
    assert "system.phi = 2" in capsys.readouterr().err


# --------------------------------------------------------------------------- review fixes
def test_parse_value_reads_numbers_as_a_scene_file_does():
    from taichi_gran.sweep import parse_value

    # 1e-3 inside a list or mapping is a float too, as in a scene file
    assert parse_settings(["k=[1e-3,2]"]) == {"k": [[0.001, 2]]}
    assert parse_value("{a: 1e-3, b: [-2E+2]}") == {"a": 0.001, "b": [-200.0]}
    assert parse_value("1e-3") == 0.001 and parse_value("abc") == "abc" and parse_value("0x") == "0x"


def _tiny_run(tmp_path, cycles=1):
    scene = base_scene(integration={"dt": STABLE})
    path = tmp_path / "tiny.h5"
    Simulation(scene).run(cycles=cycles, out=path)
    return scene, path


def test_no_complete_checkpoint_slot_is_not_resumable(tmp_path):
    from taichi_gran.sweep import _existing_status

    scene, path = _tiny_run(tmp_path)
    with h5py.File(path, "r+") as h:  # an unfinished run whose every checkpoint slot is half written
        h.attrs["status"] = "running"
        del h["checkpoint"]
        for g in h["checkpoint_slots"].values():
            g.attrs["complete"] = 0
    assert _existing_status(path, scene.data, 1) == ("incomplete", None)  # rerun, not resumed


def _resume_task(scene, path, cycles, engine):
    data = scene.data
    data["engine"].update(engine)
    return {"label": "tiny", "scene": data, "path": str(path), "cycles": cycles, "analyze": False,
            "overwrite": False, "parameters": {}, "resume": True}


def test_resume_uses_the_task_engine_and_counts_only_its_own_steps(tmp_path, monkeypatch):
    from taichi_gran.sweep import run_point

    scene, path = _tiny_run(tmp_path, cycles=1)
    made = []
    original = Simulation.from_checkpoint.__func__

    def spy(cls, p, engine=None):
        sim = original(cls, p, engine=engine)
        made.append((sim, int(sim.state.step)))
        return sim

    monkeypatch.setattr(Simulation, "from_checkpoint", classmethod(spy))
    task = _resume_task(scene, path, 2, {"threads": 1, "structure": "serial"})
    summary = run_point(task)
    assert summary["status"] == "complete"
    (sim, step0), = made
    assert sim.scene["engine"] == task["scene"]["engine"]  # the worker's engine, not the file's
    assert step0 == scene.steps_per_cycle and summary["steps"] == 2 * scene.steps_per_cycle
    assert summary["steps_per_s"] == pytest.approx((summary["steps"] - step0) / sim.wall_time)
