"""Campaign safety (issue 19): one writer per run file, no output that replaces an input or an
existing file by surprise, resume to the run's own target, sweeps that survive signals,
``taichi-gran info``, and messages that name the real problem."""
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

from taichi_gran import Scene, SceneError, Simulation
from taichi_gran.cli import main
from taichi_gran.runfile import RunFileError, RunLockedError, RunWriter, WriterLock, holder, lock_path

#: 100 steps per cycle: a cycle of 60 disks takes milliseconds
FAST = {"name": "fast", "system": {"n": 60, "phi": 0.80, "seed": 5}, "contact": {"mu": 1.0},
        "drive": {"omega": 62.83185307179586}, "output": {"cycles": 5}}
#: 1000 steps per cycle and many cycles: still running when a test acts on it
SLOW = {"name": "slow", "system": {"n": 60, "phi": 0.80, "seed": 5}, "output": {"cycles": 100000}}


def status(path):
    with h5py.File(path, "r") as h:
        return str(h.attrs["status"])


def frame_steps(path):
    with h5py.File(path, "r") as h:
        return list(h["particles/all/position/step"][: int(h.attrs["frames_written"])])


def cli(*args, env=None, timeout=300):
    return subprocess.run([sys.executable, "-m", "taichi_gran", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env=env)


def _wait_for(predicate, proc, timeout=120):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        if proc is not None and proc.poll() is not None:
            return False
        time.sleep(0.05)
    return False


def _frames_written(path):
    try:
        with h5py.File(path, "r", locking=False) as h:
            return int(h.attrs.get("frames_written", 0))
    except (OSError, KeyError):
        return 0


@pytest.fixture
def running(tmp_path):
    """A `taichi-gran run` of SLOW in a subprocess, HDF5's own file locking off (as on NFS), with 2 frames."""
    scene = tmp_path / "slow.yaml"
    scene.write_text(yaml.safe_dump(SLOW))
    env = dict(os.environ, HDF5_USE_FILE_LOCKING="FALSE")
    proc = subprocess.Popen([sys.executable, "-m", "taichi_gran", "run", str(scene), "--out", str(tmp_path),
                             "--quiet"], stderr=subprocess.PIPE, text=True, env=env)
    run = tmp_path / "slow.h5"
    assert _wait_for(lambda: _frames_written(run) >= 2, proc), proc.stderr.read() if proc.poll() is not None else ""
    yield proc, run, scene, env
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=120)


# ------------------------------------------------------------------ 1. one writer per run file
def test_a_second_writer_is_refused_while_hdf5_locking_is_off(running):
    """resume and run --overwrite of a file another process writes: refused (exit 2) naming its pid
    and host, the file untouched; after that writer stops, resume works (its lock went with it)."""
    proc, run, scene, env = running
    import socket

    for argv in (["resume", run, "--quiet"], ["run", scene, "--out", run.parent, "--overwrite", "--quiet"]):
        p = cli(*argv, env=env)
        assert p.returncode == 2, p.stderr
        assert f"being written by pid {proc.pid} on host {socket.gethostname()}" in p.stderr, p.stderr
        assert "Traceback" not in p.stderr
    assert proc.poll() is None  # the first writer goes on
    assert not list(run.parent.glob(".slow.h5.new-*"))
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert status(run).startswith("interrupted: SIGTERM") and not lock_path(run).exists()


def test_the_writer_lock_is_refused_in_process_and_a_stale_lock_file_blocks_nobody(tmp_path):
    run = tmp_path / "r.h5"
    with WriterLock(run):
        assert holder(run).startswith(f"pid {os.getpid()} on host ")
        with pytest.raises(RunLockedError, match=f"being written by pid {os.getpid()}"):
            WriterLock(run).acquire()
    assert holder(run) is None and not lock_path(run).exists()
    # a lock file left by a dead process (SIGKILL): its content names it, but nobody holds the flock
    lock_path(run).write_text("pid=999999 host=elsewhere started=then\n")
    assert holder(run) is None
    Simulation(Scene.from_dict(FAST)).run(cycles=1, out=run)
    assert status(run) == "complete" and not lock_path(run).exists()


