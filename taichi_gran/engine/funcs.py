"""The physics of one step as ``ti.func``s on views, shared by the serial and split structures.

Each function takes the argument groups of :mod:`taichi_gran.engine.views` as
``ti.template()`` parameters (``p`` particles, ``m`` model, ``nl`` neighbour list, ``grid``,
``pairs`` pair scratch, ``tr`` tracers, ``lim`` step limits, ``terms`` the compile-time
switches) and works on a particle range lo ≤ i < hi, so the split structure runs the same
code per thread. Errors go to the stats block at offset ``sb`` (:mod:`.status`). The step
order is LAMMPS's ``Verlet`` with ``fix nve/sphere`` (``docs/force-law.md``).
"""
from typing import Any, NamedTuple

import taichi as ti

from .contacts import LANES, ContactLaw, lanes_of, pair_force, pair_law, plate_force
from .model import box_lengths, candidate_skin, contact_law, max_overlap, plate_law, skin
from .neighbours import build_half_list, gather_candidates, min_image
from .status import (ERR_NONE, ERR_NONFINITE, ERR_OVERFLOW, ERR_OVERLAP, ERR_SPEED, ST_ERR_PARTICLE, ST_ERR_STEP,
                     ST_ERROR, ST_NEEDED, ST_REBUILDS)
from .views import EXPLICIT_EULER, VELOCITY_VERLET, present

vec2 = ti.math.vec2


class TouchingPair(NamedTuple):
    """One touching pair of :func:`pair_forces`' second pass, between its force law and its sums."""

    i: Any  #: owner
    e: Any  #: list entry
    j: Any  #: partner
    ri: Any  #: R_i
    rj: Any  #: R_j
    rsq: Any  #: r² = del·del
    F: Any  #: force on i (−F on j)
    tor3: Any  #: τ_z per unit radius
    hist: Any  #: the updated history ξ


@ti.func
def record_error(stats: ti.template(), sb, code, step, i):
    """Record error ``code`` of particle i at ``step`` in the stats block at ``sb``, unless one is there
    (the first error wins: it is the cause, later ones its consequences)."""
    if stats[sb + ST_ERROR] == ERR_NONE:
        stats[sb + ST_ERROR] = code
        stats[sb + ST_ERR_STEP] = step
        stats[sb + ST_ERR_PARTICLE] = i


@ti.func
def react(j, F, torque, f: ti.template(), tq: ti.template(), base, terms: ti.template()):
    """Newton's third law: −F and the torque −R_j·tor3 on partner j, at slot ``base + j`` of f and tq."""
    f[2 * (base + j)] = f[2 * (base + j)] - F[0]
    f[2 * (base + j) + 1] = f[2 * (base + j) + 1] - F[1]
    if ti.static(terms.friction):
        tq[base + j] = tq[base + j] - torque


