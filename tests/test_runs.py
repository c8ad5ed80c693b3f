"""Run files: layout, bit-identical reruns, bit-identical resume, starting from stored states."""
import subprocess
import sys

import h5py
import numpy as np
import pytest
import yaml

from taichi_gran import Scene, Simulation
from taichi_gran._taichi import available_cpus
from taichi_gran.storage import read_frame

SMALL = {"name": "small", "system": {"n": 120, "phi": 0.80, "seed": 3},
         "contact": {"mu": 1.0}, "output": {"cycles": 3, "tracers": [0, 7]}}


def frames(path):
    with h5py.File(path) as h:
        return {k: h[f"particles/all/{k}/value"][...] for k in ("position", "velocity", "angular_velocity")}


def test_run_file_layout(tmp_path):
    out = tmp_path / "r.h5"
    sim = Simulation(Scene.from_dict(SMALL))
    sim.run(out=out)
    with h5py.File(out) as h:
        assert h.attrs["status"] == "complete"
        part = h["particles/all"]
        assert list(part["position/step"][...]) == [0, 1000, 2000, 3000]
        assert part["position/value"].shape == (4, 120, 2)
        assert part["position/time"][-1] == pytest.approx(3.0)
        assert list(part["box"].attrs["boundary"]) == [b"periodic", b"periodic"]
        L = part["box/edges"][...]
        assert np.sum(np.pi * part["radius"][...] ** 2) / (L[0] * L[1]) == pytest.approx(0.80, rel=1e-12)
        assert sorted(set(part["species"][...])) == [0, 1]
        p = h["parameters/taichi_gran"]
        resolved = yaml.safe_load(p.attrs["scene_yaml"])
        assert resolved["contact"]["kt"] == pytest.approx(2 / 7 * 1000)  # defaults filled in
        assert list(p.attrs["species_names"]) == ["small", "large"]
        tr = h["observables/tracers"]
        assert tr["position"].shape == (3000, 2, 2) and list(tr["id"][...]) == [0, 7]
        # tracer samples at cycle ends equal the stroboscopic frames
        np.testing.assert_array_equal(tr["position"][999], part["position/value"][1][[0, 7]])
        assert "checkpoint" in h


def test_identical_reruns_are_bit_identical(tmp_path):
    for name in ("a.h5", "b.h5"):
        Simulation(Scene.from_dict(SMALL)).run(out=tmp_path / name)
    fa, fb = frames(tmp_path / "a.h5"), frames(tmp_path / "b.h5")
    for k in fa:
        assert np.array_equal(fa[k], fb[k]), k
    assert np.any(fa["position"][-1] != fa["position"][0])
    other = dict(SMALL, system=dict(SMALL["system"], seed=4))
    Simulation(Scene.from_dict(other)).run(out=tmp_path / "c.h5")
    assert not np.array_equal(frames(tmp_path / "c.h5")["position"], fa["position"])


def test_resume_from_checkpoint_is_bit_identical(tmp_path):
    full = tmp_path / "full.h5"
    Simulation(Scene.from_dict(SMALL)).run(cycles=4, out=full)
    part = tmp_path / "part.h5"
    Simulation(Scene.from_dict(SMALL)).run(cycles=2, out=part)
    sim = Simulation.from_checkpoint(part)
    assert sim.state.step == 2000
    sim.run(cycles=2, out=part, append=True)
    fa, fb = frames(full), frames(part)
    for k in fa:
        assert np.array_equal(fa[k], fb[k]), k
    with h5py.File(part) as h:
        assert h.attrs["status"] == "complete"
        assert list(h["particles/all/position/step"][...]) == [0, 1000, 2000, 3000, 4000]
        assert h["observables/tracers/step"][-1] == 4000 and h["observables/tracers/step"].shape == (4000,)


