"""Pair law: analytic binary collisions, Coulomb stick/slip against a NumPy oracle,
periodic boundaries and the contact-history bookkeeping."""
import math

import numpy as np
import pytest
import taichi as ti

from taichi_gran.engine.contacts import LANES, ContactLaw, pair_force, pair_law

KN, GN = 1000.0, 0.5
# tolerances of float64 round-off (in float32 a step of Δt = 1e-5 moves a disk near x = 6 by ~10 ulp only)
FLOAT64 = pytest.mark.only_on(fp="float64", reason="tolerances at float64 round-off")


def m_sphere(r):
    return 4.0 * math.pi / 3.0 * r ** 3


@FLOAT64
@pytest.mark.parametrize("ra,rb", [(0.5, 0.5), (0.5, 0.7), (0.7, 0.7)])
def test_head_on_collision_restitution_and_contact_time(ra, rb, scene_factory, sim_factory):
    """Damped spring k_n δ − m_eff γ_n δ̇: e = exp(−βπ/ω), t_c = π/ω, β = γ_n/2, ω² = k_n/m_eff − β².

    With Δt = 1e-5 a contact lasts ≥ 5000 steps; contact onset/end are resolved to one step,
    so e and t_c carry errors O(Δt/t_c) ≈ 2e-4 relative at most; we allow 5e-4.
    """
    scene = scene_factory(box=(12.0, 12.0), integration={"dt": 1e-5, "skin": 0.1}, contact={"kn": KN, "gamma_n": GN})
    sp = [0 if ra == 0.5 else 1, 0 if rb == 0.5 else 1]
    v0 = 0.5
    x = [[6.0 - ra - 0.01, 6.0], [6.0 + rb + 0.01, 6.0]]
    sim = sim_factory(x, [[v0, 0.0], [-v0, 0.0]], sp, scene)
    ma, mb = m_sphere(ra), m_sphere(rb)
    meff = ma * mb / (ma + mb)
    beta = GN / 2
    omega = math.sqrt(KN / meff - beta ** 2)
    e_exact, tc_exact = math.exp(-beta * math.pi / omega), math.pi / omega
    # step through the collision, recording when the disks touch
    touching = []
    for _ in range(300):
        sim.advance(50)
        xs = sim.state.unwrapped_positions()
        touching.append(np.linalg.norm(xs[1] - xs[0]) < ra + rb)
    v = sim.state.velocities()
    e = (v[1, 0] - v[0, 0]) / (2 * v0)
    tc = sum(touching) * 50 * 1e-5
    assert e == pytest.approx(e_exact, rel=5e-4)
    # t_c sampled every 50 steps: ±1 sample = 5e-4 absolute
    assert tc == pytest.approx(tc_exact, abs=6e-4)
    # the test tells the conventions apart: damping γ_n v_n without m_eff would give (0.9526 for small-small)
    beta_wrong = GN / (2 * meff)
    e_wrong = math.exp(-beta_wrong * math.pi / math.sqrt(KN / meff - beta_wrong ** 2))
    assert abs(e_exact - e_wrong) > 10 * 5e-4 * e_exact


# ---------------------------------------------------------------- stick / slip, kernel vs oracle
@ti.kernel
def _pair_kernel(inp: ti.types.ndarray(), out: ti.types.ndarray(), update: ti.template()):
    for c in range(inp.shape[0]):
        d = ti.math.vec2(inp[c, 0], inp[c, 1])
        F, tor3, xi = pair_force(d, d.dot(d), ti.math.vec2(inp[c, 2], inp[c, 3]),
                                 ti.math.vec2(inp[c, 4], inp[c, 5]), inp[c, 6], inp[c, 7], inp[c, 8], inp[c, 9],
                                 inp[c, 10] * inp[c, 11] / (inp[c, 10] + inp[c, 11]),
                                 ti.math.vec2(inp[c, 12], inp[c, 13]),
                                 ti.static(ContactLaw(inp[c, 14], inp[c, 15], inp[c, 16], inp[c, 17], inp[c, 18],
                                                      inp[c, 19])), update, 2)
        out[c, 0], out[c, 1], out[c, 2], out[c, 3], out[c, 4] = F[0], F[1], tor3, xi[0], xi[1]


