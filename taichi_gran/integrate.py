"""Time integration: many steps per kernel launch, in LAMMPS ``fix nve/sphere`` order.

One step of velocity-Verlet (``Verlet::run`` with ``nve/sphere``, ``viscous``,
``addforce``, ``enforce2d``; see ``docs/force-law.md``):

1. v += ½Δt f/m;  x += Δt v;  ω += ½Δt τ/I   (I = 0.4 m R²)
2. if some particle moved more than skin/2 since the last build: wrap, bin, rebuild list
3. pair forces at (x_{n+1}, v_{n+½}, ω_{n+½}), history incremented
4. drag f −= γ_v v_{n+½};  plate friction;  drive f_y += F0 sin(ω t_{n+1}) on driven species
5. v += ½Δt f/m;  ω += ½Δt τ/I

The CPU structure runs the whole step serially in one thread, many steps per launch,
over a half list with Newton's third law: Taichi's launch and thread hand-off costs (tens
of µs, ``docs/taichi-cpu-notes.md``) would otherwise exceed the step's real work,
and a serial sum is deterministic. Terms a scene does not use are compiled out with
``ti.static`` flags (friction, drag, drive, plate, tracers).

All arrays are NumPy arrays passed as Taichi ndarrays (no copies on the CPU), owned by
:class:`taichi_gran.state.State`.
"""

import taichi as ti

from .contacts import pair_force, plate_force
from .neighbours import build_half_list, gather_candidates, min_image

vec2 = ti.math.vec2

# stats[] slots, written by the kernels
ST_STEPS, ST_REBUILDS, ST_ERROR, ST_ERR_STEP, ST_ERR_PARTICLE, ST_NEEDED, ST_FLAG = range(7)
ERR_NONE, ERR_OVERFLOW, ERR_NONFINITE, ERR_OVERLAP, ERR_SPEED = range(5)
# integrators (compile-time)
VELOCITY_VERLET, SEMI_IMPLICIT_EULER, EXPLICIT_EULER = range(3)
INTEGRATORS = {"velocity_verlet": VELOCITY_VERLET, "euler": SEMI_IMPLICIT_EULER, "explicit_euler": EXPLICIT_EULER}

# params[] slots (floats, in the state's precision)
(P_LX, P_LY, P_DT, P_SKIN, P_KN, P_KT, P_GN, P_GT, P_MU,
 P_PKT, P_PGT, P_PMU, P_PG, P_MAXOVL, P_VMAX, P_CSKIN) = range(16)
N_PARAMS = 16

nd = ti.types.ndarray()