@ti.func
def pair_forces(p: ti.template(), m: ti.template(), nl: ti.template(), pairs: ti.template(), stats: ti.template(),
                sb, cand_end, lo, hi, step, update_history: ti.template(), terms: ti.template(),
                spill: ti.template(), spill_base):
    """Add the pair forces and torques of the owners lo ≤ i < hi (half list, Newton's third law).

    Two passes, because about half of the list entries touch and a branch on that
    mispredicts every other entry (measured: the passes take ~27 % less time):

    1. over the candidate entries ``pairs.candidates[lo·capacity .. cand_end)`` (the list
       entries that can touch, :func:`~taichi_gran.engine.neighbours.gather_candidates`): the
       minimum-image distance, as x_i − x_j minus the image shift the gather stored (no rounding
       per step), and r² against the stored (R_i + R_j)²; each is written to the end of a compact
       list of touching pairs
       (``pairs.touching``: owner i, entry e and partner j; ``pairs.touching_del``: del;
       ``pairs.touching_hist``: the history ξ), whose end only advances when the pair touches, so
       there is no branch. The table's ξ of every candidate is zeroed, so a pair that does not
       touch keeps 0 (LAMMPS).
    2. over the touching pairs: the pair law, +F on i and −F on j, and the
       updated ξ back into the table. The law runs on LANES pairs at a time in vector lanes
       (:func:`contact_forces`, the same bits as one at a time), the remainder one by one.

    Every f[i] sees the same operations in the same order as in one nested loop over the
    list (serial: deterministic); entries that are not candidates do not touch and add
    nothing. The entries of owners lo..hi−1 lie at lo·capacity .. hi·capacity, so their
    contact list fits there. With a ``spill`` view (static; the split structure,
    :mod:`taichi_gran.engine.split`) the reactions on partners j ≥ hi, which another thread
    owns, go to this thread's spill buffers at offset ``spill_base``; ``spill`` None: serial.
    """
    kn, kt, gn, gt, mu, dt = contact_law(m)
    law = ti.static(ContactLaw(kn=kn, kt=kt, gamma_n=gn, gamma_t=gt, mu=mu, dt=dt))
    max_ovl = max_overlap(m)
    cap = nl.capacity
    start = lo * cap
    end = start
    for a in range(start, cand_end):
        # every load first, then every store (after a store, each array's address is loaded again)
        i = pairs.candidates[3 * a]
        e = pairs.candidates[3 * a + 1]
        j = pairs.candidates[3 * a + 2]
        d = (vec2(p.x[2 * i], p.x[2 * i + 1]) - vec2(p.x[2 * j], p.x[2 * j + 1])) - \
            vec2(pairs.cand_geom[3 * a], pairs.cand_geom[3 * a + 1])
        cut2 = pairs.cand_geom[3 * a + 2]
        hist = vec2(0.0, 0.0)
        if ti.static(terms.friction):
            hist = vec2(nl.hist[2 * e], nl.hist[2 * e + 1])
        rsq = d.dot(d)
        touch = rsq < cut2
        pairs.touching[3 * end] = i
        pairs.touching[3 * end + 1] = e
        pairs.touching[3 * end + 2] = j
        pairs.touching_del[2 * end] = d[0]
        pairs.touching_del[2 * end + 1] = d[1]
        if ti.static(terms.friction):
            # the history moves to the compact list and is zeroed in the table: a pair that does not touch
            # keeps 0 (LAMMPS), one that does gets its updated history back in pass 2. Stores only: a
            # select(touch, ξ, 0) stored in place is compiled into a branch on touch, mispredicted about
            # every other entry
            pairs.touching_hist[2 * end] = hist[0]
            pairs.touching_hist[2 * end + 1] = hist[1]
            nl.hist[2 * e] = 0.0
            nl.hist[2 * e + 1] = 0.0
        end += ti.cast(touch, ti.i32)
    # LANES touching pairs at a time (one vector instruction for their square roots, divisions, ...), the rest
    # one by one; the pairs' forces are added in the list's order either way
    full = (end - start) // LANES
    for q in range(full):
        pair = contact_forces(start + LANES * q, p, nl, pairs, law, update_history, terms)
        for k in ti.static(range(LANES)):
            apply_contact(pair[k], p, nl, stats, sb, hi, step, max_ovl, terms, spill, spill_base)
    for c in range(start + LANES * full, end):
        apply_contact(contact_force(c, p, nl, pairs, law, update_history, terms), p, nl, stats, sb, hi, step,
                      max_ovl, terms, spill, spill_base)


@ti.func
def contact_force(c, p: ti.template(), nl: ti.template(), pairs: ti.template(), law: ti.template(),
                  update_history: ti.template(), terms: ti.template()):
    """The pair law for touching pair c of :func:`pair_forces`' compact list, as a :class:`TouchingPair`."""
    i = pairs.touching[3 * c]
    e = pairs.touching[3 * c + 1]
    j = pairs.touching[3 * c + 2]  # stored, not nl.partner[e]: one dependent load fewer before v_j
    d = vec2(pairs.touching_del[2 * c], pairs.touching_del[2 * c + 1])
    rsq = d.dot(d)  # the same operations as in pass 1: the same bits
    hist = vec2(pairs.touching_hist[2 * c], pairs.touching_hist[2 * c + 1])
    ri = p.radius[i]
    rj = p.radius[j]
    F, tor3, hist = pair_force(d, rsq, vec2(p.v[2 * i], p.v[2 * i + 1]), vec2(p.v[2 * j], p.v[2 * j + 1]),
                               p.w[i], p.w[j], ri, rj, nl.meff[e], hist, law, update_history, terms.friction)
    return ti.static(TouchingPair(i=i, e=e, j=j, ri=ri, rj=rj, rsq=rsq, F=F, tor3=tor3, hist=hist))


