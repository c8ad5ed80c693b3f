"""Contact laws as Taichi functions, shared by every step structure (serial CPU, parallel/GPU).

The pair law is LAMMPS ``pair_style gran/hooke/history`` operation for operation
(``src/GRANULAR/pair_gran_hooke_history.cpp``; see ``docs/force-law.md``), written
for 2D (z = 0, only ω_z and τ_z), so that our trajectories agree with LAMMPS to round-off.
For a pair (i, j) with del = x_i − x_j, r = |del|, n = del/r, δ = R_i + R_j − r > 0,
m_eff = m_i m_j/(m_i + m_j):

* normal:      F_n = (k_n δ − m_eff γ_n v_n) n
* tangential:  ξ += v_tr Δt, then ξ −= (ξ·n) n  (history spring, projected, not rescaled);
               F_t = −k_t ξ − m_eff γ_t v_tr,  v_tr = v_t − (R_i ω_i + R_j ω_j) ẑ × n
* Coulomb:     |F_t| ≤ μ |k_n δ − m_eff γ_n v_n|; on the cap ξ is rescaled so that
               −k_t ξ − m_eff γ_t v_tr equals the capped force (spring and damping together).
* torque:      τ_i = τ_j = −R n × F_t (full radii as lever arms).

The plate law (surface system) is the same tangential law against an infinitely heavy
plate (m_eff = m) with a fixed normal load m g.
"""
from typing import Any, NamedTuple

import taichi as ti

vec2 = ti.math.vec2


class ContactLaw(NamedTuple):
    """The pair law's coefficients (scalars in the state's precision), one ``ti.template()``."""

    kn: Any  #: normal stiffness k_n
    kt: Any  #: tangential stiffness k_t
    gamma_n: Any  #: normal damping γ_n (per unit m_eff)
    gamma_t: Any  #: tangential damping γ_t (per unit m_eff)
    mu: Any  #: Coulomb friction coefficient μ
    dt: Any  #: time step Δt (the history increment v_tr Δt)


@ti.func
def pair_force(d: vec2, rsq, vi: vec2, vj: vec2, wi, wj, ri, rj, meff, xi: vec2, law: ti.template(),
               update_history: ti.template(), friction: ti.template()):
    """Force on i from j for one touching pair (caller checks r² < (R_i+R_j)²).

    Args:
        d: del = x_i − x_j (minimum image); rsq = d·d.
        vi, vj, wi, wj: velocities and ω_z (half-step values inside a step).
        ri, rj: radii; meff: m_i m_j/(m_i + m_j) (the caller may cache it per list entry).
        xi: the stored tangential history ξ of the pair (owner i's sign convention).
        law: the coefficients (:class:`ContactLaw`).
        update_history: static; 0 during setup (LAMMPS ``shearupdate`` off), 1 in a step.
        friction: static; 0 drops the whole tangential part (μ = 0 gives F_t ≡ 0 in LAMMPS too),
            1 has no tangential damping (γ_t = 0, the paper's case: the terms in γ_t are exactly
            zero, so leaving them out changes no bit and saves ~7 % of a step), 2 the full law.

    Returns:
        (F, tor3, xi_new): force on i (−F on j), τ_z contribution per unit radius
        (τ_i −= R_i·tor3, τ_j −= R_j·tor3), and the updated history.
    """
    kn, kt, gamma_n, gamma_t, mu, dt = law
    r = ti.sqrt(rsq)
    rinv = 1.0 / r
    rsqinv = 1.0 / rsq
    vr = vi - vj
    vnnr = vr[0] * d[0] + vr[1] * d[1]
    damp = meff * gamma_n * vnnr * rsqinv
    ccel = kn * (ri + rj - r) * rinv - damp
    fs = vec2(0.0, 0.0)
    tor3 = 0.0 * r
    xi_new = xi
    if ti.static(friction):
        vn = vec2(d[0] * vnnr * rsqinv, d[1] * vnnr * rsqinv)
        vt = vr - vn
        wr3 = (ri * wi + rj * wj) * rinv
        # LAMMPS: vtr1 = vt1 - (delz*wr2 - dely*wr3), vtr2 = vt2 - (delx*wr3 - delz*wr1), z terms are 0.
        vtr = vec2(vt[0] + d[1] * wr3, vt[1] - d[0] * wr3)
        if ti.static(update_history):
            xi_new = xi_new + vtr * dt
        shrmag2 = xi_new.dot(xi_new)  # LAMMPS tests shrmag = sqrt(.) != 0: the same as shrmag² != 0
        rsht = (xi_new[0] * d[0] + xi_new[1] * d[1]) * rsqinv
        if ti.static(update_history):
            xi_new = xi_new - rsht * d
        fs = (-kt) * xi_new  # = −(k_t ξ) bit for bit: rounding is symmetric in the sign
        if ti.static(friction == 2):
            fsum = kt * xi_new + meff * gamma_t * vtr
            fs = vec2(-fsum[0], -fsum[1])
        fs2 = fs.dot(fs)
        fn = mu * ti.abs(ccel * r)
        # LAMMPS caps where sqrt(fs²) > fn. Far below the cap (fs² < fn² (1 − 10⁻¹²): sqrt(fs²) < fn by ~10⁴ ulp,
        # beyond any rounding) that is false, so the sqrt is only taken near or on the cap: the same decision
        # and the same bits, one sqrt fewer for almost every contact, unless fn² overflows (|F_n| > 1e154) or
        # is subnormal (|F_n| < 1e-154). NaN fails both tests, as in LAMMPS.
        if fs2 > (fn * fn) * (1.0 - 1e-12):
            fsmag = ti.sqrt(fs2)
            if fsmag > fn:
                if shrmag2 != 0.0:
                    if ti.static(friction == 2):
                        xi_new = (fn / fsmag) * (xi_new + meff * gamma_t * vtr / kt) - meff * gamma_t * vtr / kt
                    else:
                        xi_new = (fn / fsmag) * xi_new
                    fs = fs * (fn / fsmag)
                else:
                    fs = vec2(0.0, 0.0)
        tor3 = rinv * (d[0] * fs[1] - d[1] * fs[0])
    force = vec2(d[0] * ccel, d[1] * ccel)
    if ti.static(friction):
        force = vec2(d[0] * ccel + fs[0], d[1] * ccel + fs[1])
    # (without friction F_t is no term at all: adding a constant +0 would be kept or dropped as the compiler
    # folds it, and the sign of a zero F with it; the sums of f start at +0, where ±0 adds nothing either way)
    return force, tor3, xi_new