def test_a_writer_holds_the_lock_for_its_whole_life_and_never_truncates(tmp_path):
    run = tmp_path / "r.h5"
    sim = Simulation(Scene.from_dict(FAST))
    writer = RunWriter(run, sim.scene, sim.state, 100, target_step=100)
    try:
        assert holder(run) is not None
        with pytest.raises(RunLockedError):  # --overwrite of a file being written
            RunWriter(run, sim.scene, sim.state, 100, overwrite=True)
        with pytest.raises(RunLockedError):  # a resume of it
            RunWriter(run, sim.scene, sim.state, 100, append=True)
    finally:
        writer.close("complete")
    assert holder(run) is None
    with h5py.File(run, "r") as h:
        assert h.attrs["status"] == "complete" and h.attrs["target_step"] == 100


# ------------------------------------------------------------------ 3. resume goes to the run's own target
def test_resume_goes_to_the_target_the_run_was_started_with(tmp_path, monkeypatch, capsys):
    """run --cycles 7 (the scene says 5) stopped at cycle 3: resume runs to 7, not to 5 (nor marks it
    complete at 3); a complete --cycles 2 run is not stretched to the scene's 5; --cycles N adds N."""
    run = tmp_path / "r.h5"
    sim = Simulation(Scene.from_dict(FAST))
    calls = {"n": 0}

    def stop():  # SIGTERM after the third frame interval, as a signal would
        calls["n"] += 1
        return signal.SIGTERM if calls["n"] > 3 else None

    from taichi_gran.simulation import RunInterrupted

    with pytest.raises(RunInterrupted):
        sim.run(cycles=7, out=run, stop=stop)
    assert status(run).startswith("interrupted: SIGTERM at step 300")
    assert main(["resume", str(run), "--quiet"]) == 0
    assert frame_steps(run) == [100 * k for k in range(8)] and status(run) == "complete"

    short = tmp_path / "short.h5"
    assert main(["run", _scene_file(tmp_path), "--out", str(tmp_path / "o"), "--cycles", "2", "--quiet"]) == 0
    short = tmp_path / "o" / "fast.h5"
    capsys.readouterr()
    assert main(["resume", str(short), "--quiet"]) == 0
    assert frame_steps(short) == [0, 100, 200] and "at its target already (cycle 2 of 2)" in capsys.readouterr().err
    assert main(["resume", str(short), "--cycles", "2", "--quiet"]) == 0  # adds 2, and that is the new target
    assert frame_steps(short) == [0, 100, 200, 300, 400]
    with h5py.File(short, "r") as h:
        assert h.attrs["target_step"] == 400 and h.attrs["status"] == "complete"
    assert main(["resume", str(short), "--quiet"]) == 0
    assert frame_steps(short) == [0, 100, 200, 300, 400]


