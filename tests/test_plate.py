"""The surface system: a particle on a frictional plate (normal load m g, Coulomb limit μ_s m g)."""
import math

import numpy as np
import pytest


M = 4 * math.pi / 3 * 0.5 ** 3  # small particle, ρ = 1
MU_S, G, KT, GT = 1.0, 1.0, 2 / 7 * 1000.0, 5.0
FRICTION = MU_S * M * G  # sliding threshold μ_s m g
# tolerances of float64 round-off (float32 resolves positions near 5 to 5e-7 only)
FLOAT64 = pytest.mark.only_on(fp="float64", reason="tolerances at float64 round-off")


def plate_scene(scene_factory, **drive):
    return scene_factory(species=[{"name": "s", "radius": 0.5, "driven": True, "plate": True}],
                         plate={"mu": MU_S, "g": G, "gamma_t": GT}, drive=drive, output={"tracers": [0]})


def run_tracer(sim_factory, scene, steps, x0=(5.0, 5.0)):
    sim = sim_factory([list(x0)], [[0.0, 0.0]], [0], scene)
    buf = np.zeros((steps, 1, 4))
    sim.advance(steps, buf)
    return sim, buf[:, 0]


@FLOAT64
def test_constant_force_below_threshold_sticks_with_elastic_deflection(scene_factory, sim_factory):
    """F = 0.5 μ_s m g: after the transient (the plate spring rings at √(k_t/m) and decays as
    e^{−γ_t t/2}: e^{−25} after 10 periods) the particle rests at y0 + F/k_t, the plate spring's
    static deflection, and does not creep: unchanged to 1e-12 over the next 5 periods."""
    F = 0.5 * FRICTION
    sim, tr = run_tracer(sim_factory, plate_scene(scene_factory, F0=0.0, Fc=F), 15000)
    y = tr[:, 1]
    assert y[10000] - 5.0 == pytest.approx(F / KT, rel=1e-6)
    np.testing.assert_allclose(y[10000:], y[10000], rtol=0, atol=1e-12)


@FLOAT64
def test_constant_force_above_threshold_slides_with_coulomb_acceleration(scene_factory, sim_factory):
    """F = 2 μ_s m g: the particle slides with a = (F − μ_s m g)/m (the cap holds the plate force at
    μ_s m g exactly once sliding, so the velocity slope matches to round-off)."""
    F = 2.0 * FRICTION
    _, tr = run_tracer(sim_factory, plate_scene(scene_factory, F0=0.0, Fc=F), 3000)
    v = tr[:, 3]
    a = np.diff(v[1000:]) / 1e-3
    np.testing.assert_allclose(a, (F - FRICTION) / M, rtol=1e-9)


@FLOAT64
def test_sinusoidal_drive_below_threshold_is_the_elastic_spring_response(scene_factory, sim_factory):
    """F0 = 0.8 μ_s m g never overcomes friction: no net slip; the particle follows the linear
    response of the plate spring, amplitude F0/|k_t − mω² + i m γ_t ω| (quasi-static F0/k_t
    enhanced ~8 % by inertia), to 1e-3 (O(Δt) damping delay and the start-up transient)."""
    F0, w = 0.8 * FRICTION, 2 * math.pi
    _, tr = run_tracer(sim_factory, plate_scene(scene_factory, F0=F0), 10000)
    y = tr[5000:, 1]
    amp = (y.max() - y.min()) / 2
    assert amp == pytest.approx(F0 / abs(KT - M * w ** 2 + 1j * M * GT * w), rel=1e-3)
    assert abs(tr[-1, 1] - tr[-1001, 1]) < 1e-9  # periodic: no slip from cycle to cycle


def rigid_plastic(F0, cycles=4, dt=2e-6):
    """Oracle: m ẍ = F0 sin ωt − μ_s m g sgn ẋ while sliding; stuck while |F| ≤ μ_s m g.

    Explicit time stepping with Δt = 2e-6 (O(Δt) error ~1e-5 relative). Returns the slip amplitude
    and the energy dissipated in the last cycle.
    """
    w = 2 * math.pi
    n = int(round(cycles / dt))
    t = np.arange(n) * dt
    F = F0 * np.sin(w * t)
    x = np.empty(n)
    v = 0.0
    xi = 0.0
    for k in range(n):
        if v == 0.0:
            if abs(F[k]) > FRICTION:
                v = dt * (F[k] - math.copysign(FRICTION, F[k])) / M
        else:
            s = math.copysign(1.0, v)
            vn = v + dt * (F[k] / M - s * MU_S * G)
            v = 0.0 if vn * s <= 0 else vn
        xi += v * dt
        x[k] = xi
    last = slice(n - int(round(1 / dt)), n)
    amp = (x[last].max() - x[last].min()) / 2
    diss = FRICTION * np.sum(np.abs(np.diff(x[last])))
    return amp, diss


