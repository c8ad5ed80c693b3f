"""The parallel step structure (GPU, or many CPU threads at large N): one launch per step.

Same physics functions and the same step order as :mod:`taichi_gran.integrate`, but every
phase is a parallel loop over particles, and the neighbour list is a *full* list: particle
i gathers the force of each partner j itself (F_ij from its own copy of the pair history,
which stays the exact negative of j's copy because every operation of the pair law is
antisymmetric in floating point). No atomic float additions, so the result does not depend
on thread scheduling; each particle's list is sorted by partner index, so neither does the
order of the sums. It differs from the serial structure only in summation order (round-off).

The kernel of one step runs its top-level loops one after another (Taichi offloads each as
a parallel task with a barrier in between); the rebuild loops do nothing unless some
particle moved more than skin/2. An error (overflow, blow-up) makes every later loop and
step a no-op, so the caller finds the state of the failing step.
"""

import taichi as ti

from .contacts import pair_force
from .integrate import (ERR_NONE, ERR_NONFINITE, ERR_OVERFLOW, ERR_OVERLAP, ERR_SPEED, P_DT, P_GN, P_GT, P_KN,
                        P_KT, P_LX, P_LY, P_MAXOVL, P_MU, P_SKIN, P_VMAX, 
                        ST_ERR_PARTICLE, ST_ERR_STEP, ST_ERROR, ST_FLAG, ST_NEEDED, ST_REBUILDS, ST_STEPS,
                        drive_force, external_force_on, kick_drift, second_kick, store_tracers)
from .neighbours import min_image, wrap_particle

vec2 = ti.math.vec2
nd = ti.types.ndarray()


@ti.func
def _fail(stats: ti.template(), code, step, i):
    ti.atomic_max(stats[ST_ERROR], code)
    ti.atomic_min(stats[ST_ERR_STEP], step)
    ti.atomic_min(stats[ST_ERR_PARTICLE], i)


