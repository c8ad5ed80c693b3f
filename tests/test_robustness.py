"""Runs that never lie (issue 11): failed writes, a full disk, signals, kills, --overwrite, damaged
files, files of the previous writer, and scene values that must be refused with the key named."""
import errno
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from taichi_gran import Scene, Simulation
from taichi_gran.runfile import writer as storage
from taichi_gran.analysis import AnalysisError, read_run
from taichi_gran.cli import main
from taichi_gran.scene import SECTIONS, SceneError, _pos, load_yaml
from taichi_gran.simulation import SimulationError
from taichi_gran.runfile import RunFileError, RunWriteError, read_frame

DATA = Path(__file__).parent / "data"
#: 100 steps per cycle: a cycle of 100 disks takes milliseconds
FAST = {"name": "fast", "system": {"n": 100, "phi": 0.80, "seed": 5}, "contact": {"mu": 1.0},
        "drive": {"omega": 62.83185307179586}, "output": {"cycles": 4, "tracers": [3]}}
#: the default 1000 steps per cycle: long enough to be hit by a signal
SLOW = {"name": "slow", "system": {"n": 100, "phi": 0.80, "seed": 5}, "output": {"cycles": 1000}}


def frames(path):
    with h5py.File(path, "r") as h:
        n = h.attrs.get("frames_written", h["particles/all/position/value"].shape[0])
        return {k: h[f"particles/all/{k}/value"][:n] for k in ("position", "velocity", "angular_velocity")}


def status(path):
    with h5py.File(path, "r") as h:
        return str(h.attrs["status"])


def cli(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "taichi_gran.cli", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout)


# ------------------------------------------------------------------ failed writes
@pytest.mark.parametrize("code, text", [(errno.EIO, "Input/output error"), (errno.ENOSPC, "No space left on device")])
def test_a_failed_write_stops_the_run_with_one_message_and_keeps_every_frame(tmp_path, monkeypatch, code, text):
    """An I/O error (or a disk that fills up without the writer seeing it coming) while writing frame 3:
    RunWriteError naming the file and the cause, status 'failed: ...', frames 0-2 intact (equal to an
    undisturbed run's) and verified by the readers."""
    ref = tmp_path / "ref.h5"
    Simulation(Scene.from_dict(FAST)).run(out=ref)
    out = tmp_path / "broken.h5"
    real = storage.RunWriter._append
    calls = {"n": 0}

    def failing_append(ds, values):
        if ds.name == "/particles/all/velocity/value":
            calls["n"] += 1
            if calls["n"] == 4:  # frame 3: position already appended, velocity fails
                raise OSError(code, "Can't synchronously write data")
        real(ds, values)

    monkeypatch.setattr(storage.RunWriter, "_append", staticmethod(failing_append))
    with pytest.raises(RunWriteError, match=rf"broken\.h5: cannot write frame 3 \(step 300\): {text}"):
        Simulation(Scene.from_dict(FAST)).run(out=out)
    assert status(out).startswith("failed: ") and text in status(out)
    got, want = frames(out), frames(ref)
    for k in got:
        assert np.array_equal(got[k], want[k][:3]), k
    assert read_frame(out, -1)["step"] == 200
    assert read_run(out).frames.shape[0] == 3
    assert not list(tmp_path.glob(".*reserve"))


def test_refuses_to_start_a_run_that_cannot_fit_its_first_checkpoint(tmp_path, monkeypatch):
    monkeypatch.setattr(storage, "free_bytes", lambda d: 1000)
    with pytest.raises(RunWriteError, match="not enough free space"):
        Simulation(Scene.from_dict(FAST)).run(out=tmp_path / "r.h5")
    assert not (tmp_path / "r.h5").exists()


