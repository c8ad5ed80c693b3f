"""The split step structure: one system on P CPU threads, many steps per launch.

The serial structure (:mod:`taichi_gran.engine.serial`) keeps one core busy. Here the
particles (spatially sorted) are cut into P contiguous owner ranges of about equal work, one
per thread, for the pair phase, and into P equal ranges for the particle phases (kicks,
external forces: the same cost per particle, and no sum depends on which thread does them);
every thread runs the whole chunk of steps over its own ranges inside a single kernel launch.
The threads meet at spin barriers (a shared counter; a few hundred ns each, against a Taichi
launch's tens of µs), two per step (seven on a rebuild step):

1. kick and drift of the own particles (particle range); each flags whether one
   moved > skin/2                                                                 | barrier
2. if any flagged: all threads rebuild the list, each for its particle range, and
   thread 0 re-cuts the ranges (:func:`rebuild_list_together`)                   | 5 barriers
3. pair forces of the own owners (half list, j > i). A reaction on a partner j
   of a later range goes to this thread's spill buffer instead of f (the
   list of such j, a few per cent of the particles, is made at each rebuild)    | barrier
4. each thread adds the spill buffers to the particles of its particle range (in
   thread order), then drag, plate, drive, second kick, error checks, and in
   the same pass the next step's phase 1. No barrier: the kicks touch only the
   thread's own particles, and a failure flag set here is read by all after the
   next step's first barrier.

No float atomics and a fixed summation order for every particle, so a run is
bit-identical from run to run for the same P. It differs from the serial structure in
round-off only (the spilled reactions are summed separately), so P is part of what
determines the bits, as is the thread count in LAMMPS.

A barrier that waits longer than ``spin_limit`` iterations (seconds: Taichi's thread pool
did not start all P threads, or the machine is oversubscribed) aborts the launch; the
caller restores the chunk and falls back to the serial structure, so a run never hangs.

Taichi's CPU thread pool ran a parallel loop of fewer than ~1,000 iterations on one
thread in our measurements, so the P threads are the P blocks of a loop of P·BLOCK
iterations with ``block_dim = BLOCK``; only the first iteration of each block works.
"""

import warnings

import numpy as np
import taichi as ti

from .._taichi import available_cpus
from ..scene import SceneError
from .base import Engine, LaunchAborted
from .funcs import advance_particles, gather, kick_range, pair_forces, record_list_build, store_tracers
from .model import box_lengths, drive_force, skin, step_limits
from .neighbours import carry_history, commit_list, min_image, new_list_of, sort_into_cells, wrap_particle
from .serial import SerialEngine
from .status import ERR_NONE, N_SLOTS, ST_ERROR, ST_STEPS, Status, fresh_stats, reset_stats
from .views import Grid, Model, NeighbourList, PairScratch, Particles, Spill, StepLimits, Tracers

vec2 = ti.math.vec2
BLOCK = 1024
# sync[] slots: barrier counter, abort flag, then per thread a "moved > skin/2" flag, then per thread
# a "failed" flag, then per thread the longest new list of a rebuild
SYNC_COUNT, SYNC_ABORT, SYNC_FLAGS = 0, 1, 2

nd = ti.types.ndarray()


@ti.func
def barrier(sync: ti.template(), target, spin_limit: ti.i64) -> ti.i32:
    """Wait until all P threads have arrived (the counter reaches ``target``); 1 if aborted.

    Taichi emits the atomics as sequentially consistent read-modify-writes (LLVM ``atomicrmw
    ... seq_cst``; the read is ``or 0``, which LLVM does not hoist out of the loop): they order
    every thread's plain loads and stores of the step before and after the barrier, on any CPU.
    """
    ti.atomic_add(sync[SYNC_COUNT], 1)
    spins = ti.i64(0)
    while ti.atomic_add(sync[SYNC_COUNT], 0) < target and ti.atomic_add(sync[SYNC_ABORT], 0) == 0:
        spins += 1
        if spins > spin_limit:
            ti.atomic_max(sync[SYNC_ABORT], 1)
    return ti.atomic_add(sync[SYNC_ABORT], 0)