@ti.func
def pair_forces(x: ti.template(), v: ti.template(), w: ti.template(), f: ti.template(), tq: ti.template(),
                radius: ti.template(), nb_count: ti.template(), nb_j: ti.template(), nb_hist: ti.template(),
                nb_meff: ti.template(), cand: ti.template(), cand_end: ti.i32, touching: ti.template(),
                touching_geom: ti.template(), params: ti.template(),
                stats: ti.template(), sb: ti.i32, lo: ti.i32, hi: ti.i32, cap: ti.i32, step: ti.i64,
                update_history: ti.template(), friction: ti.template(), spill: ti.template(), g: ti.template(),
                g_tq: ti.template(), gbase):
    """Add the pair forces and torques of the owners lo ≤ i < hi (half list, Newton's third law).

    Two passes, because about half of the list entries touch and a branch on that
    mispredicts every other entry (measured: the passes take ~27 % less time):

    1. over the candidate entries ``cand[lo·cap .. cand_end)`` (the list entries that can
       touch, :func:`taichi_gran.neighbours.gather_candidates`): the minimum-image distance;
       each is written to the end of a compact list of touching pairs (``touching``: owner i
       and entry e; ``touching_geom``: del), whose end only advances when the pair touches,
       so there is no branch. The history of a pair that does not touch is zeroed (LAMMPS).
    2. over the touching pairs: the pair law, +F on i and −F on j.

    Every f[i] sees the same operations in the same order as in one nested loop over the
    list (serial: deterministic); entries that are not candidates do not touch and add
    nothing. The entries of owners lo..hi−1 lie at lo·cap .. hi·cap, so their contact
    list fits there. With ``spill`` (static; the split structure,
    :mod:`taichi_gran.integrate_split`) the reactions on partners j ≥ hi, which another
    thread owns, go to this thread's own buffers ``g``/``g_tq`` at offset ``gbase``.
    Errors are recorded in ``stats`` at the slots ``sb`` + ST_*.
    """
    lx, ly, dt = params[P_LX], params[P_LY], params[P_DT]
    kn, kt, gn, gt, mu = params[P_KN], params[P_KT], params[P_GN], params[P_GT], params[P_MU]
    max_ovl = params[P_MAXOVL]
    start = lo * cap
    end = start
    for a in range(start, cand_end):
        i = cand[2 * a]
        e = cand[2 * a + 1]
        j = nb_j[e]
        d = min_image(vec2(x[2 * i], x[2 * i + 1]) - vec2(x[2 * j], x[2 * j + 1]), lx, ly)
        radsum = radius[i] + radius[j]
        rsq = d.dot(d)
        touch = rsq < radsum * radsum
        touching[2 * end] = i
        touching[2 * end + 1] = e
        touching_geom[2 * end] = d[0]
        touching_geom[2 * end + 1] = d[1]
        if ti.static(friction):
            nb_hist[2 * e] = ti.select(touch, nb_hist[2 * e], 0.0)
            nb_hist[2 * e + 1] = ti.select(touch, nb_hist[2 * e + 1], 0.0)
        end += ti.cast(touch, ti.i32)
    for c in range(start, end):
        i = touching[2 * c]
        e = touching[2 * c + 1]
        j = nb_j[e]
        d = vec2(touching_geom[2 * c], touching_geom[2 * c + 1])
        rsq = d.dot(d)  # the same operations as in pass 1: the same bits
        ri = radius[i]
        rj = radius[j]
        hist = vec2(nb_hist[2 * e], nb_hist[2 * e + 1])
        F, tor3, hist = pair_force(d, rsq, vec2(v[2 * i], v[2 * i + 1]), vec2(v[2 * j], v[2 * j + 1]), w[i], w[j],
                                   ri, rj, nb_meff[e], hist, kn, kt, gn, gt, mu, dt, update_history, friction)
        f[2 * i] = f[2 * i] + F[0]
        f[2 * i + 1] = f[2 * i + 1] + F[1]
        if ti.static(friction):
            tq[i] = tq[i] - ri * tor3
            nb_hist[2 * e] = hist[0]
            nb_hist[2 * e + 1] = hist[1]
        if ti.static(spill) and j >= hi:
            g[2 * (gbase + j)] = g[2 * (gbase + j)] - F[0]
            g[2 * (gbase + j) + 1] = g[2 * (gbase + j) + 1] - F[1]
            if ti.static(friction):
                g_tq[gbase + j] = g_tq[gbase + j] - rj * tor3
        else:
            f[2 * j] = f[2 * j] - F[0]
            f[2 * j + 1] = f[2 * j + 1] - F[1]
            if ti.static(friction):
                tq[j] = tq[j] - rj * tor3
        # overlap δ > max_ovl·min(R): r < radsum − max_ovl·min(R), tested without a sqrt
        lim = ri + rj - max_ovl * ti.min(ri, rj)
        if rsq < lim * lim:
            if stats[sb + ST_ERROR] == ERR_NONE:
                stats[sb + ST_ERROR] = ERR_OVERLAP
                stats[sb + ST_ERR_STEP] = step
                stats[sb + ST_ERR_PARTICLE] = i


