"""Many-body dynamics: conservation, a driven disk against the analytic solution, invariance
under the skin and the history-table capacity, LAMMPS agreement, and failure handling."""
import json
import math
import warnings
from pathlib import Path

import h5py
import numpy as np
import pytest

from taichi_gran import Scene, SceneError, Simulation, SimulationError
from taichi_gran._taichi import available_cpus
from taichi_gran.engine.split import SplitEngine

LAMMPS = Path(__file__).parent / "data" / "lammps"
# Tests that take the taichi_options fixture run on the session's --taichi-arch/--taichi-fp
# (taichi_options.apply(scene)); those of the CPU structures only with --taichi-arch cpu.
CPU = pytest.mark.only_on(arch="cpu", reason="the CPU structures (serial, split)")
FLOAT64 = pytest.mark.only_on(fp="float64", reason="tolerances at float64 round-off")
CPU_FLOAT64 = pytest.mark.only_on(arch="cpu", fp="float64", reason="the split structure (CPU only) in float64")
SERIAL = pytest.param("serial", marks=CPU)
# the split structure runs one system on every CPU thread (the test session's Taichi default)
SPLIT = pytest.param("split", marks=[pytest.mark.skipif(available_cpus() < 2, reason="needs 2 CPU threads"), CPU])


def lammps_scene(case, **integration):
    meta = json.loads((LAMMPS / f"ref_{case}.json").read_text())
    return meta, Scene.from_dict({
        "species": [{"name": "small", "radius": 0.5, "driven": True, "drag": meta["gamma_v"]},
                    {"name": "large", "radius": 0.7, "drag": meta["gamma_v"]}],
        "contact": {"kn": meta["kn"], "gamma_n": meta["gamma_n"], "gamma_t": meta["gamma_t"], "mu": meta["mu"]},
        "drive": {"F0": meta["f0"]},
        "integration": {"skin": meta["skin"], "dt": meta["dt"], **integration},
        "initial": {"source": "lammps", "path": str(LAMMPS / "initial_n200.data"), "velocity": "keep"}})


@pytest.mark.lammps
@pytest.mark.only_on(arch="cpu", fp="float64", reason="bit-identity with LAMMPS at 1e-11, the CPU structures")
@pytest.mark.parametrize("structure", ["serial", SPLIT])
@pytest.mark.parametrize("case", ["mu1", "mu1_gt", "mu0"])
def test_agrees_with_lammps_over_2000_steps(case, structure):
    """N = 200, φ = 0.80, the same data file in both engines (LAMMPS 22 Jul 2025, serial):
    positions agree to ≤ 1e-11 (issue 2 asks 1e-8), velocities to 1e-10 and spins to 1e-9 at every
    dump over 2000 steps. Measured: |Δx| ≤ 1.2e-12, |Δv| ≤ 2.4e-11, |Δω| ≤ 7.0e-11 (μ = 0.5, γ_t = 2;
    ~10× smaller for the others), on one thread and split over two alike — round-off from a
    different summation order, amplified by the dense frictional packing; a wrong operation
    anywhere in the law shows at ≥ 1e-10 within 100 steps."""
    meta, scene = lammps_scene(case)
    ref = np.load(LAMMPS / f"ref_{case}.npz")
    sim = Simulation(scene.replace(engine={"structure": structure}))
    assert sim.structure == structure
    for k, step in enumerate(ref["step"]):
        if step > 0:
            sim.advance(int(step - sim.state.step))
        np.testing.assert_allclose(sim.state.unwrapped_positions(), ref["x_unwrapped"][k], rtol=0, atol=1e-11)
        np.testing.assert_allclose(sim.state.velocities(), ref["v"][k], rtol=0, atol=1e-10)
        np.testing.assert_allclose(sim.state.angular_velocities(), ref["omega"][k], rtol=0, atol=1e-9)
    # the same neighbour-list decisions as LAMMPS (its count excludes the setup build)
    assert sim.rebuilds == meta["lammps_neighbor_builds"] + 1


@FLOAT64
def test_results_unchanged_when_skin_changes(taichi_options):
    """The skin only decides how often the list is rebuilt: trajectories agree to round-off
    (different summation order) for skins 0.1, 0.3 and 0.8 over 1000 steps."""
    finals = []
    for skin in (0.1, 0.3, 0.8):
        _, scene = lammps_scene("mu1", skin=skin)
        sim = Simulation(taichi_options.apply(scene))
        sim.advance(1000)
        finals.append((sim.state.unwrapped_positions(), sim.rebuilds))
    for x, _ in finals[1:]:
        np.testing.assert_allclose(x, finals[0][0], rtol=0, atol=1e-10)
    assert finals[0][1] > finals[1][1] > finals[2][1]  # the skin did change the rebuild count