@ti.func
def work_of(i, xs: ti.template(), p: ti.template(), m: ti.template(), nl: ti.template()) -> ti.i32:
    """The pair phase's modelled work of owner i (:func:`cut_ranges`), "touching" judged at positions
    ``xs``, which must be the last build's (``x_ref``, or ``x`` while the build is being committed)."""
    cap = nl.capacity
    lx, ly = box_lengths(m)
    xi = vec2(xs[2 * i], xs[2 * i + 1])
    touching = 0
    for k in range(nl.count[i]):
        j = nl.partner[i * cap + k]
        d = min_image(xi - vec2(xs[2 * j], xs[2 * j + 1]), lx, ly)
        radsum = p.radius[i] + p.radius[j]
        touching += ti.cast(d.dot(d) < radsum * radsum, ti.i32)
    return 4 * nl.count[i] + 15 * touching + 5


@ti.func
def cut_at_marks(spill: ti.template(), n):
    """``spill.bounds`` from the work of each particle in ``spill.mark`` (:func:`cut_ranges`)."""
    parts = spill.parts
    total = ti.i64(0)
    for i in range(n):
        total += spill.mark[i]
    spill.bounds[0] = 0
    q = 1
    acc = ti.i64(0)
    for i in range(n):
        while q < parts and acc * parts >= q * total:
            spill.bounds[q] = i
            q += 1
        acc += spill.mark[i]
    while q < parts:
        spill.bounds[q] = n
        q += 1
    spill.bounds[parts] = n


@ti.func
def cut_ranges(p: ti.template(), m: ti.template(), nl: ti.template(), spill: ti.template()):
    """Cut 0..N into ``spill.parts`` contiguous ranges of about equal work (``spill.bounds``).

    The work of particle i is modelled from the costs measured on this CPU, in units of
    one list entry of the gather pass (~5 ns): 4 per list entry, 15 per touching pair
    (the pair law) and 5 for the particle itself. The particle phases now take equal ranges of
    their own, so the last term models no work of the pair phase any more; without it the split
    ran at the same speed (1.005 and 1.010 × against 1.011 × with it), and it would change the
    split structure's bits (the spill partition), so it stays. "Touching" is
    judged at the positions of the last rebuild (``x_ref``), so the cut is a function of
    the state that does not change between rebuilds: a resumed run cuts where the
    original did, whatever the launch boundaries. ``spill.mark`` holds the work.
    """
    n = p.radius.shape[0]
    for i in range(n):
        spill.mark[i] = work_of(i, p.x_ref, p, m, nl)
    cut_at_marks(spill, n)


@ti.func
def find_spill_targets(nl: ti.template(), spill: ti.template(), n):
    """For each thread p, the distinct partners j ≥ hi_p of its owners (their reactions spill).

    ``spill.targets[p·N + k]``, k < ``spill.n_targets[p]``, in order of first appearance;
    ``spill.mark`` (N) is scratch. Only these slots of p's spill buffer are ever written,
    zeroed and read.
    """
    cap = nl.capacity
    for j in range(n):
        spill.mark[j] = -1
    for p in range(spill.parts):
        hi = spill.bounds[p + 1]
        cnt = 0
        for i in range(spill.bounds[p], hi):
            for k in range(nl.count[i]):
                j = nl.partner[i * cap + k]
                if j >= hi and spill.mark[j] != p:
                    spill.mark[j] = p
                    spill.targets[p * n + cnt] = j
                    cnt += 1
        spill.n_targets[p] = cnt


@ti.func
def cut_and_find_targets(p: ti.template(), m: ti.template(), nl: ti.template(), spill: ti.template()):
    """Thread 0, after each list build: new ranges, and their spill targets."""
    cut_ranges(p, m, nl, spill)
    find_spill_targets(nl, spill, p.radius.shape[0])


