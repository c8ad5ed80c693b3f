"""Run files: layout, bit-identical reruns, bit-identical resume, starting from stored states."""
import getpass
import subprocess
import sys

import h5py
import numpy as np
import pytest
import yaml

from taichi_gran import Scene, Simulation
from taichi_gran._taichi import available_cpus
from taichi_gran import runfile
from taichi_gran.runfile import read_frame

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
        tr = h["particles/tracers"]
        assert tr["position/value"].shape == (3000, 2, 2) and list(tr["id"][...]) == [0, 7]
        assert list(tr["velocity/step"][[0, -1]]) == [1, 3000] and tr.attrs["samples_written"] == 3000
        # tracer samples at cycle ends equal the stroboscopic frames
        np.testing.assert_array_equal(tr["position/value"][999], part["position/value"][1][[0, 7]])
        assert "checkpoint" in h and "observables" not in h


def test_h5md_header_units_box_and_compression(tmp_path, monkeypatch):
    """H5MD 1.1: fixed-length author/creator strings (the author from $TAICHI_GRAN_AUTHOR), the
    units module with reduced-unit ``unit`` attributes, a box in every particles group (the
    tracers' is a hard link to the frames' box), and frame and tracer values chunked, shuffled,
    deflated and checksummed."""
    monkeypatch.setenv("TAICHI_GRAN_AUTHOR", "A. Physicist")
    out = tmp_path / "r.h5"
    Simulation(Scene.from_dict(dict(SMALL, output=dict(SMALL["output"], cycles=1)))).run(out=out)
    with h5py.File(out) as h:
        for group, key, text in (("h5md/author", "name", b"A. Physicist"), ("h5md/creator", "name", b"taichi_gran")):
            attr = h[group].attrs.get_id(key)
            assert attr.dtype.kind == "S" and h[group].attrs[key] == text  # fixed-length, not variable
        assert h["h5md/creator"].attrs.get_id("version").dtype.kind == "S"
        assert list(h["h5md/modules/units"].attrs["version"]) == [1, 0]
        units = {"particles/all/position/value": "d", "particles/all/velocity/value": "d T-1",
                 "particles/all/angular_velocity/value": "T-1", "particles/all/position/time": "T",
                 "particles/all/box/edges": "d", "particles/all/radius": "d",
                 "particles/tracers/position/value": "d", "particles/tracers/velocity/value": "d T-1",
                 "particles/tracers/velocity/time": "T"}
        for key, unit in units.items():
            assert h[key].attrs["unit"] == unit, key
        assert h["particles/tracers/box"] == h["particles/all/box"]  # one group, two names
        for key in ("particles/tracers/position/value", "particles/tracers/velocity/value"):
            ds = h[key]
            assert (ds.compression, ds.shuffle, ds.fletcher32) == ("gzip", True, True), key
        for key in ("particles/all/position/value", "particles/all/velocity/value",
                    "particles/all/angular_velocity/value"):  # frames: checksummed, not compressed
            ds = h[key]
            assert (ds.compression, ds.fletcher32) == (None, True), key
        assert h["particles/all/position/value"].chunks == (1, 120, 2)  # one chunk per frame
        assert h["particles/tracers/position/value"].chunks == (1000, 2, 2)  # one per frame interval
    monkeypatch.delenv("TAICHI_GRAN_AUTHOR")
    monkeypatch.setattr(getpass, "getuser", lambda: "login")
    assert runfile.author_name() == "login"  # without the variable: the login name

    def no_user():
        raise KeyError("getpwuid(): uid not found")

    monkeypatch.setattr(getpass, "getuser", no_user)
    assert runfile.author_name() == "unknown"  # no USER/LOGNAME and no passwd entry


def test_frames_and_compressed_tracers_round_trip_exactly(tmp_path):
    """The frames and the compressed tracer samples hold the engine's float64 values bit for bit: the
    last frame equals the (uncompressed) checkpoint's state, the tracer samples the frames."""
    out = tmp_path / "r.h5"
    sim = Simulation(Scene.from_dict(SMALL))
    sim.run(out=out)
    last = read_frame(out, -1)
    st = Simulation.from_checkpoint(out).state
    assert np.array_equal(last["position"], st.unwrapped_positions())
    assert np.array_equal(last["velocity"], st.velocities())
    assert np.array_equal(last["angular_velocity"], st.angular_velocities())
    assert np.array_equal(last["position"], sim.state.unwrapped_positions())
    with h5py.File(out) as h:
        tr = h["particles/tracers"]
        assert np.array_equal(tr["position/value"][-1], last["position"][[0, 7]])
        assert np.array_equal(tr["velocity/value"][-1], last["velocity"][[0, 7]])