@ti.func
def contact_forces(c0, p: ti.template(), nl: ti.template(), pairs: ti.template(), law: ti.template(),
                   update_history: ti.template(), terms: ti.template()):
    """The pair law for touching pairs c0 .. c0 + LANES − 1 of the compact list (:func:`~.contacts.pair_law` in lanes),
    as LANES :class:`TouchingPair` tuples: each the bits :func:`contact_force` gives for it."""
    owner, entry, partner = lanes_of(0), lanes_of(0), lanes_of(0)
    dx, dy, vrx, vry = lanes_of(0.0), lanes_of(0.0), lanes_of(0.0), lanes_of(0.0)
    ri, rj, meff = lanes_of(0.0), lanes_of(0.0), lanes_of(0.0)
    wi, wj, hx, hy = lanes_of(0.0), lanes_of(0.0), lanes_of(0.0), lanes_of(0.0)
    for k in ti.static(range(LANES)):
        c = c0 + k
        i = pairs.touching[3 * c]
        e = pairs.touching[3 * c + 1]
        j = pairs.touching[3 * c + 2]
        owner[k], entry[k], partner[k] = i, e, j
        dx[k] = pairs.touching_del[2 * c]
        dy[k] = pairs.touching_del[2 * c + 1]
        vrx[k] = p.v[2 * i] - p.v[2 * j]
        vry[k] = p.v[2 * i + 1] - p.v[2 * j + 1]
        ri[k] = p.radius[i]
        rj[k] = p.radius[j]
        meff[k] = nl.meff[e]
        if ti.static(terms.friction):
            wi[k] = p.w[i]
            wj[k] = p.w[j]
            hx[k] = pairs.touching_hist[2 * c]
            hy[k] = pairs.touching_hist[2 * c + 1]
    rsq = dx * dx + dy * dy  # the same operations as in pass 1: the same bits
    fx, fy, tor3, hx, hy = pair_law(dx, dy, rsq, vrx, vry, wi, wj, ri, rj, meff, hx, hy, law, update_history,
                                    terms.friction, LANES)
    return ti.static([TouchingPair(i=owner[k], e=entry[k], j=partner[k], ri=ri[k], rj=rj[k], rsq=rsq[k], F=vec2(fx[k], fy[k]),
                                   tor3=tor3[k], hist=vec2(hx[k], hy[k])) for k in range(LANES)])


@ti.func
def apply_contact(c: ti.template(), p: ti.template(), nl: ti.template(), stats: ti.template(), sb, hi, step, max_ovl,
                  terms: ti.template(), spill: ti.template(), spill_base):
    """+F on i and −F on j (or into the spill buffer), the torques and the history of one touching pair
    ``c`` (a :class:`TouchingPair`); records an overlap beyond the limit."""
    i, e, j, ri, rj, rsq, F, tor3, hist = c
    p.f[2 * i] = p.f[2 * i] + F[0]
    p.f[2 * i + 1] = p.f[2 * i + 1] + F[1]
    if ti.static(terms.friction):
        p.tq[i] = p.tq[i] - ri * tor3
        nl.hist[2 * e] = hist[0]
        nl.hist[2 * e + 1] = hist[1]
    if ti.static(present(spill)):
        if j >= hi:  # another thread owns j: into this thread's spill buffer
            react(j, F, rj * tor3, spill.f, spill.tq, spill_base, terms)
        else:
            react(j, F, rj * tor3, p.f, p.tq, 0, terms)
    else:
        react(j, F, rj * tor3, p.f, p.tq, 0, terms)
    # overlap δ > max_ovl·min(R): r < radsum − max_ovl·min(R), tested without a sqrt
    lim = ri + rj - max_ovl * ti.min(ri, rj)
    if rsq < lim * lim:
        record_error(stats, sb, ERR_OVERLAP, step, i)


