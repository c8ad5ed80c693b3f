"""The facade: ``Simulation(scene).run(cycles)``.

A :class:`Simulation` holds a scene, its :class:`~taichi_gran.state.State` and the step
engine of the scene's structure (:mod:`taichi_gran.engine`: serial, split or parallel), and
writes frames through a :class:`~taichi_gran.runfile.RunWriter`. The order of a step and of
the time loop is the contract stated in :meth:`Simulation.run`.
"""
from __future__ import annotations

import signal
import time
import warnings
from pathlib import Path
from typing import Callable

import numpy as np

from ._taichi import ensure_init
from .engine import Engine, make_engine, structure_of
from .engine.status import Err
from .initial import check_box, initial_state
from .run_control import CheckpointSchedule, RunInterrupted, StopSignals
from .runfile import RunWriter, open_run, recorded_frames
from .runfile.reader import checked_read, stored_scene
from .runfile.lock import RunLockedError, holder
from .runfile.checkpoint import read_checkpoint
from .scene import Scene, SceneError
from .stability import checked_dt_limit
from .state import State, spatial_order

__all__ = ["Simulation", "SimulationError", "RunInterrupted"]


class SimulationError(RuntimeError):
    """A run stopped on a numerical failure (names the step and particle)."""


class Simulation:
    """One system and its time loop.

    Args:
        scene: a :class:`~taichi_gran.scene.Scene` (or a path to a YAML scene file).
        state: start from this state instead of the scene's ``initial`` section.

    Attributes:
        scene (Scene): the scene.
        state (State): the system now (internal order; ``state.step`` steps done).
        dt (float): Δt; dt_limit (float): its stability limit.
        rebuilds (int): neighbour-list rebuilds so far.
        wall_time (float): seconds spent advancing (launches, reruns included).

    Raises:
        SceneError: invalid scene, tracer ids that do not exist, or Δt above ``dt_safety`` × the
            stability limit (unless ``integration.allow_unstable_dt``).
    """

    def __init__(self, scene: Scene | str | Path, state: State | None = None):
        if not isinstance(scene, Scene):
            scene = Scene.from_yaml(scene)
        self.scene = scene
        integ = scene["integration"]
        try:
            ensure_init(scene["engine"]["arch"], integ["precision"], scene["engine"]["threads"])
        except RuntimeError as e:  # arch 'gpu' where no GPU backend works
            raise SceneError(str(e)) from None
        self.dt, self.dt_limit = integ["dt"], checked_dt_limit(scene)
        self.state = state if state is not None else initial_state(scene)
        st = self.state
        check_box(st.box, 2 * float(np.max(st.radius)) + integ["skin"], scene)
        tracers = scene["output"]["tracers"]
        bad = [t for t in tracers if t >= st.n]
        if bad:
            raise SceneError(f"output.tracers = {tracers}: ids {bad} do not exist (N = {st.n})")
        self._tracer_ids = np.asarray(tracers, dtype=np.int64)
        self.engine = self._make_engine(structure_of(scene))
        self.rebuilds = 0
        self.wall_time = 0.0
        #: from_checkpoint: the run file's target step (None: none stored) and its last recorded frame's step
        self.stored_target_step: int | None = None
        self.last_frame_step: int | None = None
        #: from_checkpoint: the frames recorded when the checkpoint was read; the first append checks that the
        #: file still has them (another process may have continued it in between)
        self.resumed_frames: int | None = None

    def _make_engine(self, structure: str, on_device: bool | None = None) -> Engine:
        internal = np.empty(self.state.n, np.int32)
        internal[self.state.tag] = np.arange(self.state.n, dtype=np.int32)  # id → internal index
        return make_engine(self.scene, self.state, internal[self._tracer_ids], structure, on_device)

    @property
    def structure(self) -> str:
        """str: the step structure running now ('serial', 'split' or 'parallel'; a split run whose
        threads did not all start continues on 'serial')."""
        return self.engine.structure

    # ------------------------------------------------------------------ stepping
    def setup(self) -> None:
        """Build the neighbour list and compute forces at (x, v) without a history increment."""
        status = self.engine.setup()
        self.rebuilds += status.rebuilds
        self._raise_on_error(status)
        self.state.forces_valid = True

    def advance(self, nsteps: int, tracer_buf: np.ndarray | None = None) -> None:
        """Advance ``nsteps`` steps (one kernel launch on the serial and split structures, one per step
        on the parallel one), growing the contact-history table and rerunning if it overflows.

        ``tracer_buf`` (nsteps, T, 4): receives the tracers' unwrapped x, y and v_x, v_y every step.
        """
        st = self.state
        if not st.forces_valid:
            self.setup()
        t0 = time.perf_counter()
        status = self.engine.advance(nsteps, tracer_buf)
        self.wall_time += time.perf_counter() - t0
        st.step += status.steps
        self.rebuilds += status.rebuilds
        self._raise_on_error(status)

    def _raise_on_error(self, status) -> None:
        if status.ok:
            return
        pid = int(self.state.tag[status.error_particle])
        what = status.describe(self.engine.model.v_max, self.engine.model.max_overlap)
        stable = self.dt <= self.scene["integration"]["dt_safety"] * self.dt_limit
        if status.error == Err.OVERLAP and stable:
            # a stable Δt: the contacts are too soft for the forces (e.g. F0/k_n near the disks' size)
            why = (f"the contacts are too soft for the forces (integration.max_overlap; raise contact.kn or lower "
                   f"drive.F0; dt = {self.dt:g} is stable, limit {self.dt_limit:.4g})")
        elif status.error == Err.SPEED and stable:
            # a stable Δt, but a disk crosses 0.1 R_min per step (a driven disk's terminal speed is F0/γ_v):
            # contacts would be met within too few steps to be resolved
            why = (f"too fast for dt = {self.dt:g}: contacts would be resolved in too few steps (dt is stable, "
                   f"limit {self.dt_limit:.4g}, but the speed guard is 0.1 R_min per step; lower dt or drive.F0)")
        else:
            why = f"the run is unstable (dt = {self.dt:g}, stability limit {self.dt_limit:.4g})"
        raise SimulationError(f"step {status.error_step}: {what} at particle id {pid}; {why}")

    def reorder(self, order: np.ndarray) -> None:
        """Renumber the particles (new internal index k holds old particle ``order[k]``), keeping
        every contact and its history (:meth:`State.permute`); results change at round-off only."""
        self.state.permute(order, full_list=not self.engine.half_list)
        # the same structure (a split run that fell back stays serial) and the same arrays' home
        self.engine = self._make_engine(self.engine.structure, self.engine.buffers.on_device)

    def resort(self) -> None:
        """Renumber particles along the cell grid again: diffusion slowly scatters a sorted order,
        and partners far apart in memory cost cache misses."""
        st = self.state
        order = spatial_order(st.x, st.box, 2 * float(np.max(st.radius)) + self.scene["integration"]["skin"])
        if not np.array_equal(order, np.arange(st.n)):
            self.reorder(order)

    # ------------------------------------------------------------------ the run
    def run(self, cycles: int | None = None, steps: int | None = None, out: str | Path | None = None,
            overwrite: bool = False, progress: bool = False, append: bool = False,
            stop: Callable[[], int | None] | None = None) -> Path | None:
        """Run for ``cycles`` driving periods (or ``steps`` steps), writing frames to ``out``.

        The contract, in order (LAMMPS ``Verlet`` with ``fix nve/sphere``, ``docs/force-law.md``)::

            if the state has no forces (a fresh initial state):   # a checkpoint has them
                build the list; forces at (x0, v0), no history increment   # Verlet::setup
            write frame 0; checkpoint                              # a new file only
            repeat in chunks of one frame interval (stroboscopic frames by default):
                snapshot; run the chunk (one launch; the parallel structure: one per step),
                every step being (velocity Verlet; the Euler integrators kick once, in full)
                    v += ½Δt f/m;  x += Δt v;  ω += ½Δt τ/I
                    rebuild the list if some particle moved > skin/2
                    pair forces at (x_{n+1}, v_{n+½}, ω_{n+½}), history incremented
                    f −= γ_v v;  plate friction;  f_y += F0 sin(ω t_{n+1}) on driven species
                    v += ½Δt f/m;  ω += ½Δt τ/I
                table too small   → restore the snapshot, grow it, rerun (the same bits)
                split threads did not all start → restore, warn, rerun it and go on serially
                blow-up / overlap → SimulationError (step, particle); frames before it kept
                write the frame and tracer samples; every resort_every frames re-sort
                checkpoint after checkpoint_every frames or checkpoint_seconds
                SIGINT/SIGTERM/SIGHUP → finish the chunk, checkpoint, RunInterrupted
            checkpoint; status "complete"

        Args:
            cycles: driving periods to run (default: the scene's ``output.cycles``).
            steps: run this many steps instead (need not be a whole number of frames).
            out: run-file path (None: run without writing).
            overwrite: replace an existing file at ``out``.
            progress: show progress on stderr: a bar (cycles done, cycles/s, time left) on a
                terminal, else a log line every 5 % (:mod:`taichi_gran.progress`).
            append: continue an existing run file (resume from its checkpoint).
            stop: polled after each chunk besides the signals (a sweep's worker, where signal
                handlers cannot be set): a signal number stops the run as that signal would.

        The run file stores the step the run is to end at (``target_step``, the current step +
        ``steps``): a resume without ``--cycles`` continues to it (:meth:`steps_left`).

        Returns:
            Path | None: the run file.

        Raises:
            SimulationError: the run blew up (the file keeps every frame before it).
            RunWriteError: a write failed or would not fit on the disk (the file keeps its recorded
                frames and says ``failed``).
            RunInterrupted: SIGINT, SIGTERM or SIGHUP arrived (checkpoint written, status ``interrupted``).
        """
        sc = self.scene
        spc = sc.steps_per_cycle
        spf = spc // sc["output"]["frames_per_cycle"]
        if steps is None:
            steps = spc * (sc["output"]["cycles"] if cycles is None else int(cycles))
        st = self.state
        writer = None
        if out is not None:
            writer = RunWriter(out, sc, st, spf, self._tracer_ids, overwrite=overwrite, append=append,
                               target_step=st.step + steps,
                               expect_frames=self.resumed_frames if append else None)
            self.resumed_frames = None  # from here on this simulation is the file's writer
        bar = None
        if progress:  # a bar on a terminal, else a log line every 5 % (taichi_gran.progress)
            from .progress import Progress

            bar = Progress(steps / spc, label=str(out) if out is not None else sc["name"])
        status = "complete"
        checkpoints = CheckpointSchedule(writer, sc["output"])
        try:
            with StopSignals(poll=stop) as signals:
                self._run_loop(st.step + steps, spf, spc, writer, checkpoints, signals, bar, fresh=not append)
                if signals.signum is not None:
                    status = f"interrupted: {signal.Signals(signals.signum).name} at step {st.step}"
                    raise RunInterrupted(signals.signum, st.step, out, checkpoints.enabled)
        except RunInterrupted:
            raise
        except SimulationError as e:
            status = f"failed: {e}"
            raise
        except BaseException as e:  # KeyboardInterrupt included: the file must not look complete
            status = f"failed: {type(e).__name__}: {e}"
            raise
        finally:
            if bar is not None:
                bar.close()
            if writer is not None:
                writer.close(status)
                if writer.kept_old:
                    warnings.warn(f"{out}: the new run stopped before its first checkpoint; the previous "
                                  f"file was kept unchanged", RuntimeWarning, stacklevel=2)
        return Path(out) if out is not None else None

    def _run_loop(self, end: int, spf: int, spc: int, writer, checkpoints, stop, bar, fresh: bool) -> None:
        """The time loop of :meth:`run` up to step ``end``, or to the end of the chunk a signal came in."""
        sc, st = self.scene, self.state
        if not st.forces_valid:
            self.setup()
        if writer is not None and fresh:
            writer.append_frame(st, self.dt)
            checkpoints.write(st)  # at frame 0: a run killed at any later time can be resumed
        step0, wall0 = st.step, self.wall_time
        while st.step < end and stop.poll() is None:
            n = min(spf - st.step % spf, end - st.step)
            buf = np.zeros((n, len(self._tracer_ids), 4), st.dtype) if len(self._tracer_ids) else None
            s0 = st.step
            try:
                self.advance(n, buf)
            finally:
                if writer is not None and buf is not None and st.step > s0:
                    writer.append_tracers(np.arange(s0 + 1, st.step + 1), buf[: st.step - s0], self.dt)
            if st.step % spf == 0:
                if writer is not None:
                    if self.wall_time > wall0:  # this call's kernel speed, for taichi-gran info
                        writer.steps_per_s = (st.step - step0) / (self.wall_time - wall0)
                    writer.append_frame(st, self.dt)
                    checkpoints.frames += 1
                resort = sc["integration"]["resort_every"]
                if resort and (st.step // spf) % resort == 0:  # by absolute step: resumes alike
                    self.resort()
                if checkpoints.due():
                    checkpoints.write(st)
            if bar is not None:
                bar.update(n / spc)
        if writer is not None and writer.checkpoint_step != st.step:
            checkpoints.write(st)  # the final (or interrupted) state, unless the last checkpoint is it

    def target_step(self, cycles: int | None = None) -> int:
        """The step a continuation of this run ends at: ``cycles`` driving periods in all if given,
        else the target its run file stores (``from_checkpoint``; the ``--cycles`` of the run that
        made it, or of the last ``resume --cycles``), else the scene's ``output.cycles`` (files
        written before the target was stored, and a Simulation not made from a file)."""
        if cycles is not None:
            return int(cycles) * self.scene.steps_per_cycle
        if self.stored_target_step is not None:
            return self.stored_target_step
        return self.scene["output"]["cycles"] * self.scene.steps_per_cycle

    def steps_left(self, cycles: int | None = None) -> int:
        """Steps from the current state to :meth:`target_step` (``cycles`` in all, else the run's
        stored target, else the scene's ``output.cycles``); 0 when the run is already there (what
        ``resume`` without ``--cycles`` runs, and a sweep's or reproduce's continuation)."""
        return max(0, self.target_step(cycles) - int(self.state.step))

    def steps_for_more(self, cycles: int) -> int:
        """Steps that make the run end ``cycles`` driving periods after its last recorded frame
        (``resume --cycles N``). After a fall-back to an older checkpoint (or a writer killed after
        its last checkpoint) the frames go further than the checkpoint: N counts from the last
        good frame, so no cycle the file showed is given up (:attr:`last_frame_step`)."""
        base = max(int(self.state.step), self.last_frame_step or 0)
        return base + int(cycles) * self.scene.steps_per_cycle - int(self.state.step)

    @classmethod
    def from_checkpoint(cls, path: str | Path, engine: dict | None = None) -> "Simulation":
        """Continue a run file from its checkpoint: same scene, bit-identical state.

        ``engine``: overrides of the scene's ``engine`` section (e.g. ``{"structure": "serial"}``);
        the continuation is then bit-identical only if they match the original run's. A damaged
        checkpoint (failed checksum) is named in a warning and the older slot is used.

        Raises:
            RunFileError: not a run file, frames that are not the ones its writer recorded, no
                checkpoint (with the reason), or no readable one.
        """
        writer = holder(path)
        if writer is not None:  # (the writer's own lock decides; this only says so before any work)
            raise RunLockedError(f"{path}: being written by {writer}; wait for it to finish, or stop that "
                                 f"process first")
        with open_run(path) as h:
            n = recorded_frames(h, path)  # refuses a file whose frames are not those its writer recorded
            scene = Scene(stored_scene(h, path), source=str(path))  # checked against its SHA-256
            state = read_checkpoint(h, path, scene)
            target = h.attrs.get("target_step")
            last = int(checked_read(h, "particles/all/position/step", n - 1, path)) if n else None
        if engine:
            scene = scene.replace(engine=engine)
        sim = cls(scene, state=state)
        sim.stored_target_step = None if target is None else int(target)
        sim.last_frame_step = last
        sim.resumed_frames = n  # an append refuses a file another writer continued since (RunWriter)
        return sim

