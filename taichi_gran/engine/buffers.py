"""The owner of every array the step kernels read besides the State: scratch, coefficients, mirrors.

:class:`Buffers` allocates the engine's scratch once (and again only when the contact table
grows), holds the model's coefficient arrays, and chooses a kernel's arguments *by name*:
:meth:`Buffers.kwargs_for` reads the kernel's parameter names (``inspect.signature``) and takes
each from the State (``x``, ``nb_hist``, …), the model, the scratch, or the per-launch values
the caller passes (``step0``, ``nsteps``, ``terms``, …). A parameter nothing provides, or a
per-launch value no parameter takes, is a ``TypeError`` before the launch. The chosen arguments
are then handed over in the kernel's own parameter order (:meth:`launch`): Taichi 1.7 matches
keywords pairwise on every call, which costs ~100 µs per launch at ~40 parameters.

On the CPU the kernels get the NumPy arrays themselves (no copies); the pair loop's compact list
of touching pairs is the exception, Taichi fields shared by the process (:func:`compact_list_fields`).
With device mirrors (a GPU) every array gets a device copy that lives as long as the engine: constants and scratch are copied
in once, and around each launch only what a launch changes — the state arrays, m_eff and the stats
(:data:`SYNCED_EACH_LAUNCH`) — goes in and comes back (``sync_in``/``sync_out``). The host may
change the state between launches (a restore, a checkpoint read, a user), so it is always copied in.
"""
from __future__ import annotations

import inspect
import threading

import numpy as np
import taichi as ti

from .. import _taichi
from ..scene import Scene
from ..state import State
from .model import ModelArrays
from .neighbours import grid_shape
from .status import fresh_stats

#: kernel parameter name → the State attribute it is (flattened)
STATE_ARRAYS = {"x": "x", "image": "image", "x_ref": "x_ref", "v": "v", "w": "w", "f": "f", "tq": "tq",
                "radius": "radius", "mass": "mass", "nb_count": "nb_count", "nb_partner": "nb_j",
                "nb_hist": "nb_hist"}
#: the arrays a launch changes: copied to and from the device mirrors around each launch
SYNCED_EACH_LAUNCH = ("x", "image", "x_ref", "v", "w", "f", "tq", "nb_count", "nb_partner", "nb_hist", "plate_hist",
           "nb_meff", "stats")

_parameter_names: dict = {}


def parameter_names(kernel) -> tuple[str, ...]:
    """tuple[str, ...]: a Taichi kernel's parameter names, in declaration order."""
    names = _parameter_names.get(kernel)
    if names is None:
        names = _parameter_names[kernel] = tuple(inspect.signature(kernel).parameters)
    return names


def _ti_dtype(a: np.ndarray):
    return {np.float64: ti.f64, np.float32: ti.f32, np.int64: ti.i64, np.int32: ti.i32}[a.dtype.type]


_compact_lists: dict = {}  # precision → (Taichi generation, entries, SNode tree, fields)
MIN_COMPACT_LIST = 1 << 16  # entries of the first set (3 MB in float64: N·capacity of most runs)
_compact_list_lock = threading.Lock()  # one launch at a time (Python threads of one process share the set)


def compact_list_fields(dtype, entries: int) -> dict:
    """The pair loop's compact list of touching pairs (``touching``, ``touching_del``, ``touching_hist``)
    for tables of ``entries`` list entries, as Taichi fields shared by every engine of the process.

    Fields, not ndarrays: the compiled pass 1 reloads an ndarray's address from the argument block
    after every store, a field's not (1.05–1.06 × on the serial step, ``docs/engine.md``). Shared:
    a kernel is compiled for each field it is given, so engines of their own would each compile the
    step again. The list is scratch, written and read within one step of a launch, so launches one
    after the other may share it (:meth:`Buffers.kwargs_for` takes it at each launch; :meth:`Buffers.launch`
    lets one launch at a time use it, whatever the Python threads do). The set only grows (the old one is
    freed) and is made anew after Taichi is initialised again.
    """
    key = np.dtype(dtype).str
    have = _compact_lists.get(key)
    if have is None or have[0] != _taichi.generation() or have[1] < entries:
        if have is not None and have[0] == _taichi.generation():
            have[2].destroy()
            entries = max(entries, 2 * have[1])  # grow by doubling: few sets, few compilations per process
        entries = max(entries, MIN_COMPACT_LIST)
        fl = _ti_dtype(np.empty(0, dtype))
        fields = dict(touching=ti.field(ti.i32), touching_del=ti.field(fl), touching_hist=ti.field(fl))
        fb = ti.FieldsBuilder()
        fb.dense(ti.i, 3 * entries).place(fields["touching"])
        fb.dense(ti.i, 2 * entries).place(fields["touching_del"])
        fb.dense(ti.i, 2 * entries).place(fields["touching_hist"])
        have = _compact_lists[key] = (_taichi.generation(), entries, fb.finalize(), fields)
    return have[3]


