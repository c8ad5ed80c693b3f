"""The parallel structure (GPU, or many CPU threads at large N): one launch per step.

Same physics functions and the same step order as :mod:`taichi_gran.engine.serial`, but every
phase is a parallel loop over particles, and the neighbour list is a *full* list: particle
i gathers the force of each partner j itself (F_ij from its own copy of the pair history,
which stays the exact negative of j's copy because every operation of the pair law is
antisymmetric in floating point). No atomic float additions, so the result does not depend
on thread scheduling; each particle's list is sorted by partner index, so neither does the
order of the sums. It differs from the serial structure only in summation order (round-off).

The kernel of one step runs its top-level loops one after another (Taichi offloads each as
a parallel task with a barrier in between); the rebuild loops do nothing unless some
particle moved more than skin/2. An error (overflow, blow-up) makes every later loop and
step a no-op, so the caller finds the state of the failing step. The per-particle pieces of
the list build (binning, carrying the histories over, committing the new list) are the serial
structure's own functions with their full-list/atomic switches.
"""
import numpy as np
import taichi as ti

from .base import Engine
from .buffers import parameter_names
from .contacts import ContactLaw, pair_force
from .funcs import displacement2, external_force_on, kick_drift, second_kick, store_tracers
from .model import box_lengths, contact_law, drive_force, max_overlap, skin, step_limits
from .neighbours import bin_particle, carry_history, commit_list, find_partners, min_image, wrap_particle
from .status import (ERR_NONE, ERR_NONFINITE, ERR_OVERFLOW, ERR_OVERLAP, ERR_SPEED, ST_ERR_PARTICLE, ST_ERR_STEP,
                     ST_ERROR, ST_NEEDED, ST_REBUILD_PENDING, ST_REBUILDS, ST_STEPS, Status, reset_stats)
from .views import Grid, Model, NeighbourList, Particles, Tracers

vec2 = ti.math.vec2
nd = ti.types.ndarray()


@ti.func
def _fail(stats: ti.template(), code, step, i):
    """Record an error from a parallel loop: the largest code, the earliest step, the lowest particle.

    Three independent atomics (threads fail in any order): where two particles fail in the same step
    the record may pair one's code with the other's index; the step is always the first failing one.
    """
    ti.atomic_max(stats[ST_ERROR], code)
    ti.atomic_min(stats[ST_ERR_STEP], step)
    ti.atomic_min(stats[ST_ERR_PARTICLE], i)


