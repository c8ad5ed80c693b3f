"""The step engine: Taichi kernels over typed views, one engine class per step structure.

* :mod:`.views` — the argument groups (:class:`Particles`, :class:`Model`, :class:`NeighbourList`,
  :class:`Grid`, :class:`PairScratch`, :class:`Tracers`, :class:`Spill`, :class:`Terms`);
* :mod:`.model` — the model's coefficients and their named accessors;
* :mod:`.buffers` — the owner of the kernels' arrays, which fills their arguments by name;
* :mod:`.status` — the typed stats slots, error codes and :class:`Status`;
* :mod:`.contacts`, :mod:`.neighbours`, :mod:`.funcs` — the physics as ``ti.func``s;
* :mod:`.serial`, :mod:`.split`, :mod:`.parallel` — the three structures.

``docs/engine.md`` describes the layout, the argument groups and how to add a force term.
"""
from __future__ import annotations

import numpy as np

from ..scene import Scene
from ..state import State
from .base import Engine
from .parallel import ParallelEngine
from .serial import SerialEngine
from .split import SplitEngine
from .status import Err, Status
from .views import Terms

ENGINES = {"serial": SerialEngine, "split": SplitEngine, "parallel": ParallelEngine}


def structure_of(scene: Scene) -> str:
    """str: the structure a scene runs on (``engine.structure``; 'auto': serial on the CPU, parallel on a GPU)."""
    structure = scene["engine"]["structure"]
    if structure != "auto":
        return structure
    return "serial" if scene["engine"]["arch"] == "cpu" else "parallel"


def make_engine(scene: Scene, state: State, tracer_ids: np.ndarray, structure: str | None = None,
                on_device: bool | None = None) -> Engine:
    """Engine: the engine of ``structure`` (default: :func:`structure_of` the scene) for ``state``
    (``on_device``: keep device mirrors; default: on a GPU arch)."""
    return ENGINES[structure or structure_of(scene)](scene, state, tracer_ids, on_device=on_device)


__all__ = ["Engine", "SerialEngine", "SplitEngine", "ParallelEngine", "Status", "Err", "Terms", "make_engine",
           "structure_of", "ENGINES"]