class Buffers:
    """Kernel arguments of one engine (see the module docstring).

    Args:
        scene, state: the system; the state's arrays are read at every launch (a resort or a
            grown table replaces them).
        model: its coefficients.
        plate: keep plate histories (else the kernels get a 2-element stub; the plate term is
            compiled out).
        half_list: the half list caches m_eff per entry and has the serial pair scratch.
        on_device: keep device mirrors (GPU back-ends); False: pass the NumPy arrays.
    """

    def __init__(self, scene: Scene, state: State, model: ModelArrays, plate: bool, half_list: bool = True,
                 on_device: bool = False):
        self.state, self.model = state, model
        self.half_list, self.on_device = half_list, on_device
        want = (state.n, 2) if plate else (0, 2)
        if state.plate_hist.shape != want:  # plate histories exist only where a plate is used
            state.plate_hist = np.zeros(want, state.dtype)
        self._plate = plate
        self.ncx, self.ncy = grid_shape(state.box, 2 * float(np.max(state.radius)) + scene["integration"]["skin"])
        n, ncell = state.n, self.ncx * self.ncy
        self.owned: dict[str, np.ndarray] = dict(
            half_dt_over_m=model.half_dt_over_m, half_dt_over_I=model.half_dt_over_I, drag=model.drag,
            driven=model.driven, plate_on=model.plate_on, params=model.params,
            cell_start=np.zeros(ncell + 1, np.int32), cell_cursor=np.zeros(ncell, np.int32),
            cell_items=np.zeros(n, np.int32), cell_of=np.zeros(n, np.int32), stats=fresh_stats())
        self.scalars = dict(dt64=model.dt, F0=model.F0, omega=model.omega, Fc=model.Fc, ncx=self.ncx, ncy=self.ncy)
        self._mirror: dict[str, object] = {}
        self.allocate_list_scratch()

    @property
    def stats(self) -> np.ndarray:
        """np.ndarray: the stats block of the serial and parallel kernels (host copy)."""
        return self.owned["stats"]

    def add(self, **arrays: np.ndarray) -> None:
        """Own more arrays (a structure's own scratch, e.g. the split structure's spill buffers)."""
        self.owned.update(arrays)
        for k in arrays:
            self._mirror.pop(k, None)

    def allocate_list_scratch(self) -> None:
        """(Re)allocate the arrays sized by the list capacity; m_eff is derived from the list."""
        st = self.state
        size = st.nb_j.size
        # new_partner: the new list, and a spare slot at the end for the partners a full list rejects
        scratch = dict(new_count=np.zeros(st.n, np.int32), new_partner=np.zeros(size + 1, np.int32),
                       new_hist=np.zeros(2 * size, st.dtype))
        if self.half_list:
            # m_eff of each list entry (the kernels refresh it at every rebuild)
            m = st.mass
            mj = m[st.nb_j]
            scratch.update(nb_meff=(m[:, None] * mj / (m[:, None] + mj)).astype(st.dtype).reshape(-1),
                           candidates=np.zeros(3 * size, np.int32),
                           cand_geom=np.zeros(3 * size, st.dtype), x_at_gather=np.zeros(2 * st.n, st.dtype))
        self.add(**scratch)

    def grow(self, needed: int) -> None:
        """Enlarge the contact-history table to ``needed`` entries per particle (and the scratch)."""
        self.state.grow_capacity(needed)
        self.allocate_list_scratch()

    def _host(self) -> dict:
        st = self.state
        arrays = {k: getattr(st, a).reshape(-1) for k, a in STATE_ARRAYS.items()}
        assert all(np.shares_memory(arrays[k], getattr(st, a)) for k, a in STATE_ARRAYS.items()), \
            "the State's arrays must be C-contiguous (the kernels write into them)"
        arrays["plate_hist"] = st.plate_hist.reshape(-1) if self._plate else np.zeros(2, st.dtype)
        arrays.update(self.owned)
        return arrays

    def kwargs_for(self, kernel, **per_launch) -> dict:
        """dict: ``kernel``'s arguments by name (device mirrors on a GPU), ``per_launch`` first.

        Raises:
            TypeError: a parameter that nothing provides, or a ``per_launch`` name no parameter has.
        """
        names = parameter_names(kernel)
        unused = sorted(set(per_launch) - set(names))
        if unused:
            raise TypeError(f"kernel {kernel.__name__} has no parameter {unused[0]!r}")
        source = self._host() if not self.on_device else self._device()
        source.update(self.scalars, capacity=self.state.capacity)
        if self.half_list:  # taken at each launch: another engine may have grown the shared set since
            source.update(compact_list_fields(self.state.dtype, self.state.nb_j.size))
        source.update(per_launch)
        try:
            return {k: source[k] for k in names}
        except KeyError as e:
            raise TypeError(f"kernel {kernel.__name__}: no buffer provides parameter {e.args[0]!r}") from None

    def args_for(self, kernel, **per_launch) -> list:
        """list: :meth:`kwargs_for` in the kernel's parameter order, to call it positionally.

        The arguments are still chosen by name; only the hand-over is positional, because Taichi
        1.7 matches keywords to parameters pairwise on every call (~100 µs per launch for ~40
        parameters, measured: 9 % of a parallel-structure step at N = 2,500 on this CPU).
        """
        return list(self.kwargs_for(kernel, **per_launch).values())

    def launch(self, kernel, **per_launch) -> None:
        """Run ``kernel`` with its arguments filled by name (:meth:`args_for`), one launch at a time in
        the process (the half-list kernels share the compact list, :func:`compact_list_fields`)."""
        with _compact_list_lock:
            kernel(*self.args_for(kernel, **per_launch))

    # ------------------------------------------------------------------ device mirrors
    def _device(self) -> dict:
        host = self._host()
        for k, a in host.items():
            d = self._mirror.get(k)
            if d is None or d.shape != a.shape:
                d = self._mirror[k] = ti.ndarray(dtype=_ti_dtype(a), shape=a.shape)
                d.from_numpy(a)
        return dict(self._mirror)

    def device_array(self, name: str, a: np.ndarray):
        """A per-launch array (tracer ids, tracer samples) as the kernels take it: ``a`` itself on the
        CPU, its device mirror ``name`` with ``a`` copied in otherwise (:meth:`copy_back` returns it)."""
        if not self.on_device:
            return a
        d = self._mirror.get(name)
        if d is None or d.shape != a.shape:
            d = self._mirror[name] = ti.ndarray(dtype=_ti_dtype(a), shape=a.shape)
        d.from_numpy(a)
        return d

    @staticmethod
    def copy_back(device, a: np.ndarray) -> None:
        """Copy a :meth:`device_array` back into ``a`` (nothing to do on the CPU)."""
        if device is not a:
            a[...] = device.to_numpy()

    def sync_in(self, *extra: str) -> None:
        """Copy the dynamic arrays (and ``extra`` ones) to the device before a launch."""
        if self.on_device:
            host = self._host()
            self._device()
            for k in SYNCED_EACH_LAUNCH + extra:
                if k in host:
                    self._mirror[k].from_numpy(host[k])

    def sync_out(self, *extra: str) -> None:
        """Copy the dynamic arrays (and ``extra`` ones) back to the host after a launch."""
        if self.on_device:
            host = self._host()
            for k in SYNCED_EACH_LAUNCH + extra:
                if k in host:  # (the host arrays are contiguous: host[k] is a view of the State's)
                    np.copyto(host[k], self._mirror[k].to_numpy().reshape(host[k].shape))