@ti.kernel
def step_parallel(x: nd, image: nd, x_ref: nd, v: nd, w: nd, f: nd, tq: nd, radius: nd, mass: nd, plate_hist: nd,
                  half_dt_over_m: nd, half_dt_over_I: nd, drag: nd, driven: nd, plate_on: nd, params: nd,
                  dt64: ti.f64, F0: ti.f64, omega: ti.f64, Fc: ti.f64,
                  nb_count: nd, nb_partner: nd, nb_hist: nd, new_count: nd, new_partner: nd, new_hist: nd,
                  capacity: ti.i32,
                  cell_start: nd, cell_cursor: nd, cell_items: nd, cell_of: nd, ncx: ti.i32, ncy: ti.i32,
                  stats: nd, step: ti.i64, setup: ti.template(), terms: ti.template()):
    """One step ending at ``step`` (or, with ``setup`` = 1, LAMMPS's setup force evaluation at ``step``)."""
    p = ti.static(Particles(x=x, image=image, x_ref=x_ref, v=v, w=w, f=f, tq=tq, radius=radius, mass=mass,
                             plate_hist=plate_hist))
    m = ti.static(Model(half_dt_over_m=half_dt_over_m, half_dt_over_I=half_dt_over_I, drag=drag, driven=driven,
                         plate_on=plate_on, params=params, dt64=dt64, F0=F0, omega=omega, Fc=Fc))
    nl = ti.static(NeighbourList(count=nb_count, partner=nb_partner, hist=nb_hist, meff=None, new_count=new_count,
                                  new_partner=new_partner, new_hist=new_hist, capacity=capacity))
    grid = ti.static(Grid(start=cell_start, cursor=cell_cursor, items=cell_items, cell_of=cell_of, ncx=ncx, ncy=ncy))
    # (kernel-scope scalars live in global temporaries between the parallel loops: as few as possible,
    # the rest is read where it is used; measured ~5 % of a step at N = 2,500 on the CPU)
    n = radius.shape[0]
    lx, ly = box_lengths(m)
    dt, rebuild_dr2, regather_dr2, vmax2 = step_limits(m)  # (regather: serial structure only)
    # 1. first kick and drift (not in setup); flag a rebuild
    for i in range(n):
        if stats[ST_ERROR] == ERR_NONE:
            if ti.static(setup):
                stats[ST_REBUILD_PENDING] = 1
            elif displacement2(i, kick_drift(i, p, m, dt, terms), p) > rebuild_dr2:
                stats[ST_REBUILD_PENDING] = 1  # every writer stores the same value
    # 2. rebuild: wrap, bin (counts), prefix sum, fill cells, full list sorted by partner
    ncell = ncx * ncy
    for c in range(ncell + 1):
        if stats[ST_REBUILD_PENDING] and stats[ST_ERROR] == ERR_NONE:
            cell_start[c] = 0
    for i in range(n):
        if stats[ST_REBUILD_PENDING] and stats[ST_ERROR] == ERR_NONE:
            wrap_particle(i, x, image, lx, ly)
            bin_particle(i, p, grid, lx, ly, True)
    for _ in range(1):  # serial prefix sum (cells are few)
        if stats[ST_REBUILD_PENDING] and stats[ST_ERROR] == ERR_NONE:
            for c in range(ncell):
                cell_start[c + 1] += cell_start[c]
            for c in range(ncell):
                cell_cursor[c] = cell_start[c]
    for i in range(n):
        if stats[ST_REBUILD_PENDING] and stats[ST_ERROR] == ERR_NONE:
            # (the order within a cell is arbitrary: find_partners sorts each full list by partner)
            cell_items[ti.atomic_add(cell_cursor[cell_of[i]], 1)] = i
    for i in range(n):
        if stats[ST_REBUILD_PENDING] and stats[ST_ERROR] == ERR_NONE:
            cnt = find_partners(i, p, nl, grid, lx, ly, skin(m), True)
            new_count[i] = cnt
            if cnt > capacity:
                ti.atomic_max(stats[ST_NEEDED], cnt)
                _fail(stats, ERR_OVERFLOW, step, i)
    for i in range(n):
        if stats[ST_REBUILD_PENDING] and stats[ST_ERROR] == ERR_NONE:
            for k in range(new_count[i]):
                new_hist[2 * (i * capacity + k)] = 0.0
                new_hist[2 * (i * capacity + k) + 1] = 0.0
            carry_history(i, nl)
    for i in range(n):
        if stats[ST_REBUILD_PENDING] and stats[ST_ERROR] == ERR_NONE:
            commit_list(i, p, nl)
    for _ in range(1):
        if stats[ST_REBUILD_PENDING] and stats[ST_ERROR] == ERR_NONE:
            stats[ST_REBUILDS] += 1
        stats[ST_REBUILD_PENDING] = 0
    # 3. pair forces, gathered per particle (each pair evaluated from both sides)
    for i in range(n):
        if stats[ST_ERROR] == ERR_NONE:
            xi = vec2(x[2 * i], x[2 * i + 1])
            vi = vec2(v[2 * i], v[2 * i + 1])
            ri = radius[i]
            fi = vec2(0.0, 0.0)
            ti_acc = 0.0 * ri
            kn, kt, gn, gt, mu, dt_law = contact_law(m)
            law = ti.static(ContactLaw(kn=kn, kt=kt, gamma_n=gn, gamma_t=gt, mu=mu, dt=dt_law))
            for k in range(nb_count[i]):
                e = i * capacity + k
                j = nb_partner[e]
                d = min_image(xi - vec2(x[2 * j], x[2 * j + 1]), lx, ly)
                radsum = ri + radius[j]
                rsq = d.dot(d)
                if rsq < radsum * radsum:
                    hist = vec2(nb_hist[2 * e], nb_hist[2 * e + 1])
                    meff = mass[i] * mass[j] / (mass[i] + mass[j])
                    F, tor3, hist = pair_force(d, rsq, vi, vec2(v[2 * j], v[2 * j + 1]), w[i], w[j], ri, radius[j],
                                               meff, hist, law, ti.static(1 - setup), terms.friction)
                    fi += F
                    if ti.static(terms.friction):
                        ti_acc -= ri * tor3
                        nb_hist[2 * e] = hist[0]
                        nb_hist[2 * e + 1] = hist[1]
                    lim = radsum - max_overlap(m) * ti.min(ri, radius[j])
                    if rsq < lim * lim:
                        _fail(stats, ERR_OVERLAP, step, i)
                elif ti.static(terms.friction):
                    nb_hist[2 * e] = 0.0
                    nb_hist[2 * e + 1] = 0.0
            f[2 * i] = fi[0]
            f[2 * i + 1] = fi[1]
            tq[i] = ti_acc
    # 4.–5. external forces and the second kick
    fy = drive_force(m, ti.cast(step, ti.f64) * dt64)
    for i in range(n):
        # finish the failing step too (not after an overflow: its forces were never computed)
        if stats[ST_ERROR] == ERR_NONE or (stats[ST_ERR_STEP] == step and stats[ST_ERROR] != ERR_OVERFLOW):
            external_force_on(i, p, m, fy, ti.static(1 - setup), terms)
            if ti.static(not setup):
                sp2 = second_kick(i, p, m, terms)
                if not (sp2 <= vmax2):
                    _fail(stats, ERR_SPEED if sp2 == sp2 else ERR_NONFINITE, step, i)
    for _ in range(1):
        done = stats[ST_ERROR] == ERR_NONE or (stats[ST_ERR_STEP] == step and stats[ST_ERROR] != ERR_OVERFLOW)
        if done and ti.static(not setup):
            stats[ST_STEPS] += 1


