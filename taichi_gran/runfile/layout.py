"""Where a run file keeps what: the dataset names and shapes of ``docs/file-layout.md``.

Shared by the writer and the reader. Tracers are H5MD elements in ``/particles/tracers``; files of
the previous writer keep theirs in ``/observables/tracers``, and :func:`tracer_datasets` finds
either.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass

import h5py
import numpy as np

SCHEMA = "taichi_gran-run-1"
#: what every run file holds (readers refuse a file without one of them; the box first, the
#: message names the missing ones in this order)
REQUIRED = ("particles/all/box/edges", "particles/all/position/value", "particles/all/position/step",
            "particles/all/position/time", "particles/all/radius", "particles/all/species",
            "parameters/taichi_gran")
#: the per-particle fields a frame can store (scene key ``output.fields``), in file order
FRAME_FIELDS = ("position", "velocity", "angular_velocity")
#: the shape of one particle's value of each frame field
FIELD_SHAPES = {"position": (2,), "velocity": (2,), "angular_velocity": ()}
#: H5MD ``unit`` attributes (units module syntax): reduced units, lengths in d (the small-disk
#: diameter), times in T (the scene's time unit: the driving period at drive.omega = 2π)
UNITS = {"position": "d", "velocity": "d T-1", "angular_velocity": "T-1", "time": "T", "length": "d"}
#: H5MD particles group of the tracer samples (this writer) and the group of the previous writer
TRACERS = "particles/tracers"
LEGACY_TRACERS = "observables/tracers"


#: the attributes of ``/parameters/taichi_gran`` that readers trust (a resume, the analysis): each one's
#: SHA-256 is stored with them, in the attribute ``sha256`` (a JSON object, name -> hex digest)
CHECKED_PARAMETERS = ("scene_yaml", "species_names", "driven", "dt", "period", "steps_per_frame")
#: the constant per-particle datasets, stored with a Fletcher-32 checksum like the frames
CONSTANT_DATASETS = ("particles/all/box/edges", "particles/all/radius", "particles/all/species")


def parameter_digest(value) -> str:
    """The SHA-256 of an attribute value as plain Python (bytes as str, arrays as lists, numbers as
    JSON numbers: a float's repr is exact), the same before writing and after reading back."""
    if isinstance(value, bytes):
        value = value.decode("utf-8")
    elif isinstance(value, np.ndarray):
        value = [v.decode("utf-8") if isinstance(v, bytes) else v for v in value.tolist()]
    elif isinstance(value, np.generic):
        value = value.item()
    return hashlib.sha256(json.dumps(value, sort_keys=True).encode("utf-8")).hexdigest()


def frame_fields(h: h5py.File) -> tuple[str, ...]:
    """The per-particle fields the frames of a run file store (``/particles/all`` attribute
    ``fields``; all three in files of the writers before ``output.fields``)."""
    stored = h["particles/all"].attrs.get("fields") if "particles/all" in h else None
    if stored is None:
        return FRAME_FIELDS
    names = [s.decode() if isinstance(s, bytes) else str(s) for s in np.atleast_1d(stored)]
    return tuple(f for f in FRAME_FIELDS if f in names)


def frame_datasets(h: h5py.File) -> tuple[str, ...]:
    """The step, time and value datasets of the fields the file's frames store."""
    return tuple(f"particles/all/{g}/{d}" for g in frame_fields(h) for d in ("step", "time", "value"))


@dataclass
class TracerDatasets:
    """Where a run file keeps its tracer samples, in either layout (see :func:`tracer_datasets`).

    Attributes:
        holder: the group with the ``samples_written`` attribute (``/particles/tracers`` or
            ``/observables/tracers``).
        id: (K,) particle id of each tracer column.
        step, time: (S,) step and time of each sample (of the position samples).
        position: (S, K, 2) unwrapped positions.
        velocity: (S, K, 2) velocities, or None.
        sample_groups: the groups whose datasets (all but ``id``) run along the sample axis.
        legacy: the previous writer's ``/observables/tracers`` layout.
    """

    holder: h5py.Group
    id: h5py.Dataset
    step: h5py.Dataset
    time: h5py.Dataset | None
    position: h5py.Dataset
    velocity: h5py.Dataset | None
    sample_groups: list
    legacy: bool

    @property
    def samples(self) -> int:
        """The samples a reader may use: those in every dataset, and no more than the writer recorded."""
        lengths = [ds.shape[0] for g in self.sample_groups for name, ds in g.items()
                   if name != "id" and isinstance(ds, h5py.Dataset)]
        n = min(lengths, default=0)
        if "samples_written" in self.holder.attrs:  # samples after the record belong to no finished write
            n = min(n, int(self.holder.attrs["samples_written"]))
        return n


def tracer_datasets(h: h5py.File) -> TracerDatasets | None:
    """The tracer datasets of a run file: ``/particles/tracers/{id, position, velocity}`` (H5MD
    elements, this writer) or ``/observables/tracers/{id, step, time, position, velocity}`` (the
    previous writer); None if the file has neither (or they lack ids or positions)."""
    if TRACERS in h:
        g = h[TRACERS]
        if "id" not in g or "position" not in g or not all(k in g["position"] for k in ("step", "value")):
            return None
        pos, vel = g["position"], g.get("velocity")
        has_vel = vel is not None and "value" in vel
        return TracerDatasets(holder=g, id=g["id"], step=pos["step"], time=pos.get("time"), position=pos["value"],
                              velocity=vel["value"] if has_vel else None,
                              sample_groups=[pos] + ([vel] if has_vel else []), legacy=False)
    if LEGACY_TRACERS in h:
        g = h[LEGACY_TRACERS]
        if not all(k in g for k in ("id", "step", "position")):
            return None
        return TracerDatasets(holder=g, id=g["id"], step=g["step"], time=g.get("time"), position=g["position"],
                              velocity=g.get("velocity"), sample_groups=[g], legacy=True)
    return None