@ti.func
def external_force_on(i, v: ti.template(), f: ti.template(), mass: ti.template(), drag: ti.template(),
                      driven: ti.template(), plate_on: ti.template(), plate_hist: ti.template(),
                      params: ti.template(), fy, update_history: ti.template(), use_drag: ti.template(),
                      use_drive: ti.template(), use_plate: ti.template()):
    """Add drag −γ_v v, plate friction and the drive ``fy`` to particle i, in LAMMPS's fix order."""
    if ti.static(use_drag):
        f[2 * i] = f[2 * i] - (drag[i] * v[2 * i])
        f[2 * i + 1] = f[2 * i + 1] - (drag[i] * v[2 * i + 1])
    if ti.static(use_plate):
        if plate_on[i]:
            fs, h = plate_force(vec2(v[2 * i], v[2 * i + 1]), mass[i], vec2(plate_hist[2 * i], plate_hist[2 * i + 1]),
                                params[P_PKT], params[P_PGT], params[P_PMU], params[P_PG], params[P_DT],
                                update_history)
            f[2 * i] = f[2 * i] + fs[0]
            f[2 * i + 1] = f[2 * i + 1] + fs[1]
            plate_hist[2 * i] = h[0]
            plate_hist[2 * i + 1] = h[1]
    if ti.static(use_drive):
        if driven[i]:
            f[2 * i + 1] = f[2 * i + 1] + fy


@ti.func
def kick_drift(i, x: ti.template(), x_ref: ti.template(), v: ti.template(), w: ti.template(), f: ti.template(),
               tq: ti.template(), hdtm: ti.template(), hdti: ti.template(), dt, friction: ti.template(),
               method: ti.template()):
    """First kick and drift of particle i; clears its force and torque for the next evaluation.

    ``method``: VELOCITY_VERLET (half kick, drift), SEMI_IMPLICIT_EULER (full kick, drift with the
    new velocity) or EXPLICIT_EULER (drift with the old velocity, full kick). Returns the squared
    displacement since the last list build.
    """
    kick = 1.0 if ti.static(method == VELOCITY_VERLET) else 2.0
    if ti.static(method == EXPLICIT_EULER):
        x[2 * i] = x[2 * i] + (dt * v[2 * i])
        x[2 * i + 1] = x[2 * i + 1] + (dt * v[2 * i + 1])
    v[2 * i] = v[2 * i] + (kick * hdtm[i] * f[2 * i])
    v[2 * i + 1] = v[2 * i + 1] + (kick * hdtm[i] * f[2 * i + 1])
    if ti.static(method != EXPLICIT_EULER):
        x[2 * i] = x[2 * i] + (dt * v[2 * i])
        x[2 * i + 1] = x[2 * i + 1] + (dt * v[2 * i + 1])
    if ti.static(friction):
        w[i] = w[i] + (kick * hdti[i] * tq[i])
        tq[i] = 0.0
    f[2 * i] = 0.0
    f[2 * i + 1] = 0.0
    dx = x[2 * i] - x_ref[2 * i]
    dy = x[2 * i + 1] - x_ref[2 * i + 1]
    return dx * dx + dy * dy


@ti.func
def second_kick(i, v: ti.template(), w: ti.template(), f: ti.template(), tq: ti.template(), hdtm: ti.template(),
                hdti: ti.template(), friction: ti.template(), method: ti.template()):
    """Second half kick of particle i (velocity-Verlet only). Returns its squared speed."""
    if ti.static(method == VELOCITY_VERLET):
        v[2 * i] = v[2 * i] + (hdtm[i] * f[2 * i])
        v[2 * i + 1] = v[2 * i + 1] + (hdtm[i] * f[2 * i + 1])
        if ti.static(friction):
            w[i] = w[i] + (hdti[i] * tq[i])
    return v[2 * i] * v[2 * i] + v[2 * i + 1] * v[2 * i + 1]


@ti.func
def store_tracers(x: ti.template(), image: ti.template(), v: ti.template(), tracer_ids: ti.template(),
                  tracer_buf: ti.template(), params: ti.template(), s, lo, hi):
    """Store unwrapped x, y, v_x, v_y of the tracer particles lo ≤ i < hi as sample ``s`` of the chunk."""
    nt = tracer_ids.shape[0]
    for q in range(nt):
        i = tracer_ids[q]
        if lo <= i and i < hi:
            b = 4 * (s * nt + q)
            tracer_buf[b] = x[2 * i] + image[2 * i] * params[P_LX]
            tracer_buf[b + 1] = x[2 * i + 1] + image[2 * i + 1] * params[P_LY]
            tracer_buf[b + 2] = v[2 * i]
            tracer_buf[b + 3] = v[2 * i + 1]