@ti.func
def external_force_value(i, f: vec2, v: vec2, p: ti.template(), m: ti.template(), fy,
                         update_history: ti.template(), terms: ti.template()) -> vec2:
    """f + drag −γ_v v + plate friction + the drive ``fy`` for particle i at velocity v, in LAMMPS's fix
    order (the plate history is updated in place)."""
    fx = f[0]
    f_y = f[1]
    if ti.static(terms.drag):
        fx = fx - (m.drag[i] * v[0])
        f_y = f_y - (m.drag[i] * v[1])
    if ti.static(terms.plate):
        if m.plate_on[i]:
            kt, gamma_t, mu, g, dt = plate_law(m)
            fs, h = plate_force(v, p.mass[i], vec2(p.plate_hist[2 * i], p.plate_hist[2 * i + 1]), kt, gamma_t, mu,
                                g, dt, update_history)
            fx = fx + fs[0]
            f_y = f_y + fs[1]
            p.plate_hist[2 * i] = h[0]
            p.plate_hist[2 * i + 1] = h[1]
    if ti.static(terms.drive):
        # fy·1 on the driven, fy·0 = ±0 on the passive disks, instead of a branch on the species, which the
        # spatial sort leaves in random order (mispredicted about every other particle; a select of two floats
        # is compiled into the same branch). The same bits: f starts from +0 and only gains sums, which in
        # round-to-nearest are never −0, and f ± 0 = f for every other f
        f_y = f_y + fy * ti.cast(m.driven[i], float)
    return vec2(fx, f_y)


@ti.func
def external_force_on(i, p: ti.template(), m: ti.template(), fy, update_history: ti.template(),
                      terms: ti.template()):
    """Add drag −γ_v v, plate friction and the drive ``fy`` to particle i's force in place."""
    f = external_force_value(i, vec2(p.f[2 * i], p.f[2 * i + 1]), vec2(p.v[2 * i], p.v[2 * i + 1]), p, m, fy,
                             update_history, terms)
    p.f[2 * i] = f[0]
    p.f[2 * i + 1] = f[1]


@ti.func
def kick_drift_value(x: vec2, v: vec2, w, f: vec2, tq, half_dt_over_m, half_dt_over_I, dt, terms: ti.template()):
    """First kick and drift of one particle: the new (x, v, ω).

    ``terms.integrator``: VELOCITY_VERLET (half kick, drift), SEMI_IMPLICIT_EULER (full kick,
    drift with the new velocity) or EXPLICIT_EULER (drift with the old velocity, full kick).
    """
    kick = 1.0 if ti.static(terms.integrator == VELOCITY_VERLET) else 2.0
    xn = x
    if ti.static(terms.integrator == EXPLICIT_EULER):
        xn = vec2(x[0] + (dt * v[0]), x[1] + (dt * v[1]))
    vn = vec2(v[0] + (kick * half_dt_over_m * f[0]), v[1] + (kick * half_dt_over_m * f[1]))
    if ti.static(terms.integrator != EXPLICIT_EULER):
        xn = vec2(x[0] + (dt * vn[0]), x[1] + (dt * vn[1]))
    wn = w
    if ti.static(terms.friction):
        wn = w + (kick * half_dt_over_I * tq)
    return xn, vn, wn


@ti.func
def spin_and_torque(i, p: ti.template(), terms: ti.template()):
    """(ω_z, τ_z) of particle i; (0, 0) without friction, where neither is ever used."""
    w = 0.0
    tq = 0.0
    if ti.static(terms.friction):
        w = p.w[i]
        tq = p.tq[i]
    return w, tq


@ti.func
def store_motion(i, v: vec2, w, f: vec2, p: ti.template(), terms: ti.template()):
    """Store v, ω (with friction) and f of particle i."""
    p.v[2 * i] = v[0]
    p.v[2 * i + 1] = v[1]
    p.f[2 * i] = f[0]
    p.f[2 * i + 1] = f[1]
    if ti.static(terms.friction):
        p.w[i] = w