def _scene_file(tmp_path, data=FAST, name="fast.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return str(p)


def test_files_without_a_stored_target_resume_to_the_scenes_cycles(tmp_path):
    run = tmp_path / "r.h5"
    Simulation(Scene.from_dict(FAST)).run(cycles=2, out=run)
    with h5py.File(run, "r+") as h:  # as written before the target was stored
        del h.attrs["target_step"]
    sim = Simulation.from_checkpoint(run)
    assert sim.stored_target_step is None and sim.steps_left() == 300  # to output.cycles = 5
    assert main(["resume", str(run), "--quiet"]) == 0
    assert frame_steps(run)[-1] == 500


def test_after_a_fall_back_cycles_count_from_the_last_good_frame(tmp_path, capsys):
    """The newest checkpoint damaged: resume falls back to the older one (cycle 2) although the
    frames go to cycle 4; --cycles 1 then ends at cycle 5 (not 3), and says so."""
    run = tmp_path / "r.h5"
    scene = Scene.from_dict({**FAST, "output": {"cycles": 4, "checkpoint_every": 2, "checkpoint_seconds": 1e9}})
    Simulation(scene).run(out=run)
    with h5py.File(run, "r+") as h:  # damage the newest slot so that only the one of cycle 2 is readable
        newest = h["checkpoint"]
        assert int(newest.attrs["step"]) == 400
        del h["checkpoint"]
        newest.attrs["complete"] = 0
        h.attrs["status"] = "running"
        steps = sorted(int(g.attrs["step"]) for g in h["checkpoint_slots"].values() if g.attrs["complete"])
        assert steps == [200]
    capsys.readouterr()
    assert main(["resume", str(run), "--cycles", "1", "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "checkpoint at cycle 2" in err and "frames go to cycle 4" in err and "to cycle 5" in err, err
    assert frame_steps(run) == [100 * k for k in range(6)]
    ref = tmp_path / "ref.h5"
    Simulation(scene).run(cycles=5, out=ref)
    with h5py.File(run, "r") as a, h5py.File(ref, "r") as b:
        assert np.array_equal(a["particles/all/position/value"][...], b["particles/all/position/value"][...])


# ------------------------------------------------------------------ 2. no output replaces an input or a file by surprise
@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("small") / "r.h5"
    Simulation(Scene.from_dict(FAST)).run(cycles=2, out=path)
    return path


def test_export_plot_render_never_write_over_their_input(small_run, tmp_path, capsys):
    run = tmp_path / "r.h5"
    run.write_bytes(small_run.read_bytes())
    before = run.read_bytes()
    alias = tmp_path / "alias.h5"
    alias.symlink_to(run)
    for argv in (["export", run, "--format", "xyz", "--out", run, "--overwrite"],
                 ["export", run, "--format", "xyz", "--out", alias, "--overwrite"],
                 ["plot", "fig5", run, "--out", run, "--overwrite"],
                 ["plot", "fig5", alias, "--out", run]):
        assert main([str(a) for a in argv]) == 2, argv
        err = capsys.readouterr().err
        assert "is the input" in err and "Traceback" not in err, err
    assert run.read_bytes() == before


def test_existing_outputs_need_overwrite_and_are_replaced_whole(small_run, tmp_path, capsys, monkeypatch):
    out = tmp_path / "x.xyz"
    out.write_text("keep me")
    assert main(["export", str(small_run), "--format", "xyz", "--out", str(out)]) == 2
    assert "exists already; pass --overwrite" in capsys.readouterr().err and out.read_text() == "keep me"
    assert main(["export", str(small_run), "--format", "xyz", "--out", str(out), "--overwrite"]) == 0
    assert out.read_text().startswith("60\n")
    # a write that fails half-way leaves the old file, and no temporary file
    from taichi_gran import export

    def broken(run, frames, path):
        Path(path).write_text("half")
        raise OSError(28, "No space left on device")

    monkeypatch.setitem(export._WRITERS, "xyz", broken)
    good = out.read_text()
    assert main(["export", str(small_run), "--format", "xyz", "--out", str(out), "--overwrite"]) == 2
    assert out.read_text() == good and sorted(p.name for p in tmp_path.iterdir()) == ["x.xyz"]
    monkeypatch.undo()

    png = tmp_path / "fig.png"
    png.write_bytes(b"old")
    assert main(["plot", "fig5", str(small_run), "--out", str(png)]) == 2
    assert "exists already" in capsys.readouterr().err and png.read_bytes() == b"old"

    frames = tmp_path / "frames"
    assert main(["render", str(small_run), "--frames", "-1", "--size", "40", "--out", str(frames)]) == 0
    (image,) = frames.iterdir()
    image.write_bytes(b"mine")
    assert main(["render", str(small_run), "--frames", "-1", "--size", "40", "--out", str(frames)]) == 2
    assert "exists already; pass --overwrite" in capsys.readouterr().err and image.read_bytes() == b"mine"
    assert main(["render", str(small_run), "--frames", "-1", "--size", "40", "--out", str(frames),
                 "--overwrite"]) == 0
    assert image.read_bytes()[:4] == b"\x89PNG" and [p.name for p in frames.iterdir()] == [image.name]


def test_run_never_writes_over_its_initial_state(small_run, tmp_path, capsys):
    start = tmp_path / "start.h5"
    start.write_bytes(small_run.read_bytes())
    before = start.read_bytes()
    scene = {**{k: v for k, v in FAST.items() if k != "system"}, "name": "start",
             "initial": {"source": "hdf5", "path": str(start)}}
    assert main(["run", _scene_file(tmp_path, scene), "--out", str(tmp_path), "--overwrite", "--quiet"]) == 2
    assert "is the input" in capsys.readouterr().err and start.read_bytes() == before


# ------------------------------------------------------------------ 4. sweeps survive signals
#: N = 40, 1000 steps a cycle: a few seconds a point, long enough to be signalled while running
SWEEP = {"name": "tiny", "system": {"n": 40, "phi": 0.80, "seed": 3}, "contact": {"mu": 0.5},
         "output": {"cycles": 600, "checkpoint_seconds": 1000.0}}


def _start_sweep(tmp_path, **popen):
    scene = _scene_file(tmp_path, SWEEP, "tiny.yaml")
    out = tmp_path / "sweep"
    argv = [sys.executable, "-m", "taichi_gran", "sweep", scene, "--set", "system.phi=0.78,0.80", "--out", str(out),
            "--workers", "2"]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **popen)
    files = [out / f"tiny__system.phi={phi}__seed=3.h5" for phi in ("0.78", "0.8")]
    assert _wait_for(lambda: all(_frames_written(f) >= 2 for f in files), proc, timeout=240), \
        proc.communicate()[1] if proc.poll() is not None else "no frames"
    return proc, argv, out, files


def _points(out):
    return {p["label"]: p["status"] for p in json.loads((out / "sweep.json").read_text())["points"]}


def _stopped_points(out, files, signame):
    """The points a signal stopped; every other point must have completed (on a busy machine one point may
    finish in the moment before the signal)."""
    statuses = _points(out)
    stopped = [f for f in files if statuses[f.stem].startswith(f"interrupted: {signame} at step ")]
    assert stopped and all(statuses[f.stem] == "complete" for f in files if f not in stopped), statuses
    return stopped


def test_sigterm_to_a_sweep_checkpoints_its_points_and_a_rerun_continues_them(tmp_path):
    proc, argv, out, files = _start_sweep(tmp_path)
    proc.send_signal(signal.SIGTERM)
    stdout, err = proc.communicate(timeout=240)
    assert proc.returncode == 143, err
    assert "Traceback" not in err and "Traceback" not in stdout, err
    stopped = _stopped_points(out, files, "SIGTERM")
    assert err.count(f"interrupted: SIGTERM: sweep stopped: {len(stopped)} running point(s) checkpointed") == 1, err
    inodes = [f.stat().st_ino for f in files]
    for f in stopped:
        assert status(f).startswith("interrupted: SIGTERM at step ") and not lock_path(f).exists()
        with h5py.File(f, "r") as h:
            assert int(h["checkpoint"].attrs["step"]) == int(h.attrs["last_frame_step"]) < 600_000
    assert not list(out.glob(".sweep-stop-*"))
    rerun = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    assert set(_points(out).values()) == {"complete"}
    assert [f.stat().st_ino for f in files] == inodes  # continued in place, not run again into a new file
    for f in files:
        assert frame_steps(f)[-1] == 600_000 and status(f) == "complete"
    assert f"sweep: {len(stopped)}/{len(stopped)} points finished, 0 running, 0 left" in rerun.stderr


def test_ctrl_c_to_the_whole_process_group_stops_a_sweep_without_worker_tracebacks(tmp_path):
    """Ctrl-C on a terminal signals the driver and its worker processes alike."""
    proc, argv, out, files = _start_sweep(tmp_path, start_new_session=True)
    os.killpg(proc.pid, signal.SIGINT)
    stdout, err = proc.communicate(timeout=240)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    stopped = _stopped_points(out, files, "SIGINT")
    assert all(status(f).startswith("interrupted: SIGINT") for f in stopped)


def test_sweep_progress_lines(caplog):
    import logging

    from taichi_gran import sweep

    caplog.set_level(logging.INFO, logger="taichi_gran")
    progress = sweep._Progress(total=5, slots=2)
    progress.point_done({"status": "complete"})
    progress.point_done({"status": "failed: step 3: ..."})
    progress.tick()  # within PROGRESS_SECONDS: no line
    progress.last -= sweep.PROGRESS_SECONDS
    progress.tick()
    lines = [r.getMessage() for r in caplog.records if r.getMessage().startswith("sweep:")]
    assert lines[0].startswith("sweep: 1/5 points finished, 2 running, 2 left, ETA ")
    assert lines[1].startswith("sweep: 2/5 points finished (1 failed), 2 running, 1 left, ETA ")
    assert len(lines) == 3 and lines[2].startswith("sweep: 2/5 points finished (1 failed)")


# ------------------------------------------------------------------ 5. taichi-gran info
def test_info_of_a_complete_and_an_interrupted_run(tmp_path, capsys):
    done = tmp_path / "done.h5"
    assert main(["run", _scene_file(tmp_path), "--out", str(tmp_path), "--cycles", "3", "--quiet"]) == 0
    (tmp_path / "fast.h5").rename(done)
    stopped = tmp_path / "stopped.h5"
    sim = Simulation(Scene.from_dict(FAST))
    from taichi_gran.simulation import RunInterrupted

    with pytest.raises(RunInterrupted):
        sim.run(cycles=9, out=stopped, stop=iter([None, None, signal.SIGHUP]).__next__)
    capsys.readouterr()
    assert main(["info", str(done), str(stopped)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2
    assert lines[0].startswith(f"{done}: complete, cycle 3 of 3, ") and "steps/s" in lines[0]
    assert "checkpoint at step 300 (cycle 3)" in lines[0] and "left" not in lines[0]
    assert "scene fast: n=60 phi=0.8 F0=50 omega=62.8319 dt=0.001 mu=1" in lines[0]
    assert lines[1].startswith(f"{stopped}: interrupted: SIGHUP at step 200, cycle 2 of 9, ") and " left" in lines[1]
    assert main(["info", "--json", str(done), str(stopped), str(tmp_path / "missing.h5")]) == 2
    infos = json.loads(capsys.readouterr().out)
    assert [i["status"] for i in infos] == ["complete", "interrupted: SIGHUP at step 200", None]
    assert infos[0]["cycles_done"] == 3 and infos[0]["target_cycles"] == 3 and infos[0]["target_from"] == "file"
    assert infos[1]["checkpoint_step"] == 200 and infos[1]["time_left_s"] > 0 and infos[1]["writer"] is None
    assert infos[0]["size_bytes"] == done.stat().st_size and infos[0]["parameters"]["n"] == 60
    assert infos[2]["error"].endswith("no such file")


def _h5_open(path, tries=100):
    """h5py.File(path, "r"), again where HDF5's lock met the writer mid-write (it locks without waiting)."""
    for _ in range(tries - 1):
        try:
            return h5py.File(path, "r")
        except BlockingIOError:
            time.sleep(0.01)
    return h5py.File(path, "r")


def test_a_run_being_written_is_read_by_every_tool_with_hdf5_locking_on(tmp_path):
    """The writer holds no HDF5 lock, only ours, and pauses its writes while a reader has the file open:
    plain h5py, read_run, analyze (not stored), render, export and info read the recorded frames of a
    running campaign's file, and what they read is what the file holds after the run."""
    scene = _scene_file(tmp_path, SLOW, "slow.yaml")
    env = {k: v for k, v in os.environ.items() if k != "HDF5_USE_FILE_LOCKING"}
    proc = subprocess.Popen([sys.executable, "-m", "taichi_gran", "run", scene, "--out", str(tmp_path), "--quiet"],
                            stderr=subprocess.PIPE, text=True, env=env)
    run = tmp_path / "slow.h5"
    try:
        assert _wait_for(lambda: _frames_written(run) >= 3, proc)
        with _h5_open(run) as h:  # HDF5's default locking: it takes the read lock, shared
            n = int(h.attrs["frames_written"])
            seen = h["particles/all/position/value"][:n]
            time.sleep(0.5)  # the writer waits meanwhile: the record does not move under a reader
            assert int(h.attrs["frames_written"]) == n
        from taichi_gran.analysis import read_run

        assert read_run(run).frames.shape[0] >= n
        p = cli("analyze", run, env=env)
        assert p.returncode == 0 and "not stored" in p.stderr, p.stderr
        p = cli("render", run, "--frames", "0,-1", "--out", tmp_path / "png", "--size", "64", env=env)
        assert p.returncode == 0 and len(list((tmp_path / "png").glob("*.png"))) == 2, p.stderr
        p = cli("export", run, "--format", "xyz", "--out", tmp_path / "x.xyz", env=env)
        assert p.returncode == 0, p.stderr
        p = cli("info", run, env=env)
        assert p.returncode == 0 and p.stdout.startswith(f"{run}: running (being written by pid {proc.pid}"), p.stdout
        assert _frames_written(run) > n  # the writer went on
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=120)
    with h5py.File(run, "r") as h:
        assert "analysis" not in h and np.array_equal(h["particles/all/position/value"][:n], seen)


def test_info_of_a_run_being_written_with_hdf5_locking_on(tmp_path):
    """info reports a file being written, naming the writer; analyze does not store into it."""
    scene = _scene_file(tmp_path, SLOW, "slow.yaml")
    env = {k: v for k, v in os.environ.items() if k != "HDF5_USE_FILE_LOCKING"}
    proc = subprocess.Popen([sys.executable, "-m", "taichi_gran", "run", scene, "--out", str(tmp_path), "--quiet"],
                            stderr=subprocess.PIPE, text=True, env=env)
    run = tmp_path / "slow.h5"
    try:
        assert _wait_for(lambda: _frames_written(run) >= 2, proc)
        p = cli("info", run, env=env)
        assert p.returncode == 0, p.stderr
        assert p.stdout.startswith(f"{run}: running (being written by pid {proc.pid} on host "), p.stdout
        assert "of 100000" in p.stdout and "Traceback" not in p.stderr
        p = cli("analyze", run, env=env)  # its recorded frames, not stored, naming the writer
        assert p.returncode == 0 and f"being written by pid {proc.pid}" in p.stderr, p.stderr
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=120)


# ------------------------------------------------------------------ 6. messages that name the real problem
def test_a_truncated_file_is_called_truncated_not_locked(small_run, tmp_path, capsys):
    cut = tmp_path / "cut.h5"
    data = small_run.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(RunFileError) as e:
        Simulation.from_checkpoint(cut)
    assert "truncated" in str(e.value) and "lock" not in str(e.value).replace("sblock", "")
    assert main(["info", str(cut)]) == 2
    assert "truncated" in capsys.readouterr().out


@pytest.fixture
def read_only_dir(tmp_path):
    """A folder on a read-only file system (as root, permissions alone do not stop a write)."""
    mnt = tmp_path / "ro"
    mnt.mkdir()
    p = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(mnt)], capture_output=True, text=True)
    if p.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {p.stderr.strip()}")
    yield mnt
    subprocess.run(["umount", str(mnt)], capture_output=True)