@ti.func
def drive_force(t: ti.f64, F0: ti.f64, omega: ti.f64, Fc: ti.f64) -> ti.f64:
    """F0 sin(ωt) + F_c, in float64 whatever the precision: ω t grows to ~1e6 over a long run."""
    return F0 * ti.sin(omega * t) + Fc


@ti.func
def advance_particles(lo, hi, x: ti.template(), x_ref: ti.template(), v: ti.template(), w: ti.template(),
                      f: ti.template(), tq: ti.template(), mass: ti.template(), hdtm: ti.template(),
                      hdti: ti.template(), drag: ti.template(), driven: ti.template(), plate_on: ti.template(),
                      plate_hist: ti.template(), x_cand: ti.template(), params: ti.template(),
                      stats: ti.template(), sb, fy, dt, trig, ctrig, vmax2, step, next_kick,
                      friction: ti.template(), use_drag: ti.template(), use_drive: ti.template(),
                      use_plate: ti.template(), method: ti.template()) -> ti.i32:
    """Particles lo ≤ i < hi after the pair forces: drag, plate, drive, second half kick and the
    blow-up checks (recorded in ``stats`` at ``sb`` + ST_*); with ``next_kick`` also the next
    step's first kick and drift in the same pass (one sweep over the particle arrays instead of
    two; each particle sees the same operations in the same order). Returns flags: a particle
    then moved more than skin/2 since the last build (bit 1) or more than the candidate skin / 2
    since the candidates were gathered (bit 2), as :func:`moved_flags`.
    """
    moved = 0
    for i in range(lo, hi):
        external_force_on(i, v, f, mass, drag, driven, plate_on, plate_hist, params, fy, 1,
                          use_drag, use_drive, use_plate)
        sp2 = second_kick(i, v, w, f, tq, hdtm, hdti, friction, method)
        if not (sp2 <= vmax2):  # also true for NaN
            if stats[sb + ST_ERROR] == ERR_NONE:
                stats[sb + ST_ERROR] = ERR_SPEED if sp2 == sp2 else ERR_NONFINITE
                stats[sb + ST_ERR_STEP] = step
                stats[sb + ST_ERR_PARTICLE] = i
        if next_kick:
            kick_drift(i, x, x_ref, v, w, f, tq, hdtm, hdti, dt, friction, method)
            moved |= moved_flags(i, x, x_ref, x_cand, trig, ctrig)
    return moved


@ti.func
def moved_flags(i, x: ti.template(), x_ref: ti.template(), x_cand: ti.template(), trig, ctrig) -> ti.i32:
    """Bit 1: particle i moved more than skin/2 since the list build (rebuild the list); bit 2: more
    than the candidate skin / 2 since the candidates were gathered (gather them again)."""
    dx = x[2 * i] - x_ref[2 * i]
    dy = x[2 * i + 1] - x_ref[2 * i + 1]
    cx = x[2 * i] - x_cand[2 * i]
    cy = x[2 * i + 1] - x_cand[2 * i + 1]
    return ti.cast(dx * dx + dy * dy > trig, ti.i32) | (ti.cast(cx * cx + cy * cy > ctrig, ti.i32) << 1)


@ti.func
def step_thresholds(params: ti.template()):
    """(Δt, (skin/2)², (candidate skin/2)², v_max²): the per-step limits, from ``params``."""
    return (params[P_DT], 0.25 * params[P_SKIN] * params[P_SKIN], 0.25 * params[P_CSKIN] * params[P_CSKIN],
            params[P_VMAX] * params[P_VMAX])


@ti.func
def kick_range(lo, hi, x: ti.template(), x_ref: ti.template(), x_cand: ti.template(), v: ti.template(),
               w: ti.template(), f: ti.template(), tq: ti.template(), hdtm: ti.template(), hdti: ti.template(), dt,
               trig, ctrig, friction: ti.template(), method: ti.template()) -> ti.i32:
    """First kick and drift of particles lo ≤ i < hi; returns their :func:`moved_flags`, or-ed."""
    moved = 0
    for i in range(lo, hi):
        kick_drift(i, x, x_ref, v, w, f, tq, hdtm, hdti, dt, friction, method)
        moved |= moved_flags(i, x, x_ref, x_cand, trig, ctrig)
    return moved