@ti.kernel
def record_tracers(x: nd, image: nd, v: nd, params: nd, tracer_ids: nd, tracer_buf: nd, s: ti.i32):
    """Store the tracers of step ``s`` of the chunk (one small launch per step)."""
    p = ti.static(Particles(x=x, image=image, x_ref=None, v=v, w=None, f=None, tq=None, radius=None, mass=None,
                             plate_hist=None))
    m = ti.static(Model(half_dt_over_m=None, half_dt_over_I=None, drag=None, driven=None, plate_on=None,
                         params=params, dt64=None, F0=None, omega=None, Fc=None))
    store_tracers(p, m, ti.static(Tracers(ids=tracer_ids, buf=tracer_buf)), s, 0, x.shape[0] // 2)


class ParallelEngine(Engine):
    """The parallel structure (see the module docstring): one launch per step, full list."""

    structure = "parallel"
    half_list = False

    def _setup_launch(self) -> None:
        self.buffers.launch(step_parallel, step=self.state.step, setup=1, terms=self.terms)

    def _launch(self, nsteps: int, tracer_buf: np.ndarray | None) -> Status:
        b = self.buffers
        _, ids, buf = self.tracer_arrays(tracer_buf)
        reset_stats(b.stats)
        b.sync_in()
        # the arguments are filled by name once; per step only the step number changes
        args = b.args_for(step_parallel, step=0, setup=0, terms=self.terms)
        at_step = parameter_names(step_parallel).index("step")
        if tracer_buf is not None:
            dev_buf = b.device_array("tracer_buf", buf)
            tracer_args = b.args_for(record_tracers, tracer_ids=b.device_array("tracer_ids", ids), tracer_buf=dev_buf,
                                     s=0)
            at_sample = parameter_names(record_tracers).index("s")
        for s in range(nsteps):
            args[at_step] = self.state.step + s + 1
            step_parallel(*args)
            if tracer_buf is not None:
                tracer_args[at_sample] = s
                record_tracers(*tracer_args)
        b.sync_out()
        if tracer_buf is not None:
            b.copy_back(dev_buf, buf)
        return Status.from_stats(b.stats)