def test_analyze_of_a_read_only_run_says_read_only(small_run, read_only_dir, capsys):
    run = read_only_dir / "r.h5"
    run.write_bytes(small_run.read_bytes())
    assert subprocess.run(["mount", "-o", "remount,ro", str(read_only_dir)]).returncode == 0
    assert main(["analyze", str(run)]) == 2
    err = capsys.readouterr().err
    assert "read-only" in err and "being written" not in err, err


# ------------------------------------------------------------------ 7. the local copy of a scene; option bounds
def test_run_quickstart_prefers_the_copy_scenes_copy_made(tmp_path, monkeypatch, caplog):
    import logging

    from taichi_gran.shipped_scenes import resolve_scene_path

    monkeypatch.chdir(tmp_path)
    shipped = resolve_scene_path("quickstart")
    assert main(["scenes", "copy", "quickstart"]) == 0
    edited = Path("quickstart.yaml")
    edited.write_text(edited.read_text().replace("name: quickstart", "name: edited"))
    caplog.set_level(logging.INFO, logger="taichi_gran")
    assert resolve_scene_path("quickstart") == edited != shipped
    assert "using the file quickstart.yaml here, not the shipped scene" in caplog.text
    assert Scene.from_yaml(resolve_scene_path("quickstart"))["name"] == "edited"


