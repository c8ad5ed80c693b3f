"""The serial structure: the whole step in one CPU thread, many steps per launch.

Taichi's launch and thread hand-off costs (tens of µs, ``docs/taichi-cpu-notes.md``) would
otherwise exceed a step's real work at N ≈ 2,500, and a serial sum is deterministic. The list is
a half list with Newton's third law. One step, in LAMMPS ``fix nve/sphere`` order
(``docs/force-law.md``):

1. v += ½Δt f/m;  x += Δt v;  ω += ½Δt τ/I   (I = 0.4 m R²)
2. if some particle moved more than skin/2 since the last build: wrap, bin, rebuild the list;
   if one moved more than half the candidate skin: gather the candidate pairs again
3. pair forces at (x_{n+1}, v_{n+½}, ω_{n+½}), history incremented
4. drag f −= γ_v v_{n+½};  plate friction;  drive f_y += F0 sin(ω t_{n+1}) on driven species
5. v += ½Δt f/m;  ω += ½Δt τ/I
"""
import numpy as np
import taichi as ti

from .base import Engine
from .funcs import advance_particles, external_force_on, gather, kick_range, pair_forces, rebuild_list, store_tracers
from .model import drive_force, step_limits
from .status import ERR_NONE, ST_ERROR, ST_STEPS, Status, reset_stats
from .views import Grid, Model, NeighbourList, PairScratch, Particles, StepLimits, Tracers

nd = ti.types.ndarray()


@ti.kernel
def advance(x: nd, image: nd, x_ref: nd, v: nd, w: nd, f: nd, tq: nd, radius: nd, mass: nd, plate_hist: nd,
            half_dt_over_m: nd, half_dt_over_I: nd, drag: nd, driven: nd, plate_on: nd, params: nd,
            dt64: ti.f64, F0: ti.f64, omega: ti.f64, Fc: ti.f64,
            nb_count: nd, nb_partner: nd, nb_hist: nd, nb_meff: nd, new_count: nd, new_partner: nd, new_hist: nd,
            capacity: ti.i32,
            cell_start: nd, cell_cursor: nd, cell_items: nd, cell_of: nd, ncx: ti.i32, ncy: ti.i32,
            candidates: nd, cand_geom: nd, x_at_gather: nd, touching: ti.template(), touching_del: ti.template(),
            touching_hist: ti.template(),
            tracer_ids: nd, tracer_buf: nd, stats: nd, step0: ti.i64, nsteps: ti.i32, setup: ti.template(),
            terms: ti.template()):
    """Advance ``nsteps`` steps from step ``step0`` (serial; stops early on an error in ``stats``).

    ``setup`` (static) 1: instead, LAMMPS's ``Verlet::setup`` — build the list and compute the forces
    at (x_n, v_n) without a history increment. ``half_dt_over_m`` = ½Δt/m and ``half_dt_over_I`` =
    (½Δt/0.4)/(R² m) are precomputed exactly as LAMMPS forms ``dtfm`` and ``dtirotate``;
    ``terms.integrator`` selects the integrator.
    """
    p = ti.static(Particles(x=x, image=image, x_ref=x_ref, v=v, w=w, f=f, tq=tq, radius=radius, mass=mass,
                             plate_hist=plate_hist))
    m = ti.static(Model(half_dt_over_m=half_dt_over_m, half_dt_over_I=half_dt_over_I, drag=drag, driven=driven,
                         plate_on=plate_on, params=params, dt64=dt64, F0=F0, omega=omega, Fc=Fc))
    nl = ti.static(NeighbourList(count=nb_count, partner=nb_partner, hist=nb_hist, meff=nb_meff, new_count=new_count,
                                  new_partner=new_partner, new_hist=new_hist, capacity=capacity))
    grid = ti.static(Grid(start=cell_start, cursor=cell_cursor, items=cell_items, cell_of=cell_of, ncx=ncx, ncy=ncy))
    pairs = ti.static(PairScratch(candidates=candidates, cand_geom=cand_geom, x_at_gather=x_at_gather, touching=touching,
                                   touching_del=touching_del, touching_hist=touching_hist))
    tr = ti.static(Tracers(ids=tracer_ids, buf=tracer_buf))
    n = radius.shape[0]
    dt, rebuild_dr2, regather_dr2, vmax2 = step_limits(m)
    lim = ti.static(StepLimits(dt=dt, rebuild_dr2=rebuild_dr2, regather_dr2=regather_dr2, vmax2=vmax2))
    ti.loop_config(serialize=True)
    for _ in range(1):
        if ti.static(setup):
            if not rebuild_list(p, m, nl, grid, stats, 0, step0):
                for i in range(n):
                    f[2 * i] = 0.0
                    f[2 * i + 1] = 0.0
                    tq[i] = 0.0
                cand_end = gather(p, m, nl, pairs, 0, n)
                pair_forces(p, m, nl, pairs, stats, 0, cand_end, 0, n, step0, 0, terms, None, 0)
                fy = drive_force(m, ti.cast(step0, ti.f64) * dt64)
                for i in range(n):
                    external_force_on(i, p, m, fy, 0, terms)
        else:  # nsteps steps
            cand_end = gather(p, m, nl, pairs, 0, n)
            # 1. first half kick and drift of the first step; track the largest displacements since the
            # build and since the candidates were gathered. The later first kicks share a pass with the
            # previous step's second kick (below).
            moved = kick_range(0, n, p, m, pairs, lim, terms)
            for s in range(nsteps):
                step = step0 + s + 1
                # 2. neighbour list
                if moved & 1:
                    if rebuild_list(p, m, nl, grid, stats, 0, step):
                        break
                if moved:  # a new list, or a particle moved more than half the candidate skin
                    cand_end = gather(p, m, nl, pairs, 0, n)
                # 3. pair forces at (x_{n+1}, v_{n+1/2}, ω_{n+1/2})
                pair_forces(p, m, nl, pairs, stats, 0, cand_end, 0, n, step, 1, terms, None, 0)
                # 4.–5. external forces and the second half kick; catch a blow-up where it shows
                fy = drive_force(m, ti.cast(step, ti.f64) * dt64)
                moved = advance_particles(0, n, p, m, pairs, stats, 0, fy, lim, step,
                                          s + 1 < nsteps and not terms.tracers, terms)
                if ti.static(terms.tracers):  # they sample the state between the second and the next first kick
                    store_tracers(p, m, tr, s, 0, n)
                    if s + 1 < nsteps:
                        moved |= kick_range(0, n, p, m, pairs, lim, terms)
                stats[ST_STEPS] = s + 1
                if stats[ST_ERROR] != ERR_NONE:
                    break


class SerialEngine(Engine):
    """The serial structure (see the module docstring): one launch per chunk."""

    structure = "serial"

    def _setup_launch(self) -> None:
        _, ids, buf = self.tracer_arrays(None)
        self.buffers.launch(advance, step0=self.state.step, nsteps=0, setup=1, terms=self.terms, tracer_ids=ids,
                            tracer_buf=buf)

    def _launch(self, nsteps: int, tracer_buf: np.ndarray | None) -> Status:
        b = self.buffers
        terms, ids, buf = self.tracer_arrays(tracer_buf)
        dev_ids, dev_buf = b.device_array("tracer_ids", ids), b.device_array("tracer_buf", buf)
        reset_stats(b.stats)
        b.sync_in()
        b.launch(advance, step0=self.state.step, nsteps=nsteps, setup=0, terms=terms, tracer_ids=dev_ids,
                 tracer_buf=dev_buf)
        b.sync_out()
        b.copy_back(dev_buf, buf)
        return Status.from_stats(b.stats)
