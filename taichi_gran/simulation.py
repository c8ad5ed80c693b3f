"""The facade: ``Simulation(scene).run(cycles)``.

A :class:`Simulation` owns one :class:`~taichi_gran.state.State` and advances it with the
step kernels of :mod:`taichi_gran.integrate`. The time loop of :meth:`Simulation.run`:

1. If the state has no forces yet (a fresh initial state), a setup evaluation builds the
   neighbour list and computes forces at (x₀, v₀) without a history increment, as LAMMPS's
   ``Verlet::setup``. A restored checkpoint has its forces and skips this.
2. The frame writer stores the initial state as frame 0 of a new file.
3. Repeat in chunks of one frame interval (by default one driving period, so frames are
   stroboscopic): snapshot the state, run the chunk in one kernel launch (every step:
   half kick and drift, list rebuild if some particle moved > skin/2, forces, drag,
   plate, drive, half kick), then

   * contact-history table too small → restore the snapshot, grow the table, rerun
     the chunk (same result as if it had been large enough);
   * non-finite or runaway velocity, or an overlap above ``max_overlap`` × radius →
     stop with :class:`SimulationError` naming the step and particle id; every frame
     written before it stays in the file and its status says ``failed``;
   * otherwise write the frame (and tracer samples) and go on;
   * a checkpoint (the complete state) after frame 0, then every ``output.checkpoint_every``
     frames or ``output.checkpoint_seconds`` of wall time, whichever comes first;
   * SIGINT, SIGTERM or SIGHUP: the chunk under way finishes, a checkpoint is written, the
     status becomes ``interrupted: ...`` and :class:`RunInterrupted` is raised (the command
     line exits with 128 + the signal number);
   * a failed write (disk full, I/O error) stops the run with
     :class:`~taichi_gran.storage.RunWriteError`; the file keeps its recorded frames.
4. At the end: checkpoint, status ``complete``.
"""
from __future__ import annotations

import math
import signal
import threading
import time
import warnings
from pathlib import Path

import h5py
import numpy as np
import yaml

from . import integrate as K
from . import integrate_parallel as P
from . import integrate_split as S
from ._taichi import available_cpus, ensure_init
from .initial import check_box, initial_state
from .neighbours import grid_shape
from .scene import Scene, SceneError
from .stability import plate_rests, stability_limits
from .state import INERTIA, State, spatial_order
from .storage import RunFileError, RunWriter, open_run, recorded_frames


class SimulationError(RuntimeError):
    """A run stopped on a numerical failure (names the step and particle)."""


class RunInterrupted(KeyboardInterrupt):
    """A run stopped on SIGINT, SIGTERM or SIGHUP after writing a checkpoint (status ``interrupted``).

    Attributes:
        signum: the signal; ``exit_code`` = 128 + signum, the shell's convention.
        step: the step the run stopped at (and, where checkpoints are on, its checkpoint's step).
    """

    def __init__(self, signum: int, step: int, path=None, checkpointed: bool = True):
        self.signum, self.step, self.path = signum, step, path
        self.exit_code = 128 + signum
        name = signal.Signals(signum).name
        if path is None:
            what = "no run file"
        elif checkpointed:
            what = f"checkpoint written; continue with: taichi-gran resume {path}"
        else:
            what = "no checkpoint (output.checkpoint is false)"
        super().__init__(f"{name} at step {step}: {what}")


class _StopSignals:
    """While a run goes on, SIGINT, SIGTERM and SIGHUP only note that the run should stop.

    The run looks at :attr:`signum` after every chunk (a kernel launch cannot be cut short
    anyway) and stops cleanly with a checkpoint; a second SIGINT while it finishes the chunk
    stops at once (status ``failed: KeyboardInterrupt``, the previous checkpoint intact), other
    repeats are ignored. Handlers can only be set in the main thread; elsewhere (a Dask worker
    thread) the signals keep their usual effect.
    """

    NAMES = ("SIGINT", "SIGTERM", "SIGHUP")

    def __enter__(self):
        self.signum = None
        self._previous = {}
        if threading.current_thread() is threading.main_thread():
            for name in self.NAMES:
                sig = getattr(signal, name, None)
                if sig is not None:
                    self._previous[sig] = signal.signal(sig, self._note)
        return self

    def _note(self, signum, frame):
        if self.signum is None:  # the first signal decides
            self.signum = signum
        elif signum == signal.SIGINT:  # a second Ctrl-C: stop now (the last checkpoint stays intact)
            raise KeyboardInterrupt

    def __exit__(self, *exc):
        for sig, previous in self._previous.items():
            # (None: the handler was not set from Python; the default is the closest there is)
            signal.signal(sig, previous if previous is not None else signal.SIG_DFL)
        return False


