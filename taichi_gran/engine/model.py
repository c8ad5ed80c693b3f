"""The model's coefficients, as the kernels read them.

Per particle (internal order): ½Δt/m and ½Δt/I exactly as LAMMPS forms ``dtfm`` and
``dtirotate``, the species' drag γ_v, and whether the particle is driven or rests on the plate.
The scalars (box, Δt, skins, contact and plate law, limits) travel in one small array
``params`` in the *state's* precision, indexed by the ``P_*`` slots: a float32 run must see its
constants in float32, exactly as a float32 LAMMPS build would, and a kernel scalar parameter
has one fixed type. The named accessors (:func:`box_lengths`, :func:`contact_law`, …) are the
only readers of the slots. The drive F0 sin(ωt) + F_c is formed in float64 whatever the
precision (ω t grows to ~10⁶ over a long run).
"""
from dataclasses import dataclass

import numpy as np
import taichi as ti

from ..scene import Scene
from ..state import INERTIA, State
from .contacts import ContactLaw
from .views import INTEGRATORS, Terms

# params[] slots
(P_LX, P_LY, P_DT, P_SKIN, P_KN, P_KT, P_GN, P_GT, P_MU,
 P_PKT, P_PGT, P_PMU, P_PG, P_MAXOVL, P_VMAX, P_CSKIN) = range(16)
N_PARAMS = 16


@dataclass
class ModelArrays:
    """The per-particle coefficients and the scalar parameters of one scene and state."""

    half_dt_over_m: np.ndarray
    half_dt_over_I: np.ndarray
    drag: np.ndarray
    driven: np.ndarray
    plate_on: np.ndarray
    params: np.ndarray
    dt: float
    F0: float
    omega: float
    Fc: float

    @classmethod
    def build(cls, scene: Scene, state: State) -> "ModelArrays":
        """ModelArrays: the coefficients of ``state``'s particles (internal order) under ``scene``."""
        fl = state.dtype
        sp = scene["species"]
        integ, c, pl = scene["integration"], scene["contact"], scene["plate"] or {}
        dt = integ["dt"]
        m = state.mass.astype(np.float64)
        r = state.radius.astype(np.float64)
        dtf = 0.5 * dt
        p = np.zeros(N_PARAMS, dtype=fl)
        p[P_LX], p[P_LY] = state.box
        p[P_DT], p[P_SKIN] = dt, integ["skin"]
        p[P_KN], p[P_KT], p[P_GN], p[P_GT], p[P_MU] = c["kn"], c["kt"], c["gamma_n"], c["gamma_t"], c["mu"]
        if pl:
            p[P_PKT], p[P_PGT], p[P_PMU], p[P_PG] = pl["kt"], pl["gamma_t"], pl["mu"], pl["g"]
        p[P_MAXOVL] = integ["max_overlap"]
        p[P_CSKIN] = integ["skin"] / 6  # the inner (contact-candidate) skin, see neighbours.gather_candidates
        # a particle faster than this crosses a contact's overlap range in a few steps
        p[P_VMAX] = 0.1 * float(np.min(state.radius)) / dt
        return cls(
            half_dt_over_m=(dtf / m).astype(fl),  # LAMMPS dtfm = dtf / rmass
            half_dt_over_I=((dtf / INERTIA) / (r * r * m)).astype(fl),  # dtirotate = dtfrotate / (r r m)
            drag=np.array([sp[k]["drag"] for k in state.species], dtype=fl),
            driven=np.array([int(sp[k]["driven"]) for k in state.species], dtype=np.int32),
            plate_on=np.array([int(sp[k]["plate"]) for k in state.species], dtype=np.int32),
            params=p, dt=dt, F0=float(scene["drive"]["F0"]), omega=float(scene["drive"]["omega"]),
            Fc=float(scene["drive"]["Fc"]))

    def terms(self, scene: Scene) -> Terms:
        """Terms: the force terms this model uses (the others are compiled out); tracers off (a launch
        that records them sets ``tracers``)."""
        c = scene["contact"]
        return Terms(
            friction=0 if c["mu"] == 0 else (2 if c["gamma_t"] > 0 else 1),
            drag=int(bool(np.any(self.drag > 0))),
            drive=int((self.F0 != 0 or self.Fc != 0) and bool(np.any(self.driven))),
            plate=int(bool(np.any(self.plate_on))),
            tracers=0,
            integrator=INTEGRATORS[scene["integration"]["integrator"]])

    @property
    def v_max(self) -> float:
        """float: the speed limit of the blow-up check (0.1 R_min per step)."""
        return float(self.params[P_VMAX])

    @property
    def max_overlap(self) -> float:
        """float: the overlap limit, in units of the smaller radius."""
        return float(self.params[P_MAXOVL])


@ti.func
def box_lengths(m: ti.template()):
    """(L_x, L_y)."""
    return m.params[P_LX], m.params[P_LY]


@ti.func
def contact_law(m: ti.template()):
    """The pair law's coefficients (:class:`~taichi_gran.engine.contacts.ContactLaw` order)."""
    return m.params[P_KN], m.params[P_KT], m.params[P_GN], m.params[P_GT], m.params[P_MU], m.params[P_DT]


@ti.func
def plate_law(m: ti.template()):
    """(k_t, γ_t, μ_s, g, Δt) of the plate."""
    return m.params[P_PKT], m.params[P_PGT], m.params[P_PMU], m.params[P_PG], m.params[P_DT]


@ti.func
def step_limits(m: ti.template()):
    """(Δt, (skin/2)², (candidate skin/2)², v_max²): the per-step limits."""
    return (m.params[P_DT], 0.25 * m.params[P_SKIN] * m.params[P_SKIN],
            0.25 * m.params[P_CSKIN] * m.params[P_CSKIN], m.params[P_VMAX] * m.params[P_VMAX])


@ti.func
def skin(m: ti.template()):
    """The Verlet skin."""
    return m.params[P_SKIN]


@ti.func
def candidate_skin(m: ti.template()):
    """The inner (contact-candidate) skin."""
    return m.params[P_CSKIN]


@ti.func
def max_overlap(m: ti.template()):
    """The overlap limit in units of the smaller radius."""
    return m.params[P_MAXOVL]


@ti.func
def drive_force(m: ti.template(), t: ti.f64) -> ti.f64:
    """F0 sin(ωt) + F_c, in float64 whatever the precision: ω t grows to ~1e6 over a long run."""
    return m.F0 * ti.sin(m.omega * t) + m.Fc


__all__ = ["ModelArrays", "ContactLaw", "N_PARAMS", "box_lengths", "contact_law", "plate_law", "step_limits",
           "skin", "candidate_skin", "max_overlap", "drive_force"]
