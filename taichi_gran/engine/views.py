"""Typed views: the step kernels' arguments in named groups.

A Taichi kernel takes flat parameters, so each kernel declares its ndarrays and scalars by
name (the host fills them by name: :class:`taichi_gran.engine.buffers.Buffers`) and, at its
top, groups them into these NamedTuples with ``ti.static``::

    p = ti.static(Particles(x, image, x_ref, v, w, f, tq, radius, mass, plate_hist))

(by keyword in the kernels: ``Particles(x=x, image=image, …)``). The ``ti.func``s take a group as
one ``ti.template()`` parameter and read ``p.x[2 * i]``. A view is resolved at compile time: it
costs nothing at run time (measured: paired speed ratio ≥ 0.99 against flat positional
parameters, bit-identical results, ``docs/engine.md``), and a misspelt member is a compile error.

Every per-particle array is flat: component a of particle i at ``2 i + a``; list entry k of
particle i at ``i·capacity + k`` (its history ξ at ``2 (i·capacity + k) + a``).
"""
from __future__ import annotations

from typing import Any, NamedTuple

# integrators (compile-time choice, Terms.integrator)
VELOCITY_VERLET, SEMI_IMPLICIT_EULER, EXPLICIT_EULER = range(3)
INTEGRATORS = {"velocity_verlet": VELOCITY_VERLET, "euler": SEMI_IMPLICIT_EULER, "explicit_euler": EXPLICIT_EULER}


class Terms(NamedTuple):
    """The compile-time switches: force terms a scene does not use are compiled out.

    Passed to kernels as one ``ti.template()``; each distinct value compiles its own kernel.
    """

    friction: int  #: 0 no tangential force (μ = 0), 1 friction without, 2 with tangential damping γ_t
    drag: int  #: 1 if some species has Stokes drag γ_v > 0
    drive: int  #: 1 if F0 or F_c ≠ 0 and some species is driven
    plate: int  #: 1 if some species rests on the frictional plate (surface system)
    tracers: int  #: 1 if the launch records tracer samples every step
    integrator: int  #: VELOCITY_VERLET, SEMI_IMPLICIT_EULER or EXPLICIT_EULER


class Particles(NamedTuple):
    """Per-particle state (the :class:`~taichi_gran.state.State` arrays, flattened)."""

    x: Any  #: (2N) positions, wrapped into the box at every list build
    image: Any  #: (2N) int32 image counts: unwrapped = x + image·L
    x_ref: Any  #: (2N) positions at the last list build
    v: Any  #: (2N) velocities
    w: Any  #: (N) ω_z
    f: Any  #: (2N) forces of the current evaluation
    tq: Any  #: (N) torques τ_z
    radius: Any  #: (N) R
    mass: Any  #: (N) m
    plate_hist: Any  #: (2N) plate histories (a 2-element stub where no species has a plate)


class Model(NamedTuple):
    """Per-particle coefficients and scalar parameters (:mod:`taichi_gran.engine.model`)."""

    half_dt_over_m: Any  #: (N) ½Δt/m (LAMMPS ``dtfm``)
    half_dt_over_I: Any  #: (N) ½Δt/I, I = 0.4 m R² (LAMMPS ``dtirotate``)
    drag: Any  #: (N) γ_v of the particle's species
    driven: Any  #: (N) int32, 1 for the driven species
    plate_on: Any  #: (N) int32, 1 for species on the plate
    params: Any  #: the scalar parameters in the state's precision (``model.P_*`` slots)
    dt64: Any  #: Δt in float64 (the drive's phase ω t is formed in float64)
    F0: Any  #: drive amplitude F0 (float64)
    omega: Any  #: drive angular frequency ω (float64)
    Fc: Any  #: constant drive F_c (float64)


class NeighbourList(NamedTuple):
    """The Verlet list, which is also the fixed-capacity contact-history table."""

    count: Any  #: (N) entries of each particle
    partner: Any  #: (N·capacity) partner index j of each entry
    hist: Any  #: (2·N·capacity) tangential history ξ of each entry
    meff: Any  #: (N·capacity) m_eff of each entry (half list), or None (full list: formed per pair)
    new_count: Any  #: scratch of the rebuild (the new list is built here, copied back on success)
    new_partner: Any  #: (N·capacity + 1) the new partners; the last slot takes those a full list rejects
    new_hist: Any  #: (2·N·capacity) the new histories
    capacity: Any  #: entries per particle


class Grid(NamedTuple):
    """The cell grid of a list build (counting sort of the particles into cells)."""

    start: Any  #: (ncx·ncy + 1) prefix sums: cell c holds items[start[c] .. start[c+1])
    cursor: Any  #: (ncx·ncy) fill cursor
    items: Any  #: (N) particle indices sorted by cell
    cell_of: Any  #: (N) each particle's cell
    ncx: Any  #: cells along x
    ncy: Any  #: cells along y


class PairScratch(NamedTuple):
    """Scratch of the serial pair loop (half list): candidates and touching pairs (the three ``touching*``
    arrays are Taichi fields shared by the process, :func:`taichi_gran.engine.buffers.compact_list_fields`;
    they may be longer than shown)."""

    candidates: Any  #: (3·N·capacity) (owner, entry, partner) of the entries within the candidate skin
    cand_geom: Any  #: (3·N·capacity) per candidate: the image shift L·round(del/L) (x, y) and (R_i + R_j)²
    x_at_gather: Any  #: (2N) positions when the candidates were gathered
    touching: Any  #: (3·N·capacity) (owner, entry, partner) of the touching pairs of this step
    touching_del: Any  #: (2·N·capacity) their del = x_i − x_j
    touching_hist: Any  #: (2·N·capacity) their history ξ before this step's increment


class Tracers(NamedTuple):
    """Tracer particles sampled every step of a launch."""

    ids: Any  #: (T) internal indices
    buf: Any  #: (nsteps·T·4) unwrapped x, y and v_x, v_y per step and tracer


class Spill(NamedTuple):
    """Split structure only: the per-thread spill buffers, ranges and barrier state."""

    f: Any  #: (2·P·N) reactions on later threads' particles, thread p at offset p·N
    tq: Any  #: (P·N) their torques
    targets: Any  #: (P·N) the partners that spill, per thread
    n_targets: Any  #: (P) how many
    mark: Any  #: (N) scratch (the work model, spill marks)
    bounds: Any  #: (P + 1) particle ranges of the threads
    sync: Any  #: barrier counter, abort flag, per-thread moved and failed flags
    parts: Any  #: P, the number of threads
    spin_limit: Any  #: spins after which a barrier gives up


class StepLimits(NamedTuple):
    """Per-step thresholds, formed once per launch from the model (:func:`model.step_limits`)."""

    dt: Any  #: Δt
    rebuild_dr2: Any  #: (skin/2)²: a particle moved farther since the build → rebuild the list
    regather_dr2: Any  #: (candidate skin/2)²: moved farther since the gather → gather the candidates again
    vmax2: Any  #: v_max²: a faster particle stops the run


def present(member: Any) -> bool:
    """bool: a view member (or view) is given; for ``ti.static(present(...))`` (Taichi has no ``is``)."""
    return member is not None