#: touching pairs per :func:`pair_force_lanes` call: four float64 lanes fill a 256-bit AVX register
LANES = 4


@ti.func
def lanes_of(value):
    """A ti.Vector of LANES copies of ``value``."""
    return ti.Vector([value for _ in ti.static(range(LANES))])


@ti.func
def pair_force_lanes(dx, dy, vrx, vry, wi, wj, ri, rj, meff, hx, hy, law: ti.template(),
                     update_history: ti.template(), friction: ti.template()):
    """:func:`pair_force` for LANES touching pairs at once, each argument a ti.Vector over the pairs.

    Args:
        dx, dy: del = x_i − x_j per pair (its two components); vrx, vry: v_i − v_j.
        wi, wj, ri, rj, meff, hx, hy: ω_z, R, m_eff and the history ξ (components) per pair.
        law, update_history, friction: as :func:`pair_force`.

    Returns:
        (F_x, F_y, tor3, ξ_x, ξ_y, r²) per pair.

    Each lane does :func:`pair_force`'s operations in its order, so each lane's result is
    :func:`pair_force`'s to the bit (``tests/test_contacts.py``). Kernels compiled with
    ``real_matrix_scalarize`` off (the CPU, :mod:`taichi_gran._taichi`) keep a ti.Vector as an LLVM
    vector: one AVX instruction does four pairs' square roots, divisions and products. What is not
    written as in :func:`pair_force`:

    * the Coulomb cap is a select per lane instead of a branch, with √(F_t²) taken in every lane; the
      decision is :func:`pair_force`'s, pre-test included (F_t² > F_n² (1 − 10⁻¹²) and √(F_t²) > F_n),
      which differs from √(F_t²) > F_n alone only where F_n² overflows or is subnormal;
    * |ccel·r| and −(k_t ξ + m_eff γ_t v_tr) are taken lane by lane, and −(k_t ξ) is written (−k_t)·ξ
      (the same bits: rounding is symmetric in the sign): Taichi 1.7 fails to compile ``ti.abs``, the
      unary minus and ``ti.cast`` of a comparison on a vector.
    """
    kn, kt, gamma_n, gamma_t, mu, dt = law
    rsq = dx * dx + dy * dy
    r = ti.sqrt(rsq)
    rinv = 1.0 / r
    rsqinv = 1.0 / rsq
    vnnr = vrx * dx + vry * dy
    damp = meff * gamma_n * vnnr * rsqinv
    ccel = kn * (ri + rj - r) * rinv - damp
    fsx = lanes_of(0.0)
    fsy = lanes_of(0.0)
    tor3 = 0.0 * r
    if ti.static(friction):
        vtx = vrx - dx * vnnr * rsqinv
        vty = vry - dy * vnnr * rsqinv
        wr3 = (ri * wi + rj * wj) * rinv
        vtrx = vtx + dy * wr3
        vtry = vty - dx * wr3
        if ti.static(update_history):
            hx = hx + vtrx * dt
            hy = hy + vtry * dt
        shrmag2 = hx * hx + hy * hy
        rsht = (hx * dx + hy * dy) * rsqinv
        if ti.static(update_history):
            hx = hx - rsht * dx
            hy = hy - rsht * dy
        fsx = (-kt) * hx
        fsy = (-kt) * hy
        if ti.static(friction == 2):
            sx = kt * hx + meff * gamma_t * vtrx
            sy = kt * hy + meff * gamma_t * vtry
            for k in ti.static(range(LANES)):  # (a vector's unary minus does not compile)
                fsx[k] = -sx[k]
                fsy[k] = -sy[k]
        fs2 = fsx * fsx + fsy * fsy
        ccel_r = ccel * r
        fn = lanes_of(0.0)
        for k in ti.static(range(LANES)):
            fn[k] = mu * ti.abs(ccel_r[k])
        fsmag = ti.sqrt(fs2)
        capped = (fs2 > (fn * fn) * (1.0 - 1e-12)) & (fsmag > fn)
        rescale = capped & (shrmag2 != 0.0)  # capped with ξ = 0 (setup only): F_t = 0 instead
        scale = fn / fsmag
        if ti.static(friction == 2):
            hx = ti.select(rescale, scale * (hx + meff * gamma_t * vtrx / kt) - meff * gamma_t * vtrx / kt, hx)
            hy = ti.select(rescale, scale * (hy + meff * gamma_t * vtry / kt) - meff * gamma_t * vtry / kt, hy)
        else:
            hx = ti.select(rescale, scale * hx, hx)
            hy = ti.select(rescale, scale * hy, hy)
        fsx = ti.select(capped, ti.select(rescale, fsx * scale, 0.0), fsx)
        fsy = ti.select(capped, ti.select(rescale, fsy * scale, 0.0), fsy)
        tor3 = rinv * (dx * fsy - dy * fsx)
        return dx * ccel + fsx, dy * ccel + fsy, tor3, hx, hy, rsq
    return dx * ccel, dy * ccel, tor3, hx, hy, rsq  # (as in pair_force: no F_t to add)


@ti.func
def plate_force(v: vec2, m, xi: vec2, kt, gamma_t, mu, g, dt, update_history: ti.template()):
    """Tangential plate contact of one particle (surface system), updating its history.

    The plate is infinitely heavy (m_eff = m) and carries the normal load N = m g, so
    the Coulomb limit is μ_s m g. In 2D ω_z does not move the bottom contact point: the
    plate resists sliding only. Same increment/cap/rescale rules as :func:`pair_force`.

    Returns:
        (F, xi_new): the plate force on the particle and the updated history.
    """
    xi_new = xi
    if ti.static(update_history):
        xi_new = xi + v * dt
    shrmag2 = xi_new.dot(xi_new)
    fsum = kt * xi_new + m * gamma_t * v
    fs = vec2(-fsum[0], -fsum[1])  # (a vector's unary minus: see lanes)
    fsmag = ti.sqrt(fs.dot(fs))
    fn = mu * m * g
    if fsmag > fn:
        if shrmag2 != 0.0:
            xi_new = (fn / fsmag) * (xi_new + m * gamma_t * v / kt) - m * gamma_t * v / kt
            fs = fs * (fn / fsmag)
        else:
            fs = vec2(0.0, 0.0)
    return fs, xi_new
