"""Shared fixtures and options of the test suite.

Fixtures (request them by name; no test module imports from this file):

* ``scene_factory(box=(10, 10), species=None, **sections)`` -> a Scene for a hand-built state,
  with ``engine.arch`` and ``integration.precision`` from the options below;
* ``sim_factory(x, v, species_index, scene, w=None, image=None, sort=True)`` -> a Simulation of
  particles given in id order (positions inside the box), its state in the scene's precision;
* ``run_file_factory(path, positions, ...)`` -> a run file written by the real writer
  (``taichi_gran.runfile.RunWriter``) with prescribed unwrapped positions: synthetic
  trajectories with known answers for the analysis, plot and render tests;
* ``taichi_options`` (session): the ``--taichi-arch``/``--taichi-fp`` choice; ``taichi_init``:
  Taichi initialised with it again (for tests that launch their own kernels); ``rng``.

Options (defaults: the CPU in float64, what CI runs):

    python -m pytest -q --taichi-arch gpu                    # the scene factory's scenes on the GPU
    python -m pytest -q --taichi-arch gpu --taichi-fp float32
    python -m pytest -q --taichi-fp float32                  # float32 on the CPU

They select the session's Taichi initialisation, the scenes of ``scene_factory`` and those of the
tests that take ``taichi_options`` (``taichi_options.apply(scene)``, in test_dynamics.py); on the
GPU these run the parallel structure (``engine.structure: auto``).
Tests that build their own scenes (``Scene.from_dict``, shipped scenes) run on the CPU in float64
whatever the options (Taichi is re-initialised for them). ``--taichi-arch gpu`` skips every test,
with the reason, where Taichi finds no GPU backend (probed in a subprocess first: here Taichi's
fallback crashes the process, see ``taichi_gran._taichi.gpu_backend``). Tests marked
``only_on(arch=..., fp=..., reason=...)`` are skipped when the options differ: those pinned to the CPU structures or to float64
(bit-identity against the LAMMPS references at 1e-11, the split structure, tolerances at float64
round-off, a float32 run of its own in a subprocess).

Markers (``[tool.pytest.ini_options]`` in pyproject.toml registers them; ``--strict-markers``):

    python -m pytest -q -m "not slow"       # without the tests that take more than ~5 s (~1.5 min less)
    python -m pytest -q -m lammps           # only the comparisons with the LAMMPS references
    python -m pytest -q -m "not lammps"

The default run runs everything.
"""
from dataclasses import dataclass

import numpy as np
import pytest

from taichi_gran._taichi import ensure_init, gpu_backend

ARCHS = ("cpu", "gpu")
PRECISIONS = ("float64", "float32")


def pytest_addoption(parser):
    group = parser.getgroup("taichi_gran", "taichi_gran: the Taichi configuration of the engine tests")
    group.addoption("--taichi-arch", choices=ARCHS, default="cpu",
                    help="Taichi arch of the session and of the scene factory's scenes (engine.arch); "
                         "gpu skips every test where no GPU backend is found (default: cpu)")
    group.addoption("--taichi-fp", choices=PRECISIONS, default="float64",
                    help="Taichi default float type of the session and the scene factory's "
                         "integration.precision (default: float64)")


def pytest_collection_modifyitems(config, items):
    """Skip the tests marked ``only_on(arch=..., fp=...)`` whose configuration is not the session's."""
    have = {"arch": config.getoption("--taichi-arch"), "fp": config.getoption("--taichi-fp")}
    for item in items:
        for mark in item.iter_markers("only_on"):
            want = {k: mark.kwargs[k] for k in ("arch", "fp") if mark.kwargs.get(k) is not None}
            if any(have[k] != v for k, v in want.items()):
                given = " ".join(f"--taichi-{k} {v}" for k, v in want.items())
                item.add_marker(pytest.mark.skip(reason=f"only with {given}: {mark.kwargs.get('reason', '')}"))
                break