@ti.func
def rebuild_list_together(p: ti.template(), m: ti.template(), nl: ti.template(), grid: ti.template(),
                          spill: ti.template(), stats: ti.template(), step, t, plo, phi, arrived):
    """The list rebuild of the serial :func:`~taichi_gran.engine.funcs.rebuild_list` on all P threads
    (thread t, particle range plo..phi), then new owner ranges and spill targets, as thread 0 did alone.

    1. each thread wraps its particles into the box                                      | barrier
    2. thread 0 sorts them into the cells (a counting sort: serial, cheap)                | barrier
    3. each thread builds the new lists of its owners; the longest goes to ``sync``       | barrier
    4. thread 0 counts the build or records the overflow (and all stop); otherwise each thread carries
       its owners' histories over, commits their lists and models their work (``spill.mark``) | barrier
    5. thread 0 cuts the owner ranges at the marks and finds the spill targets           | barrier

    Every owner's list is made by the same operations as in the serial build (from the same
    sorted cells), so the list, the histories and the cut are the same bits. The work is
    modelled at x, not x_ref: a partner's x_ref may still be committed by another thread, and
    both are the same positions once it is. Returns (barriers passed, aborted, overflow).
    """
    lx, ly = box_lengths(m)
    parts = spill.parts
    aborted = 0
    overflow = 0
    for i in range(plo, phi):
        wrap_particle(i, p.x, p.image, lx, ly)
    arrived += parts
    aborted |= barrier(spill.sync, arrived, spill.spin_limit)
    if not aborted and t == 0:
        sort_into_cells(p, grid, lx, ly)
    arrived += parts
    aborted |= barrier(spill.sync, arrived, spill.spin_limit)
    if not aborted:
        longest = 0
        for i in range(plo, phi):
            longest = ti.max(longest, new_list_of(i, p, nl, grid, lx, ly, skin(m)))
        spill.sync[SYNC_FLAGS + 2 * parts + t] = longest
    arrived += parts
    aborted |= barrier(spill.sync, arrived, spill.spin_limit)
    if not aborted:
        needed = 0
        for q in range(parts):
            needed = ti.max(needed, spill.sync[SYNC_FLAGS + 2 * parts + q])
        overflow = ti.cast(needed > nl.capacity, ti.i32)  # every thread sees the same maximum: all stop together
        if t == 0:
            record_list_build(stats, 0, step, needed * overflow)
        if not overflow:
            for i in range(plo, phi):
                carry_history(i, nl)  # owner i's entries only: per owner, as well as all carries first
                commit_list(i, p, nl)
                spill.mark[i] = work_of(i, p.x, p, m, nl)
    if not overflow:
        arrived += parts
        aborted |= barrier(spill.sync, arrived, spill.spin_limit)
        if not aborted and t == 0:
            cut_at_marks(spill, p.radius.shape[0])
            find_spill_targets(nl, spill, p.radius.shape[0])
        arrived += parts
        aborted |= barrier(spill.sync, arrived, spill.spin_limit)
    return arrived, aborted, overflow