@pytest.mark.parametrize("structure", [SERIAL, SPLIT])
def test_history_table_grows_instead_of_dropping_contacts(structure, taichi_options):
    """A table of capacity 1 overflows at once; the run grows it and reruns the chunk, giving
    exactly the trajectory of a large-enough table."""
    _, scene = lammps_scene("mu1")
    scene = taichi_options.apply(scene).replace(engine={"structure": structure})
    ref = Simulation(scene)
    ref.advance(500)
    small = Simulation(scene.replace(integration={"neighbor_capacity": 1}))
    assert small.state.capacity == 1
    small.advance(500)
    assert small.state.capacity > 1
    np.testing.assert_array_equal(small.state.unwrapped_positions(), ref.state.unwrapped_positions())


@pytest.mark.parametrize("structure", [SERIAL, SPLIT])
def test_table_exactly_full_keeps_every_partner(structure, taichi_options):
    """A table whose capacity equals the longest list (a particle's list exactly full) gives the
    trajectory of a roomy table bit for bit: a candidate looked at after the list is full must not
    take the last entry's place."""
    _, scene = lammps_scene("mu1")
    scene = taichi_options.apply(scene).replace(engine={"structure": structure})
    ref = Simulation(scene.replace(integration={"neighbor_capacity": 16}))
    ref.advance(1)
    longest = int(ref.state.nb_count.max())  # of the setup's build
    full = Simulation(scene.replace(integration={"neighbor_capacity": longest}))
    full.advance(1)  # a step of its own: a later overflow (and the grown table's rerun) cannot undo this build
    assert full.state.capacity == longest and int(full.state.nb_count.max()) == longest  # (exactly full)
    ref.advance(299)
    full.advance(299)
    np.testing.assert_array_equal(full.state.unwrapped_positions(), ref.state.unwrapped_positions())


@pytest.mark.parametrize("structure", [SERIAL, SPLIT])
def test_table_outgrown_at_a_rebuild_inside_the_run(structure, taichi_options):
    """A table exactly full after the setup, then outgrown at a rebuild inside a launch (a thin skin: many
    rebuilds, the longest list changes): the table grows, the chunk reruns, and the trajectory is the roomy
    table's bit for bit. In the split structure the threads build their owners' lists and the longest decides;
    here the list that outgrows the table is thread 0's (the low-index owners hold the partners across the
    periodic edge), so the test fails if thread 0's overflow is missed, or its chunk not rerun."""
    _, scene = lammps_scene("mu1", skin=0.02)
    scene = taichi_options.apply(scene).replace(engine={"structure": structure})
    ref = Simulation(scene.replace(integration={"neighbor_capacity": 16}))
    ref.advance(1)
    longest = int(ref.state.nb_count.max())
    full = Simulation(scene.replace(integration={"neighbor_capacity": longest}))
    full.advance(1)
    ref.advance(1999)
    full.advance(1999)
    assert full.state.capacity > longest  # (it was outgrown)
    np.testing.assert_array_equal(full.state.unwrapped_positions(), ref.state.unwrapped_positions())


@FLOAT64
def test_momentum_conserved_without_drag_and_drive(rng, taichi_options):
    """Pair forces are equal and opposite (Newton's third law applied per pair): Σ m v stays at
    its initial value to round-off (1e-12 of Σ m|v|) over 2000 frictional steps."""
    _, scene = lammps_scene("mu1")
    scene = scene.replace(species=[{"name": "small", "radius": 0.5, "driven": True, "drag": 0.0},
                                   {"name": "large", "radius": 0.7, "drag": 0.0}], drive={"F0": 0.0})
    sim = Simulation(taichi_options.apply(scene))
    st = sim.state

    def momentum():
        return (st.mass[:, None] * st.v).sum(axis=0), (st.mass * np.linalg.norm(st.v, axis=1)).sum()

    p0, scale = momentum()
    sim.advance(2000)
    p1, _ = momentum()
    assert sim.rebuilds > 1
    np.testing.assert_allclose(p1, p0, rtol=0, atol=1e-12 * scale)