@ti.func
def kick_drift_particle(i, v: vec2, w, f: vec2, tq, half_dt_over_m, p: ti.template(), m: ti.template(), dt,
                        terms: ti.template()) -> vec2:
    """:func:`kick_drift_value` on particle i from its v, ω, f, τ (in registers), stored; clears f and τ for the
    next evaluation. Returns the new position."""
    x, vn, wn = kick_drift_value(vec2(p.x[2 * i], p.x[2 * i + 1]), v, w, f, tq, half_dt_over_m,
                                 m.half_dt_over_I[i] if ti.static(terms.friction) else 0.0, dt, terms)
    p.x[2 * i] = x[0]
    p.x[2 * i + 1] = x[1]
    store_motion(i, vn, wn, vec2(0.0, 0.0), p, terms)
    if ti.static(terms.friction):
        p.tq[i] = 0.0
    return x


@ti.func
def kick_drift(i, p: ti.template(), m: ti.template(), dt, terms: ti.template()) -> vec2:
    """First kick and drift of particle i (:func:`kick_drift_value`) in place; clears its force and torque.
    Returns its new position."""
    w, tq = spin_and_torque(i, p, terms)
    return kick_drift_particle(i, vec2(p.v[2 * i], p.v[2 * i + 1]), w, vec2(p.f[2 * i], p.f[2 * i + 1]), tq,
                               m.half_dt_over_m[i], p, m, dt, terms)


@ti.func
def displacement2(i, x: vec2, p: ti.template()):
    """Squared displacement of particle i, now at x, since the last list build."""
    dx = x[0] - p.x_ref[2 * i]
    dy = x[1] - p.x_ref[2 * i + 1]
    return dx * dx + dy * dy


@ti.func
def second_kick_value(v: vec2, w, f: vec2, tq, half_dt_over_m, m: ti.template(), i, terms: ti.template()):
    """Second half kick of particle i from its v, ω, f, τ (velocity-Verlet only; the Euler integrators have
    none): the new (v, ω)."""
    vn = v
    wn = w
    if ti.static(terms.integrator == VELOCITY_VERLET):
        vn = vec2(v[0] + (half_dt_over_m * f[0]), v[1] + (half_dt_over_m * f[1]))
        if ti.static(terms.friction):
            wn = w + (m.half_dt_over_I[i] * tq)
    return vn, wn


@ti.func
def second_kick(i, p: ti.template(), m: ti.template(), terms: ti.template()):
    """:func:`second_kick_value` on particle i in place. Returns its squared speed."""
    w, tq = spin_and_torque(i, p, terms)
    f = vec2(p.f[2 * i], p.f[2 * i + 1])
    v, w = second_kick_value(vec2(p.v[2 * i], p.v[2 * i + 1]), w, f, tq, m.half_dt_over_m[i], m, i, terms)
    store_motion(i, v, w, f, p, terms)
    return v[0] * v[0] + v[1] * v[1]


@ti.func
def store_tracers(p: ti.template(), m: ti.template(), tr: ti.template(), s, lo, hi):
    """Store unwrapped x, y, v_x, v_y of the tracer particles lo ≤ i < hi as sample ``s`` of the chunk."""
    lx, ly = box_lengths(m)
    nt = tr.ids.shape[0]
    for q in range(nt):
        i = tr.ids[q]
        if lo <= i and i < hi:
            b = 4 * (s * nt + q)
            tr.buf[b] = p.x[2 * i] + p.image[2 * i] * lx
            tr.buf[b + 1] = p.x[2 * i + 1] + p.image[2 * i + 1] * ly
            tr.buf[b + 2] = p.v[2 * i]
            tr.buf[b + 3] = p.v[2 * i + 1]


@ti.func
def moved_flags(i, x: vec2, p: ti.template(), pairs: ti.template(), lim: ti.template()) -> ti.i32:
    """Bit 1: particle i, now at x, moved more than skin/2 since the list build (rebuild the list);
    bit 2: more than the candidate skin / 2 since the candidates were gathered (gather them again)."""
    cx = x[0] - pairs.x_at_gather[2 * i]
    cy = x[1] - pairs.x_at_gather[2 * i + 1]
    return ti.cast(displacement2(i, x, p) > lim.rebuild_dr2, ti.i32) | \
        (ti.cast(cx * cx + cy * cy > lim.regather_dr2, ti.i32) << 1)