def _slip_cycle(scene_factory, sim_factory, F0, kt, dt, cycle=2):
    scene = scene_factory(species=[{"name": "s", "radius": 0.5, "driven": True, "plate": True}],
                          plate={"mu": MU_S, "g": G, "gamma_t": GT, "kt": kt}, drive={"F0": F0},
                          output={"tracers": [0]}, integration={"dt": dt})
    spc = scene.steps_per_cycle
    _, tr = run_tracer(sim_factory, scene, (cycle + 1) * spc)
    y, vy = tr[cycle * spc:, 1], tr[cycle * spc:, 3]
    t = np.arange(cycle * spc + 1, (cycle + 1) * spc + 1) * dt
    work = np.sum(F0 * np.sin(2 * math.pi * t) * vy) * dt  # drive work = dissipation over a cycle
    return (y.max() - y.min()) / 2, work


def test_sinusoidal_drive_above_threshold_approaches_rigid_plastic_coulomb(scene_factory, sim_factory):
    """F0 = 4 μ_s m g from rest: the third cycle's slip amplitude and dissipated energy against
    the rigid-plastic Coulomb oracle (same start, same cycle).

    Our plate is elastic-plastic: the history spring k_t must unload by 2 μ_s m g/k_t (3.6e-3 d)
    at each reversal and then rings (√(k_t/m) = 23 /T, Q = √(k_t/m)/γ_t ≈ 5), dissipating more
    through m γ_t v. At the paper's k_t this shifts amplitude and dissipation by several per cent
    (measured 6.7 % and 9.6 %; we allow 12 %), and the shift must shrink as k_t → ∞: at 20 k_t the
    amplitude error falls below half and the dissipation error by a third (measured 1.9 % and 6 %).
    The slip is far beyond the elastic range."""
    F0 = 4.0 * FRICTION
    amp_ref, diss_ref = rigid_plastic(F0, cycles=3, dt=1e-5)
    errs = []
    for kt, dt in ((KT, 1e-3), (20 * KT, 2e-4)):
        amp, work = _slip_cycle(scene_factory, sim_factory, F0, kt, dt)
        errs.append((abs(amp / amp_ref - 1), abs(work / diss_ref - 1)))
        assert amp > 10 * FRICTION / kt
    assert max(errs[0]) < 0.12, errs
    assert errs[1][0] < errs[0][0] / 2 and errs[1][1] < errs[0][1] / 1.5, errs


@FLOAT64
def test_collision_on_plate_changes_momentum_only_by_plate_forces(scene_factory, sim_factory):
    """Two sliding particles collide head-on on the plate (no drag, no drive). At every step the
    total force equals the sum of the plate forces −k_t ξ_i − m_i γ_t v_i(½) (the invariant the
    Coulomb rescale keeps), so pair forces cancel: momentum changes only through the plate."""
    scene = scene_factory(species=[{"name": "s", "radius": 0.5, "plate": True},
                                   {"name": "l", "radius": 0.7, "plate": True}],
                          plate={"mu": MU_S, "g": G, "gamma_t": GT})
    sim = sim_factory([[3.8, 5.0], [5.1, 5.05]], [[3.0, 0.0], [-2.0, 0.0]], [0, 1], scene)
    st = sim.state
    peak_pair = 0.0
    for _ in range(400):
        sim.advance(1)
        v_half = st.v - 0.5 * 1e-3 * st.f / st.mass[:, None]
        plate = -KT * st.plate_hist - (st.mass * GT)[:, None] * v_half
        np.testing.assert_allclose(st.f.sum(axis=0), plate.sum(axis=0), rtol=0, atol=1e-11)
        peak_pair = max(peak_pair, np.abs(st.f - plate).max())
    assert peak_pair > 10 * FRICTION  # the collision did happen