def test_layout_reads_with_pyh5md(tmp_path):
    """pyh5md (where installed) opens the file as H5MD and reads every particles group's elements."""
    pyh5md = pytest.importorskip("pyh5md")
    out = tmp_path / "r.h5"
    Simulation(Scene.from_dict(dict(SMALL, output=dict(SMALL["output"], cycles=1)))).run(out=out)
    with pyh5md.File(str(out), "r") as f:
        assert sorted(f["particles"]) == ["all", "tracers"]
        for name in ("all", "tracers"):
            group = f.particles_group(name)
            assert group["box"].attrs["dimension"] == 2 and "edges" in group["box"]
            for key in ("position", "velocity"):
                element = pyh5md.element(group, key)
                assert element.element_type == "TimeElement"
                assert element.value.shape[0] == element.step.shape[0] == element.time.shape[0]
        ids = pyh5md.element(f.particles_group("tracers"), "id")
        assert ids.element_type == "FixedElement" and list(ids.value[()]) == [0, 7]
        spins = pyh5md.element(f.particles_group("all"), "angular_velocity")
        assert spins.value.shape == (2, 120)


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
        assert h["particles/tracers/position/step"][-1] == 4000
        assert h["particles/tracers/position/step"].shape == h["particles/tracers/velocity/time"].shape == (4000,)


def test_start_from_stored_frame_and_refuse_overwrite(tmp_path):
    first = tmp_path / "first.h5"
    Simulation(Scene.from_dict(SMALL)).run(cycles=1, out=first)
    last = read_frame(first, -1)
    # the file sets N, the box and the particles: the scene names no system keys (they would be refused)
    from_file = {k: v for k, v in SMALL.items() if k != "system"}
    scene = Scene.from_dict(dict(from_file, initial={"source": "hdf5", "path": str(first), "velocity": "keep"}))
    sim = Simulation(scene)
    np.testing.assert_allclose(sim.state.unwrapped_positions(), last["position"], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(sim.state.velocities(), last["velocity"])
    from taichi_gran.runfile import RunFileError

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
        for k in ("position/step", "position/value", "velocity/time", "velocity/value"):
            assert np.array_equal(a[f"particles/tracers/{k}"][...], b[f"particles/tracers/{k}"][...]), k
        assert b.attrs["status"] == "complete"


@pytest.mark.only_on(arch="cpu", fp="float64", reason="runs its own float32 Taichi in a subprocess, against float64")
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


@pytest.mark.only_on(arch="cpu", fp="float64", reason="the split and serial structures (CPU only) in float64")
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


def test_positions_only_frames_analyse_and_resume_bit_identically(tmp_path):
    """output.fields: [position] stores only positions in the frames (the checkpoint still holds the
    full state): analysis reads it, resume continues it bit-identically to a full-fields run, and a
    reader that needs velocities names the missing field."""
    from taichi_gran.analysis import read_run
    from taichi_gran.scene import SceneError

    slim = dict(SMALL, output=dict(SMALL["output"], fields=["position"]))
    full, part = tmp_path / "full.h5", tmp_path / "slim.h5"
    Simulation(Scene.from_dict(SMALL)).run(cycles=3, out=full)
    Simulation(Scene.from_dict(slim)).run(cycles=2, out=part)
    with h5py.File(part) as h:
        assert list(h["particles/all"]) == ["box", "position", "radius", "species"]
        assert list(h["particles/all"].attrs["fields"]) == [b"position"]
    Simulation.from_checkpoint(part).run(cycles=1, out=part, append=True)
    with h5py.File(full) as a, h5py.File(part) as b:
        assert np.array_equal(a["particles/all/position/value"][...], b["particles/all/position/value"][...])
        assert np.array_equal(a["particles/tracers/velocity/value"][...], b["particles/tracers/velocity/value"][...])
        for k in a["checkpoint"]:  # the same state, bit for bit
            assert np.array_equal(a["checkpoint"][k][...], b["checkpoint"][k][...]), k
    run = read_run(part)
    assert run.n_frames == 4 and run.status == "complete" and run.tracers["position"].shape == (3000, 2, 2)
    last = read_frame(part, -1)
    assert last["velocity"] is None and last["angular_velocity"] is None and last["step"] == 3000
    keep = {"name": "from_slim", "initial": {"source": "hdf5", "path": str(part), "velocity": "keep"},
            "output": {"cycles": 1}}
    with pytest.raises(SceneError, match=r"slim\.h5: stores no velocity frames .*output\.fields = \[position\].*"
                                         r"initial\.velocity = 'keep'"):
        Simulation(Scene.from_dict(keep))
    zero = Simulation(Scene.from_dict(dict(keep, initial=dict(keep["initial"], velocity="zero"))))
    assert np.array_equal(zero.state.unwrapped_positions(), last["position"])