@dataclass(frozen=True)
class TaichiOptions:
    """The session's ``--taichi-arch`` and ``--taichi-fp``."""

    arch: str = "cpu"
    fp: str = "float64"

    @property
    def is_default(self) -> bool:
        return (self.arch, self.fp) == ("cpu", "float64")

    @property
    def sections(self) -> dict:
        """The scene keys that select them."""
        return {"engine": {"arch": self.arch}, "integration": {"precision": self.fp}}

    def apply(self, scene):
        """``scene`` on this arch and precision (unchanged with the defaults)."""
        return scene if self.is_default else scene.replace(**self.sections)

    def init(self) -> None:
        """Taichi initialised for them (again, after a test that ran a scene of another configuration)."""
        ensure_init(self.arch, self.fp)


@pytest.fixture(scope="session")
def taichi_options(request):
    """The session's Taichi configuration (``--taichi-arch``, ``--taichi-fp``)."""
    return TaichiOptions(request.config.getoption("--taichi-arch"), request.config.getoption("--taichi-fp"))


@pytest.fixture(scope="session", autouse=True)
def taichi_session(taichi_options):
    """Initialise Taichi once (by default CPU, float64); every test shares the compiled kernels.

    With ``--taichi-arch gpu`` and no GPU backend, every test is skipped with the reason.
    """
    if taichi_options.arch == "gpu":
        found, why = gpu_backend(taichi_options.fp)
        if found is None:
            pytest.skip(f"--taichi-arch gpu: {why}")
    taichi_options.init()
    if taichi_options.arch == "gpu":
        import taichi as ti

        arch = ti.lang.impl.current_cfg().arch
        if arch in (ti.x64, ti.arm64):
            pytest.skip(f"--taichi-arch gpu: Taichi found no GPU backend (arch=gpu fell back to {arch.name})")
    yield taichi_options


@pytest.fixture
def taichi_init(taichi_options):
    """Taichi initialised with the session's options (a test before may have run a default CPU scene)."""
    taichi_options.init()
    return taichi_options


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


# ------------------------------------------------------------------ hand-built scenes and simulations
@pytest.fixture
def scene_factory(taichi_options):
    """``make(box=(10, 10), species=None, **sections)``: a Scene for a hand-built state (``initial``
    is bypassed by passing the state to the Simulation), on the session's arch and precision.

    ``sections`` update the defaults key by key (``integration={"dt": 1e-5}``).
    """
    from taichi_gran import Scene

    def make(box=(10.0, 10.0), species=None, **sections):
        data = {"initial": {"source": "hdf5", "path": "unused.h5"},
                "species": species or [{"name": "small", "radius": 0.5, "driven": True, "drag": 0.0},
                                       {"name": "large", "radius": 0.7, "drag": 0.0}],
                "drive": {"F0": 0.0}, **taichi_options.sections}
        for k, v in sections.items():
            data.setdefault(k, {})
            data[k].update(v)
        scene = Scene.from_dict(data)
        scene.box = tuple(float(b) for b in box)  # the hand-built state's box (a file source has no system.box)
        return scene

    return make


@pytest.fixture
def sim_factory():
    """``make(x, v, species_index, scene, w=None, image=None, sort=True)``: a Simulation of particles
    given in id order (positions inside the box), the state in the scene's precision; ``sort=False``
    keeps the internal order = id order (no spatial sort)."""
    from taichi_gran import Simulation
    from taichi_gran.state import State, sphere_mass

    def make(x, v, species_index, scene, w=None, image=None, sort=True):
        x = np.asarray(x, float)
        n = len(x)
        sp = np.asarray(species_index, int)
        radius = np.array([scene["species"][k]["radius"] for k in sp])
        density = np.array([scene["species"][k]["density"] for k in sp])
        w = np.zeros(n) if w is None else np.asarray(w, float)
        image = np.zeros((n, 2), int) if image is None else np.asarray(image)
        box = scene.box  # (scene_factory's)
        cutoff = 2 * radius.max() + scene["integration"]["skin"]
        dtype = np.float32 if scene["integration"]["precision"] == "float32" else np.float64
        if sort:
            st = State.from_id_order(box, x, image, v, w, radius, density, sp, cutoff, dtype=dtype)
        else:  # internal order = id order
            st = State(box, x, image, v, w, radius, sphere_mass(radius, density), sp, np.arange(n),
                       dtype=dtype, skin=scene["integration"]["skin"])
        return Simulation(scene, state=st)

    return make


