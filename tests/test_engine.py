"""The engine's plumbing: kernel arguments by name, device mirrors, typed status."""
import hashlib

import numpy as np
import pytest

from taichi_gran import Scene, Simulation
from taichi_gran.engine import ENGINES, Err, Status
from taichi_gran._taichi import available_cpus
from taichi_gran.engine.buffers import STATE_ARRAYS, compact_list_fields
from taichi_gran.engine.parallel import record_tracers, step_parallel
from taichi_gran.engine.serial import advance
from taichi_gran.engine.split import advance_split
from taichi_gran.engine.status import N_SLOTS, ST_ERR_PARTICLE, ST_ERR_STEP, ST_ERROR, ST_STEPS, fresh_stats

#: what each launch passes itself; everything else must come from the engine's Buffers
PER_LAUNCH = {
    advance: dict(step0=0, nsteps=1, setup=0, terms=None, tracer_ids=None, tracer_buf=None),
    advance_split: dict(step0=0, nsteps=1, terms=None, tracer_ids=None, tracer_buf=None, parts=2, spin_limit=1,
                        stats=None),
    step_parallel: dict(step=1, setup=0, terms=None),
    record_tracers: dict(tracer_ids=None, tracer_buf=None, s=0),
}
KERNELS = {"serial": (advance,), "split": (advance, advance_split),
           "parallel": (step_parallel, record_tracers)}

pytestmark = pytest.mark.only_on(arch="cpu", fp="float64", reason="the bits compared are cpu/float64 ones")


def small_scene(structure="serial", **sections):
    data = {"system": {"n": 120, "phi": 0.8, "seed": 4}, "contact": {"mu": 1.0}, "output": {"tracers": [0, 5]},
            "engine": {"structure": structure, "threads": 2 if structure == "split" else None}}
    for k, v in sections.items():
        data.setdefault(k, {}).update(v)
    return Scene.from_dict(data)


@pytest.mark.parametrize("structure", [
    "serial", "parallel",
    pytest.param("split", marks=pytest.mark.skipif(available_cpus() < 2, reason="the split structure needs 2 CPUs"))])
def test_buffers_provide_every_kernel_parameter_by_name(structure):
    """Every parameter is filled, and with the right thing: the State's own arrays (no copies), the
    engine's coefficients and scratch, the per-launch values."""
    sim = Simulation(small_scene(structure))
    st, b = sim.state, sim.engine.buffers
    for kernel in KERNELS[structure]:
        kw = b.kwargs_for(kernel, **PER_LAUNCH[kernel])
        for name, attr in STATE_ARRAYS.items():
            if name in kw:
                assert np.shares_memory(kw[name], getattr(st, attr)), name
        for name in (set(kw) & set(b.owned)) - set(PER_LAUNCH[kernel]):
            assert kw[name] is b.owned[name], name
        for name, value in PER_LAUNCH[kernel].items():
            assert kw[name] is value, name
        if "capacity" in kw:
            assert kw["capacity"] == st.capacity and kw["ncx"] == b.ncx


def test_a_parameter_nothing_provides_or_a_value_nothing_takes_is_named():
    sim = Simulation(small_scene())
    with pytest.raises(TypeError, match="kernel advance: no buffer provides parameter 'nsteps'"):
        sim.engine.buffers.kwargs_for(advance, step0=0, setup=0, terms=None, tracer_ids=None, tracer_buf=None)
    with pytest.raises(TypeError, match="kernel advance has no parameter 'n_steps'"):
        sim.engine.buffers.kwargs_for(advance, step0=0, n_steps=1, setup=0, terms=None, tracer_ids=None,
                                      tracer_buf=None)


def _digest(sim):
    h = hashlib.sha256()
    for name in ("x", "image", "v", "w", "f", "tq", "x_ref", "nb_count", "nb_j", "nb_hist"):
        h.update(np.ascontiguousarray(getattr(sim.state, name)).tobytes())
    return h.hexdigest()


@pytest.mark.parametrize("structure", ["parallel"])  # the GPU structure (serial's mirror code is the same)
def test_device_mirrors_give_the_same_bits(structure):
    """The GPU path (persistent device mirrors, copies at launch boundaries) run on the CPU: the same
    state bits and tracer samples as passing the NumPy arrays, across a table growth and a resort."""
    runs = []
    for on_device in (False, True):
        sim = Simulation(small_scene(structure))
        st = sim.state  # a table of 2 entries per particle: the setup must grow it
        st.nb_j, st.nb_hist = np.zeros((st.n, 2), np.int32), np.zeros((st.n, 2, 2))
        sim.engine = ENGINES[structure](sim.scene, sim.state, sim.engine.tracer_ids, on_device=on_device)
        assert sim.engine.buffers.on_device is on_device
        samples = []
        for k in range(3):
            buf = np.zeros((300, 2, 4))
            sim.advance(300, buf)
            samples.append(buf)
            if k == 1:
                sim.resort()
                assert sim.engine.buffers.on_device is on_device  # a re-sort keeps the arrays' home
        runs.append((_digest(sim), np.concatenate(samples), sim.rebuilds))
        assert sim.state.capacity > 2
    assert runs[0][0] == runs[1][0]
    assert np.array_equal(runs[0][1], runs[1][1]) and runs[0][2] == runs[1][2] > 0