def _driven_disk_orbit(scene_factory, sim_factory, dt):
    F0, gamma = 50.0, 50.0
    scene = scene_factory(species=[{"name": "s", "radius": 0.5, "driven": True, "drag": gamma}],
                          drive={"F0": F0}, output={"tracers": [0]}, integration={"dt": dt})
    sim = sim_factory([[5.0, 5.0]], [[0.0, 0.0]], [0], scene)
    spc = scene.steps_per_cycle
    sim.advance(5 * spc)
    buf = np.zeros((spc, 1, 4))
    sim.advance(spc, buf)
    t = np.arange(5 * spc + 1, 6 * spc + 1) * dt
    w = 2 * math.pi
    # least squares y = c + a sin ωt + b cos ωt
    M = np.column_stack([np.ones_like(t), np.sin(w * t), np.cos(w * t)])
    (c, a, b), *_ = np.linalg.lstsq(M, buf[:, 0, 1], rcond=None)
    assert np.all(buf[:, 0, 0] == 5.0)  # nothing acts along x
    return math.hypot(a, b), math.atan2(-b, a), c - 5.0  # y = c + A sin(ωt − δ)


@FLOAT64
def test_single_driven_disk_with_drag_matches_steady_state(scene_factory, sim_factory):
    """m ÿ = −γ ẏ + F0 sin ωt: steady amplitude A = F0/|D|, position lag δ = arg D with
    D = −mω² + iγω, i.e. δ = π/2 + atan(mω/γ); from rest the orbit centre is F0/(γω) above the start.

    LAMMPS's scheme (and ours) applies the drag with the half-step velocity, i.e. delayed by
    τ = Δt/2: then D = −mω² + iγω e^{−iωτ}, an O(Δt) shift (2e-4 in A at Δt = 1e-3). We check the
    measured orbit against that delayed-drag solution to 2e-5 (second-order remainder), and that
    the error against the continuum solution halves with Δt (first order, ratio 2 ± 10 %).
    The transient decays as exp(−γt/m) = e^{-95 t}: gone after 5 cycles.
    """
    F0, gamma, m, w = 50.0, 50.0, 4 * math.pi / 3 * 0.5 ** 3, 2 * math.pi

    def solution(tau):
        D = -m * w ** 2 + 1j * gamma * w * np.exp(-1j * w * tau)
        return np.array([F0 / abs(D), np.angle(D), F0 / (gamma * w)])

    err_continuum = []
    for dt in (1e-3, 5e-4):
        got = np.array(_driven_disk_orbit(scene_factory, sim_factory, dt))
        np.testing.assert_allclose(got, solution(dt / 2), rtol=2e-5)
        err_continuum.append(np.abs(got / solution(0.0) - 1)[:2])
    assert err_continuum[0][0] == pytest.approx(2.06e-4, rel=0.05)  # mγω²τ/(m²ω² + γ²)
    np.testing.assert_allclose(err_continuum[0] / err_continuum[1], 2.0, rtol=0.1)


@pytest.mark.parametrize("structure", [SERIAL, SPLIT])
def test_blow_up_stops_with_step_and_particle_and_keeps_frames(tmp_path, structure, taichi_options):
    """Δt far beyond 2/ω₀ (allowed explicitly) blows up; the error names step and particle,
    the file says failed and keeps every frame written before."""
    meta, scene = lammps_scene("mu0", dt=0.05, allow_unstable_dt=True)
    scene = taichi_options.apply(scene).replace(drive={"F0": 50.0, "omega": 2 * math.pi / 0.5},  # 10 steps a cycle
                                                engine={"structure": structure})
    sim = Simulation(scene)
    out = tmp_path / "blow.h5"
    with pytest.raises(SimulationError, match=r"step \d+: .* particle id \d+") as info:
        sim.run(cycles=1000, out=out)
    step = int(str(info.value).split()[1].rstrip(":"))
    with h5py.File(out) as h:
        assert h.attrs["status"].startswith(f"failed: step {step}:")
        # every frame before the failing step was written (10 steps per frame, frame 0 at step 0)
        assert list(h["particles/all/position/step"][...]) == list(range(0, step, 10))
        assert np.all(np.isfinite(h["particles/all/position/value"][...]))


def test_nan_is_reported_as_non_finite(scene_factory, sim_factory):
    """A NaN velocity (e.g. from a bad input file) stops the run at the first step, naming it."""
    scene = scene_factory(species=[{"name": "s", "radius": 0.5, "drag": 1.0}])
    sim = sim_factory([[5.0, 5.0]], [[float("nan"), 0.0]], [0], scene)
    with pytest.raises(SimulationError, match=r"step 1: non-finite velocity .* particle id 0"):
        sim.advance(10)


