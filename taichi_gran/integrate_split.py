"""The split step structure: one system on P CPU threads, many steps per launch.

The serial structure (:mod:`taichi_gran.integrate`) keeps one core busy. Here the
particles (spatially sorted) are cut into P contiguous ranges of about equal work, one
per thread, and every thread runs the whole chunk of steps over its own range inside a
single kernel launch. The threads meet at spin barriers (a shared counter; a few hundred
ns each, against a Taichi launch's tens of µs), two per step (three on a rebuild step):

1. kick and drift of the own particles; each flags whether one moved > skin/2    | barrier
2. if any flagged: thread 0 rebuilds the whole list and re-cuts the ranges      | barrier
3. pair forces of the own owners (half list, j > i). A reaction on a partner j
   of a later range goes to this thread's spill buffer g_p instead of f (the
   list of such j, a few per cent of the particles, is made at each rebuild)    | barrier
4. each thread adds the spill buffers of the earlier threads to its particles
   (in thread order), then drag, plate, drive, second kick, error checks, and in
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

import taichi as ti

from .integrate import (ERR_NONE, ERR_OVERFLOW, P_CSKIN, P_LX, P_LY, ST_ERROR, ST_STEPS, advance_particles,
                        drive_force, kick_range, pair_forces, rebuild_list, step_thresholds, store_tracers)
from .neighbours import gather_candidates, min_image

vec2 = ti.math.vec2
BLOCK = 1024
N_STATS = 8  # per-thread stats slots (the serial kernels' ST_* layout)
# sync[] slots: barrier counter, abort flag, then per thread a "moved > skin/2" flag, then per thread
# a "failed" flag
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
def cut_ranges(x_ref: ti.template(), radius: ti.template(), nb_count: ti.template(), nb_j: ti.template(),
               work: ti.template(), bounds: ti.template(), n: ti.i32, parts: ti.i32, cap: ti.i32, lx, ly):
    """Cut 0..n into ``parts`` contiguous ranges of about equal work.

    The work of particle i is modelled from the costs measured on this CPU, in units of
    one list entry of the gather pass (~5 ns): 4 per list entry, 15 per touching pair
    (the pair law) and 5 for the particle itself (kicks, drag, checks). "Touching" is
    judged at the positions of the last rebuild (``x_ref``), so the cut is a function of
    the state that does not change between rebuilds: a resumed run cuts where the
    original did, whatever the launch boundaries.
    """
    total = ti.i64(0)
    for i in range(n):
        xi = vec2(x_ref[2 * i], x_ref[2 * i + 1])
        touching = 0
        for k in range(nb_count[i]):
            j = nb_j[i * cap + k]
            d = min_image(xi - vec2(x_ref[2 * j], x_ref[2 * j + 1]), lx, ly)
            radsum = radius[i] + radius[j]
            touching += ti.cast(d.dot(d) < radsum * radsum, ti.i32)
        work[i] = 4 * nb_count[i] + 15 * touching + 5
        total += work[i]
    bounds[0] = 0
    p = 1
    acc = ti.i64(0)
    for i in range(n):
        while p < parts and acc * parts >= p * total:
            bounds[p] = i
            p += 1
        acc += work[i]
    while p < parts:
        bounds[p] = n
        p += 1
    bounds[parts] = n


@ti.func
def find_spill_targets(nb_count: ti.template(), nb_j: ti.template(), bounds: ti.template(), targets: ti.template(),
                       n_targets: ti.template(), mark: ti.template(), n: ti.i32, parts: ti.i32, cap: ti.i32):
    """For each thread p, the distinct partners j ≥ hi_p of its owners (their reactions spill).

    ``targets[p·n + k]``, k < ``n_targets[p]``, in order of first appearance; ``mark`` (n)
    is scratch. Only these slots of p's spill buffer are ever written, zeroed and read.
    """
    for j in range(n):
        mark[j] = -1
    for p in range(parts):
        hi = bounds[p + 1]
        cnt = 0
        for i in range(bounds[p], hi):
            for k in range(nb_count[i]):
                j = nb_j[i * cap + k]
                if j >= hi and mark[j] != p:
                    mark[j] = p
                    targets[p * n + cnt] = j
                    cnt += 1
        n_targets[p] = cnt


@ti.kernel
def advance_split(x: nd, image: nd, x_ref: nd, v: nd, w: nd, f: nd, tq: nd, radius: nd, mass: nd,
                  hdtm: nd, hdti: nd, drag: nd, driven: nd, plate_on: nd, plate_hist: nd,
                  nb_count: nd, nb_j: nd, nb_hist: nd, nb_meff: nd, new_count: nd, new_j: nd, new_hist: nd,
                  cell_start: nd, cell_cursor: nd, cell_items: nd, cell_of: nd, cand: nd, x_cand: nd, touching: nd,
                  touching_geom: nd,
                  spill: nd, spill_tq: nd, targets: nd, n_targets: nd, mark: nd, bounds: nd, sync: nd, pstats: nd,
                  tracer_ids: nd, tracer_buf: nd, params: nd, cap: ti.i32, parts: ti.i32, spin_limit: ti.i64,
                  step0: ti.i64, nsteps: ti.i32, dt64: ti.f64, F0: ti.f64, omega: ti.f64, Fc: ti.f64,
                  ncx: ti.i32, ncy: ti.i32, friction: ti.template(), use_drag: ti.template(),
                  use_drive: ti.template(), use_plate: ti.template(), use_tracers: ti.template(),
                  method: ti.template()):
    """Advance ``nsteps`` steps from ``step0`` on ``parts`` threads (see the module docstring).

    ``spill`` (2·parts·n) and ``spill_tq`` (parts·n) hold thread p's reactions on later
    threads' particles at offset p·n, for the particles listed in ``targets`` (parts·n) /
    ``n_targets`` (parts); ``mark`` (n) is scratch (the work model, spill marks); ``pstats``
    holds each thread's stats (ST_* slots at p·N_STATS); ``sync`` must be zero on entry.
    Arguments otherwise as :func:`taichi_gran.integrate.advance`.
    """
    n = radius.shape[0]
    dt, trig, ctrig, vmax2 = step_thresholds(params)
    ti.loop_config(block_dim=BLOCK)
    for t in range(parts * BLOCK):
        if t % BLOCK == 0:
            p = t // BLOCK
            sb = p * N_STATS
            gbase = p * n
            arrived = 0  # barriers passed by this thread (all threads pass the same ones)
            if p == 0:
                cut_ranges(x_ref, radius, nb_count, nb_j, mark, bounds, n, parts, cap, params[P_LX], params[P_LY])
                find_spill_targets(nb_count, nb_j, bounds, targets, n_targets, mark, n, parts, cap)
            arrived += parts
            aborted = barrier(sync, arrived, spin_limit)
            done = 0  # steps completed
            cand_end = gather_candidates(x, radius, nb_count, nb_j, cand, x_cand, bounds[p], bounds[p + 1], cap,
                                         params[P_LX], params[P_LY], params[P_CSKIN])
            arrived += parts  # the gathers read partners' positions: no thread may drift before all are done
            aborted = barrier(sync, arrived, spin_limit)
            # 1. kick and drift of the first step; the later ones share a pass with phase 4
            moved = kick_range(bounds[p], bounds[p + 1], x, x_ref, x_cand, v, w, f, tq, hdtm, hdti, dt, trig, ctrig,
                               friction, method)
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
                    if p == 0:
                        if not rebuild_list(x, image, x_ref, radius, mass, nb_count, nb_j, nb_hist, nb_meff, new_count,
                                            new_j, new_hist, cell_start, cell_cursor, cell_items, cell_of, params,
                                            pstats, 0, step, n, cap, ncx, ncy):
                            cut_ranges(x_ref, radius, nb_count, nb_j, mark, bounds, n, parts, cap, params[P_LX],
                                       params[P_LY])
                            find_spill_targets(nb_count, nb_j, bounds, targets, n_targets, mark, n, parts, cap)
                    arrived += parts
                    aborted = barrier(sync, arrived, spin_limit)
                    if aborted or pstats[ST_ERROR] == ERR_OVERFLOW:
                        break
                    lo = bounds[p]
                    hi = bounds[p + 1]
                if moved_any:  # every thread, at the same step: x_cand stays one consistent snapshot
                    cand_end = gather_candidates(x, radius, nb_count, nb_j, cand, x_cand, lo, hi, cap, params[P_LX],
                                                 params[P_LY], params[P_CSKIN])
                # 3. pair forces of the own owners, reactions on later threads' particles into the
                # (cleared) spill slots
                for k in range(n_targets[p]):
                    j = targets[p * n + k]
                    spill[2 * (gbase + j)] = 0.0
                    spill[2 * (gbase + j) + 1] = 0.0
                    if ti.static(friction):
                        spill_tq[gbase + j] = 0.0
                pair_forces(x, v, w, f, tq, radius, nb_count, nb_j, nb_hist, nb_meff, cand, cand_end, touching,
                            touching_geom, params, pstats, sb, lo, hi, cap, step, 1, friction, 1, spill, spill_tq,
                            gbase)
                arrived += parts
                aborted = barrier(sync, arrived, spin_limit)
                if aborted:
                    break
                # 4. spilled reactions, external forces, second kick
                for q in range(p):  # in thread order: a fixed summation order
                    for k in range(n_targets[q]):
                        j = targets[q * n + k]
                        if lo <= j and j < hi:
                            f[2 * j] = f[2 * j] + spill[2 * (q * n + j)]
                            f[2 * j + 1] = f[2 * j + 1] + spill[2 * (q * n + j) + 1]
                            if ti.static(friction):
                                tq[j] = tq[j] + spill_tq[q * n + j]
                fy = drive_force(ti.cast(step, ti.f64) * dt64, F0, omega, Fc)
                moved = advance_particles(lo, hi, x, x_ref, v, w, f, tq, mass, hdtm, hdti, drag, driven, plate_on,
                                          plate_hist, x_cand, params, pstats, sb, fy, dt, trig, ctrig, vmax2, step,
                                          s + 1 < nsteps and not use_tracers, friction, use_drag, use_drive,
                                          use_plate, method)
                if ti.static(use_tracers):  # each thread stores the tracers it owns, then kicks
                    store_tracers(x, image, v, tracer_ids, tracer_buf, params, s, lo, hi)
                    if s + 1 < nsteps:
                        moved |= kick_range(lo, hi, x, x_ref, x_cand, v, w, f, tq, hdtm, hdti, dt, trig, ctrig,
                                            friction, method)
                # no barrier here: the next step's kicks touch only own particles, and its first
                # barrier publishes this flag (written only here, read only after that barrier)
                sync[SYNC_FLAGS + parts + p] = ti.cast(pstats[sb + ST_ERROR] != ERR_NONE, ti.i32)
                done = s + 1
            if p == 0:
                pstats[ST_STEPS] = done