@ti.kernel
def advance_split(x: nd, image: nd, x_ref: nd, v: nd, w: nd, f: nd, tq: nd, radius: nd, mass: nd, plate_hist: nd,
                  half_dt_over_m: nd, half_dt_over_I: nd, drag: nd, driven: nd, plate_on: nd, params: nd,
                  dt64: ti.f64, F0: ti.f64, omega: ti.f64, Fc: ti.f64,
                  nb_count: nd, nb_partner: nd, nb_hist: nd, nb_meff: nd, new_count: nd, new_partner: nd,
                  new_hist: nd, capacity: ti.i32,
                  cell_start: nd, cell_cursor: nd, cell_items: nd, cell_of: nd, ncx: ti.i32, ncy: ti.i32,
                  candidates: nd, cand_geom: nd, x_at_gather: nd, touching: ti.template(), touching_del: ti.template(),
                  touching_hist: ti.template(),
                  spill_f: nd, spill_tq: nd, spill_targets: nd, n_spill_targets: nd, spill_mark: nd, bounds: nd,
                  sync: nd, parts: ti.i32, spin_limit: ti.i64,
                  tracer_ids: nd, tracer_buf: nd, stats: nd, step0: ti.i64, nsteps: ti.i32, terms: ti.template()):
    """Advance ``nsteps`` steps from ``step0`` on ``parts`` threads (see the module docstring).

    ``spill_f`` (2·parts·N) and ``spill_tq`` (parts·N) hold thread p's reactions on later
    threads' particles at offset p·N, for the particles listed in ``spill_targets`` (parts·N) /
    ``n_spill_targets`` (parts); ``spill_mark`` (N) is scratch (the work model, spill marks);
    ``stats`` holds each thread's stats block at p·N_SLOTS; ``sync`` must be zero on entry.
    Arguments otherwise as :func:`taichi_gran.engine.serial.advance`.
    """
    pv = ti.static(Particles(x=x, image=image, x_ref=x_ref, v=v, w=w, f=f, tq=tq, radius=radius, mass=mass,
                              plate_hist=plate_hist))
    m = ti.static(Model(half_dt_over_m=half_dt_over_m, half_dt_over_I=half_dt_over_I, drag=drag, driven=driven,
                         plate_on=plate_on, params=params, dt64=dt64, F0=F0, omega=omega, Fc=Fc))
    nl = ti.static(NeighbourList(count=nb_count, partner=nb_partner, hist=nb_hist, meff=nb_meff, new_count=new_count,
                                  new_partner=new_partner, new_hist=new_hist, capacity=capacity))
    grid = ti.static(Grid(start=cell_start, cursor=cell_cursor, items=cell_items, cell_of=cell_of, ncx=ncx, ncy=ncy))
    pairs = ti.static(PairScratch(candidates=candidates, cand_geom=cand_geom, x_at_gather=x_at_gather, touching=touching,
                                   touching_del=touching_del, touching_hist=touching_hist))
    tr = ti.static(Tracers(ids=tracer_ids, buf=tracer_buf))
    sp = ti.static(Spill(f=spill_f, tq=spill_tq, targets=spill_targets, n_targets=n_spill_targets, mark=spill_mark,
                         bounds=bounds, sync=sync, parts=parts, spin_limit=spin_limit))
    n = radius.shape[0]
    dt, rebuild_dr2, regather_dr2, vmax2 = step_limits(m)
    lim = ti.static(StepLimits(dt=dt, rebuild_dr2=rebuild_dr2, regather_dr2=regather_dr2, vmax2=vmax2))
    ti.loop_config(block_dim=BLOCK)
    for t in range(parts * BLOCK):
        if t % BLOCK == 0:
            p = t // BLOCK
            sb = p * N_SLOTS
            spill_base = p * n
            arrived = 0  # barriers passed by this thread (all threads pass the same ones)
            if p == 0:
                cut_and_find_targets(pv, m, nl, sp)
            arrived += parts
            aborted = barrier(sync, arrived, spin_limit)
            done = 0  # steps completed
            cand_end = gather(pv, m, nl, pairs, bounds[p], bounds[p + 1])
            arrived += parts  # the gathers read partners' positions: no thread may drift before all are done
            aborted = barrier(sync, arrived, spin_limit)
            # the particle phases (1 and 4) split the particles evenly, whatever the owner ranges of the
            # pair phase: their cost is the same for every particle, and no sum depends on who does them
            plo = p * n // parts
            phi = (p + 1) * n // parts
            # 1. kick and drift of the first step; the later ones share a pass with phase 4
            moved = kick_range(plo, phi, pv, m, pairs, lim, terms)
            for s in range(nsteps):
                if aborted:
                    break
                step = step0 + s + 1
                lo = bounds[p]
                hi = bounds[p + 1]
                sync[SYNC_FLAGS + p] = moved
                arrived += parts
                aborted = barrier(sync, arrived, spin_limit)
                if aborted:
                    break
                # a thread that failed in the previous step said so at its end: all stop after it
                failed = 0
                for q in range(parts):
                    failed |= sync[SYNC_FLAGS + parts + q]
                if failed:
                    break
                done = s
                # 2. neighbour list, by thread 0 while the others wait
                moved_any = 0  # bit 1: rebuild the list; bit 2: gather the candidates again
                for q in range(parts):
                    moved_any |= sync[SYNC_FLAGS + q]
                if moved_any & 1:
                    arrived, aborted, overflow = rebuild_list_together(pv, m, nl, grid, sp, stats, step, p, plo,
                                                                       phi, arrived)
                    if aborted or overflow:
                        break
                    lo = bounds[p]
                    hi = bounds[p + 1]
                if moved_any:  # every thread, at the same step: x_at_gather stays one consistent snapshot
                    cand_end = gather(pv, m, nl, pairs, lo, hi)
                # 3. pair forces of the own owners, reactions on later threads' particles into the
                # (cleared) spill slots
                for k in range(n_spill_targets[p]):
                    j = spill_targets[p * n + k]
                    spill_f[2 * (spill_base + j)] = 0.0
                    spill_f[2 * (spill_base + j) + 1] = 0.0
                    if ti.static(terms.friction):
                        spill_tq[spill_base + j] = 0.0
                pair_forces(pv, m, nl, pairs, stats, sb, cand_end, lo, hi, step, 1, terms, sp, spill_base)
                arrived += parts
                aborted = barrier(sync, arrived, spin_limit)
                if aborted:
                    break
                # 4. spilled reactions, external forces, second kick of the particles plo..phi−1
                for q in range(parts):  # in thread order: a fixed summation order
                    for k in range(n_spill_targets[q]):
                        j = spill_targets[q * n + k]
                        if plo <= j and j < phi:
                            f[2 * j] = f[2 * j] + spill_f[2 * (q * n + j)]
                            f[2 * j + 1] = f[2 * j + 1] + spill_f[2 * (q * n + j) + 1]
                            if ti.static(terms.friction):
                                tq[j] = tq[j] + spill_tq[q * n + j]
                fy = drive_force(m, ti.cast(step, ti.f64) * dt64)
                moved = advance_particles(plo, phi, pv, m, pairs, stats, sb, fy, lim, step,
                                          s + 1 < nsteps and not terms.tracers, terms)
                if ti.static(terms.tracers):  # each thread stores the tracers it kicks, then kicks
                    store_tracers(pv, m, tr, s, plo, phi)
                    if s + 1 < nsteps:
                        moved |= kick_range(plo, phi, pv, m, pairs, lim, terms)
                # no barrier here: the next step's kicks touch only own particles, and its first
                # barrier publishes this flag (written only here, read only after that barrier)
                sync[SYNC_FLAGS + parts + p] = ti.cast(stats[sb + ST_ERROR] != ERR_NONE, ti.i32)
                done = s + 1
            if p == 0:
                stats[ST_STEPS] = done