def test_unstable_dt_refused_with_clear_message():
    """Δt above dt_safety (0.8) × the analytic limit (here contact with drag, Δt²ω₀² + 2Δt(γ_v/m + γ_n) < 4,
    0.01584; measured 0.0161) is refused; Δt = 1/75 (a whole number of steps per period) is 0.84 × the limit,
    just below the 0.89-1.02 band where measured limits fall."""
    _, scene = lammps_scene("mu1", dt=1 / 75)
    with pytest.raises(SceneError, match=r"integration.dt = 0.0133333: unstable or too close to the stability limit "
                                         r"0.01584 set by contact \+ damping"):
        Simulation(scene)


def test_stable_dt_above_the_validated_one_warns_and_runs():
    """Δt = 0.01 is stable here (0.63 × the limit) and above the validated 0.008: it runs without blowing up, with
    a warning that names the frontier table instead of calling it unstable."""
    from taichi_gran.stability import DtNotValidated

    _, scene = lammps_scene("mu1", dt=0.01)
    with pytest.warns(DtNotValidated, match=r"is stable .*docs/dt-frontier\.md") as rec:
        sim = Simulation(scene)
    assert not any("unstable" in str(w.message) for w in rec)
    sim.advance(2000)
    assert np.all(np.isfinite(sim.state.v))


@pytest.mark.lammps
@FLOAT64
def test_parallel_structure_agrees_with_lammps_and_reruns_bit_identically(taichi_options):
    """The GPU-style structure (full list, per-particle gather, parallel loops on all CPU threads)
    gives the LAMMPS trajectory to ≤ 1e-8 and is deterministic despite thread scheduling."""
    ref = np.load(LAMMPS / "ref_mu1_gt.npz")
    runs = []
    for _ in range(2):
        _, scene = lammps_scene("mu1_gt")
        sim = Simulation(taichi_options.apply(scene).replace(engine={"structure": "parallel"}))
        assert sim.structure == "parallel"
        sim.advance(1000)
        runs.append(sim.state.snapshot())
        k = list(ref["step"]).index(1000)
        np.testing.assert_allclose(sim.state.unwrapped_positions(), ref["x_unwrapped"][k], rtol=0, atol=1e-8)
        np.testing.assert_allclose(sim.state.angular_velocities(), ref["omega"][k], rtol=0, atol=1e-8)
    for key in ("x", "v", "w", "nb_hist"):
        assert np.array_equal(runs[0][key], runs[1][key]), key


@FLOAT64
@pytest.mark.parametrize("structure", [SERIAL, SPLIT, "parallel"])
def test_renumbering_particles_keeps_contacts_history_and_trajectory(rng, structure, taichi_options):
    """State.permute (used by the periodic spatial re-sort) with a random order mid-run, for the
    half list and the full list: the same touching pairs with the same history (sign follows the
    owner), and the trajectory continues to round-off (only the order of the force sums changed)."""
    _, scene = lammps_scene("mu1_gt")
    scene = taichi_options.apply(scene).replace(engine={"structure": structure})
    a, b = Simulation(scene), Simulation(scene)
    a.advance(500)
    b.advance(500)

    def contacts(st):
        ids, xi = st.contact_pairs()
        flip = ids[:, 0] > ids[:, 1]  # express every pair as (lower id, higher id)
        ids[flip] = ids[flip][:, ::-1]
        xi[flip] = -xi[flip]
        order = np.lexsort((ids[:, 1], ids[:, 0]))
        return ids[order], xi[order]

    before = contacts(b.state)
    b.reorder(rng.permutation(b.state.n))
    after = contacts(b.state)
    np.testing.assert_array_equal(after[0], before[0])
    np.testing.assert_array_equal(after[1], before[1])
    assert len(before[0]) > 100
    a.advance(500)
    b.advance(500)
    np.testing.assert_allclose(b.state.unwrapped_positions(), a.state.unwrapped_positions(), rtol=0, atol=1e-10)
    assert b.rebuilds == a.rebuilds


@pytest.mark.parametrize("structure", [SERIAL, SPLIT, pytest.param("parallel", marks=pytest.mark.slow)])
def test_periodic_resort_is_deterministic_and_resumes_bit_identically(tmp_path, structure, taichi_options):
    """With a re-sort every frame, reruns and a resume still give bit-identical frames."""
    data = {"system": {"n": 150, "phi": 0.8, "seed": 5}, "contact": {"mu": 1.0},
            "integration": {"resort_every": 1, "precision": taichi_options.fp}, "output": {"cycles": 4},
            "engine": {"structure": structure, "arch": taichi_options.arch}}
    full = tmp_path / "full.h5"
    sim = Simulation(Scene.from_dict(data))
    tags = sim.state.tag.copy()
    sim.run(out=full)
    assert np.any(sim.state.tag != tags)  # the re-sort did renumber particles
    part = tmp_path / "part.h5"
    Simulation(Scene.from_dict(data)).run(cycles=2, out=part)
    Simulation.from_checkpoint(part).run(cycles=2, out=part, append=True)
    with h5py.File(full) as f, h5py.File(part) as p:
        assert np.array_equal(f["particles/all/position/value"][...], p["particles/all/position/value"][...])