@pytest.fixture
def small_disk(tmp_path):
    """A 1 MiB tmpfs (needs root, or skips)."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    if shutil.which("mount") is None or os.geteuid() != 0:
        pytest.skip("a small file system needs root and mount(8)")
    p = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mnt)], capture_output=True, text=True)
    if p.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {p.stderr.strip()}")
    yield mnt
    subprocess.run(["umount", str(mnt)], capture_output=True)


def test_full_disk(small_disk, tmp_path, monkeypatch, capsys):
    """On a 1 MiB file system: the CLI stops at the frame that does not fit (exit 4, one line, no
    'done'), the file says failed and reads back; a resume on the full disk stops the same way and
    keeps every earlier frame. Then a real ENOSPC (the free-space probe blinded) ends the same way."""
    scene = tmp_path / "fill.yaml"
    scene.write_text(yaml.safe_dump(dict(FAST, name="fill", system=dict(FAST["system"], n=400),
                                         output={"cycles": 200})))
    p = cli("run", scene, "--out", small_disk, "--quiet")
    assert p.returncode == 4, p.stderr
    lines = [ln for ln in p.stderr.splitlines() if "error" in ln]
    assert len(lines) == 1 and "fill.h5" in lines[0] and "not enough free space" in lines[0], p.stderr
    assert "done" not in p.stderr and "Traceback" not in p.stderr
    run = small_disk / "fill.h5"
    assert status(run).startswith("failed: ")
    n = read_run(run).frames.shape[0]
    assert 1 < n < 201 and read_frame(run, -1)["step"] == 100 * (n - 1)
    before = frames(run)
    # refused before it drops the frames after the checkpoint that it has not the room to write again
    assert main(["resume", str(run), "--quiet"]) == 4
    assert "not enough free space" in capsys.readouterr().err
    assert status(run).startswith("failed: ")
    after = frames(run)
    for k in before:
        assert np.array_equal(after[k][:n], before[k]), k

    run.unlink()
    monkeypatch.setattr(storage, "free_bytes", lambda d: 2**40)  # the writer no longer sees it coming
    with pytest.raises(RunWriteError, match="No space left on device"):
        Simulation(Scene.from_yaml(scene)).run(out=run)
    assert status(run).startswith("failed: ") and "No space left" in status(run)
    data = read_run(run)
    assert data.frames.shape[0] > 1 and np.all(np.isfinite(data.frames))
    assert list(data.step) == [100 * i for i in range(data.frames.shape[0])]


def test_analyze_without_room_leaves_the_run_file_unchanged(tmp_path, monkeypatch):
    import taichi_gran.analysis.pipeline as an

    run = tmp_path / "r.h5"
    Simulation(Scene.from_dict(FAST)).run(out=run)
    before = run.read_bytes()
    monkeypatch.setattr(an, "free_bytes", lambda d: 100)
    with pytest.raises(AnalysisError, match="not enough free space to store the /analysis group"):
        an.analyze_file(run, transient=1)
    assert run.read_bytes() == before


# ------------------------------------------------------------------ signals and kills
def _start(scene_file, out_dir, *extra):
    """Start `taichi-gran run` and wait until its writer has made the file (its reserve appears)."""
    proc = subprocess.Popen([sys.executable, "-m", "taichi_gran.cli", "run", str(scene_file), "--out", str(out_dir),
                             "--quiet", *extra], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not list(Path(out_dir).glob(".*.reserve")) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    return proc


def _wait_for_frames(run, count, proc, timeout=60):
    """Wait until a running writer has recorded ``count`` frames (read without HDF5's file lock; a
    read that catches the writer mid-flush is retried)."""
    deadline = time.monotonic() + timeout
    while proc.poll() is None and time.monotonic() < deadline:
        try:
            with h5py.File(run, "r", locking=False) as h:
                if int(h.attrs.get("frames_written", 0)) >= count:
                    return
        except (OSError, KeyError):
            pass
        time.sleep(0.05)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_a_signal_checkpoints_marks_interrupted_and_resumes_bit_identically(tmp_path, sig):
    scene = tmp_path / "slow.yaml"
    scene.write_text(yaml.safe_dump(SLOW))
    proc = _start(scene, tmp_path)
    _wait_for_frames(tmp_path / "slow.h5", 2, proc)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + sig, err
    assert f"interrupted: {sig.name} at step" in err and "taichi-gran resume" in err and "Traceback" not in err
    run = tmp_path / "slow.h5"
    assert status(run).startswith(f"interrupted: {sig.name} at step")
    with h5py.File(run, "r") as h:
        step = int(h["checkpoint"].attrs["step"])
        assert step == int(h.attrs["last_frame_step"]) and step % 1000 == 0 and step >= 1000
    cycles = step // 1000
    assert main(["resume", str(run), "--cycles", "1", "--quiet"]) == 0
    assert status(run) == "complete"
    ref = tmp_path / "ref.h5"
    Simulation(Scene.from_dict(SLOW)).run(cycles=cycles + 1, out=ref)
    got, want = frames(run), frames(ref)
    for k in want:
        assert np.array_equal(got[k], want[k]), k


def test_killed_at_random_times_resumes_or_says_why(tmp_path):
    """SIGKILL at random times before the frame-100 checkpoint: the frame-0 checkpoint makes every file
    with a frame resumable (bit-identical); a file killed before it (or while its layout was written)
    says it has no checkpoint or cannot be opened, without blaming the user."""
    scene = tmp_path / "slow.yaml"
    scene.write_text(yaml.safe_dump(SLOW))
    ref = tmp_path / "ref.h5"
    Simulation(Scene.from_dict(SLOW)).run(cycles=1, out=ref)
    rng = random.Random(11)
    resumed = 0
    # at once, at a random time, and after 3 frames (the frame-0 checkpoint is then certainly there)
    for k, delay in enumerate([0.0, rng.uniform(0.2, 1.5), "3 frames"]):
        out = tmp_path / f"k{k}"
        out.mkdir()
        proc = _start(scene, out)
        if delay == "3 frames":
            _wait_for_frames(out / "slow.h5", 3, proc)
        else:
            time.sleep(delay)
        proc.kill()
        proc.communicate(timeout=60)
        run = out / "slow.h5"
        if not run.exists():
            continue
        try:
            sim = Simulation.from_checkpoint(run)
        except RunFileError as e:  # killed while making the file, or before its frame-0 checkpoint
            assert "cannot open as HDF5" in str(e) or "before its first checkpoint" in str(e), str(e)
            assert "output.checkpoint: false?" not in str(e)
            continue
        assert status(run) == "running"  # killed: it never looks complete
        assert sim.state.step == 0
        sim.run(cycles=1, out=run, append=True)
        got, want = frames(run), frames(ref)
        for key in want:
            assert np.array_equal(got[key], want[key]), key
        resumed += 1
    assert resumed >= 1  # the resume path ran (at least for the kill after 3 frames)


def test_checkpoint_at_frame_0_and_every_checkpoint_seconds(tmp_path):
    out = tmp_path / "r.h5"
    scene = Scene.from_dict(dict(FAST, output=dict(FAST["output"], checkpoint_seconds=1e-9, checkpoint_every=1000)))
    steps_seen = []
    real = storage.RunWriter._write_checkpoint

    def spy(self, state):
        steps_seen.append(state.step)
        real(self, state)

    storage.RunWriter._write_checkpoint = spy
    try:
        Simulation(scene).run(out=out)
    finally:
        storage.RunWriter._write_checkpoint = real
    assert steps_seen == [0, 100, 200, 300, 400]  # frame 0, then every frame by the wall-clock rule


# ------------------------------------------------------------------ resume and overwrite
def test_resume_without_cycles_goes_to_the_runs_target(tmp_path):
    """To the target stored when the run started (here the scene's 4 cycles), not past it."""
    run = tmp_path / "r.h5"
    sim = Simulation(Scene.from_dict(FAST))

    def crash_after_the_first_cycle():
        if sim.state.step:
            raise SimulationError("a crash")

    with pytest.raises(SimulationError):
        sim.run(out=run, stop=crash_after_the_first_cycle)
    assert main(["resume", str(run), "--quiet"]) == 0
    with h5py.File(run, "r") as h:
        assert list(h["particles/all/position/step"][...]) == [0, 100, 200, 300, 400]
        assert h.attrs["status"] == "complete" and h.attrs["frames_written"] == 5
    before = frames(run)
    assert main(["resume", str(run), "--quiet"]) == 0  # nothing left to do
    assert all(np.array_equal(before[k], v) for k, v in frames(run).items())
    full = tmp_path / "full.h5"
    Simulation(Scene.from_dict(FAST)).run(out=full)
    assert all(np.array_equal(frames(full)[k], v) for k, v in before.items())


def test_overwrite_keeps_the_old_file_until_the_new_run_has_a_checkpoint(tmp_path, monkeypatch):
    old = tmp_path / "r.h5"
    Simulation(Scene.from_dict(FAST)).run(cycles=1, out=old)
    original = old.read_bytes()
    sim = Simulation(Scene.from_dict(FAST))

    def blow_up(n, buf=None):
        raise SimulationError("step 11: non-finite velocity (NaN/inf) at particle id 3")

    monkeypatch.setattr(sim, "advance", blow_up)
    with pytest.warns(RuntimeWarning, match="previous file was kept"), pytest.raises(SimulationError):
        sim.run(out=old, overwrite=True)
    assert old.read_bytes() == original
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.h5"]
    Simulation(Scene.from_dict(FAST)).run(out=old, overwrite=True)  # a good new run replaces it
    assert status(old) == "complete" and read_frame(old, -1)["step"] == 400
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.h5"]


@pytest.mark.parametrize("bad", ["ABSOLUTE", "../up.h5", "sub/../../up.h5"])
def test_output_file_outside_out_is_refused(tmp_path, capsys, bad):
    elsewhere = tmp_path / "elsewhere.h5"  # an absolute path outside --out
    bad = str(elsewhere) if bad == "ABSOLUTE" else bad
    scene = tmp_path / "s.yaml"
    scene.write_text(yaml.safe_dump(dict(FAST, output={"file": bad})))
    assert main(["run", str(scene), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "output.file" in capsys.readouterr().err
    assert not (tmp_path / "o").exists() and not (tmp_path / "up.h5").exists() and not elsewhere.exists()


# ------------------------------------------------------------------ damage and legacy files
def _flip_byte(path, dataset, chunk=0):
    with h5py.File(path, "r") as h:
        offset = h[dataset].id.get_chunk_info(chunk).byte_offset
    with open(path, "r+b") as f:
        f.seek(offset + 5)
        b = f.read(1)
        f.seek(offset + 5)
        f.write(bytes([b[0] ^ 0xFF]))


def test_damaged_frames_and_checkpoints_are_named(tmp_path):
    run = tmp_path / "r.h5"
    Simulation(Scene.from_dict(dict(FAST, output=dict(FAST["output"], tracers=[])))).run(cycles=2, out=run)
    _flip_byte(run, "particles/all/position/value", chunk=1)
    with pytest.raises(RunFileError, match="position/value: checksum mismatch"):
        read_frame(run, 1)
    with pytest.raises(AnalysisError, match="checksum mismatch"):
        read_run(run)
    from taichi_gran.render import RenderError, render_run

    with pytest.raises(RenderError, match="position/value: checksum mismatch"):
        render_run(run, frames="1", out_dir=tmp_path / "png", size=64)
    with h5py.File(run, "r") as h:  # the checkpoint at the end, the one at frame 0 in the other slot
        linked = h.get("checkpoint", getlink=True).path
    _flip_byte(run, f"{linked}/v")
    with pytest.warns(RuntimeWarning, match="checksum mismatch.*older checkpoint at step 0"):
        assert Simulation.from_checkpoint(run).state.step == 0
    other = "/checkpoint_slots/0" if linked.endswith("1") else "/checkpoint_slots/1"
    _flip_byte(run, f"{other}/v")
    with pytest.raises(RunFileError, match="no readable checkpoint.*checksum mismatch"):
        Simulation.from_checkpoint(run)


def test_damaged_scene_box_radii_and_species_are_named_never_used(tmp_path, capsys):
    """The stored scene and the constant datasets carry checksums like the frames: damage is an error
    naming what is damaged (exit 2), never a run or an analysis of wrong input; a damaged input met by
    resume is damage, not a failed write, and the file's status stays as it was."""
    run = tmp_path / "r.h5"
    Simulation(Scene.from_dict(FAST)).run(cycles=2, out=run)
    good = run.read_bytes()
    for ds in ("particles/all/box/edges", "particles/all/radius", "particles/all/species"):
        run.write_bytes(good)
        _flip_byte(run, ds)
        with pytest.raises(RunFileError, match=f"{ds}: checksum mismatch"):
            read_run(run)
        assert main(["analyze", str(run)]) == 2
        assert f"{ds}: checksum mismatch" in capsys.readouterr().err
    # one digit of the stored scene changed: still a valid scene, but not the one the run was made from
    assert good.count(b"seed: 5") == 1
    run.write_bytes(good.replace(b"seed: 5", b"seed: 6"))
    for argv in (["resume", str(run), "--cycles", "1", "--quiet"], ["analyze", str(run)], ["info", str(run)]):
        assert main(argv) == 2, argv
        out = capsys.readouterr()
        assert "attribute 'scene_yaml': checksum mismatch" in out.err + out.out, out
    assert status(run) == "complete"
    with h5py.File(run, "r+") as h:  # missing metadata: a named error, not an 'unexpected error: KeyError'
        del h["parameters/taichi_gran"].attrs["scene_yaml"]
    assert main(["resume", str(run), "--quiet"]) == 2
    assert "lacks attribute 'scene_yaml'" in capsys.readouterr().err
    # a damaged tracer step met while resume cuts the frames after the checkpoint
    run.write_bytes(good)
    _flip_byte(run, "particles/tracers/position/step")
    assert main(["resume", str(run), "--cycles", "1", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "/particles/tracers/position/step: checksum mismatch" in err and "cannot write" not in err, err
    assert status(run) == "complete" and frames(run)["position"].shape[0] == 3


def test_frames_that_are_not_the_recorded_ones_are_refused(tmp_path):
    run = tmp_path / "r.h5"
    Simulation(Scene.from_dict(FAST)).run(cycles=2, out=run)
    with h5py.File(run, "r+") as h:
        h.attrs["frames_written"] = 5
    for read in (read_frame, Simulation.from_checkpoint):
        with pytest.raises(RunFileError, match="recorded 5 frames"):
            read(run)
    with pytest.raises(AnalysisError, match="recorded 5 frames"):
        read_run(run)
    with h5py.File(run, "r+") as h:
        h.attrs["frames_written"] = 3
        h["particles/all/position/step"][2] = 12345  # a garbage step array
    with pytest.raises(RunFileError, match="frame 2 has step 12345"):
        read_frame(run)
    with h5py.File(run, "r+") as h:  # a frame begun but not recorded (killed mid-frame) is not used
        h["particles/all/position/step"][2] = 200
        h.attrs["frames_written"], h.attrs["last_frame_step"] = 2, 100
    assert read_frame(run, -1)["step"] == 100 and read_run(run).frames.shape[0] == 2


def test_files_of_the_previous_writer_are_read_and_resumed(tmp_path):
    """tests/data/legacy_run_v0.1.h5 was written by the writer before this one (no checksums, no
    frame record): every reader takes it as it is, and resume continues it."""
    run = tmp_path / "legacy.h5"
    shutil.copy(DATA / "legacy_run_v0.1.h5", run)
    with h5py.File(run, "r") as h:
        assert "frames_written" not in h.attrs and not h["particles/all/position/value"].fletcher32
    before = frames(run)
    assert read_run(run).frames.shape[0] == 4 and read_frame(run)["step"] == 300
    from taichi_gran.runfile import RunFile as _Run
    from taichi_gran.sweep import _existing_status

    r = _Run(run)
    assert r.n_frames == 4
    r.close()
    stored = Scene(yaml.safe_load(h5py.File(run, "r")["parameters/taichi_gran"].attrs["scene_yaml"]))
    assert _existing_status(run, stored.data, 3) == ("complete", None)
    assert main(["resume", str(run), "--cycles", "1", "--quiet"]) == 0
    after = frames(run)
    assert status(run) == "complete" and after["position"].shape[0] == 5
    for k in before:
        assert np.array_equal(after[k][:4], before[k]), k
    assert Simulation.from_checkpoint(run).state.step == 400
    # its tracers stay in the previous writer's /observables/tracers, read as before and continued there
    tracers = read_run(run).tracers
    assert list(tracers["id"]) == [1] and tracers["position"].shape == (400, 1, 2)
    assert list(tracers["step"][[0, 299, 300, -1]]) == [1, 300, 301, 400]
    with h5py.File(run, "r") as h:
        assert "particles/tracers" not in h and h["observables/tracers/velocity"].shape == (400, 1, 2)


def _to_previous_tracer_layout(path):
    """Rewrite a run file's tracers as the previous writer (the campaigns' frozen code) wrote them:
    /observables/tracers/{id, step, time, position, velocity} with ``samples_written``."""
    with h5py.File(path, "r+") as h:
        new, old = h["particles/tracers"], h.create_group("observables/tracers")
        old["id"] = new["id"][...]
        for key, src in (("step", "position/step"), ("time", "position/time"), ("position", "position/value"),
                         ("velocity", "velocity/value")):
            data = new[src]
            old.create_dataset(key, data=data[...], maxshape=(None,) + data.shape[1:], chunks=data.chunks,
                               fletcher32=True)
        old.attrs["samples_written"] = new.attrs["samples_written"]
        del h["particles/tracers"]
        del h.attrs["target_step"]  # nor did it store the run's target: a resume goes to the scene's cycles


def test_runs_with_the_previous_tracer_layout_are_read_rendered_and_resumed(tmp_path):
    """A run whose tracers are in /observables/tracers (files of the running campaigns): read_run,
    the fig2 plot and the tracer paths of render read them, and a resume continues them there,
    bit-identically to a run of the new layout."""
    from taichi_gran.plots import plot
    from taichi_gran.render import _tracer_source
    from taichi_gran.runfile import RunFile as _Run

    scene = Scene.from_dict(FAST)
    new, old = tmp_path / "new.h5", tmp_path / "old.h5"
    Simulation(scene).run(out=new)
    Simulation(scene).run(cycles=2, out=old)
    _to_previous_tracer_layout(old)
    tracers = read_run(old).tracers
    assert tracers["position"].shape == (200, 1, 2) and list(tracers["id"]) == [3]
    r = _Run(old)
    paths = _tracer_source(r, [3], 0)(2)
    r.close()
    assert paths[0].shape == (201, 2) and np.array_equal(paths[0][-2], tracers["position"][-1, 0])
    plot("fig2", [old], tmp_path / "fig2.png")
    assert main(["resume", str(old), "--quiet"]) == 0
    with h5py.File(new, "r") as a, h5py.File(old, "r") as b:
        assert "particles/tracers" not in b and b["observables/tracers"].attrs["samples_written"] == 400
        for key, src in (("step", "position/step"), ("position", "position/value"), ("velocity", "velocity/value")):
            assert np.array_equal(b[f"observables/tracers/{key}"][...], a[f"particles/tracers/{src}"][...]), key
    assert np.array_equal(read_run(old).tracers["position"], read_run(new).tracers["position"])


# ------------------------------------------------------------------ scene validation
@pytest.mark.parametrize("text, key", [
    ("system:\n  n: 100\n  n: 200\n", "system.n: duplicate key"),
    ("system: {n: 100}\nsystem: {phi: 0.8}\n", "system: duplicate key"),
    ("", "empty"),
    ("# only a comment\n", "empty"),
    ("a:\n" + "".join("  " * i + " b:\n" for i in range(1, 40)), "nested deeper"),
    ("[" * 3000 + "]" * 3000, "nested"),
])
def test_malformed_scene_files(tmp_path, text, key):
    path = tmp_path / "s.yaml"
    path.write_text(text)
    with pytest.raises(SceneError, match=key):
        Scene.from_yaml(path)


def test_binary_and_latin1_scene_files_are_refused(tmp_path):
    for data, what in ((b"\x89HDF\r\n\x1a\n\x00\x00", "UTF-8"), ("name: café\n".encode("latin-1"), "UTF-8"),
                       (b"name: a\x00b\n", "NUL")):
        path = tmp_path / "s.yaml"
        path.write_bytes(data)
        with pytest.raises(SceneError, match=what):
            Scene.from_yaml(path)


def test_exponent_numbers_are_numbers(tmp_path):
    assert load_yaml("dt: 1e-3\nkn: 2E+4\nx: '1e-3'\n") == {"dt": 0.001, "kn": 20000.0, "x": "1e-3"}
    path = tmp_path / "s.yaml"
    path.write_text("integration:\n  dt: 1e-3\ncontact:\n  kn: 1e3\n")
    s = Scene.from_yaml(path)
    assert s["integration"]["dt"] == 0.001 and s["contact"]["kn"] == 1000.0


@pytest.mark.parametrize("data, key", [
    ({"drive": {"omega": 1e-9}}, "drive.omega"),
    ({"contact": {"gamma_n": 1e308}}, "contact.gamma_n"),
    ({"system": {"n": 10**30}}, "system.n"),
    ({"system": {"n": 1e30}}, "system.n"),
    ({"system": {"n": 10**7}}, "system.n"),
    ({"system": {"phi": 1e-300}}, "system.phi"),
    ({"system": {"box": [1e29, 1e29]}}, "system.box"),
    ({"integration": {"neighbor_capacity": 10**9}}, "integration.neighbor_capacity"),
    ({"species": [{"name": "a", "radius": 1e-120, "fraction": 1.0}]}, r"species\[0\].radius"),
    ({"species": [{"name": "a", "radius": 0.5, "density": 1e300, "fraction": 1.0}]}, r"species\[0\].density"),
    ({"system": {"n": 3}, "species": [{"name": "a", "radius": 0.5, "fraction": 0.9},
                                      {"name": "b", "radius": 0.7, "fraction": 0.1}]}, r"species\[1\].fraction"),
    ({"output": {"tracers": [True]}}, "output.tracers"),
    ({"output": {"checkpoint_seconds": 0}}, "output.checkpoint_seconds"),
    ({"name": ""}, "name"),
    ({"name": "../x"}, "name"),
])
def test_values_that_break_arithmetic_are_refused_with_the_key(data, key):
    with pytest.raises(SceneError, match=key):
        Scene.from_dict(data)


def test_missing_initial_file_names_the_key(tmp_path):
    scene = Scene.from_dict({"initial": {"source": "hdf5", "path": str(tmp_path / "nope.h5")}})
    with pytest.raises(SceneError, match="initial.path = .*nope.h5.*no such file"):
        Simulation(scene)


_NUMERIC = [(sec, name) for sec, schema in SECTIONS.items() for name, key in schema.items()
            if key.kind in (int, (int, float)) and key.check is not None]
_BAD_NUMBERS = st.one_of(st.just(float("nan")), st.just(float("inf")), st.just(-float("inf")),
                         st.floats(min_value=1e31, max_value=1e300), st.floats(max_value=-1e31, min_value=-1e300),
                         st.integers(min_value=10**31, max_value=10**40))
_WRONG_TYPES = st.one_of(st.text(max_size=5), st.booleans(), st.lists(st.integers(), max_size=2),
                         st.dictionaries(st.text(max_size=3), st.integers(), max_size=2))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(target=st.sampled_from(_NUMERIC), value=st.one_of(_BAD_NUMBERS, _WRONG_TYPES))
def test_property_bad_numbers_and_types_name_their_key(target, value):
    sec, name = target
    if isinstance(value, str):
        try:  # a string that YAML would read as a number is not a wrong type
            float(value)
            return
        except ValueError:
            pass
    with pytest.raises(SceneError) as e:
        Scene.from_dict({sec: {name: value}})
    assert f"{sec}.{name}" in str(e.value)


_POSITIVE = [(sec, name) for sec, schema in SECTIONS.items() for name, key in schema.items()
             if key.check is _pos]


@settings(max_examples=40, deadline=None)
@given(target=st.sampled_from(_POSITIVE), value=st.one_of(st.floats(max_value=0.0, allow_nan=False,
                                                                    allow_infinity=False, min_value=-1e30),
                                                          st.integers(max_value=0, min_value=-10**9)))
def test_property_out_of_range_values_name_their_key(target, value):
    sec, name = target
    if SECTIONS[sec][name].kind is int:
        value = int(value)
    with pytest.raises(SceneError) as e:
        Scene.from_dict({sec: {name: value}})
    assert f"{sec}.{name} = " in str(e.value)


@settings(max_examples=40, deadline=None)
@given(where=st.sampled_from([("system", "phi", "system.phi"), ("integration", "dt", "integration.dt"),
                              ("drive", "omega", "drive.omega"), ("radius", None, "species[0].radius"),
                              ("density", None, "species[0].density")]),
       tiny=st.floats(min_value=1e-300, max_value=1e-40))
def test_property_tiny_numbers_are_refused_not_crashed(where, tiny):
    """Tiny φ (a huge box), Δt or ω (a frame of more than 2^31 steps), radius or density (a zero mass)."""
    sec, name, named = where
    if name is None:  # a species key
        species = {"name": "a", "radius": 0.5, "fraction": 1.0}
        species[sec] = tiny
        data = {"species": [species]}
    else:
        data = {sec: {name: tiny}}
    with pytest.raises(SceneError) as e:
        Scene.from_dict(data)
    assert named in str(e.value)


@settings(max_examples=40, deadline=None)
@given(sec=st.sampled_from(sorted(SECTIONS)), key=st.text("abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=12))
def test_property_unknown_keys_are_named(sec, key):
    if key in SECTIONS[sec]:
        return
    with pytest.raises(SceneError) as e:
        Scene.from_dict({sec: {key: 1}})
    assert f"{sec}.{key}: unknown key" in str(e.value)


@settings(max_examples=30, deadline=None)
@given(k=st.integers(0, 2), drop=st.sampled_from(["name", "radius"]))
def test_property_missing_required_species_keys_are_named(k, drop):
    species = [{"name": f"s{i}", "radius": 0.5 + 0.1 * i, "fraction": 1 / 3} for i in range(3)]
    del species[k][drop]
    with pytest.raises(SceneError) as e:
        Scene.from_dict({"species": species})
    assert f"species[{k}].{drop}: missing" in str(e.value)


@settings(max_examples=40, deadline=None)
@given(sec=st.sampled_from(sorted(SECTIONS)), name=st.text("abcdefghijklmnop", min_size=1, max_size=6),
       junk=st.sampled_from(["{", "[", ": :", "\t- x", "'unterminated", "&a *b"]))
def test_property_malformed_or_duplicated_yaml_is_a_scene_error(tmp_path_factory, sec, name, junk):
    path = tmp_path_factory.mktemp("s") / "s.yaml"
    path.write_text(f"{sec}:\n  {name}: 1\n  {name}: 2\n")
    with pytest.raises(SceneError, match=f"{sec}.{name}: duplicate key"):
        Scene.from_yaml(path)
    path.write_text(f"{sec}:\n  {name}: {junk}\n")  # every junk value is malformed YAML
    with pytest.raises(SceneError, match="not valid YAML"):
        Scene.from_yaml(path)


# ------------------------------------------------------------------ a file-size limit (ulimit -f, FAT32)
_UNDER_LIMIT = """
import resource, signal, sys
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # (Python ignores it already; a shell's ulimit -f may not)
limit = int(sys.argv[1])
resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
from taichi_gran.cli import main
sys.exit(main(sys.argv[2:]))
"""


def _under_limit(limit, *argv):
    return subprocess.run([sys.executable, "-c", _UNDER_LIMIT, str(limit), *map(str, argv)], capture_output=True,
                          text=True, timeout=300)


def test_a_file_size_limit_keeps_every_frame_and_a_resume_under_it_leaves_the_file_alone(tmp_path):
    """RLIMIT_FSIZE (ulimit -f) is met like a full disk: the run stops at the frame that would pass it
    (exit 4, the limit named), the file is no truncated HDF5 file but says failed and every recorded
    frame reads back; a resume under a smaller limit is refused without touching a byte, one under a
    larger one goes on and stops the same way."""
    scene = tmp_path / "big.yaml"
    scene.write_text(yaml.safe_dump(dict(FAST, name="big", output={"cycles": 200, "checkpoint_every": 10})))
    p = _under_limit(600_000, "run", scene, "--out", tmp_path, "--quiet")
    assert p.returncode == 4, p.stderr
    assert "RLIMIT_FSIZE" in p.stderr and "Traceback" not in p.stderr, p.stderr
    run = tmp_path / "big.h5"
    assert status(run).startswith("failed: ") and run.stat().st_size <= 600_000
    n = read_run(run).frames.shape[0]
    assert n >= 2 and read_frame(run, -1)["step"] == 100 * (n - 1)
    before, first = run.read_bytes(), frames(run)
    p = _under_limit(len(before) + 1000, "resume", run, "--quiet")
    assert p.returncode == 4 and "RLIMIT_FSIZE" in p.stderr, p.stderr
    assert run.read_bytes() == before
    p = _under_limit(900_000, "resume", run, "--quiet")
    assert p.returncode == 4, p.stderr
    m = read_run(run).frames.shape[0]
    assert m > n and read_frame(run, -1)["step"] == 100 * (m - 1) and status(run).startswith("failed: ")
    assert all(np.array_equal(frames(run)[k][:n], first[k]) for k in first)