def oracle_pair(d, vi, vj, wi, wj, ri, rj, mi, mj, xi, kn, kt, gn, gt, mu, dt, update=True):
    """gran/hooke/history for one pair, written plainly from docs/force-law.md."""
    r = np.linalg.norm(d)
    n = d / r
    meff = mi * mj / (mi + mj)
    vr = vi - vj
    vn = (vr @ n) * n
    fn_vec = (kn * (ri + rj - r) - meff * gn * (vr @ n)) * n
    vt = vr - vn
    vtr = vt - (ri * wi + rj * wj) * np.array([-n[1], n[0]])  # ẑ × n = (−n_y, n_x)
    xi = np.array(xi, float)
    if update:
        xi = xi + vtr * dt
    shrmag = np.linalg.norm(xi)
    if update:
        xi = xi - (xi @ n) * n
    ft = -kt * xi - meff * gt * vtr
    cap = mu * abs(kn * (ri + rj - r) - meff * gn * (vr @ n))
    if np.linalg.norm(ft) > cap:
        if shrmag != 0:
            s = cap / np.linalg.norm(ft)
            xi = s * (xi + meff * gt * vtr / kt) - meff * gt * vtr / kt
            ft = ft * s
        else:
            ft = 0 * ft
    tor = n[0] * ft[1] - n[1] * ft[0]  # (n × F_t)_z
    return fn_vec + ft, tor, xi


def random_touching_pair(rng):
    """Radii, del (overlap 0.01–5 % of R_i + R_j, any direction) and a tangential history ξ of one pair."""
    ri, rj = rng.choice([0.5, 0.7], 2)
    r = (ri + rj) * rng.uniform(0.95, 0.9999)
    ang = rng.uniform(0, 2 * np.pi)
    d = r * np.array([np.cos(ang), np.sin(ang)])
    xi = rng.normal(0, 10 ** rng.uniform(-4, -0.5)) * np.array([-d[1], d[0]]) / r
    return ri, rj, d, xi