@pytest.mark.slow
@CPU_FLOAT64
@pytest.mark.skipif(available_cpus() < 2, reason="needs 2 CPU threads")
def test_split_structure_is_deterministic_records_tracers_and_never_hangs(tmp_path, monkeypatch):
    """The split structure (one system on all threads, spin barriers): reruns are bit-identical,
    tracer samples agree with the serial structure to round-off, and a barrier that times out
    (here: at once) reruns the chunk on the serial structure with a warning, bit-identically."""
    data = {"system": {"n": 150, "phi": 0.8, "seed": 3}, "contact": {"mu": 1.0},
            "output": {"cycles": 2, "tracers": [0, 7, 149]}}
    files = {}
    for name, structure in (("serial", "serial"), ("split_a", "split"), ("split_b", "split")):
        files[name] = tmp_path / f"{name}.h5"
        Simulation(Scene.from_dict({**data, "engine": {"structure": structure}})).run(out=files[name])

    def read(name):
        with h5py.File(files[name]) as h:
            return h["particles/all/position/value"][...], h["particles/tracers/position/value"][...]

    (xa, ta), (xb, tb), (xs, ts) = read("split_a"), read("split_b"), read("serial")
    assert np.array_equal(xa, xb) and np.array_equal(ta, tb)
    np.testing.assert_allclose(ta, ts, rtol=0, atol=1e-10)
    np.testing.assert_allclose(xa, xs, rtol=0, atol=1e-10)
    assert ts.shape[0] == 2 * 1000  # one sample per step

    monkeypatch.setattr(SplitEngine, "SPIN_LIMIT", 0)
    sim = Simulation(Scene.from_dict({**data, "engine": {"structure": "split"}}))
    with pytest.warns(RuntimeWarning, match="continues on the serial structure"):
        sim.run(out=tmp_path / "fallback.h5")
    assert sim.structure == "serial"
    with h5py.File(tmp_path / "fallback.h5") as h:
        assert np.array_equal(h["particles/all/position/value"][...], xs)
    sim.reorder(np.arange(sim.state.n)[::-1].copy())  # a re-sort builds a new engine: it stays serial
    assert sim.structure == "serial"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no second timeout, no second warning
        sim.advance(100)


@pytest.mark.slow
@CPU_FLOAT64
@pytest.mark.skipif(available_cpus() < 2, reason="needs 2 CPU threads")
def test_split_structure_matches_serial_for_the_surface_system():
    """The plate history is per particle and is updated by the thread that owns the particle: the
    surface system (Fig. 4 scene, N = 300, 3000 steps) on the split structure follows the serial one to
    round-off in positions and plate histories, with the same rebuilds."""
    base = Scene.from_yaml(Path(__file__).parent.parent / "scenes" / "surface_fig4_phi0825.yaml")
    base = base.replace(system={"n": 300}, output={"tracers": []})
    runs = {}
    for structure in ("serial", "split"):
        sim = Simulation(base.replace(engine={"structure": structure}))
        sim.advance(3000)
        runs[structure] = sim
    a, b = runs["serial"], runs["split"]
    np.testing.assert_allclose(b.state.unwrapped_positions(), a.state.unwrapped_positions(), rtol=0, atol=1e-10)
    np.testing.assert_allclose(b.state.plate_hist, a.state.plate_hist, rtol=0, atol=1e-10)
    assert np.any(a.state.plate_hist != 0) and b.rebuilds == a.rebuilds


@CPU_FLOAT64
@pytest.mark.skipif(available_cpus() < 2, reason="needs 2 CPU threads")
def test_split_result_does_not_depend_on_launch_boundaries():
    """The thread ranges are cut from the state at the last rebuild (x_ref, the list), so one launch of
    1500 steps and three of 500 give the same bits: a run does not depend on how it is chunked."""
    _, scene = lammps_scene("mu1_gt")
    scene = scene.replace(engine={"structure": "split"})
    a, b = Simulation(scene), Simulation(scene)
    a.advance(1500)
    for _ in range(3):
        b.advance(500)
    for key in ("x", "v", "w", "nb_hist"):
        assert np.array_equal(getattr(a.state, key), getattr(b.state, key)), key
    assert a.rebuilds == b.rebuilds > 3