class SplitEngine(Engine):
    """The split structure (see the module docstring): one launch per chunk on P threads.

    A barrier that times out makes this engine hand over to a :class:`SerialEngine` on the same
    state for the rest of its life (with a warning): the chunk is rerun serially, never lost.
    """

    structure = "split"
    # a barrier that waits this many spins (seconds) gives up; the chunk then reruns serially.
    # Thread 0 sorts the particles into the cells while the others wait (a few spins per
    # µs), so large systems get proportionally longer.
    SPIN_LIMIT = 100_000_000

    def __init__(self, scene, state, tracer_ids, on_device: bool | None = None):
        super().__init__(scene, state, tracer_ids, on_device=False)  # CPU threads: no mirrors
        eng = scene["engine"]  # (the scene checked arch and threads)
        cpus = available_cpus()
        parts = eng["threads"] if eng["threads"] is not None else cpus
        if parts < 2:
            raise SceneError("engine.structure = 'split': this machine has one CPU thread; use 'serial'")
        if parts > cpus:
            warnings.warn(f"engine.structure 'split' with engine.threads = {parts} on {cpus} CPUs: "
                          "spinning threads then take turns on the cores and run slowly", RuntimeWarning,
                          stacklevel=4)
        n = state.n
        self.parts = int(parts)
        self.buffers.add(spill_f=np.zeros(2 * parts * n, state.dtype), spill_tq=np.zeros(parts * n, state.dtype),
                         spill_targets=np.zeros(parts * n, np.int32), n_spill_targets=np.zeros(parts, np.int32),
                         spill_mark=np.zeros(n, np.int32), bounds=np.zeros(parts + 1, np.int32),
                         sync=np.zeros(SYNC_FLAGS + 3 * parts, np.int32), thread_stats=fresh_stats(parts))
        self._serial: SerialEngine | None = None  # after a barrier timed out

    def _spin_limit(self) -> int:
        return self.SPIN_LIMIT and max(self.SPIN_LIMIT, 200 * self.state.n)

    def _setup_launch(self) -> None:
        SerialEngine._setup_launch(self)  # one evaluation: the serial kernel (the same bits)

    def setup(self) -> Status:
        return self._serial.setup() if self._serial is not None else super().setup()

    def advance(self, nsteps: int, tracer_buf: np.ndarray | None = None) -> Status:
        if self._serial is None:
            try:
                return super().advance(nsteps, tracer_buf)
            except LaunchAborted:  # a barrier timed out; the chunk's state is restored: rerun it serially
                warnings.warn("engine.structure 'split': the threads did not all start (or the machine is "
                              "oversubscribed); this simulation continues on the serial structure",
                              RuntimeWarning, stacklevel=3)
                self._serial = SerialEngine(self.scene, self.state, self.tracer_ids)
                self.structure = "serial"
        return self._serial.advance(nsteps, tracer_buf)

    def _launch(self, nsteps: int, tracer_buf: np.ndarray | None) -> Status:
        b = self.buffers
        terms, ids, buf = self.tracer_arrays(tracer_buf)
        b.owned["sync"][:] = 0
        reset_stats(b.owned["thread_stats"])
        b.launch(advance_split, stats=b.owned["thread_stats"], parts=self.parts, spin_limit=self._spin_limit(),
                 step0=self.state.step, nsteps=nsteps, terms=terms, tracer_ids=ids, tracer_buf=buf)
        if b.owned["sync"][SYNC_ABORT]:
            raise LaunchAborted("a spin barrier timed out")
        return Status.merge_threads(b.owned["thread_stats"], self.parts)
