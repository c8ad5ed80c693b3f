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
    """Force on i from j for one touching pair (caller checks r² < (R_i+R_j)²): :func:`pair_law` on vec2s.

    Args:
        d: del = x_i − x_j (minimum image); rsq = d·d.
        vi, vj, wi, wj: velocities and ω_z (half-step values inside a step).
        ri, rj: radii; meff: m_i m_j/(m_i + m_j) (the caller may cache it per list entry).
        xi: the stored tangential history ξ of the pair (owner i's sign convention).
        law, update_history, friction: as :func:`pair_law`.

    Returns:
        (F, tor3, xi_new): force on i (−F on j), τ_z contribution per unit radius
        (τ_i −= R_i·tor3, τ_j −= R_j·tor3), and the updated history.
    """
    vr = vi - vj
    fx, fy, tor3, hx, hy = pair_law(d[0], d[1], rsq, vr[0], vr[1], wi, wj, ri, rj, meff, xi[0], xi[1], law,
                                    update_history, friction, 0)
    return vec2(fx, fy), tor3, vec2(hx, hy)


#: touching pairs per vector in :func:`pair_law`'s lanes: four float64 lanes fill a 256-bit AVX register
LANES = 4


@ti.func
def lanes_of(value):
    """A ti.Vector of LANES copies of ``value``."""
    return ti.Vector([value for _ in ti.static(range(LANES))])


@ti.func
def lane_by_lane_abs(x, lanes: ti.template()):
    """|x| of a scalar (``lanes`` 0) or of each of ``lanes`` lanes: Taichi 1.7 cannot compile ``ti.abs`` of a
    vector whose matrices are not scalarized (:mod:`taichi_gran._taichi`)."""
    y = x
    if ti.static(lanes):
        for k in ti.static(range(lanes)):
            y[k] = ti.abs(x[k])
    else:
        y = ti.abs(x)
    return y


@ti.func
def lane_by_lane_neg(x, lanes: ti.template()):
    """−x of a scalar or lane by lane (the unary minus of such a vector does not compile either)."""
    y = x
    if ti.static(lanes):
        for k in ti.static(range(lanes)):
            y[k] = -x[k]
    else:
        y = -x
    return y


@ti.func
def pair_law(dx, dy, rsq, vrx, vry, wi, wj, ri, rj, meff, hx, hy, law: ti.template(),
             update_history: ti.template(), friction: ti.template(), lanes: ti.template()):
    """The pair law on components, for one pair (``lanes`` 0: scalars) or for ``lanes`` pairs at once (each
    argument a ti.Vector over the pairs, one pair per lane).

    Args:
        dx, dy: del = x_i − x_j; rsq = dx² + dy²; vrx, vry: v_i − v_j.
        wi, wj, ri, rj, meff, hx, hy: ω_z, R, m_eff and the history ξ (components).
        law: the coefficients (:class:`ContactLaw`).
        update_history: static; 0 during setup (LAMMPS ``shearupdate`` off), 1 in a step.
        friction: static; 0 drops the whole tangential part (μ = 0 gives F_t ≡ 0 in LAMMPS too),
            1 has no tangential damping (γ_t = 0, the paper's case: the terms in γ_t are exactly
            zero, so leaving them out changes no bit and saves ~7 % of a step), 2 the full law.
        lanes: static; 0, or the vectors' length.

    Returns:
        (F_x, F_y, tor3, ξ_x, ξ_y): force on i (−F on j), τ_z per unit radius, the updated history.

    One sequence of operations for both forms, so every lane has the bits of the scalar form
    (``tests/test_contacts.py``). Kernels compiled with ``real_matrix_scalarize`` off (the CPU) keep a
    ti.Vector an LLVM vector: one AVX instruction for four pairs' square roots, divisions and products.
    The forms differ only in how the Coulomb cap is applied: a branch per pair, whose square root is only
    taken near the cap, or a select per lane, with √(F_t²) taken in every lane; the decision is the same.
    """
    kn, kt, gamma_n, gamma_t, mu, dt = law
    r = ti.sqrt(rsq)
    rinv = 1.0 / r
    rsqinv = 1.0 / rsq
    vnnr = vrx * dx + vry * dy
    damp = meff * gamma_n * vnnr * rsqinv
    ccel = kn * (ri + rj - r) * rinv - damp
    fx = dx * ccel  # (without friction F_t is no term at all, not a +0: the sign of a zero F would then
    fy = dy * ccel  # depend on whether the compiler folds the + 0; the sums of f start at +0, where ±0 adds nothing)
    tor3 = 0.0 * r
    if ti.static(friction):
        vtx = vrx - dx * vnnr * rsqinv
        vty = vry - dy * vnnr * rsqinv
        wr3 = (ri * wi + rj * wj) * rinv
        # LAMMPS: vtr1 = vt1 - (delz*wr2 - dely*wr3), vtr2 = vt2 - (delx*wr3 - delz*wr1), z terms are 0.
        vtrx = vtx + dy * wr3
        vtry = vty - dx * wr3
        if ti.static(update_history):
            hx = hx + vtrx * dt
            hy = hy + vtry * dt
        shrmag2 = hx * hx + hy * hy  # LAMMPS tests shrmag = sqrt(.) != 0: the same as shrmag² != 0
        rsht = (hx * dx + hy * dy) * rsqinv
        if ti.static(update_history):
            hx = hx - rsht * dx
            hy = hy - rsht * dy
        fsx = (-kt) * hx  # = −(k_t ξ) bit for bit: rounding is symmetric in the sign
        fsy = (-kt) * hy
        if ti.static(friction == 2):
            fsx = lane_by_lane_neg(kt * hx + meff * gamma_t * vtrx, lanes)
            fsy = lane_by_lane_neg(kt * hy + meff * gamma_t * vtry, lanes)
        fs2 = fsx * fsx + fsy * fsy
        fn = mu * lane_by_lane_abs(ccel * r, lanes)
        # LAMMPS caps where sqrt(fs²) > fn. Far below the cap (fs² < fn² (1 − 10⁻¹²): sqrt(fs²) < fn by ~10⁴ ulp,
        # beyond any rounding) that is false, so the sqrt is only needed near or on the cap: the same decision
        # and the same bits, unless fn² overflows (|F_n| > 1e154) or is subnormal (|F_n| < 1e-154), where this
        # pre-test decides in both forms. NaN fails both tests, as in LAMMPS.
        near = fs2 > (fn * fn) * (1.0 - 1e-12)
        if ti.static(lanes):
            fsmag = ti.sqrt(fs2)
            capped = near & (fsmag > fn)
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
        else:
            if near:
                fsmag = ti.sqrt(fs2)
                if fsmag > fn:
                    if shrmag2 != 0.0:
                        scale = fn / fsmag
                        if ti.static(friction == 2):
                            hx = scale * (hx + meff * gamma_t * vtrx / kt) - meff * gamma_t * vtrx / kt
                            hy = scale * (hy + meff * gamma_t * vtry / kt) - meff * gamma_t * vtry / kt
                        else:
                            hx = scale * hx
                            hy = scale * hy
                        fsx = fsx * scale
                        fsy = fsy * scale
                    else:
                        fsx = 0.0
                        fsy = 0.0
        tor3 = rinv * (dx * fsy - dy * fsx)
        fx = dx * ccel + fsx
        fy = dy * ccel + fsy
    return fx, fy, tor3, hx, hy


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