@ti.kernel
def step_parallel(x: nd, image: nd, x_ref: nd, v: nd, w: nd, f: nd, tq: nd, radius: nd, mass: nd,
                  hdtm: nd, hdti: nd, drag: nd, driven: nd, plate_on: nd, plate_hist: nd,
                  nb_count: nd, nb_j: nd, nb_hist: nd, new_count: nd, new_j: nd, new_hist: nd,
                  cell_start: nd, cell_cursor: nd, cell_items: nd, cell_of: nd,
                  params: nd, stats: nd, cap: ti.i32, step: ti.i64, setup: ti.template(), dt64: ti.f64,
                  F0: ti.f64, omega: ti.f64, Fc: ti.f64, ncx: ti.i32, ncy: ti.i32,
                  friction: ti.template(), use_drag: ti.template(), use_drive: ti.template(),
                  use_plate: ti.template(), method: ti.template()):
    """One step ending at ``step`` (or, with ``setup`` = 1, LAMMPS's setup force evaluation at ``step``)."""
    n = radius.shape[0]
    lx, ly, dt = params[P_LX], params[P_LY], params[P_DT]
    trig = 0.25 * params[P_SKIN] * params[P_SKIN]
    # 1. first kick and drift (not in setup); flag a rebuild
    for i in range(n):
        if stats[ST_ERROR] == ERR_NONE:
            if ti.static(setup):
                stats[ST_FLAG] = 1
            elif kick_drift(i, x, x_ref, v, w, f, tq, hdtm, hdti, dt, friction, method) > trig:
                stats[ST_FLAG] = 1  # every writer stores the same value
    # 2. rebuild: wrap, bin (counts), prefix sum, fill cells, full list sorted by partner
    ncell = ncx * ncy
    for c in range(ncell + 1):
        if stats[ST_FLAG] and stats[ST_ERROR] == ERR_NONE:
            cell_start[c] = 0
    for i in range(n):
        if stats[ST_FLAG] and stats[ST_ERROR] == ERR_NONE:
            wrap_particle(i, x, image, lx, ly)
            cx = ti.max(0, ti.min(ti.cast(x[2 * i] / lx * ncx, ti.i32), ncx - 1))
            cy = ti.max(0, ti.min(ti.cast(x[2 * i + 1] / ly * ncy, ti.i32), ncy - 1))
            cell_of[i] = cy * ncx + cx
            ti.atomic_add(cell_start[cy * ncx + cx + 1], 1)
    for _ in range(1):  # serial prefix sum (cells are few)
        if stats[ST_FLAG] and stats[ST_ERROR] == ERR_NONE:
            for c in range(ncell):
                cell_start[c + 1] += cell_start[c]
            for c in range(ncell):
                cell_cursor[c] = cell_start[c]
    for i in range(n):
        if stats[ST_FLAG] and stats[ST_ERROR] == ERR_NONE:
            cell_items[ti.atomic_add(cell_cursor[cell_of[i]], 1)] = i  # order in a cell is arbitrary...
    for i in range(n):
        if stats[ST_FLAG] and stats[ST_ERROR] == ERR_NONE:
            ci = cell_of[i]
            cx = ci % ncx
            cy = ci // ncx
            cnt = 0
            xi = vec2(x[2 * i], x[2 * i + 1])
            for oy in range(ti.min(3, ncy)):
                ny = oy if ncy < 3 else (cy + oy - 1 + ncy) % ncy
                for ox in range(ti.min(3, ncx)):
                    nx = ox if ncx < 3 else (cx + ox - 1 + ncx) % ncx
                    c = ny * ncx + nx
                    for p in range(cell_start[c], cell_start[c + 1]):
                        j = cell_items[p]
                        if j != i:
                            d = min_image(xi - vec2(x[2 * j], x[2 * j + 1]), lx, ly)
                            cut = radius[i] + radius[j] + params[P_SKIN]
                            if d.dot(d) <= cut * cut:
                                if cnt < cap:
                                    # ...so insert sorted by j: the list order is deterministic
                                    q = cnt
                                    while q > 0 and new_j[i * cap + q - 1] > j:
                                        new_j[i * cap + q] = new_j[i * cap + q - 1]
                                        q -= 1
                                    new_j[i * cap + q] = j
                                cnt += 1
            new_count[i] = cnt
            if cnt > cap:
                ti.atomic_max(stats[ST_NEEDED], cnt)
                _fail(stats, ERR_OVERFLOW, step, i)
    for i in range(n):
        if stats[ST_FLAG] and stats[ST_ERROR] == ERR_NONE:
            for k in range(new_count[i]):
                e = i * cap + k
                j = new_j[e]
                new_hist[2 * e] = 0.0
                new_hist[2 * e + 1] = 0.0
                for q in range(nb_count[i]):
                    if nb_j[i * cap + q] == j:
                        new_hist[2 * e] = nb_hist[2 * (i * cap + q)]
                        new_hist[2 * e + 1] = nb_hist[2 * (i * cap + q) + 1]
    for i in range(n):
        if stats[ST_FLAG] and stats[ST_ERROR] == ERR_NONE:
            nb_count[i] = new_count[i]
            for k in range(new_count[i]):
                e = i * cap + k
                nb_j[e] = new_j[e]
                nb_hist[2 * e] = new_hist[2 * e]
                nb_hist[2 * e + 1] = new_hist[2 * e + 1]
            x_ref[2 * i] = x[2 * i]
            x_ref[2 * i + 1] = x[2 * i + 1]
    for _ in range(1):
        if stats[ST_FLAG] and stats[ST_ERROR] == ERR_NONE:
            stats[ST_REBUILDS] += 1
        stats[ST_FLAG] = 0
    # 3. pair forces, gathered per particle (each pair evaluated from both sides)
    for i in range(n):
        if stats[ST_ERROR] == ERR_NONE:
            xi = vec2(x[2 * i], x[2 * i + 1])
            vi = vec2(v[2 * i], v[2 * i + 1])
            ri = radius[i]
            fi = vec2(0.0, 0.0)
            ti_acc = 0.0 * ri
            for k in range(nb_count[i]):
                e = i * cap + k
                j = nb_j[e]
                d = min_image(xi - vec2(x[2 * j], x[2 * j + 1]), lx, ly)
                radsum = ri + radius[j]
                rsq = d.dot(d)
                if rsq < radsum * radsum:
                    hist = vec2(nb_hist[2 * e], nb_hist[2 * e + 1])
                    meff = mass[i] * mass[j] / (mass[i] + mass[j])
                    F, tor3, hist = pair_force(d, rsq, vi, vec2(v[2 * j], v[2 * j + 1]), w[i], w[j], ri, radius[j],
                                               meff, hist, params[P_KN], params[P_KT], params[P_GN],
                                               params[P_GT], params[P_MU], dt, ti.static(1 - setup), friction)
                    fi += F
                    if ti.static(friction):
                        ti_acc -= ri * tor3
                        nb_hist[2 * e] = hist[0]
                        nb_hist[2 * e + 1] = hist[1]
                    lim = radsum - params[P_MAXOVL] * ti.min(ri, radius[j])
                    if rsq < lim * lim:
                        _fail(stats, ERR_OVERLAP, step, i)
                elif ti.static(friction):
                    nb_hist[2 * e] = 0.0
                    nb_hist[2 * e + 1] = 0.0
            f[2 * i] = fi[0]
            f[2 * i + 1] = fi[1]
            tq[i] = ti_acc
    # 4.–5. external forces and the second kick
    fy = drive_force(ti.cast(step, ti.f64) * dt64, F0, omega, Fc)
    vmax2 = params[P_VMAX] * params[P_VMAX]
    for i in range(n):
        # finish the failing step too (not after an overflow: its forces were never computed)
        if stats[ST_ERROR] == ERR_NONE or (stats[ST_ERR_STEP] == step and stats[ST_ERROR] != ERR_OVERFLOW):
            external_force_on(i, v, f, mass, drag, driven, plate_on, plate_hist, params, fy, ti.static(1 - setup),
                              use_drag, use_drive, use_plate)
            if ti.static(not setup):
                sp2 = second_kick(i, v, w, f, tq, hdtm, hdti, friction, method)
                if not (sp2 <= vmax2):
                    _fail(stats, ERR_SPEED if sp2 == sp2 else ERR_NONFINITE, step, i)
    for _ in range(1):
        done = stats[ST_ERROR] == ERR_NONE or (stats[ST_ERR_STEP] == step and stats[ST_ERROR] != ERR_OVERFLOW)
        if done and ti.static(not setup):
            stats[ST_STEPS] += 1


@ti.kernel
def record_tracers(x: nd, image: nd, v: nd, tracer_ids: nd, tracer_buf: nd, params: nd, s: ti.i32):
    """Store the tracers of step ``s`` of the chunk (one small launch per step)."""
    store_tracers(x, image, v, tracer_ids, tracer_buf, params, s, 0, x.shape[0] // 2)
