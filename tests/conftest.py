"""Shared fixtures: one Taichi initialisation for the whole test session."""
import numpy as np
import pytest

from taichi_gran._taichi import ensure_init


@pytest.fixture(scope="session", autouse=True)
def taichi_session():
    """Initialise Taichi once (CPU, float64); every test shares the compiled kernels."""
    ensure_init("cpu", "float64")
    yield


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def make_scene(box=(10.0, 10.0), species=None, **sections):
    """A Scene for a hand-built state (``initial`` is bypassed by passing the state)."""
    from taichi_gran import Scene

    data = {"system": {"box": list(box)}, "initial": {"source": "hdf5", "path": "unused.h5"},
            "species": species or [{"name": "small", "radius": 0.5, "driven": True, "drag": 0.0},
                                   {"name": "large", "radius": 0.7, "drag": 0.0}],
            "drive": {"F0": 0.0}}
    for k, v in sections.items():
        data.setdefault(k, {})
        data[k].update(v)
    return Scene.from_dict(data)


def make_sim(x, v, species_index, scene, w=None, image=None, sort=True):
    """A Simulation of particles given in id order (positions inside the box)."""
    from taichi_gran import Simulation
    from taichi_gran.state import State, sphere_mass

    x = np.asarray(x, float)
    n = len(x)
    sp = np.asarray(species_index, int)
    radius = np.array([scene["species"][k]["radius"] for k in sp])
    density = np.array([scene["species"][k]["density"] for k in sp])
    w = np.zeros(n) if w is None else np.asarray(w, float)
    image = np.zeros((n, 2), int) if image is None else np.asarray(image)
    box = tuple(scene["system"]["box"])
    cutoff = 2 * radius.max() + scene["integration"]["skin"]
    if sort:
        st = State.from_id_order(box, x, image, v, w, radius, density, sp, cutoff)
    else:  # internal order = id order
        st = State(box, x, image, v, w, radius, sphere_mass(radius, density), sp, np.arange(n),
                   skin=scene["integration"]["skin"])
    return Simulation(scene, state=st)