@pytest.mark.parametrize("structure", [
    "serial",
    pytest.param("split", marks=pytest.mark.skipif(available_cpus() < 2, reason="the split structure needs 2 CPUs"))])
def test_engines_sharing_the_compact_list_fields_keep_their_bits(structure):
    """The compact list of touching pairs is one set of Taichi fields per process (one compiled step for all
    engines). Two simulations advanced in turns, one growing its own table on the way, with the shared set
    grown (the old one freed) between their turns, pass the set in use to their kernels and end with the same
    bits as each advanced on its own."""
    def make(seed, small_table):
        sim = Simulation(small_scene(structure, system={"seed": seed, "n": 150 if small_table else 120}))
        if small_table:  # a table of 2 entries per particle: the setup must grow it
            st = sim.state
            st.nb_j, st.nb_hist = np.zeros((st.n, 2), np.int32), np.zeros((st.n, 2, 2))
            sim.engine = ENGINES[structure](sim.scene, sim.state, sim.engine.tracer_ids)
        return sim

    def passed(sim):  # the `touching` field the engine's next launch gets
        return sim.engine.buffers.kwargs_for(advance, **PER_LAUNCH[advance])["touching"]

    alone = []
    for seed, small in ((4, False), (5, True)):
        sim = make(seed, small)
        sim.advance(900)
        alone.append(_digest(sim))
    a, b = make(4, False), make(5, True)
    for turn in range(3):
        a.advance(300)
        b.advance(300)
        if turn == 0:
            old = passed(a)
            compact_list_fields(np.float64, old.shape[0] // 3 + 1)  # grow the shared set: the old is freed
            assert passed(a) is passed(b) and passed(a) is not old
    assert [_digest(a), _digest(b)] == alone
    assert b.state.capacity > 2


def test_status_reads_the_first_error_and_says_what_it_is():
    stats = fresh_stats()
    stats[ST_STEPS], stats[ST_ERROR], stats[ST_ERR_STEP], stats[ST_ERR_PARTICLE] = 7, int(Err.SPEED), 12, 3
    status = Status.from_stats(stats)
    assert (status.steps, status.error, status.error_step, status.error_particle) == (7, Err.SPEED, 12, 3)
    assert not status.ok and not status.did_buffer_overflow
    assert status.describe(v_max=2.5, max_overlap=0.2) == "speed above 2.5 (0.1 R_min per step)"
    assert Status.from_stats(fresh_stats()).ok


def test_split_threads_merge_as_the_serial_order_would_report():
    """Thread 1 overlaps, thread 0 blows up: the overlap (found first in a step) is reported; steps and
    rebuilds are thread 0's."""
    stats = np.zeros(3 * N_SLOTS, np.int64)
    stats[ST_STEPS] = 40
    stats[ST_ERROR], stats[ST_ERR_PARTICLE] = int(Err.NONFINITE), 2
    stats[N_SLOTS + ST_ERROR], stats[N_SLOTS + ST_ERR_PARTICLE] = int(Err.OVERLAP), 90
    status = Status.merge_threads(stats, 3)
    assert (status.steps, status.error, status.error_particle) == (40, Err.OVERLAP, 90)
    stats[N_SLOTS + ST_ERROR] = int(Err.NONE)
    assert Status.merge_threads(stats, 3).error_particle == 2


def test_a_gpu_scene_where_no_gpu_works_is_a_clear_error_not_a_crash():
    """Taichi falls back to the CPU silently, or crashes in its OpenGL probe where there is no display:
    the arch is probed in a subprocess first, and the scene is refused with the reason."""
    from taichi_gran import SceneError
    from taichi_gran._taichi import gpu_backend

    if gpu_backend("float64")[0] is not None:
        pytest.skip("this machine has a GPU backend")
    with pytest.raises(SceneError, match=r"engine.arch = 'gpu': Taichi"):
        Simulation(small_scene(engine={"arch": "gpu", "structure": "auto"}))
    Simulation(small_scene()).advance(10)  # the CPU session is intact