# ------------------------------------------------------------------ run files made by the real writer
@pytest.fixture
def run_file_factory():
    """``make(path, positions, ...)``: a run file with prescribed frames, written by
    :class:`taichi_gran.runfile.RunWriter` (the engine's writer: its layout, records, checksums).

    Args of ``make``:
        path: the new file.
        positions: (F, N, 2) unwrapped positions, id order; frame k is at step k × steps_per_frame
            (steps_per_frame = period/dt / frames_per_cycle), frame 0 at step 0.
        radius: per particle (N,) or one value; box: (L_x, L_y); species: (N,) species index
            (default all 0); velocities (F, N, 2) and angular_velocities (F, N): default zero.
        species_names, driven: one entry per species (the scene's species list).
        tracers: None, or a dict with ``id`` (K,), ``step`` (S,), ``position`` and ``velocity``
            (S, K, 2): the tracer samples (their time is step × dt, as the writer stores it).
        frames_per_cycle, f0, dt, period: the scene's output.frames_per_cycle, drive.F0,
            integration.dt and 2π/drive.omega.
        status: the file's final status; checkpoint: write the last frame's state as the checkpoint.

    Each frame is written as a state wrapped into the box with image counts, so the stored
    unwrapped positions x + image·L equal ``positions`` to round-off (1 ulp), as in a real run.
    Returns the path as a string.
    """
    from taichi_gran import Scene
    from taichi_gran.state import State, sphere_mass
    from taichi_gran.export import wrap
    from taichi_gran.runfile import RunWriter

    def make(path, positions, radius=0.5, box=(20.0, 20.0), species=None, velocities=None,
             angular_velocities=None, species_names=("small", "big"), driven=(1, 0), tracers=None,
             frames_per_cycle=1, f0=50.0, dt=0.01, period=1.0, status="complete", checkpoint=True):
        positions = np.asarray(positions, dtype=float)
        nf, n = positions.shape[:2]
        species = np.zeros(n, np.int32) if species is None else np.asarray(species, np.int32)
        radius = np.broadcast_to(np.asarray(radius, float), (n,)).copy()
        velocities = np.zeros_like(positions) if velocities is None else np.asarray(velocities, float)
        omega = np.zeros((nf, n)) if angular_velocities is None else np.asarray(angular_velocities, float)
        box_a = np.asarray(box, float)
        spf = int(round(period / dt)) // frames_per_cycle
        tracer_ids = [] if tracers is None else [int(i) for i in tracers["id"]]
        scene = Scene.from_dict({
            "name": "synthetic",
            "species": [{"name": name, "driven": bool(d),
                         "radius": float(radius[species == k][0]) if np.any(species == k) else 0.5}
                        for k, (name, d) in enumerate(zip(species_names, driven))],
            "drive": {"F0": f0, "omega": 2 * np.pi / period},
            "integration": {"dt": dt},
            "initial": {"source": "hdf5", "path": "synthetic.h5"},  # the frames are given, not simulated
            "output": {"cycles": max(nf - 1, 0) // frames_per_cycle, "frames_per_cycle": frames_per_cycle,
                       "tracers": tracer_ids}})
        st = State(tuple(box_a), np.zeros((n, 2)), np.zeros((n, 2), np.int32), np.zeros((n, 2)), np.zeros(n),
                   radius, sphere_mass(radius, np.ones(n)), species, np.arange(n))  # internal order = id order
        writer = RunWriter(path, scene, st, spf, tracer_ids)
        try:
            if tracers is not None:
                buf = np.concatenate([np.asarray(tracers["position"], float),
                                      np.asarray(tracers["velocity"], float)], axis=-1)
                writer.append_tracers(np.asarray(tracers["step"], np.int64), buf, dt)
            for k in range(nf):
                st.x[...], st.image[...] = wrap(positions[k], box_a)  # into [0, L), round-off included
                st.v[...] = velocities[k]
                st.w[...] = omega[k]
                st.step = k * spf
                writer.append_frame(st, dt)
            if checkpoint and nf:
                writer.write_checkpoint(st)
        finally:
            writer.close(status)
        return str(path)

    return make