@ti.func
def rebuild_list(x: ti.template(), image: ti.template(), x_ref: ti.template(), radius: ti.template(),
                 mass: ti.template(), nb_count: ti.template(), nb_j: ti.template(), nb_hist: ti.template(),
                 nb_meff: ti.template(), new_count: ti.template(), new_j: ti.template(), new_hist: ti.template(),
                 cell_start: ti.template(), cell_cursor: ti.template(), cell_items: ti.template(),
                 cell_of: ti.template(), params: ti.template(), stats: ti.template(), sb, step, n, cap, ncx,
                 ncy) -> ti.i32:
    """Rebuild the list (:func:`taichi_gran.neighbours.build_half_list`) and count it in ``stats``
    (slots ``sb`` + ST_*); on overflow record the capacity needed and return 1."""
    needed = build_half_list(x, image, x_ref, radius, mass, nb_count, nb_j, nb_hist, nb_meff, new_count, new_j,
                             new_hist, cell_start, cell_cursor, cell_items, cell_of, n, cap, params[P_LX],
                             params[P_LY], params[P_SKIN], ncx, ncy)
    overflow = 0
    if needed > 0:
        stats[sb + ST_ERROR] = ERR_OVERFLOW
        stats[sb + ST_NEEDED] = needed
        stats[sb + ST_ERR_STEP] = step
        overflow = 1
    else:
        stats[sb + ST_REBUILDS] = stats[sb + ST_REBUILDS] + 1
    return overflow


@ti.kernel
def setup_forces(x: nd, image: nd, x_ref: nd, v: nd, w: nd, f: nd, tq: nd, radius: nd, mass: nd,
                 drag: nd, driven: nd, plate_on: nd, plate_hist: nd,
                 nb_count: nd, nb_j: nd, nb_hist: nd, nb_meff: nd, new_count: nd, new_j: nd, new_hist: nd,
                 cell_start: nd, cell_cursor: nd, cell_items: nd, cell_of: nd, cand: nd, x_cand: nd, touching: nd,
                 touching_geom: nd, params: nd, stats: nd, cap: ti.i32, step0: ti.i64, dt64: ti.f64, F0: ti.f64,
                 omega: ti.f64, Fc: ti.f64, ncx: ti.i32, ncy: ti.i32, friction: ti.template(), use_drag: ti.template(),
                 use_drive: ti.template(), use_plate: ti.template()):
    """LAMMPS ``Verlet::setup``: build the list and compute forces at (x_n, v_n), no history increment."""
    n = radius.shape[0]
    ti.loop_config(serialize=True)
    for _ in range(1):
        if not rebuild_list(x, image, x_ref, radius, mass, nb_count, nb_j, nb_hist, nb_meff, new_count, new_j,
                            new_hist, cell_start, cell_cursor, cell_items, cell_of, params, stats, 0, step0, n, cap,
                            ncx, ncy):
            for i in range(n):
                f[2 * i] = 0.0
                f[2 * i + 1] = 0.0
                tq[i] = 0.0
            cand_end = gather_candidates(x, radius, nb_count, nb_j, cand, x_cand, 0, n, cap, params[P_LX],
                                         params[P_LY], params[P_CSKIN])
            pair_forces(x, v, w, f, tq, radius, nb_count, nb_j, nb_hist, nb_meff, cand, cand_end, touching,
                        touching_geom, params, stats, 0, 0, n, cap, step0, 0, friction, 0, f, tq, 0)
            fy = drive_force(ti.cast(step0, ti.f64) * dt64, F0, omega, Fc)
            for i in range(n):
                external_force_on(i, v, f, mass, drag, driven, plate_on, plate_hist, params, fy, 0,
                                  use_drag, use_drive, use_plate)


