"""taichi_gran: dense 2D granular monolayers driven by oscillating forces.

Public API (in the spirit of HOOMD-blue): :class:`Scene` (a validated scene file),
:class:`Simulation` (owns the state and runs it), and analysis classes in
:mod:`taichi_gran.analysis`. Taichi is initialised lazily, never at import.
"""
import os as _os

# Taichi prints a banner at import; a CLI's output should be ours.
_os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "False")

__version__ = "0.1.0"

from .scene import Scene, SceneError  # noqa: E402
from .simulation import Simulation, SimulationError  # noqa: E402

__all__ = ["Scene", "SceneError", "Simulation", "SimulationError", "__version__"]
