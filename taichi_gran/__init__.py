"""taichi_gran: dense 2D granular monolayers driven by oscillating forces.

Public API (in the spirit of HOOMD-blue): :class:`Scene` (a validated scene file),
:class:`Simulation` (owns the state and runs it), and analysis classes in
:mod:`taichi_gran.analysis`. Taichi is initialised lazily, never at import.
"""
__version__ = "0.1.0"

from .scene import Scene, SceneError  # noqa: E402
from .simulation import Simulation, SimulationError  # noqa: E402

__all__ = ["Scene", "SceneError", "Simulation", "SimulationError", "__version__"]