@ti.kernel
def advance(x: nd, image: nd, x_ref: nd, v: nd, w: nd, f: nd, tq: nd, radius: nd, mass: nd,
            hdtm: nd, hdti: nd, drag: nd, driven: nd, plate_on: nd, plate_hist: nd,
            nb_count: nd, nb_j: nd, nb_hist: nd, nb_meff: nd, new_count: nd, new_j: nd, new_hist: nd,
            cell_start: nd, cell_cursor: nd, cell_items: nd, cell_of: nd, cand: nd, x_cand: nd, touching: nd,
            touching_geom: nd, tracer_ids: nd, tracer_buf: nd, params: nd, stats: nd, cap: ti.i32,
            step0: ti.i64, nsteps: ti.i32, dt64: ti.f64, F0: ti.f64, omega: ti.f64, Fc: ti.f64,
            ncx: ti.i32, ncy: ti.i32, friction: ti.template(), use_drag: ti.template(), use_drive: ti.template(),
            use_plate: ti.template(), use_tracers: ti.template(), method: ti.template()):
    """Advance ``nsteps`` steps from step ``step0`` (serial; stops early on an error in ``stats``).

    All per-particle arrays are flat (component a of particle i at 2i + a): flat indexing
    measured ~2.5× faster than 2D ndarrays in Taichi 1.7 on this CPU. ``hdtm`` = ½Δt/m and
    ``hdti`` = (½Δt/0.4)/(R² m) are precomputed exactly as LAMMPS forms ``dtfm`` and
    ``dtirotate``. ``method`` selects the integrator (see :func:`kick_drift`).
    """
    n = radius.shape[0]
    dt, trig, ctrig, vmax2 = step_thresholds(params)
    ti.loop_config(serialize=True)
    for _ in range(1):
        cand_end = gather_candidates(x, radius, nb_count, nb_j, cand, x_cand, 0, n, cap, params[P_LX], params[P_LY],
                                     params[P_CSKIN])
        # 1. first half kick and drift of the first step; track the largest displacements since the
        # build and since the candidates were gathered. The later first kicks share a pass with the
        # previous step's second kick (below).
        moved = kick_range(0, n, x, x_ref, x_cand, v, w, f, tq, hdtm, hdti, dt, trig, ctrig, friction, method)
        for s in range(nsteps):
            step = step0 + s + 1
            # 2. neighbour list
            if moved & 1:
                if rebuild_list(x, image, x_ref, radius, mass, nb_count, nb_j, nb_hist, nb_meff, new_count, new_j,
                                new_hist, cell_start, cell_cursor, cell_items, cell_of, params, stats, 0, step, n,
                                cap, ncx, ncy):
                    break
            if moved:  # a new list, or a particle moved more than half the candidate skin
                cand_end = gather_candidates(x, radius, nb_count, nb_j, cand, x_cand, 0, n, cap, params[P_LX],
                                             params[P_LY], params[P_CSKIN])
            # 3. pair forces at (x_{n+1}, v_{n+1/2}, ω_{n+1/2})
            pair_forces(x, v, w, f, tq, radius, nb_count, nb_j, nb_hist, nb_meff, cand, cand_end, touching,
                        touching_geom, params, stats, 0, 0, n, cap, step, 1, friction, 0, f, tq, 0)
            # 4.–5. external forces and the second half kick; catch a blow-up where it shows
            fy = drive_force(ti.cast(step, ti.f64) * dt64, F0, omega, Fc)
            moved = advance_particles(0, n, x, x_ref, v, w, f, tq, mass, hdtm, hdti, drag, driven, plate_on,
                                      plate_hist, x_cand, params, stats, 0, fy, dt, trig, ctrig, vmax2, step,
                                      s + 1 < nsteps and not use_tracers, friction, use_drag, use_drive,
                                      use_plate, method)
            if ti.static(use_tracers):  # they sample the state between the second and the next first kick
                store_tracers(x, image, v, tracer_ids, tracer_buf, params, s, 0, n)
                if s + 1 < nsteps:
                    moved |= kick_range(0, n, x, x_ref, x_cand, v, w, f, tq, hdtm, hdti, dt, trig, ctrig, friction,
                                        method)
            stats[ST_STEPS] = s + 1
            if stats[ST_ERROR] != ERR_NONE:
                break