@pytest.mark.parametrize("argv, words", [
    (["run", "quickstart", "--threads", "0"], "--threads = 0: must be an integer from 1 to 4096"),
    (["resume", "x.h5", "--threads", "100000"], "--threads = 100000: must be an integer from 1 to 4096"),
    (["sweep", "quickstart", "--workers", "0"], "--workers = 0: must be an integer from 1 to 4096"),
    (["sweep", "quickstart", "--seeds", "5000"], "--seeds = 5000: must be an integer from 1 to 4096"),
    (["sweep", "quickstart", "--out", ""], "--out = '': give a folder or file name"),
    (["run", "quickstart", "--out", " "], "--out = ' ': give a folder or file name"),
    (["render", "x.h5", "--out", ""], "--out = '': give a folder or file name"),
    (["render", "x.h5", "--size", "0"], "--size = 0: must be an integer from 2 to 16384"),
    (["analyze", "x.h5", "--k-max", "-3"], "--k-max = -3: must be an integer from 1 to 100000"),
])
def test_option_bounds_are_one_line_errors(argv, words, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1, err
    assert not any(tmp_path.iterdir())  # nothing was started or written


@pytest.mark.parametrize("text, words", [
    ("system: {n: 1:30}", "system.n = '1:30': must be an integer"),  # YAML 1.1 would read 90
    ("output: {cycles: 1:00:00}", "output.cycles = '1:00:00': must be an integer"),
    ("integration: {neighbor_capacity: 1e6}", "integration.neighbor_capacity = 1000000.0: must be an integer"),
    ("species: [{name: ~, radius: 0.5}]", "species[0].name = null: must be a string"),
])
def test_scene_values_yaml_reads_oddly_are_refused_by_key(tmp_path, text, words):
    from taichi_gran.scene import SceneError

    f = tmp_path / "odd.yaml"
    f.write_text(f"name: odd\n{text}\n")
    with pytest.raises(SceneError, match=re.escape(words)):
        Scene.from_yaml(f)


def test_a_resume_refuses_a_file_another_process_continued_since_its_checkpoint_was_read(tmp_path):
    """Two resumes read the same checkpoint; the first continues the run. The second, whose state is now
    stale, must not drop the frames the first wrote (it would take the lock only after the first is done)."""
    path = tmp_path / "race.h5"
    Simulation(Scene.from_dict(FAST)).run(cycles=2, out=path)
    first, second = Simulation.from_checkpoint(path), Simulation.from_checkpoint(path)
    first.run(steps=first.steps_left(4), out=path, append=True)
    steps = frame_steps(path)
    assert len(steps) == 5  # frames at cycles 0-4
    with pytest.raises(RunFileError, match="changed since its checkpoint was read"):
        second.run(steps=second.steps_left(5), out=path, append=True)
    assert frame_steps(path) == steps and status(path) == "complete"
    # a fresh resume of the same file goes on as usual
    third = Simulation.from_checkpoint(path)
    third.run(steps=third.steps_left(5), out=path, append=True)
    assert len(frame_steps(path)) == 6


# ------------------------------------------------------------------ 8. leftovers: file sources, tracer ids, temp files
@pytest.mark.parametrize("source", ["hdf5", "lammps"])
@pytest.mark.parametrize("key, value", [("n", 60), ("phi", 0.75), ("box", [10.0, 10.0]), ("aspect", 2.0),
                                        ("seed", 7)])
def test_system_keys_are_refused_with_a_file_source(source, key, value):
    with pytest.raises(SceneError) as exc:
        Scene.from_dict({"system": {key: value}, "initial": {"source": source, "path": "start.h5"}})
    msg = str(exc.value)
    assert f"system.{key} = {value!r}: not used when initial.source is '{source}'" in msg
    assert "sets N, the box and every particle" in msg
    # a key at its default (as every stored, resolved scene has them) is no claim: accepted
    resolved = Scene.from_dict({"initial": {"source": source, "path": "start.h5"}}).data
    assert Scene.from_dict(resolved).data == resolved
    Scene.from_dict({"system": {key: value}})  # with a packing they are the system


def test_a_sweep_of_seeds_from_a_file_source_is_refused():
    from taichi_gran.sweep import expand_grid

    base = Scene.from_dict({"name": "from_file", "initial": {"source": "hdf5", "path": "start.h5"}})
    with pytest.raises(SceneError, match=r"seeds = 3: the runs of a scene whose initial.source is 'hdf5'"):
        expand_grid(base, {"drive.F0": [10, 20]}, seeds=3)
    assert len(expand_grid(base, {"drive.F0": [10, 20]}, seeds=1)) == 2


def test_a_sweep_over_tracer_ids_beyond_n_is_refused_before_any_run(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["sweep", _scene_file(tmp_path), "--set", "output.tracers=[999]", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "output.tracers = [999]: ids [999] do not exist; allowed are ids 0..59 (system.n = 60)" in err
    assert not out.exists()  # nothing started


def test_the_next_run_removes_the_temp_files_of_a_killed_overwrite_run(small_run, tmp_path):
    run = tmp_path / "fast.h5"
    run.write_bytes(small_run.read_bytes())
    dead = [tmp_path / ".fast.h5.new-999999999", tmp_path / ".fast.h5.new-999999999.reserve"]
    other = [tmp_path / ".other.h5.new-12", tmp_path / ".fast.h5.new-notes"]  # not a temp file of this run
    for p in dead + other:
        p.write_bytes(b"left by a killed run")
    # while another writer holds the run's lock, its temp files may be in use: they stay
    lock = WriterLock(run)
    lock.acquire()
    try:
        with pytest.raises(RunLockedError):
            Simulation(Scene.from_dict(FAST)).run(cycles=1, out=run, overwrite=True)
        assert all(p.exists() for p in dead)
    finally:
        lock.release()
    Simulation(Scene.from_dict(FAST)).run(cycles=1, out=run, overwrite=True)
    assert not any(p.exists() for p in dead) and all(p.exists() for p in other)
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".fast.h5")) == [".fast.h5.new-notes"]
