"""What every step structure shares: the model, the buffers, and the grow-and-rerun loop.

An engine advances one :class:`~taichi_gran.state.State` under one scene. Its
:meth:`Engine.advance` runs a chunk of steps in as few launches as the structure allows and
returns a :class:`~taichi_gran.engine.status.Status`. If the contact-history table was too small
(JAX-MD's ``did_buffer_overflow``), the engine restores the chunk's starting state, grows the
table and reruns the chunk: the result is the one a large enough table gives, bit for bit.
"""
from __future__ import annotations

import numpy as np

from ..scene import Scene
from ..state import State
from .buffers import Buffers
from .model import ModelArrays
from .status import Status, reset_stats


class LaunchAborted(Exception):
    """A launch gave up before its end (the split structure's barrier timed out); :meth:`Engine.advance`
    has restored the chunk's starting state."""


class Engine:
    """Base of the serial, split and parallel structures.

    Args:
        scene: the scene (its ``engine`` section chose the structure).
        state: the state to advance (the engine changes it in place).
        tracer_ids: internal indices of the tracer particles.
        on_device: keep the arrays in device mirrors (default: on a GPU arch); on the CPU too, the
            mirrors give the same bits (tested), which is how the GPU path is checked without a GPU.

    Attributes:
        structure (str): 'serial', 'split' or 'parallel' (what runs now).
        model (ModelArrays): the coefficients.
        terms (Terms): the compile-time switches (tracers off; a launch sets them).
        buffers (Buffers): the kernels' arrays.
    """

    structure = "?"
    half_list = True

    def __init__(self, scene: Scene, state: State, tracer_ids: np.ndarray, on_device: bool | None = None):
        self.scene, self.state = scene, state
        self.model = ModelArrays.build(scene, state)
        self.terms = self.model.terms(scene)
        if on_device is None:
            on_device = scene["engine"]["arch"] != "cpu"
        self.buffers = Buffers(scene, state, self.model, plate=bool(self.terms.plate), half_list=self.half_list,
                               on_device=on_device)
        self.tracer_ids = np.ascontiguousarray(tracer_ids, dtype=np.int32)

    def setup(self) -> Status:
        """Build the list and compute the forces at (x, v) without a history increment (LAMMPS
        ``Verlet::setup``), growing the table as needed."""
        while True:
            reset_stats(self.buffers.stats)
            self.buffers.sync_in()
            self._setup_launch()
            self.buffers.sync_out()
            status = Status.from_stats(self.buffers.stats)
            if not status.did_buffer_overflow:
                return status
            self.buffers.grow(status.needed)

    def advance(self, nsteps: int, tracer_buf: np.ndarray | None = None) -> Status:
        """Advance ``nsteps`` steps from the current state (forces must be valid).

        ``tracer_buf`` (nsteps, T, 4) receives unwrapped x, y, v_x, v_y of the tracers every step.
        The state's step counter is not advanced here (the caller adds ``status.steps``).

        Raises:
            LaunchAborted: the structure gave up; the state is the chunk's starting state.
        """
        st = self.state
        while True:
            snap = st.snapshot()
            try:
                status = self._launch(int(nsteps), tracer_buf)
            except LaunchAborted:
                st.restore(snap)
                raise
            if not status.did_buffer_overflow:
                return status
            st.restore(snap)
            self.buffers.grow(status.needed)

    def tracer_arrays(self, tracer_buf: np.ndarray | None):
        """(terms, ids, buf): the launch's switches and tracer arrays (1-element stubs without tracers)."""
        if tracer_buf is None:
            return self.terms, np.zeros(1, np.int32), np.zeros(4, self.state.dtype)
        return self.terms._replace(tracers=1), self.tracer_ids, tracer_buf.reshape(-1)

    def _setup_launch(self) -> None:
        raise NotImplementedError

    def _launch(self, nsteps: int, tracer_buf: np.ndarray | None) -> Status:
        raise NotImplementedError
