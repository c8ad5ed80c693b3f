"""Reading run files: one opener, one set of checks, one error type, for every tool.

:class:`RunFile` opens a file read-only and checks it once: it exists, is HDF5, holds every
dataset a run has (:data:`~taichi_gran.runfile.layout.REQUIRED`) with consistent shapes, and its
frames are the ones its writer recorded (:func:`recorded_frames`). Its reads name damage (a failed
Fletcher-32 checksum) instead of passing h5py's bare OSError on. The analysis, the renderer, the
exporter, the sweep and a scene's ``initial.source: hdf5`` all read through it; every problem
with the file is a :class:`~taichi_gran.errors.RunFileError`.

:func:`open_run`, :func:`recorded_frames` and :func:`checked_read` are the same checks on a bare
``h5py.File`` (the engine's resume reads its checkpoint that way); :func:`read_frame` reads one
frame as a dict.
"""
from __future__ import annotations

import functools
import json
import os
from dataclasses import dataclass
from typing import Any

import h5py
import numpy as np
import yaml

from ..errors import RunFileError, failure_cause
from .layout import FIELD_SHAPES, REQUIRED, frame_datasets, frame_fields, parameter_digest, tracer_datasets

#: "no default": :meth:`RunFile.parameter` then requires the attribute
_MISSING = object()