@ti.func
def kick_range(lo, hi, p: ti.template(), m: ti.template(), pairs: ti.template(), lim: ti.template(),
               terms: ti.template()) -> ti.i32:
    """First kick and drift of particles lo ≤ i < hi; returns their :func:`moved_flags`, or-ed."""
    moved = 0
    for i in range(lo, hi):
        moved |= moved_flags(i, kick_drift(i, p, m, lim.dt, terms), p, pairs, lim)
    return moved


@ti.func
def advance_particles(lo, hi, p: ti.template(), m: ti.template(), pairs: ti.template(), stats: ti.template(), sb,
                      fy, lim: ti.template(), step, next_kick, terms: ti.template()) -> ti.i32:
    """Particles lo ≤ i < hi after the pair forces: drag, plate, drive, second half kick and the
    blow-up checks; with ``next_kick`` also the next step's first kick and drift in the same pass
    (one sweep over the particle arrays instead of two; each particle sees the same operations
    in the same order). Returns the or-ed :func:`moved_flags` of the particles then.

    Each particle's v, ω, f and τ are read once and kept in registers until they are stored: between
    a store and the next load of an array, the compiler reloads every array's address (it cannot
    rule out that the store changed it) and reads the value itself again. One load and one store per
    value measured 1.08 × faster than the array-at-a-time form of the same steps.
    """
    moved = 0
    for i in range(lo, hi):
        v = vec2(p.v[2 * i], p.v[2 * i + 1])
        f = external_force_value(i, vec2(p.f[2 * i], p.f[2 * i + 1]), v, p, m, fy, 1, terms)
        hm = m.half_dt_over_m[i]
        w, tq = spin_and_torque(i, p, terms)
        v, w = second_kick_value(v, w, f, tq, hm, m, i, terms)
        sp2 = v[0] * v[0] + v[1] * v[1]
        if not (sp2 <= lim.vmax2):  # also true for NaN
            record_error(stats, sb, ERR_SPEED if sp2 == sp2 else ERR_NONFINITE, step, i)
        if next_kick:
            x = kick_drift_particle(i, v, w, f, tq, hm, p, m, lim.dt, terms)
            moved |= moved_flags(i, x, p, pairs, lim)
        else:
            store_motion(i, v, w, f, p, terms)
    return moved


@ti.func
def rebuild_list(p: ti.template(), m: ti.template(), nl: ti.template(), grid: ti.template(), stats: ti.template(),
                 sb, step) -> ti.i32:
    """Rebuild the half list and count it in the stats block at ``sb``; on overflow record the
    capacity needed and return 1."""
    lx, ly = box_lengths(m)
    return record_list_build(stats, sb, step, build_half_list(p, nl, grid, lx, ly, skin(m)))


@ti.func
def record_list_build(stats: ti.template(), sb, step, needed) -> ti.i32:
    """Count a list build at ``step`` in the stats block at ``sb``, or, where it needed a larger table
    (``needed`` > 0, the capacity it needed), record the overflow instead. Returns 1 on overflow."""
    overflow = 0
    if needed > 0:
        stats[sb + ST_ERROR] = ERR_OVERFLOW
        stats[sb + ST_NEEDED] = needed
        stats[sb + ST_ERR_STEP] = step
        overflow = 1
    else:
        stats[sb + ST_REBUILDS] = stats[sb + ST_REBUILDS] + 1
    return overflow


@ti.func
def gather(p: ti.template(), m: ti.template(), nl: ti.template(), pairs: ti.template(), lo, hi) -> ti.i32:
    """:func:`~taichi_gran.engine.neighbours.gather_candidates` for the owners lo ≤ i < hi."""
    lx, ly = box_lengths(m)
    return gather_candidates(p, nl, pairs, lo, hi, lx, ly, candidate_skin(m))