@FLOAT64
def test_pair_law_matches_numpy_oracle_in_stick_and_slip(rng, taichi_init):
    """Random touching pairs: force, torque and history agree with the oracle to round-off;
    in stick |F_t| < μ|F_n| and the spring is −k_t ξ; in slip |F_t| = μ|F_n| exactly."""
    ncase = 400
    inp = np.zeros((ncase, 20))
    for c in range(ncase):
        ri, rj, d, xi = random_touching_pair(rng)
        inp[c] = [*d, *rng.normal(0, 1, 2), *rng.normal(0, 1, 2), *rng.normal(0, 2, 2), ri, rj,
                  m_sphere(ri), m_sphere(rj), *xi, KN, 2 / 7 * KN, GN, rng.choice([0.0, 2.0]), 0.5, 1e-3]
    out = np.zeros((ncase, 5))
    _pair_kernel(inp, out, 1)
    n_stick = n_slip = 0
    for c in range(ncase):
        a = inp[c]
        F, tor, xi = oracle_pair(a[0:2], a[2:4], a[4:6], a[6], a[7], a[8], a[9], a[10], a[11], a[12:14], *a[14:20])
        np.testing.assert_allclose(out[c, :2], F, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(out[c, 2], tor, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(out[c, 3:5], xi, rtol=1e-10, atol=1e-15)
        d = a[0:2]
        n = d / np.linalg.norm(d)
        fn = F @ n
        ft = F - fn * n
        if np.linalg.norm(ft) < 0.5 * abs(fn) * (1 - 1e-9):
            n_stick += 1
            if a[17] == 0.0:  # no tangential damping: the force is the spring alone
                np.testing.assert_allclose(ft, -a[15] * out[c, 3:5], rtol=1e-9, atol=1e-12)
        else:
            n_slip += 1
            assert np.linalg.norm(ft) == pytest.approx(0.5 * abs(fn), rel=1e-12)
    assert n_stick > 50 and n_slip > 50  # both regimes were exercised


@FLOAT64
def test_sliding_contact_sticks_below_and_slides_at_coulomb_limit(taichi_init):
    """A resting contact with overlap 0.01 (F_n = 10) and a stored tangential spring ξ: inside the
    Coulomb cone (|k_t ξ| = ½ μF_n) the force is the spring −k_t ξ; at 3× the cone the force is capped
    at μ F_n and ξ rescaled onto the cone (|ξ| = μF_n/k_t). Evaluated without a history increment."""
    ri = rj = 0.5
    m = m_sphere(0.5)
    d = np.array([0.99, 0.0])  # overlap 0.01 → F_n = 10
    kt = 2 / 7 * KN
    inp = np.zeros((2, 20))
    for c, xi_t in enumerate([0.5 * 10 * 0.5 / kt, 3.0 * 10 * 0.5 / kt]):  # half of, and 3× the cone
        inp[c] = [*d, 0, 0, 0, 0, 0, 0, ri, rj, m, m, 0, xi_t, KN, kt, 0.0, 0.0, 0.5, 1e-3]
    out = np.zeros((2, 5))
    _pair_kernel(inp, out, 0)
    assert out[0, 1] == pytest.approx(-kt * inp[0, 13], rel=1e-14)  # stick: spring force
    assert abs(out[1, 1]) == pytest.approx(0.5 * 10.0, rel=1e-12)  # slide: μ F_n
    assert abs(out[1, 4]) == pytest.approx(0.5 * 10.0 / kt, rel=1e-12)  # ξ rescaled onto the cone


# ---------------------------------------------------------------- the pair law on LANES pairs at once
@ti.kernel
def _pairs_one_by_one_and_in_lanes(inp: ti.types.ndarray(), one: ti.types.ndarray(), lanes: ti.types.ndarray(),
                                   kn: float, kt: float, gn: float, gt: float, mu: float, dt: float,
                                   update: ti.template(), friction: ti.template(), scalarized: ti.template()):
    # (``scalarized`` only makes a kernel of its own for each compile option, see the test)
    law = ti.static(ContactLaw(kn, kt, gn, gt, mu, dt))
    for c in range(inp.shape[0]):
        d = ti.math.vec2(inp[c, 0], inp[c, 1])
        F, tor3, xi = pair_force(d, d.dot(d), ti.math.vec2(inp[c, 2], inp[c, 3]), ti.math.vec2(inp[c, 4], inp[c, 5]),
                                 inp[c, 6], inp[c, 7], inp[c, 8], inp[c, 9], inp[c, 10],
                                 ti.math.vec2(inp[c, 11], inp[c, 12]), law, update, friction)
        one[c, 0], one[c, 1], one[c, 2], one[c, 3], one[c, 4], one[c, 5] = F[0], F[1], tor3, xi[0], xi[1], d.dot(d)
    for q in range(inp.shape[0] // LANES):
        a = [ti.Vector([inp[LANES * q + k, col] for k in ti.static(range(LANES))]) for col in ti.static(range(13))]
        rsq = a[0] * a[0] + a[1] * a[1]
        out = pair_law(a[0], a[1], rsq, a[2] - a[4], a[3] - a[5], a[6], a[7], a[8], a[9], a[10], a[11], a[12],
                       law, update, friction, LANES)
        for k in ti.static(range(LANES)):
            for col in ti.static(range(5)):
                lanes[LANES * q + k, col] = out[col][k]
            lanes[LANES * q + k, 5] = rsq[k]


@FLOAT64
@pytest.mark.parametrize("scalarized", [False, True], ids=["vectors", "scalarized"])
@pytest.mark.parametrize("friction", [0, 1, 2])
@pytest.mark.parametrize("update", [0, 1])
def test_pair_law_in_lanes_gives_the_bits_of_one_pair_at_a_time(friction, update, scalarized, rng, taichi_init):
    """pair_law in lanes (four pairs per vector instruction) against pair_force pair by pair, bit for bit:
    pairs that stick, slide on the Coulomb cap, have ξ = 0 on the cap (setup: F_t = 0), a zero normal
    force (F_n = 0: any F_t is capped), F_n² overflowing or subnormal (where the cap's pre-test decides) and
    non-finite inputs (NaN, coincident centres), lanes mixed.
    Compiled as LLVM vectors (the CPU's setting) and with Taichi's default, every vector split into
    scalars (the GPU's)."""
    cfg = ti.lang.impl.current_cfg()
    ncase = LANES * 400
    inp = np.zeros((ncase, 13))
    for c in range(ncase):
        ri, rj, d, xi = random_touching_pair(rng)
        mi, mj = m_sphere(ri), m_sphere(rj)
        inp[c] = [*d, *rng.normal(0, 1, 2), *rng.normal(0, 1, 2), *rng.normal(0, 2, 2), ri, rj, mi * mj / (mi + mj),
                  *xi]
        kind = rng.integers(10)
        if kind == 0:  # ξ = 0 (on the cap only through the damping, γ_t > 0)
            inp[c, 11:13] = 0.0
        elif kind == 1:  # touching exactly: δ = 0, and no normal velocity: F_n = 0
            inp[c, 0:2] = (ri + rj) * np.array([1.0, 0.0])
            inp[c, 2:6] = [0.0, 0.3, 0.0, 0.0]
        elif kind == 2:
            inp[c, rng.integers(13)] = np.nan
        elif kind == 3:  # coincident centres: r = 0
            inp[c, 0:2] = 0.0
        elif kind == 4:  # F_n² and F_t² overflow to inf: the cap's pre-test decides (not capped)
            inp[c, 2] = 1e160 * np.sign(inp[c, 0])
            inp[c, 11:13] *= 1e165
        elif kind == 5:  # F_n² subnormal: δ = 0 and a tiny normal velocity, a tiny history
            inp[c, 0:2] = (ri + rj) * np.array([1.0, 0.0])
            inp[c, 2:6] = [1e-158, 0.0, 0.0, 0.0]
            inp[c, 6:8] = 0.0
            inp[c, 11:13] = [0.0, 1e-159 * rng.uniform(0.5, 2.0)]
    one, lanes = np.zeros((ncase, 6)), np.zeros((ncase, 6))
    was = cfg.real_matrix_scalarize
    cfg.real_matrix_scalarize = scalarized or was  # read when the kernel is compiled, i.e. at its first call
    try:
        _pairs_one_by_one_and_in_lanes(inp, one, lanes, KN, 2 / 7 * KN, GN, 1.7 if friction == 2 else 0.0, 0.5,
                                       1e-3, update, friction, int(scalarized))
    finally:
        cfg.real_matrix_scalarize = was
    # the same bits (−0 and +0 told apart), NaN where the other is NaN: the sign of a NaN made by arithmetic is
    # not IEEE's to say, and follows whichever operand order the compiler picks (it differs in the scalarized form)
    nan = np.isnan(one)
    assert np.array_equal(nan, np.isnan(lanes))
    assert np.array_equal(one.view(np.uint64)[~nan], lanes.view(np.uint64)[~nan])
    # every regime was there (with friction: sticking and capped finite pairs)
    finite = np.isfinite(one).all(axis=1)
    assert finite.sum() > ncase // 2 and (~finite).sum() > ncase // 20
    if friction:
        with np.errstate(all="ignore"):  # the NaN, the overflowing and the subnormal pairs
            d = inp[:, 0:2]
            fn = np.abs(np.einsum("ij,ij->i", one[:, 0:2], d)) / np.linalg.norm(d, axis=1)
            ft = np.linalg.norm(one[:, 0:2] - (np.einsum("ij,ij->i", one[:, 0:2], d) / one[:, 5])[:, None] * d,
                                axis=1)
            on_cap = finite & (fn > 0) & np.isclose(ft, 0.5 * fn, rtol=1e-9)
            inside = finite & (ft < 0.5 * fn * (1 - 1e-6))
        assert on_cap.sum() > 50 and inside.sum() > 50


def _collision_pair(scene_factory, sim_factory, shift):
    scene = scene_factory(box=(10.0, 10.0), contact={"kn": KN, "gamma_n": GN, "mu": 0.5})
    x = np.array([[1.0, 5.0], [1.95, 5.3]])
    x[:, 0] = (x[:, 0] + shift) % 10.0
    sim = sim_factory(x, [[1.0, 0.2], [-1.0, 0.0]], [0, 0], scene, w=[3.0, -1.0])
    sim.run(steps=300)
    return sim.state


@FLOAT64
def test_collision_across_periodic_boundary_equals_interior_collision(scene_factory, sim_factory):
    """The same oblique frictional collision in the middle of the box and across x = 0 gives the
    same velocities and spins (to round-off) and positions differing by the shift."""
    a = _collision_pair(scene_factory, sim_factory, 4.0)
    # disk 0 starts at x = 9.5, disk 1 at 0.45: they meet across the edge
    b = _collision_pair(scene_factory, sim_factory, -1.5)
    np.testing.assert_allclose(b.velocities(), a.velocities(), atol=1e-12)
    np.testing.assert_allclose(b.angular_velocities(), a.angular_velocities(), atol=1e-12)
    shift = b.unwrapped_positions() - a.unwrapped_positions() - [-5.5, 0.0]
    np.testing.assert_allclose(shift - 10.0 * np.round(shift / 10.0), 0.0, atol=1e-12)  # equal modulo the box
    assert np.any(a.angular_velocities() != [3.0, -1.0])  # friction acted


def _drifting_contact(scene_factory, sim_factory, x0):
    """A slow oblique collision (~500 steps) of two disks side by side along x that drift along x at ~2
    while in contact, so that the pair straddles x = L for a while; returns, every 20 steps, the
    velocities, unwrapped positions, number of contacts, whether the pair straddles the edge
    (one disk wrapped, the other not) and the rebuilds so far."""
    scene = scene_factory(box=(10.0, 10.0), contact={"kn": 10.0, "gamma_n": 0.0, "mu": 0.5})
    sim = sim_factory([[x0, 5.0], [x0 + 1.0, 5.1]], [[2.1, 0.0], [1.9, 0.0]], [0, 0], scene, sort=False)
    states = []
    for _ in range(40):
        sim.advance(20)
        st = sim.state
        states.append((st.velocities().copy(), st.unwrapped_positions().copy(), len(st.contact_pairs()[0]),
                       int(st.image[0, 0] != st.image[1, 0]), sim.rebuilds))
    return states


@FLOAT64
def test_contact_carried_across_the_periodic_edge_through_rebuilds(scene_factory, sim_factory):
    """A contact that lasts while both disks cross x = L, through list rebuilds that wrap their
    positions, gives the same motion as the same contact inside the box. The pair loop takes the
    pair's periodic image from the candidate gather, not from rounding every step; a shift left
    stale by a wrap would lose (or misplace) the contact by L."""
    inside = _drifting_contact(scene_factory, sim_factory, 3.0)
    edge = _drifting_contact(scene_factory, sim_factory, 8.9)
    straddling = [k for k in range(1, 40) if edge[k][2] and edge[k][3] and edge[k][4] > edge[k - 1][4]]
    assert straddling, "a rebuild must leave the touching pair straddling the edge"
    assert sum(s[2] for s in edge) >= 15  # touching in at least 15 of the 40 samples
    for (va, xa, ca, _, _), (vb, xb, cb, _, _) in zip(inside, edge):
        assert ca == cb
        np.testing.assert_allclose(vb, va, atol=1e-12)
        np.testing.assert_allclose(xb - xa, [[5.9, 0.0], [5.9, 0.0]], atol=1e-12)
    assert abs(edge[-1][0][0, 1]) > 0.01  # the oblique collision gave the disks y velocities


def test_contact_history_antisymmetric_and_cleared_on_separation(scene_factory, sim_factory):
    """Swapping which particle owns the pair (internal order) negates the stored ξ and leaves
    the trajectory bit-identical; once the disks separate the history is zero."""
    scene = scene_factory(box=(10.0, 10.0), contact={"kn": KN, "gamma_n": GN, "mu": 1.0})
    x = [[4.6, 5.0], [5.4, 5.1]]
    v = [[0.0, 1.0], [0.0, -1.0]]
    a = sim_factory(x, v, [0, 0], scene, sort=False)
    b = sim_factory(x[::-1], v[::-1], [0, 0], scene, sort=False)  # same pair, reversed ownership
    a.advance(20)
    b.advance(20)
    (pa,), (ha,) = a.state.contact_pairs()
    (pb,), (hb,) = b.state.contact_pairs()
    assert np.linalg.norm(ha) > 1e-6  # a real tangential history
    np.testing.assert_array_equal(hb, -ha)
    np.testing.assert_array_equal(a.state.unwrapped_positions(), b.state.unwrapped_positions()[::-1])
    # run until the disks have separated: the history entry must be cleared
    for _ in range(40):
        a.advance(50)
        if len(a.state.contact_pairs()[0]) == 0:
            break
    assert len(a.state.contact_pairs()[0]) == 0
    st = a.state
    assert np.all(st.nb_hist[:, : st.nb_count.max()] == 0.0)


@pytest.mark.parametrize("integrator", ["velocity_verlet", "euler", "explicit_euler"])
def test_undamped_collision_energy_by_integrator(integrator, scene_factory, sim_factory):
    """γ_n = 0 head-on small–small collision at Δt = 1e-3 (ω₀Δt = 0.062): the symplectic schemes give
    e = 1 to O((ω₀Δt)²) (measured 3e-4; we allow 1e-3); forward Euler multiplies the amplitude by
    √(1 + ω₀²Δt²) per step, i.e. e ≈ exp(π ω₀ Δt / 2) = 1.102 over the contact (within 0.5 %)."""
    scene = scene_factory(box=(12.0, 12.0), integration={"integrator": integrator, "skin": 0.1},
                          contact={"kn": KN, "gamma_n": 0.0})
    sim = sim_factory([[5.45, 6.0], [6.55, 6.0]], [[0.5, 0.0], [-0.5, 0.0]], [0, 0], scene)
    sim.advance(600)
    v = sim.state.velocities()
    e = (v[1, 0] - v[0, 0]) / 1.0
    w0 = math.sqrt(KN / (m_sphere(0.5) / 2))
    if integrator == "explicit_euler":
        assert e == pytest.approx(math.exp(math.pi * w0 * 1e-3 / 2), rel=0.005)
    else:
        assert e == pytest.approx(1.0, abs=1e-3)