def decoded(value: Any) -> Any:
    """An HDF5 attribute value as plain Python: bytes as str, string arrays as lists, numpy scalars as numbers."""
    if isinstance(value, bytes):
        return value.decode("utf-8")
    if isinstance(value, np.ndarray) and value.dtype.kind in "OSU":
        return [decoded(x) for x in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [decoded(x) for x in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _damage(exc: OSError) -> str:
    """Why a read failed: a failed checksum (h5py says 'filter') or the OS error."""
    return "checksum mismatch (the data are damaged)" if "filter" in str(exc) else failure_cause(exc)


class CheckedDataset:
    """An h5py dataset whose failed reads (a Fletcher-32 checksum, a damaged chunk) raise a
    RunFileError naming the file and the dataset; ``shape``, ``ndim``, ``dtype``, ``name`` and the
    other attributes are the dataset's."""

    def __init__(self, dataset: h5py.Dataset, path=None):
        self.dataset = dataset
        self.path = os.fspath(path) if path is not None else dataset.file.filename

    def __getattr__(self, name):
        return getattr(self.dataset, name)

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, selection):
        try:
            return self.dataset[selection]
        except OSError as e:
            raise RunFileError(f"{self.path}: cannot read {self.dataset.name}: {_damage(e)}") from None


def checked_read(h: h5py.File, key: str, selection=(), path=None):
    """``h[key][selection]``, with damage (a failed checksum, an unreadable chunk) named as a RunFileError."""
    return CheckedDataset(h[key], path or h.filename)[selection]


def is_lock_refusal(exc: OSError) -> bool:
    """Whether h5py refused to open a file because HDF5's file lock is held (a writer has it open).

    (Not a bare 'lock' in the text: a truncated file's message says 'sblock->base_addr'.)
    """
    return "unable to lock file" in str(exc).lower()


def open_error(path, exc: OSError) -> RunFileError:
    """The error for a file h5py cannot open: truncated, held by a writer (ours named from its lock
    file, see :mod:`taichi_gran.runfile.lock`), or not HDF5."""
    from .lock import holder

    p = os.fspath(path)
    text = str(exc).strip()
    if "truncated file" in text:
        return RunFileError(f"{p}: truncated (cannot open as HDF5: {text}): the file is shorter than its own header "
                            f"says (a copy or download cut short, a disk that filled up, or a writer killed while "
                            f"it made the file); restore it from a good copy, or run it again")
    if is_lock_refusal(exc):
        writer = holder(p)
        who = f"being written by {writer}" if writer else "open for writing in another process (HDF5's file lock)"
        return RunFileError(f"{p}: {who}; wait for it to finish (taichi-gran info {p} shows how far it is), or "
                            f"read it as it is with HDF5_USE_FILE_LOCKING=FALSE")
    return RunFileError(f"{p} is not a taichi_gran run: not a readable HDF5 file (cannot open as HDF5: {text}); "
                        f"not an HDF5 file, or one whose writer was killed while it made it?")


class LockedFile(h5py.File):
    """An ``h5py.File`` open read-only that holds the run's read lock (:func:`~taichi_gran.runfile.lock.read_lock`)
    until it is closed: a writer of this version does not change the file under it."""

    _read_fd = None

    def close(self) -> None:
        try:
            super().close()
        finally:
            fd, self._read_fd = self._read_fd, None
            if fd is not None:
                os.close(fd)  # drops the lock


def open_h5(path, locking: bool | None = None) -> h5py.File:
    """Open ``path`` read-only for reading while it may be written (``docs/run-files.md``).

    Under the run's read lock (a writer of this version is between two writes, and waits for the
    file to be closed) the file is opened without HDF5's lock, which that writer does not hold;
    where the read lock cannot be had (another program, or an older writer, holds the file
    exclusively), as before: with ``locking`` (None: HDF5's default), and where HDF5's lock refuses
    it while a writer of ours has the file, without that lock (only its recorded frames are used).

    Raises:
        RunFileError: the file cannot be opened as HDF5 (truncated, held by a writer, not HDF5).
    """
    from .lock import holder, read_lock

    p = os.fspath(path)
    fd = read_lock(p)
    try:
        if fd is not None:
            h = LockedFile(p, "r", locking=False)
            h._read_fd, fd = fd, None
            return h
        try:
            return h5py.File(p, "r") if locking is None else h5py.File(p, "r", locking=locking)
        except OSError as e:
            if not (is_lock_refusal(e) and holder(p) is not None):
                raise open_error(p, e) from None
            first = e
        try:  # a writer of an older version holds HDF5's lock: look past it (recorded frames only)
            return h5py.File(p, "r", locking=False)
        except OSError:
            raise open_error(p, first) from None
    except OSError as e:
        raise open_error(p, e) from None
    finally:
        if fd is not None:
            os.close(fd)


def open_run(path, locking: bool | None = None) -> h5py.File:
    """Open a run file read-only, refusing a file that is missing, not HDF5 or not a run.

    Args:
        path: the run file.
        locking: h5py's ``locking`` (None: HDF5's default, ``$HDF5_USE_FILE_LOCKING``); False reads
            a file a writer holds open (what ``taichi-gran info`` does: it only looks).

    Raises:
        RunFileError: the message names the file and what is wrong (truncated, being written by a
            named process, not HDF5, the missing datasets).
    """
    p = os.fspath(path)
    if not os.path.exists(p):
        raise RunFileError(f"{p}: no such file")
    h = open_h5(p, locking)
    missing = [k for k in REQUIRED if k not in h]
    if missing:
        h.close()
        raise RunFileError(f"{p} is not a taichi_gran run: missing {', '.join('/' + k for k in missing)} "
                           f"(see docs/file-layout.md)")
    return h


def recorded_frames(h: h5py.File, path=None) -> int:
    """The number of frames a reader may use, after checking them against the writer's record.

    A file of this writer records ``frames_written`` and ``last_frame_step`` after each frame's
    data is flushed: every frame dataset must hold at least that many frames (one more is a frame
    whose writer was stopped mid-way, and is not used) and the last recorded frame's step must be
    the recorded one. A file of an older writer has no record: its frames are used as they are
    (the shortest frame dataset), unverified.

    Raises:
        RunFileError: the frames are not the ones the writer recorded (the message names them).
    """
    path = path or h.filename
    expected = frame_datasets(h)  # only the fields the file says it stores (output.fields)
    lengths = {k: h[k].shape[0] for k in expected if k in h}
    available = min(lengths.values(), default=0)
    if "frames_written" not in h.attrs:  # legacy file: not verified
        return available
    recorded = int(h.attrs["frames_written"])
    short = {k: n for k, n in lengths.items() if n < recorded}
    if short or len(lengths) < len(expected):
        what = ", ".join(f"/{k} has {n}" for k, n in short.items()) or "frame datasets are missing"
        raise RunFileError(f"{path}: damaged: the writer recorded {recorded} frames but {what}")
    if recorded:
        last = int(checked_read(h, "particles/all/position/step", recorded - 1, path))
        if last != int(h.attrs["last_frame_step"]):
            raise RunFileError(f"{path}: damaged: frame {recorded - 1} has step {last}, the writer recorded "
                               f"step {int(h.attrs['last_frame_step'])}")
    return recorded


PARAMETERS = "/parameters/taichi_gran"


def parameters(h: h5py.File, path=None) -> dict:
    """The attributes of ``/parameters/taichi_gran`` as plain values, each one its writer stored a
    SHA-256 of (attribute ``sha256``: the scene, species, Δt, period, frame interval) checked
    against it; files written before the checksums are read as they are.

    Raises:
        RunFileError: an attribute cannot be read, or does not match its checksum (named).
    """
    path = path or h.filename
    try:
        attrs = h[PARAMETERS].attrs
        raw = {k: attrs[k] for k in attrs.keys()}
    except (KeyError, OSError, ValueError, TypeError, RuntimeError) as e:
        raise RunFileError(f"{path}: damaged: cannot read the attributes of {PARAMETERS}: "
                           f"{failure_cause(e)}") from None
    if "sha256" in raw:
        try:
            digests = json.loads(decoded(raw.pop("sha256")))
            assert isinstance(digests, dict)
        except (ValueError, TypeError, AssertionError):
            raise RunFileError(f"{path}: damaged: {PARAMETERS} attribute 'sha256' (the checksums of the stored "
                               f"scene and parameters) cannot be read") from None
        for key, want in digests.items():
            if key not in raw:
                raise RunFileError(f"{path}: damaged: {PARAMETERS} lacks attribute {key!r}, which its checksums "
                                   f"list")
            if parameter_digest(raw[key]) != want:
                raise RunFileError(f"{path}: damaged: {PARAMETERS} attribute {key!r}: checksum mismatch (the "
                                   f"stored {'scene' if key == 'scene_yaml' else 'parameter'} is not what its "
                                   f"writer wrote); restore the file from a good copy")
    return {k: decoded(v) for k, v in raw.items()}


def stored_scene(h: h5py.File, path=None) -> dict:
    """The scene a run file was made from (checked, see :func:`parameters`) as a mapping.

    Raises:
        RunFileError: the file stores no scene, or a damaged one.
    """
    path = path or h.filename
    text = parameters(h, path).get("scene_yaml")
    if text is None:
        raise RunFileError(f"{path}: not a taichi_gran run file: {PARAMETERS} lacks attribute 'scene_yaml'")
    try:
        data = yaml.safe_load(str(text))
    except yaml.YAMLError as e:
        raise RunFileError(f"{path}: damaged: {PARAMETERS} attribute 'scene_yaml' is not YAML "
                           f"({str(e).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise RunFileError(f"{path}: damaged: {PARAMETERS} attribute 'scene_yaml' holds no scene")
    return data


def missing_field(path, h: h5py.File, field: str, needed_for: str) -> str:
    """The message for a reader that needs a frame field the run did not store (``output.fields``)."""
    return (f"{path}: stores no {field} frames (it was run with output.fields = [{', '.join(frame_fields(h))}]), "
            f"needed for {needed_for}; run the scene with {field} in output.fields")


def read_tracers(h: h5py.File, path=None, first_step: int | None = None, velocity: bool = True) -> dict | None:
    """The tracer samples of a run file (either layout) as arrays, cut to the recorded samples.

    Args:
        h: the open run file; ``path`` its name for messages.
        first_step: keep only the samples from the first one at or after this step (the steps
            increase), and read no others; None: all.
        velocity: read the velocities (where stored).

    Returns:
        None, or a dict with ``id`` (K,), ``step`` (S,), ``time`` (S,), ``position`` (S, K, 2)
        (unwrapped) and ``velocity`` (S, K, 2) where stored (and asked for).

    Raises:
        RunFileError: damaged tracer data.
    """
    t = tracer_datasets(h)
    if t is None:
        return None
    ns = t.samples
    path = path or h.filename

    def read(ds, selection):
        return np.asarray(CheckedDataset(ds, path)[selection])

    step = read(t.step, slice(ns))
    first = 0 if first_step is None else int(np.searchsorted(step, first_step, side="left"))
    keep = slice(first, ns)
    out = {"id": read(t.id, ()), "step": step[first:], "position": read(t.position, keep)}
    if t.time is not None:
        out["time"] = read(t.time, keep)
    if velocity and t.velocity is not None:
        out["velocity"] = read(t.velocity, keep)
    return out


@dataclass
class Frame:
    """One run frame, in id order.

    Attributes:
        index: frame number in the run file (0 = the initial state).
        step: integration step.
        time: simulated time (step × Δt).
        position: (N, 2) unwrapped positions.
        velocity: (N, 2) velocities, or None if the run does not store them.
        angular_velocity: (N,) ω_z, or None if the run does not store them.
    """

    index: int
    step: int
    time: float
    position: np.ndarray
    velocity: np.ndarray | None
    angular_velocity: np.ndarray | None


class RunFile:
    """A run file open for reading, checked on opening (``docs/file-layout.md``, ``docs/run-files.md``).

    Opening refuses a file that is missing, not HDF5, lacks a dataset every run has, has shapes
    that do not fit together, or whose frames are not the ones its writer recorded. Every read
    through it names damage. Use it as a context manager (or call :meth:`close`).

    Args:
        path: the run file.

    Attributes:
        path: the file (str); ``name`` its base name.
        h5: the open ``h5py.File``.
        n: N, the number of particles.
        n_frames: F, the frames readers use: those the writer recorded (all of an older file's).
        step: (F,) integration step of each frame.
        time: (F,) time of each frame (``step * dt``).
        box: (2,) box side lengths (L_x, L_y).
        radius: (N,) disk radii R_i.
        species: (N,) species index of each particle.
        fields: the per-particle fields the frames store (``output.fields``).
        positions: the (F', N, 2) unwrapped positions r_i(t_n), id order, read on demand (an h5py
            dataset whose reads name damage; F' may exceed F by a frame begun but not recorded).

    The run's parameters (``dt``, ``period``, ``steps_per_frame``, ``species_names``, ``driven``,
    ``scene_yaml``) are read on first use: a file without one is refused only by a reader that
    needs it (:meth:`parameter`).

    Raises:
        RunFileError: any of the problems above; the message names the file and what is wrong.
    """

    def __init__(self, path):
        self.path = os.fspath(path)
        self.name = os.path.basename(self.path)
        self.h5 = open_run(self.path)
        try:
            self._read_constants()
        except BaseException:
            self.h5.close()
            raise

    def _read_constants(self) -> None:
        part = "particles/all/"
        self.positions = self.dataset(part + "position/value")
        self.box = np.asarray(self.read(part + "box/edges"), dtype=np.float64).reshape(-1)
        self.radius = np.asarray(self.read(part + "radius"), dtype=np.float64)
        self.species = np.asarray(self.read(part + "species"), dtype=np.int64)
        pos = self.positions
        n = self.radius.shape[0] if self.radius.ndim == 1 else None
        fits = n is not None and pos.ndim == 3 and pos.shape[1:] == (n, 2) and self.species.shape == (n,)
        if not fits or self.box.shape != (2,):
            raise RunFileError(
                f"{self.path} is not a taichi_gran run: /{part}position/value has shape {pos.shape}, radius "
                f"{self.radius.shape}, species {self.species.shape}, box/edges {self.box.shape}; expected "
                f"(F, N, 2), (N,), (N,), (2,)")
        self.n = int(n)
        # a run being written may have one dataset a frame ahead of another: recorded_frames counts only
        # frames all of them hold, and of those only the ones the writer recorded
        self.n_frames = recorded_frames(self.h5, self.path)
        self.step = np.asarray(self.read(part + "position/step", slice(self.n_frames)), dtype=np.int64)
        self.time = np.asarray(self.read(part + "position/time", slice(self.n_frames)), dtype=np.float64)
        self.fields = frame_fields(self.h5)

    # ------------------------------------------------------------------ opening and closing
    def close(self) -> None:
        """Close the file."""
        self.h5.close()

    def __enter__(self) -> "RunFile":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ reads
    def read(self, key: str, selection=()):
        """``h5[key][selection]``, damage named (see :func:`checked_read`)."""
        return checked_read(self.h5, key, selection, self.path)

    def dataset(self, key: str) -> CheckedDataset:
        """The dataset ``key``, for reads on demand that name damage."""
        return CheckedDataset(self.h5[key], self.path)

    def values(self, field: str, needed_for: str) -> CheckedDataset:
        """The (F', N, ...) values of a frame field (``velocity``, ``angular_velocity``, ``position``).

        Raises:
            RunFileError: the run did not store that field (``output.fields``), or its values do not
                cover the :attr:`n_frames` frames of the run's N particles; the message says what
                needed it (``needed_for``).
        """
        key = f"particles/all/{field}/value"
        if field not in self.fields or key not in self.h5:
            raise RunFileError(missing_field(self.path, self.h5, field, needed_for))
        ds = self.dataset(key)
        need = (self.n, *FIELD_SHAPES.get(field, ds.shape[2:]))
        if ds.shape[0] < self.n_frames or ds.shape[1:] != need:
            raise RunFileError(f"{self.path}: /{key} has shape {ds.shape}; need "
                               f"({self.n_frames}+, {', '.join(map(str, need))}) for {needed_for}")
        return ds

    def frame(self, index: int) -> Frame:
        """Frame ``index`` (negative counts from the end) with every field the run stores at its step.

        Raises:
            RunFileError: no frames, or no such frame.
        """
        nf = self.n_frames
        if nf == 0:
            raise RunFileError(f"{self.path}: has no frames")
        if not -nf <= index < nf:
            raise RunFileError(f"{self.path}: frame {index} out of range (the file has {nf} frames, 0..{nf - 1})")
        index %= nf
        step = int(self.step[index])
        return Frame(index=index, step=step, time=float(self.time[index]),
                     position=np.asarray(self.positions[index], dtype=np.float64),
                     velocity=self._field_at("velocity", index, step),
                     angular_velocity=self._field_at("angular_velocity", index, step))

    def _field_at(self, field: str, index: int, step: int) -> np.ndarray | None:
        """Frame ``index`` of a field, or None if the run does not store it at that step."""
        group = f"particles/all/{field}/"
        if field not in self.fields or group + "value" not in self.h5 or group + "step" not in self.h5:
            return None
        if min(self.h5[group + "value"].shape[0], self.h5[group + "step"].shape[0]) <= index:
            return None
        if int(self.read(group + "step", index)) != step:
            return None
        return np.asarray(self.read(group + "value", index), dtype=np.float64)

    def tracers(self, first_step: int | None = None, velocity: bool = True) -> dict | None:
        """The tracer samples as arrays (see :func:`read_tracers`), or None."""
        return read_tracers(self.h5, self.path, first_step=first_step, velocity=velocity)

    # ------------------------------------------------------------------ parameters (read once)
    def parameter(self, key: str, default: Any = _MISSING) -> Any:
        """An attribute of ``/parameters/taichi_gran``, decoded (see :func:`decoded`).

        Raises:
            RunFileError: the file lacks it and no ``default`` was given.
        """
        attrs = self._parameters
        if key in attrs:
            return attrs[key]
        if default is _MISSING:
            raise RunFileError(f"{self.path}: not a taichi_gran run file: /parameters/taichi_gran lacks attribute "
                               f"{key!r}")
        return default

    @functools.cached_property
    def _parameters(self) -> dict:
        """The checked attributes of ``/parameters/taichi_gran`` (:func:`parameters`)."""
        return parameters(self.h5, self.path)

    @functools.cached_property
    def dt(self) -> float:
        """Integration time step Δt."""
        return float(self.parameter("dt"))

    @functools.cached_property
    def period(self) -> float:
        """Driving period T = 2π/ω."""
        return float(self.parameter("period"))

    @functools.cached_property
    def steps_per_frame(self) -> int | None:
        """Steps between frames (None if not stored)."""
        spf = self.parameter("steps_per_frame", None)
        return None if spf is None else int(spf)

    @functools.cached_property
    def species_names(self) -> list:
        """Name of each species index."""
        names = self.parameter("species_names")
        return [str(s) for s in (names if isinstance(names, list) else [names])]

    @functools.cached_property
    def driven(self) -> np.ndarray:
        """(S,) 0/1 per species: feels F0 sin(ωt) ŷ."""
        return np.atleast_1d(np.asarray(self.parameter("driven"), dtype=np.int64))

    @functools.cached_property
    def scene_yaml(self) -> str:
        """The fully resolved scene the run was made from (YAML text); '' if the file has none."""
        return str(self.parameter("scene_yaml", ""))

    def scene_data(self) -> dict:
        """The stored scene as a mapping.

        Raises:
            RunFileError: the file stores no scene, or a damaged one.
        """
        return stored_scene(self.h5, self.path)

    @property
    def status(self) -> str:
        """The root ``status`` attribute (``running``, ``complete``, ``interrupted: ...``, ``failed: ...``)."""
        return str(decoded(self.h5.attrs.get("status", "")))


def read_frame(path, frame: int = -1) -> dict:
    """Read one frame of a run file.

    Returns:
        dict with ``position`` (unwrapped), ``velocity``, ``angular_velocity`` (None for a
        field the run does not store, ``output.fields``), ``radius``, ``species``, ``box``,
        ``step`` (all in id order).

    Raises:
        RunFileError: not a run file, no such frame, or frames that are damaged.
    """
    with RunFile(path) as run:
        fr = run.frame(frame)
        return {"position": fr.position, "velocity": fr.velocity, "angular_velocity": fr.angular_velocity,
                "radius": run.radius, "species": run.read("particles/all/species"),  # (as stored: int32)
                "box": tuple(run.box), "step": fr.step}