def test_start_from_stored_frame_and_refuse_overwrite(tmp_path):
    first = tmp_path / "first.h5"
    Simulation(Scene.from_dict(SMALL)).run(cycles=1, out=first)
    last = read_frame(first, -1)
    scene = Scene.from_dict(dict(SMALL, initial={"source": "hdf5", "path": str(first), "velocity": "keep"}))
    sim = Simulation(scene)
    np.testing.assert_allclose(sim.state.unwrapped_positions(), last["position"], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(sim.state.velocities(), last["velocity"])
    from taichi_gran.storage import RunFileError

    with pytest.raises(RunFileError, match="exists already"):
        sim.run(cycles=1, out=first)
    assert frames(first)["position"].shape[0] == 2  # untouched


def test_cli_run_writes_complete_file(tmp_path):
    scene = tmp_path / "tiny.yaml"
    scene.write_text(yaml.safe_dump(dict(SMALL, name="tiny")))
    p = subprocess.run([sys.executable, "-m", "taichi_gran.cli", "run", str(scene), "--out", str(tmp_path),
                        "--cycles", "2", "--quiet"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    with h5py.File(tmp_path / "tiny.h5") as h:
        assert h.attrs["status"] == "complete"
        assert h["particles/all/position/value"].shape[0] == 3


def test_resume_after_a_crash_truncates_to_the_checkpoint_and_matches(tmp_path, monkeypatch):
    """A run killed after frame 5 with checkpoints every 2 frames resumes from frame 4: frames and
    tracer samples after the checkpoint are dropped and recomputed, bit-identical to one straight run."""
    scene = Scene.from_dict(dict(SMALL, output=dict(SMALL["output"], checkpoint_every=2)))
    full = tmp_path / "full.h5"
    Simulation(scene).run(cycles=6, out=full)
    crashed = tmp_path / "crashed.h5"
    sim = Simulation(scene)
    real_advance = sim.advance
    calls = {"n": 0}

    def dying_advance(n, buf=None):
        if calls["n"] == 5:
            raise KeyboardInterrupt  # killed during the 6th cycle
        calls["n"] += 1
        real_advance(n, buf)

    monkeypatch.setattr(sim, "advance", dying_advance)
    with pytest.raises(KeyboardInterrupt):
        sim.run(cycles=6, out=crashed)
    with h5py.File(crashed) as h:
        assert h.attrs["status"].startswith("failed")
        assert h["particles/all/position/step"][-1] == 5000 and h["checkpoint"].attrs["step"] == 4000
    resumed = Simulation.from_checkpoint(crashed)
    resumed.run(cycles=2, out=crashed, append=True)
    for k, v in frames(full).items():
        assert np.array_equal(v, frames(crashed)[k]), k
    with h5py.File(full) as a, h5py.File(crashed) as b:
        for k in ("step", "position", "velocity"):
            assert np.array_equal(a[f"observables/tracers/{k}"][...], b[f"observables/tracers/{k}"][...]), k
        assert b.attrs["status"] == "complete"


def test_float32_run_tracks_float64(tmp_path):
    """precision: float32 (its own Taichi initialisation, so in a subprocess): after 100 steps of a
    dilute driven system positions agree with float64 to 1e-4 (float32 resolves L·6e-8 ≈ 1e-6)."""
    data = dict(SMALL, name="f32", system={"n": 60, "phi": 0.5, "seed": 2},
                output={"cycles": 1, "frames_per_cycle": 10}, integration={"precision": "float32"})
    (tmp_path / "f32.yaml").write_text(yaml.safe_dump(data))
    p = subprocess.run([sys.executable, "-m", "taichi_gran.cli", "run", str(tmp_path / "f32.yaml"), "--out",
                        str(tmp_path), "--quiet"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    ref = Simulation(Scene.from_dict(dict(data, integration={"precision": "float64"})))
    ref.advance(100)
    x32 = read_frame(tmp_path / "f32.h5", 1)["position"]
    np.testing.assert_allclose(x32, ref.state.unwrapped_positions(), rtol=0, atol=1e-4)
    assert np.abs(x32 - ref.state.unwrapped_positions()).max() > 0  # it really ran in float32


@pytest.mark.parametrize("argv, message", [
    (["resume", "{txt}", "--cycles", "1"], "cannot open as HDF5"),
    (["resume", "{nock}", "--cycles", "1"], "has no checkpoint"),
    (["analyze", "{txt}"], "taichi-gran: error:"),
    (["render", "{h5}", "--frames", "99"], "out of range"),
    (["resume", "{nock}", "--cycles", "-1"], "--cycles = -1"),
])
def test_cli_bad_files_give_one_line_errors(tmp_path, argv, message):
    txt = tmp_path / "not_a_run.txt"
    txt.write_text("hello")
    nock = tmp_path / "nock.h5"
    Simulation(Scene.from_dict(dict(SMALL, output={"cycles": 1, "checkpoint": False}))).run(out=nock)
    args = [a.format(txt=txt, nock=nock, h5=nock) for a in argv]
    p = subprocess.run([sys.executable, "-m", "taichi_gran.cli", *args], capture_output=True, text=True, timeout=300)
    assert p.returncode == 2, p.stderr
    assert message in p.stderr and "Traceback" not in p.stderr


def test_checkpoint_survives_a_writer_killed_mid_checkpoint(tmp_path):
    """Checkpoints alternate between two slots behind a soft link. Killed while relinking (no
    /checkpoint), resume takes the newest complete slot; killed while writing a slot (marked
    incomplete), it takes the other one, and continuing from there reproduces the frames bit for bit."""
    out = tmp_path / "cp.h5"
    scene = Scene.from_dict(dict(SMALL, output=dict(SMALL["output"], checkpoint_every=1, tracers=[])))
    Simulation(scene).run(cycles=3, out=out)
    with h5py.File(out, "r+") as h:
        steps = {name: int(g.attrs["step"]) for name, g in h["checkpoint_slots"].items()}
        assert sorted(steps.values()) == [2000, 3000]
        del h["checkpoint"]  # killed between unlinking and relinking
    assert Simulation.from_checkpoint(out).state.step == 3000
    with h5py.File(out, "r+") as h:
        newest = max(steps, key=steps.get)
        h[f"checkpoint_slots/{newest}"].attrs["complete"] = 0  # killed while writing that slot
    sim = Simulation.from_checkpoint(out)
    assert sim.state.step == 2000
    sim.advance(1000)
    np.testing.assert_array_equal(sim.state.unwrapped_positions(), frames(out)["position"][3])


@pytest.mark.skipif(available_cpus() < 2, reason="the split structure needs 2 CPU threads")
def test_cli_engine_overrides_run_split_and_resume_serial(tmp_path, capsys):
    """`--structure` overrides engine.structure for run and resume (a busy machine can finish a split run
    on one core); a bad value is a one-line error with exit status 2."""
    from taichi_gran.cli import main

    scene = tmp_path / "tiny.yaml"
    scene.write_text(yaml.safe_dump(dict(SMALL, name="tiny")))
    assert main(["run", str(scene), "--out", str(tmp_path), "--cycles", "1", "--structure", "split", "--quiet"]) == 0
    run = tmp_path / "tiny.h5"
    with h5py.File(run) as h:
        assert yaml.safe_load(h["parameters/taichi_gran"].attrs["scene_yaml"])["engine"]["structure"] == "split"
    assert main(["resume", str(run), "--cycles", "1", "--structure", "serial", "--quiet"]) == 0
    with h5py.File(run) as h:
        assert h.attrs["status"] == "complete"
        assert list(h["particles/all/position/step"][...]) == [0, 1000, 2000]
    assert main(["run", str(scene), "--out", str(tmp_path), "--structure", "omp", "--overwrite", "--quiet"]) == 2
    assert "engine.structure = 'omp'" in capsys.readouterr().err