class _Checkpoints:
    """When the run loop writes a checkpoint: after frame 0, then every ``checkpoint_every`` frames
    or ``checkpoint_seconds`` of wall time, whichever comes first (``output.checkpoint: false``: never)."""

    def __init__(self, writer, output: dict):
        self.writer = writer
        self.enabled = writer is not None and bool(output["checkpoint"])
        self.every = output["checkpoint_every"]
        self.seconds = output.get("checkpoint_seconds", 300.0)
        self.frames = 0  # frames written since the last checkpoint
        self.last = time.monotonic()

    def due(self) -> bool:
        return self.enabled and (self.frames >= self.every or time.monotonic() - self.last >= self.seconds)

    def write(self, state) -> None:
        if self.enabled:
            self.writer.write_checkpoint(state)
            self.frames, self.last = 0, time.monotonic()


class Simulation:
    """One system and its time loop (see the module docstring for the order of a step).

    Args:
        scene: a :class:`~taichi_gran.scene.Scene` (or a path to a YAML scene file).
        state: start from this state instead of the scene's ``initial`` section.

    Raises:
        SceneError: invalid scene, or Δt above ``dt_safety`` × the stability limit
            (unless ``integration.allow_unstable_dt``).
    """

    def __init__(self, scene: Scene | str | Path, state: State | None = None):
        if not isinstance(scene, Scene):
            scene = Scene.from_yaml(scene)
        self.scene = scene
        integ = scene["integration"]
        ensure_init(scene["engine"]["arch"], integ["precision"], scene["engine"]["threads"])
        self._check_dt()
        self.state = state if state is not None else initial_state(scene)
        st = self.state
        check_box(st.box, 2 * float(np.max(st.radius)) + integ["skin"], scene)
        tracers = scene["output"]["tracers"]
        bad = [t for t in tracers if t >= st.n]
        if bad:
            raise SceneError(f"output.tracers = {tracers}: ids {bad} do not exist (N = {st.n})")
        self._tracer_ids = np.asarray(tracers, dtype=np.int64)
        self._split_failed = False  # a split barrier timed out once: stay serial
        self._prepare()
        self.rebuilds = 0
        self.wall_time = 0.0

    # ------------------------------------------------------------------ set-up
    def _check_dt(self):
        integ = self.scene["integration"]
        lim = stability_limits(self.scene)
        problems = plate_rests(self.scene)
        if problems:
            raise SceneError(problems[0])
        broken = [k for k, v in lim.items() if not (math.isfinite(v) and v > 0)]
        if broken:  # an overflow in the limit must not read as "any dt is stable"
            raise SceneError(f"the stability limit of {broken[0]} is {lim[broken[0]]!r}, not a usable number: "
                             f"contact.kn, contact.gamma_n, the species' drag, radius and density are too far "
                             f"apart in size")
        term, limit = min(lim.items(), key=lambda kv: kv[1])
        self.dt_limit = limit
        if integ["dt"] > integ["dt_safety"] * limit and not integ["allow_unstable_dt"]:
            raise SceneError(
                f"integration.dt = {integ['dt']:g}: above dt_safety ({integ['dt_safety']:g}) x the stability "
                f"limit {limit:.4g} set by {term}; lower dt, or set integration.allow_unstable_dt: true")

    def _prepare(self):
        sc, st = self.scene, self.state
        fl = st.dtype
        sp = sc["species"]
        dt = sc["integration"]["dt"]
        self.dt = dt
        # per particle, from the species (internal order)
        self._drag = np.array([sp[k]["drag"] for k in st.species], dtype=fl)
        self._driven = np.array([int(sp[k]["driven"]) for k in st.species], dtype=np.int32)
        self._plate_on = np.array([int(sp[k]["plate"]) for k in st.species], dtype=np.int32)
        m = st.mass.astype(np.float64)
        r = st.radius.astype(np.float64)
        dtf = 0.5 * dt
        self._hdtm = (dtf / m).astype(fl)  # LAMMPS dtfm = dtf / rmass
        self._hdti = ((dtf / INERTIA) / (r * r * m)).astype(fl)  # dtirotate = dtfrotate / (r r m)
        c, pl = sc["contact"], sc["plate"] or {}
        integ = sc["integration"]
        p = np.zeros(K.N_PARAMS, dtype=fl)
        p[K.P_LX], p[K.P_LY] = st.box
        p[K.P_DT], p[K.P_SKIN] = dt, integ["skin"]
        p[K.P_KN], p[K.P_KT], p[K.P_GN], p[K.P_GT], p[K.P_MU] = c["kn"], c["kt"], c["gamma_n"], c["gamma_t"], c["mu"]
        if pl:
            p[K.P_PKT], p[K.P_PGT], p[K.P_PMU], p[K.P_PG] = pl["kt"], pl["gamma_t"], pl["mu"], pl["g"]
        p[K.P_MAXOVL] = integ["max_overlap"]
        p[K.P_CSKIN] = integ["skin"] / 6  # the inner (contact-candidate) skin, see neighbours.gather_candidates
        # a particle faster than this crosses a contact's overlap range in a few steps
        p[K.P_VMAX] = 0.1 * float(np.min(st.radius)) / dt
        self._params = p
        self._F0 = float(sc["drive"]["F0"])
        self._omega = float(sc["drive"]["omega"])
        self._Fc = float(sc["drive"]["Fc"])
        rmax = float(np.max(st.radius))
        self._ncx, self._ncy = grid_shape(st.box, 2 * rmax + integ["skin"])
        n = st.n
        ncell = self._ncx * self._ncy
        self._cell_start = np.zeros(ncell + 1, np.int32)
        self._cell_cursor = np.zeros(ncell, np.int32)
        self._cell_items = np.zeros(n, np.int32)
        self._cell_of = np.zeros(n, np.int32)
        self._alloc_scratch()
        self._stats = np.zeros(8, np.int64)
        self.flags = dict(
            # 0: no tangential force; 1: friction without, 2: with tangential damping γ_t
            friction=0 if c["mu"] == 0 else (2 if c["gamma_t"] > 0 else 1),
            use_drag=int(bool(np.any(self._drag > 0))),
            use_drive=int((self._F0 != 0 or self._Fc != 0) and bool(np.any(self._driven))),
            use_plate=int(bool(np.any(self._plate_on))),
        )
        # plate histories exist only where a plate is used (issue 3: a scene without one pays nothing)
        want = (st.n, 2) if self.flags["use_plate"] else (0, 2)
        if st.plate_hist.shape != want:
            st.plate_hist = np.zeros(want, st.dtype)
        self._method = K.INTEGRATORS[integ["integrator"]]
        structure = sc["engine"]["structure"]
        self.structure = structure if structure != "auto" else ("serial" if sc["engine"]["arch"] == "cpu"
                                                                 else "parallel")
        if self.structure == "split" and self._split_failed:
            self.structure = "serial"
        if self.structure == "split":
            self._prepare_split()
        internal = np.empty(st.n, np.int32)
        internal[st.tag] = np.arange(st.n, dtype=np.int32)  # id → internal index
        self._tracer_internal = internal[self._tracer_ids]

    def _prepare_split(self):
        eng = self.scene["engine"]  # (the scene checked arch and threads)
        cpus = available_cpus()
        parts = eng["threads"] if eng["threads"] is not None else cpus
        if parts < 2:
            raise SceneError("engine.structure = 'split': this machine has one CPU thread; use 'serial'")
        if parts > cpus:
            warnings.warn(f"engine.structure 'split' with engine.threads = {parts} on {cpus} CPUs: "
                          "spinning threads then take turns on the cores and run slowly", RuntimeWarning,
                          stacklevel=3)
        n = self.state.n
        self._parts = int(parts)
        self._spill = np.zeros(2 * parts * n, self.state.dtype)
        self._spill_tq = np.zeros(parts * n, self.state.dtype)
        self._spill_targets = np.zeros(parts * n, np.int32)
        self._n_spill_targets = np.zeros(parts, np.int32)
        self._spill_mark = np.zeros(n, np.int32)
        self._bounds = np.zeros(parts + 1, np.int32)
        self._sync = np.zeros(S.SYNC_FLAGS + 2 * parts, np.int32)
        self._pstats = np.zeros(parts * S.N_STATS, np.int64)

    def _advance_split(self, a, nsteps, tr_ids, buf, use_tr) -> bool:
        """One split launch; merges the threads' stats into ``_stats``. False if a barrier timed out."""
        st, f = self.state, self.flags
        self._sync[:] = 0
        self._pstats[:] = 0
        S.advance_split(*self._serial_args(a), a["hdtm"], a["hdti"], a["drag"], a["driven"], a["plate_on"],
                        a["plate_hist"], *self._list_args(a), self._spill, self._spill_tq, self._spill_targets,
                        self._n_spill_targets, self._spill_mark, self._bounds,
                        self._sync, self._pstats, tr_ids, buf.reshape(-1), a["params"], st.capacity,
                        self._parts, self._spin_limit(), st.step, int(nsteps), self.dt, self._F0, self._omega,
                        self._Fc, self._ncx, self._ncy, f["friction"], f["use_drag"], f["use_drive"],
                        f["use_plate"], use_tr, self._method)
        if self._sync[S.SYNC_ABORT]:
            return False
        ps = self._pstats.reshape(self._parts, S.N_STATS)
        self._stats[K.ST_STEPS] = ps[0, K.ST_STEPS]
        self._stats[K.ST_REBUILDS] = ps[0, K.ST_REBUILDS]
        codes = ps[:, K.ST_ERROR]
        if np.any(codes != K.ERR_NONE):
            # as the serial order would find it: an overlap (pair loop) before a blow-up (second kick),
            # then the lowest particle range
            first = int(np.argmax(codes == K.ERR_OVERLAP)) if np.any(codes == K.ERR_OVERLAP) else \
                int(np.argmax(codes != K.ERR_NONE))
            for slot in (K.ST_ERROR, K.ST_ERR_STEP, K.ST_ERR_PARTICLE, K.ST_NEEDED):
                self._stats[slot] = ps[first, slot]
        return True

    # a barrier that waits this many spins (seconds) gives up; the chunk then reruns serially.
    # Thread 0 rebuilds the list while the others wait (~0.25 µs per particle, a few spins per
    # µs), so large systems get proportionally longer.
    SPIN_LIMIT = 100_000_000

    def _spin_limit(self) -> int:
        return self.SPIN_LIMIT and max(self.SPIN_LIMIT, 200 * self.state.n)

    def _alloc_scratch(self):
        st = self.state
        # m_eff of each list entry, derived from the list (the kernels refresh it at every rebuild)
        m = st.mass
        mj = m[st.nb_j]
        self._nb_meff = (m[:, None] * mj / (m[:, None] + mj)).astype(st.dtype)
        self._new_count = np.zeros(st.n, np.int32)
        self._new_j = np.zeros_like(st.nb_j)
        self._new_hist = np.zeros_like(st.nb_hist)
        # the compact list of touching pairs that the serial pair loop gathers each step
        self._cand = np.zeros(2 * st.nb_j.size, np.int32)
        self._x_cand = np.zeros(2 * st.n, st.dtype)
        self._touching = np.zeros(2 * st.nb_j.size, np.int32)
        self._touching_geom = np.zeros(2 * st.nb_j.size, st.dtype)

    def _grow(self, needed):
        self.state.grow_capacity(needed)
        self._alloc_scratch()

    # The kernels index flat arrays (component a of particle i at 2i + a); these are views of
    # the State's arrays, or their device copies when the arrays live on a GPU.
    _STATE_ARRAYS = ("x", "image", "x_ref", "v", "w", "f", "tq", "radius", "mass")
    _LIST_ARRAYS = ("nb_count", "nb_j", "nb_hist")

    def _host_arrays(self) -> dict:
        st = self.state
        arrs = {k: getattr(st, k).reshape(-1) for k in self._STATE_ARRAYS + self._LIST_ARRAYS}
        # a scene without a plate keeps no plate history; the kernels (plate work compiled out) get a stub
        plate_hist = st.plate_hist.reshape(-1) if self.flags["use_plate"] else np.zeros(2, st.dtype)
        arrs.update(plate_hist=plate_hist, hdtm=self._hdtm, hdti=self._hdti, drag=self._drag,
                    driven=self._driven, plate_on=self._plate_on, new_count=self._new_count,
                    new_j=self._new_j.reshape(-1), new_hist=self._new_hist.reshape(-1),
                    nb_meff=self._nb_meff.reshape(-1),
                    cell_start=self._cell_start, cell_cursor=self._cell_cursor, cell_items=self._cell_items,
                    cell_of=self._cell_of, cand=self._cand, x_cand=self._x_cand, touching=self._touching,
                    touching_geom=self._touching_geom,
                    params=self._params, stats=self._stats)
        return arrs

    def _to_device(self) -> dict:
        """Kernel arguments: the host arrays themselves on the CPU (no copies), device copies on a GPU."""
        host = self._host_arrays()
        if self.scene["engine"]["arch"] == "cpu":
            return host
        import taichi as ti

        dev = {}
        for k, a in host.items():
            d = ti.ndarray(dtype=ti.types.f64 if a.dtype == np.float64 else
                           ti.types.f32 if a.dtype == np.float32 else
                           ti.types.i64 if a.dtype == np.int64 else ti.types.i32, shape=a.shape)
            d.from_numpy(a)
            dev[k] = d
        return dev

    def _from_device(self, dev: dict) -> None:
        if self.scene["engine"]["arch"] == "cpu":
            return
        for k, a in self._host_arrays().items():
            a[...] = dev[k].to_numpy()

    def _serial_args(self, a):
        return (a["x"], a["image"], a["x_ref"], a["v"], a["w"], a["f"], a["tq"], a["radius"], a["mass"])

    def _list_args(self, a, half_list=True):
        # the half list (serial and split structures) caches m_eff per entry and gathers the
        # touching pairs into a scratch list; the parallel structure's full list does neither
        extra = (a["nb_meff"],) if half_list else ()
        scratch = (a["cand"], a["x_cand"], a["touching"], a["touching_geom"]) if half_list else ()
        return (a["nb_count"], a["nb_j"], a["nb_hist"], *extra, a["new_count"], a["new_j"], a["new_hist"],
                a["cell_start"], a["cell_cursor"], a["cell_items"], a["cell_of"], *scratch)

    def _reset_stats(self):
        self._stats[:] = 0
        self._stats[K.ST_ERR_STEP] = self._stats[K.ST_ERR_PARTICLE] = np.iinfo(np.int64).max

    def _step_parallel(self, a, step, setup):
        f = self.flags
        P.step_parallel(*self._serial_args(a), a["hdtm"], a["hdti"], a["drag"], a["driven"], a["plate_on"],
                        a["plate_hist"], *self._list_args(a, half_list=False), a["params"], a["stats"],
                        self.state.capacity, step,
                        setup, self.dt, self._F0, self._omega, self._Fc, self._ncx, self._ncy, f["friction"],
                        f["use_drag"], f["use_drive"], f["use_plate"], self._method)

    def setup(self) -> None:
        """Build the neighbour list and compute forces at (x, v) without a history increment."""
        st, f = self.state, self.flags
        while True:
            self._reset_stats()
            a = self._to_device()
            if self.structure == "parallel":
                self._step_parallel(a, st.step, 1)
            else:
                K.setup_forces(*self._serial_args(a), a["drag"], a["driven"], a["plate_on"], a["plate_hist"],
                               *self._list_args(a), a["params"], a["stats"], st.capacity, st.step, self.dt,
                               self._F0, self._omega, self._Fc, self._ncx, self._ncy, f["friction"],
                               f["use_drag"], f["use_drive"], f["use_plate"])
            self._from_device(a)
            if self._stats[K.ST_ERROR] == K.ERR_OVERFLOW:
                self._grow(int(self._stats[K.ST_NEEDED]))
                continue
            break
        self.rebuilds += int(self._stats[K.ST_REBUILDS])
        self._raise_on_error(None)
        st.forces_valid = True

    def resort(self) -> None:
        """Renumber particles along the cell grid again: diffusion slowly scatters a sorted order,
        and partners far apart in memory cost cache misses (``State.permute`` keeps every contact)."""
        st = self.state
        order = spatial_order(st.x, st.box, 2 * float(np.max(st.radius)) + self.scene["integration"]["skin"])
        if not np.array_equal(order, np.arange(st.n)):
            st.permute(order, full_list=self.structure == "parallel")
            self._prepare()

    # ------------------------------------------------------------------ stepping
    def advance(self, nsteps: int, tracer_buf: np.ndarray | None = None) -> None:
        """Advance ``nsteps`` steps (one kernel launch on the serial and split structures, one per step
        on the parallel one), growing the contact-history table and rerunning if it overflows."""
        st = self.state
        if not st.forces_valid:
            self.setup()
        use_tr = int(tracer_buf is not None)
        tr_ids = self._tracer_internal if use_tr else np.zeros(1, np.int32)
        buf = tracer_buf if use_tr else np.zeros((1, 1, 4), st.dtype)
        while True:
            snap = st.snapshot()
            self._reset_stats()
            t0 = time.perf_counter()
            a = self._to_device()
            if not self._launch(a, nsteps, tr_ids, buf, use_tr):  # a split barrier timed out
                st.restore(snap)
                warnings.warn("engine.structure 'split': the threads did not all start (or the machine is "
                              "oversubscribed); this simulation continues on the serial structure",
                              RuntimeWarning, stacklevel=2)
                self._split_failed = True
                self.structure = "serial"
                continue
            self._from_device(a)
            self.wall_time += time.perf_counter() - t0
            if self._stats[K.ST_ERROR] == K.ERR_OVERFLOW:
                st.restore(snap)
                self._grow(int(self._stats[K.ST_NEEDED]))
                continue
            break
        done = int(self._stats[K.ST_STEPS])
        st.step += done
        self.rebuilds += int(self._stats[K.ST_REBUILDS])
        self._raise_on_error(done)

    def _launch(self, a, nsteps, tr_ids, buf, use_tr) -> bool:
        """Run ``nsteps`` steps on the current structure; False if the split structure gave up."""
        st, f = self.state, self.flags
        if self.structure == "split":
            return self._advance_split(a, nsteps, tr_ids, buf, use_tr)
        if self.structure == "parallel":
            for s in range(int(nsteps)):
                self._step_parallel(a, st.step + s + 1, 0)
                if use_tr:
                    P.record_tracers(a["x"], a["image"], a["v"], tr_ids, buf.reshape(-1), a["params"], s)
            return True
        K.advance(*self._serial_args(a), a["hdtm"], a["hdti"], a["drag"], a["driven"], a["plate_on"], a["plate_hist"],
                  *self._list_args(a), tr_ids, buf.reshape(-1), a["params"], a["stats"], st.capacity, st.step,
                  int(nsteps), self.dt, self._F0, self._omega, self._Fc, self._ncx, self._ncy, f["friction"],
                  f["use_drag"], f["use_drive"], f["use_plate"], use_tr, self._method)
        return True

    def _raise_on_error(self, done):
        code = int(self._stats[K.ST_ERROR])
        if code == K.ERR_NONE:
            return
        step = int(self._stats[K.ST_ERR_STEP])
        pid = int(self.state.tag[int(self._stats[K.ST_ERR_PARTICLE])])
        what = {K.ERR_NONFINITE: "non-finite velocity (NaN/inf)",
                K.ERR_SPEED: f"speed above {self._params[K.P_VMAX]:.4g} (0.1 R_min per step)",
                K.ERR_OVERLAP: f"overlap above {self._params[K.P_MAXOVL]:g} x the smaller radius"}[code]
        raise SimulationError(f"step {step}: {what} at particle id {pid}; the run is unstable "
                              f"(dt = {self.dt:g}, stability limit {self.dt_limit:.4g})")

    # ------------------------------------------------------------------ the run
    def run(self, cycles: int | None = None, steps: int | None = None, out: str | Path | None = None,
            overwrite: bool = False, progress: bool = False, append: bool = False) -> Path | None:
        """Run for ``cycles`` driving periods (or ``steps`` steps), writing frames to ``out``.

        Args:
            cycles: driving periods to run (default: the scene's ``output.cycles``).
            steps: run this many steps instead (need not be a whole number of frames).
            out: run-file path (None: run without writing).
            overwrite: replace an existing file at ``out``.
            progress: show progress on stderr: a bar (cycles done, cycles/s, time left) on a
                terminal, else a log line every 5 % (:mod:`taichi_gran.progress`).
            append: continue an existing run file (resume from its checkpoint).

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
            writer = RunWriter(out, sc, st, spf, self._tracer_ids, overwrite=overwrite, append=append)
        bar = None
        if progress:  # a bar on a terminal, else a log line every 5 % (taichi_gran.progress)
            from .progress import Progress

            bar = Progress(steps / spc, label=str(out) if out is not None else sc["name"])
        status = "complete"
        checkpoints = _Checkpoints(writer, sc["output"])
        try:
            with _StopSignals() as stop:
                self._run_loop(st.step + steps, spf, spc, writer, checkpoints, stop, bar, fresh=not append)
                if stop.signum is not None:
                    status = f"interrupted: {signal.Signals(stop.signum).name} at step {st.step}"
                    raise RunInterrupted(stop.signum, st.step, out, checkpoints.enabled)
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
        while st.step < end and stop.signum is None:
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

    def steps_left(self, cycles: int | None = None) -> int:
        """Steps from the current state to ``cycles`` driving periods in all (default: the scene's
        ``output.cycles``); 0 when the run is already there (what ``resume`` without ``--cycles`` runs)."""
        total = self.scene["output"]["cycles"] if cycles is None else int(cycles)
        return max(0, total * self.scene.steps_per_cycle - int(self.state.step))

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
        with open_run(path) as h:
            recorded_frames(h, path)  # refuses a file whose frames are not those its writer recorded
            scene = Scene(yaml.safe_load(h["parameters/taichi_gran"].attrs["scene_yaml"]), source=str(path))
            state = _read_checkpoint(h, path, scene)
        if engine:
            scene = scene.replace(engine=engine)
        return cls(scene, state=state)


def _checkpoint_groups(h) -> list:
    """The checkpoints to try, best first: the one ``/checkpoint`` links to, then the other complete
    slots newest first (a writer killed while relinking leaves no link)."""
    link = h.get("checkpoint", getlink=True)
    target = link.path if isinstance(link, h5py.SoftLink) else None
    linked = h["checkpoint"] if "checkpoint" in h else None
    slots = [g for g in h["checkpoint_slots"].values() if g.attrs.get("complete", 0)] if "checkpoint_slots" in h \
        else []
    slots.sort(key=lambda g: int(g.attrs.get("step", -1)), reverse=True)
    return ([linked] if linked is not None else []) + [g for g in slots if g.name != target]


def _read_checkpoint(h, path, scene: Scene) -> State:
    """The state of the newest readable checkpoint; a damaged one is named, and an older one used."""
    groups = _checkpoint_groups(h)
    if not groups:
        if not scene["output"]["checkpoint"]:
            why = "it was run with output.checkpoint: false"
        else:
            why = f"the run stopped before its first checkpoint (status {str(h.attrs.get('status', '?'))!r})"
        raise RunFileError(f"{path}: has no checkpoint to resume from: {why}; start it again with "
                           f"taichi-gran run (--overwrite replaces this file)")
    errors = []
    for g in groups:
        try:
            state = State.from_group(g)
        except ValueError as e:
            errors.append(str(e))
            continue
        if errors:
            warnings.warn(f"{errors[0]}; resuming from the older checkpoint at step {state.step}", RuntimeWarning,
                          stacklevel=3)
        return state
    raise RunFileError(f"{path}: no readable checkpoint: " + "; ".join(errors))
