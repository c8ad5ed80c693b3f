"""Run files: an H5MD-style HDF5 trajectory writer and the readers for it.

Layout: ``docs/file-layout.md``. Frames go into resizable chunked datasets and are
flushed one by one, and the root attribute ``status`` says ``running``, ``complete`` or
``failed: ...``: a run that stops on an error keeps every frame written before it, and a
file whose writer was killed still says ``running`` — it never looks complete.
"""
from __future__ import annotations

import math
from pathlib import Path

import h5py
import numpy as np

from . import __version__

SCHEMA = "taichi_gran-run-1"
REQUIRED = ("particles/all/position/value", "particles/all/velocity/value", "particles/all/angular_velocity/value",
            "particles/all/radius", "particles/all/species", "particles/all/box/edges", "parameters/taichi_gran")


class RunFileError(ValueError):
    """A file is missing, is not a taichi_gran run, or lacks what was asked for."""


class RunWriter:
    """Writes one run file.

    Args:
        path: output file; refused if it exists unless ``overwrite``.
        scene: the resolved :class:`~taichi_gran.scene.Scene`.
        state: the initial :class:`~taichi_gran.state.State` (for N, species, radii, box).
        steps_per_frame: frame interval in steps.
        tracer_ids: ids of the tracer particles (may be empty).
        append: open an existing run file to continue it (resume).
    """

    def __init__(self, path, scene, state, steps_per_frame: int, tracer_ids=(), overwrite=False, append=False):
        import taichi as ti

        self.path = Path(path)
        self.steps_per_frame = int(steps_per_frame)
        self.checkpoint_step = None  # step of the last checkpoint this writer wrote
        if append:
            try:
                self.h5 = h5py.File(self.path, "r+")
            except OSError as e:
                raise RunFileError(f"{self.path}: cannot open to append ({e})") from None
            self._truncate_after(state.step)
            if "analysis" in self.h5:  # it describes the frames before the resume
                del self.h5["analysis"]
            self.h5.attrs["status"] = "running"
            return
        if self.path.exists() and not overwrite:
            raise RunFileError(f"{self.path}: exists already; choose another --out or pass --overwrite")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.h5 = h5py.File(self.path, "w")
        h = self.h5
        h.attrs["status"] = "running"
        h.attrs["schema"] = SCHEMA
        hm = h.create_group("h5md")
        hm.attrs["version"] = np.array([1, 1])
        hm.create_group("creator").attrs.update({"name": "taichi_gran", "version": __version__})
        hm.create_group("author").attrs["name"] = "taichi_gran user"
        part = h.create_group("particles/all")
        box = part.create_group("box")
        box.attrs["dimension"] = 2
        box.attrs["boundary"] = np.array([b"periodic", b"periodic"])
        box.create_dataset("edges", data=np.array(state.box, dtype=np.float64))
        n = state.n
        for name, shape in (("position", (n, 2)), ("velocity", (n, 2)), ("angular_velocity", (n,))):
            g = part.create_group(name)
            g.create_dataset("step", shape=(0,), maxshape=(None,), dtype=np.int64, chunks=(256,))
            g.create_dataset("time", shape=(0,), maxshape=(None,), dtype=np.float64, chunks=(256,))
            g.create_dataset("value", shape=(0,) + shape, maxshape=(None,) + shape, dtype=np.float64,
                             chunks=(1,) + shape)
        part["position"].attrs["unwrapped"] = 1
        part.create_dataset("species", data=state.species_by_id())
        part.create_dataset("radius", data=state.radii())
        p = h.create_group("parameters/taichi_gran")
        p.attrs["scene_yaml"] = scene.to_yaml()
        p.attrs["package_version"] = __version__
        p.attrs["taichi_version"] = ".".join(str(v) for v in ti.__version__)
        p.attrs["species_names"] = [sp["name"] for sp in scene["species"]]
        p.attrs["driven"] = np.array([int(sp["driven"]) for sp in scene["species"]])
        p.attrs["dt"] = scene["integration"]["dt"]
        p.attrs["period"] = 2 * math.pi / scene["drive"]["omega"]
        p.attrs["steps_per_frame"] = self.steps_per_frame
        if len(tracer_ids):
            t = h.create_group("observables/tracers")
            k = len(tracer_ids)
            t.create_dataset("id", data=np.asarray(tracer_ids, dtype=np.int64))
            t.create_dataset("step", shape=(0,), maxshape=(None,), dtype=np.int64, chunks=(4096,))
            t.create_dataset("time", shape=(0,), maxshape=(None,), dtype=np.float64, chunks=(4096,))
            for name in ("position", "velocity"):
                t.create_dataset(name, shape=(0, k, 2), maxshape=(None, k, 2), dtype=np.float64,
                                 chunks=(max(1, min(4096, (1 << 20) // (16 * k))), k, 2))
        h.flush()

    def _truncate_after(self, step: int) -> None:
        """Drop frames and tracer samples written after ``step`` (a resume from an older checkpoint)."""
        groups = [self.h5[f"particles/all/{n}"] for n in ("position", "velocity", "angular_velocity")]
        if "observables/tracers" in self.h5:
            groups.append(self.h5["observables/tracers"])
        for g in groups:
            keep = int(np.searchsorted(g["step"][...], step, side="right"))
            for name in g:
                if name != "id" and g[name].shape[0] > keep:
                    g[name].resize(keep, axis=0)

    @staticmethod
    def _append(ds, values):
        m = ds.shape[0]
        ds.resize(m + len(values), axis=0)
        ds[m:] = values

    def append_frame(self, state, dt: float) -> None:
        """Append the current state as one frame (id order, unwrapped) and flush."""
        part = self.h5["particles/all"]
        for name, val in (("position", state.unwrapped_positions()), ("velocity", state.velocities()),
                          ("angular_velocity", state.angular_velocities())):
            g = part[name]
            self._append(g["step"], [state.step])
            self._append(g["time"], [state.step * dt])
            self._append(g["value"], val[None])
        self.h5.flush()

    def append_tracers(self, steps, buf: np.ndarray, dt: float) -> None:
        """Append tracer samples: ``buf`` (S, K, 4) = unwrapped x, y, v_x, v_y per step."""
        t = self.h5["observables/tracers"]
        self._append(t["step"], steps)
        self._append(t["time"], np.asarray(steps) * dt)
        self._append(t["position"], buf[:, :, :2].astype(np.float64))
        self._append(t["velocity"], buf[:, :, 2:].astype(np.float64))

    def write_checkpoint(self, state) -> None:
        """Point ``/checkpoint`` at a fresh copy of the complete state (bit-identical resume).

        Two slots, ``/checkpoint_slots/0`` and ``/1``, take turns: the new state is written into
        the slot ``/checkpoint`` does not point at, marked complete, and only then does the (soft)
        link move. A writer killed mid-way leaves the previous checkpoint intact, and the slots are
        overwritten in place, so a long run's file does not grow with every checkpoint.
        """
        if "checkpoint_tmp" in self.h5:  # left by an older writer
            del self.h5["checkpoint_tmp"]
        slots = self.h5.require_group("checkpoint_slots")
        link = self.h5.get("checkpoint", getlink=True)
        current = link.path if isinstance(link, h5py.SoftLink) else None
        target = "/checkpoint_slots/1" if current == "/checkpoint_slots/0" else "/checkpoint_slots/0"
        g = slots.require_group(target.rsplit("/", 1)[1])
        g.attrs["complete"] = 0
        self.h5.flush()
        state.to_group(g)
        g.attrs["complete"] = 1
        self.h5.flush()
        if "checkpoint" in self.h5 or link is not None:
            del self.h5["checkpoint"]
        self.h5["checkpoint"] = h5py.SoftLink(target)
        self.h5.flush()
        self.checkpoint_step = state.step

    def close(self, status: str = "complete") -> None:
        """Set the status attribute and close the file."""
        if self.h5:
            self.h5.attrs["status"] = status
            self.h5.close()
            self.h5 = None


def open_run(path) -> h5py.File:
    """Open a run file read-only, with a clear error if it is not one."""
    p = Path(path)
    if not p.exists():
        raise RunFileError(f"{p}: no such file")
    try:
        h = h5py.File(p, "r")
    except OSError as e:
        raise RunFileError(f"{p}: cannot open as HDF5 ({e}); not an HDF5 file, or still being written?") from None
    missing = [k for k in REQUIRED if k not in h]
    if missing:
        h.close()
        raise RunFileError(f"{p}: not a taichi_gran run file (missing {', '.join(missing)})")
    return h


def read_frame(path, frame: int = -1) -> dict:
    """Read one frame of a run file.

    Returns:
        dict with ``position`` (unwrapped), ``velocity``, ``angular_velocity``, ``radius``,
        ``species``, ``box``, ``step`` (all in id order).
    """
    with open_run(path) as h:
        part = h["particles/all"]
        nf = part["position/value"].shape[0]
        if nf == 0:
            raise RunFileError(f"{path}: has no frames")
        if not -nf <= frame < nf:
            raise RunFileError(f"{path}: frame {frame} out of range (the file has {nf} frames, 0..{nf - 1})")
        return {
            "position": part["position/value"][frame],
            "velocity": part["velocity/value"][frame],
            "angular_velocity": part["angular_velocity/value"][frame],
            "radius": part["radius"][...],
            "species": part["species"][...],
            "box": tuple(part["box/edges"][...]),
            "step": int(part["position/step"][frame]),
        }
