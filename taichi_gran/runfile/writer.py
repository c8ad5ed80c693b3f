"""Writing run files: :class:`RunWriter`, an H5MD-style HDF5 trajectory writer.

Layout: ``docs/file-layout.md``; what a file promises: ``docs/run-files.md``. Frames go into
resizable chunked datasets with Fletcher-32 checksums and are flushed one by one; after each
frame the writer records how many frames it wrote (root attributes ``frames_written`` and
``last_frame_step``), and readers (:mod:`taichi_gran.runfile.reader`) refuse a file whose frames
are not those. The root attribute ``status`` says ``running``, ``complete``, ``interrupted: ...``
or ``failed: ...``: a run that stops on an error keeps every frame written before it, and a file
whose writer was killed still says ``running`` — it never looks complete.

Every write is checked: the first one that fails (no space, quota, I/O error), or a frame or
checkpoint that would not fit in the free space, raises :class:`RunWriteError` naming the file
and the cause, and :meth:`RunWriter.close` then rolls the datasets back to the recorded frames
and marks the file ``failed``. The raw-data chunk cache is off (``rdcc_nbytes=0``) so that a
failed write fails in the call that made it rather than later in a destructor, and a small
reserve file beside the run is given back on a failure so that closing the file has room.

Tracer values are stored chunked and compressed losslessly (byte shuffle, then deflate level 1:
built into every HDF5 library, so any HDF5 reader decodes them), the Fletcher-32 checksum last;
frame values are stored uncompressed (``docs/file-layout.md`` says why). A resumed file of the
previous writer keeps its tracers in ``/observables/tracers``.
"""
from __future__ import annotations

import contextlib
import getpass
import glob
import json
import logging
import math
import os
import re
import resource
import shutil
from pathlib import Path

import h5py
import numpy as np

from .. import __version__
from ..errors import RunFileError, RunWriteError, failure_cause
from .lock import WriterLock, WriteSections
from .reader import recorded_frames
from .layout import (CHECKED_PARAMETERS, FIELD_SHAPES, FRAME_FIELDS, SCHEMA, TRACERS, UNITS, frame_fields,
                     parameter_digest, tracer_datasets)

#: the HDF5 filter arguments that add a checksum to every chunk (damage is detected on read)
CHECKSUM = {"fletcher32": True}
#: lossless compression of frame and tracer data, before the checksum (h5py's filter order is
#: shuffle, deflate, Fletcher-32): the byte shuffle groups the float64 exponent bytes, which
#: deflate then packs; level 1 because higher levels gain little on float data and cost time.
#: Deflate (not lzf) because every HDF5 library has it, so other tools read the files.
COMPRESSED = {"shuffle": True, "compression": "gzip", "compression_opts": 1, **CHECKSUM}
#: the largest tracer chunk (bytes of raw data)
TRACER_CHUNK_BYTES = 1 << 20
#: bytes kept in a reserve file beside a run being written, given back to close it after a failed write
RESERVE_BYTES = 256 * 1024
#: the HDF5 bookkeeping (chunk index, object headers) a frame may add, on top of its raw data
FRAME_OVERHEAD = 4096


log = logging.getLogger(__name__)

def free_bytes(directory) -> int:
    """Free bytes on the file system holding ``directory`` (what a non-root writer may use)."""
    return shutil.disk_usage(directory).free


#: the largest file of the file systems that limit it (FAT32: 4 GiB - 1 byte), by type in /proc/mounts
FS_MAX_FILE = {"vfat": 2**32 - 1, "msdos": 2**32 - 1, "fat": 2**32 - 1, "umsdos": 2**32 - 1}
#: bytes a run file keeps below a file-size limit: what HDF5 writes when the file is closed (its
#: bookkeeping, the status). A limit, unlike a full disk, cannot be undone by giving a reserve
#: file back, so the writer never goes closer to it than this.
LIMIT_MARGIN = 256 * 1024


def _fs_type(path) -> str | None:
    """The type of the file system holding ``path`` (the longest mount point above it), or None."""
    try:
        target = os.path.realpath(path)
        best, kind = "", None
        with open("/proc/self/mounts") as f:
            for line in f:
                parts = line.split()
                if len(parts) < 3:
                    continue
                point = parts[1].replace("\\040", " ")
                if (target == point or target.startswith(point.rstrip("/") + "/")) and len(point) >= len(best):
                    best, kind = point, parts[2]
        return kind
    except OSError:
        return None


def file_size_limit(directory) -> tuple[int, str] | None:
    """The largest size a file written in ``directory`` may reach, and why: this process's
    RLIMIT_FSIZE (``ulimit -f``; a write past it fails with EFBIG, or kills a process that does not
    ignore SIGXFSZ) or the file system's own limit (FAT32's 4 GiB); None if there is none."""
    limits = []
    soft = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    if soft != resource.RLIM_INFINITY:
        limits.append((int(soft), "the file-size limit of this process (ulimit -f, RLIMIT_FSIZE)"))
    kind = _fs_type(directory)
    if kind in FS_MAX_FILE:
        limits.append((FS_MAX_FILE[kind], f"the largest file a {kind} file system holds"))
    return min(limits) if limits else None


def _quietly(action) -> None:
    """Run a last-resort clean-up step whose failure must not hide the error that led to it."""
    try:
        action()
    except Exception:
        pass


def _mib(nbytes: float) -> str:
    return f"{nbytes / 2**20:.3g} MiB"


def state_bytes(state) -> int:
    """Bytes a checkpoint of ``state`` holds (its datasets' raw data)."""
    from ..state import DYNAMIC, STATIC

    return sum(int(getattr(state, k).nbytes) for k in DYNAMIC + STATIC) + FRAME_OVERHEAD


def frame_bytes(n: int, n_tracers: int, steps_per_frame: int, fields=FRAME_FIELDS) -> int:
    """Bytes one frame (and the tracer samples of one frame interval) adds to a run file, at most.

    The raw (uncompressed) size, so a free-space check with it is on the safe side: ``fields``
    as ``output.fields`` (8 bytes per component and particle, plus step and time per field),
    the tracers' position and velocity with a step and time each per sample.
    """
    per_frame = sum(8 * n * math.prod(FIELD_SHAPES[f]) + 16 for f in fields)
    per_sample = 2 * (16 * n_tracers + 16) if n_tracers else 0
    return per_frame + per_sample * steps_per_frame + FRAME_OVERHEAD


def _fixed_string(text: str) -> np.bytes_:
    """``text`` as a fixed-length string attribute value (H5MD asks for those in ``/h5md``)."""
    return np.bytes_(str(text).encode("utf-8"))


def author_name() -> str:
    """The H5MD author: ``$TAICHI_GRAN_AUTHOR``, else the login name, else ``unknown``."""
    name = os.environ.get("TAICHI_GRAN_AUTHOR", "").strip()
    if name:
        return name
    try:
        return getpass.getuser() or "unknown"
    except Exception:  # no USER/LOGNAME and no passwd entry (some containers)
        return "unknown"


def _tracer_chunk_rows(n_tracers: int, steps_per_frame: int) -> int:
    """Samples per tracer chunk: the largest divisor of the frame interval that fits in
    TRACER_CHUNK_BYTES, so that each frame interval's samples fill whole chunks (a compressed
    chunk written in parts would be read back, decompressed and rewritten for every part)."""
    fit = max(1, TRACER_CHUNK_BYTES // (16 * max(1, n_tracers)))
    spf = max(1, int(steps_per_frame))
    if spf <= fit:
        return spf
    best = 1
    d = 1
    while d * d <= spf:
        if spf % d == 0:
            for c in (d, spf // d):
                if c <= fit:
                    best = max(best, c)
        d += 1
    return best


def run_file_path(scene, out_dir=None) -> Path:
    """The run file of ``scene`` in ``out_dir`` (default ``runs/``): ``output.file`` or ``<name>.h5``.

    Raises:
        SceneError: ``output.file`` (or the name) is absolute or climbs out of the folder with ``..``.
    """
    from ..scene import SceneError

    given = scene["output"]["file"]
    name = given or f"{scene['name']}.h5"
    key = "output.file" if given else "name"
    parts = Path(name).parts
    if Path(name).is_absolute() or ".." in parts or not parts:
        raise SceneError(f"{key} = {name!r}: must be a relative file name inside --out (not absolute, "
                         f"no '..'); choose the folder with --out")
    return Path(out_dir if out_dir else "runs") / name


def remove_stale_new_files(path: Path) -> list[Path]:
    """Delete the ``.<name>.new-<pid>`` files (and their reserve files) that an ``--overwrite`` run of
    ``path`` left when it was killed before its first checkpoint; call it holding the run's lock.

    Every writer of ``path``, the one of such a file too, holds the run's lock until it closes: so while
    we hold it no living process writes any of them, whatever their pid (and on whichever host). What
    such a file holds is a run stopped before its first checkpoint after step 0: nothing to resume.
    """
    removed = []
    mine = re.compile(rf"\.{re.escape(path.name)}\.new-[0-9]+(\.reserve)?")  # (and its reserve file)
    for tmp in path.parent.glob(f".{glob.escape(path.name)}.new-*"):
        if mine.fullmatch(tmp.name):
            try:
                tmp.unlink()
            except OSError as e:  # (best effort: the new run does not need it gone)
                log.warning("%s: cannot remove this left-over of a killed --overwrite run: %s", tmp, e.strerror)
                continue
            log.info("%s: removed, left by a killed --overwrite run of %s", tmp, path.name)
            removed.append(tmp)
    return removed


class RunWriter:
    """Writes one run file.

    Args:
        path: output file; refused if it exists unless ``overwrite``. With ``overwrite`` an existing
            file stays untouched until the new run's first checkpoint after step 0 (or its
            completion): until then the new run goes to ``.<name>.new-<pid>`` beside it.
        scene: the resolved :class:`~taichi_gran.scene.Scene`.
        state: the initial :class:`~taichi_gran.state.State` (for N, species, radii, box).
        steps_per_frame: frame interval in steps.
        tracer_ids: ids of the tracer particles (may be empty).
        append: open an existing run file to continue it (resume); its frames keep the fields
            and its tracers the layout the file has (a file of the previous writer stays in its
            layout, so that its readers still read it).
        target_step: the step the run is to end at, stored as the root attribute ``target_step``
            (a resume continues to it; ``complete`` means it was reached).

    The writer holds the run's lock (:mod:`taichi_gran.runfile.lock`) from its creation to
    :meth:`close`: a second writer of the same file, in any process, gets
    :class:`~taichi_gran.runfile.lock.RunLockedError` naming this one's pid and host.
    """

    def __init__(self, path, scene, state, steps_per_frame: int, tracer_ids=(), overwrite=False, append=False,
                 target_step: int | None = None, expect_frames: int | None = None):
        self.path = Path(path)
        # append: the recorded frame count the resumed state was read with; another writer that resumed and
        # wrote in between (after that read, before our lock) must not have its frames dropped
        self._expect_frames = expect_frames
        self.target_step = None if target_step is None else int(target_step)
        self.steps_per_s = None  # the run's speed, recorded with each frame when the caller sets it
        self._lock = WriterLock(self.path)
        self.steps_per_frame = int(steps_per_frame)
        self.checkpoint_step = None  # step of the last checkpoint this writer wrote
        self.failed = None  # the message of the first failed write; nothing is written after it
        self.h5 = None
        self._replaces = None  # --overwrite: the old file this one replaces at its first checkpoint
        self.kept_old = False  # --overwrite: the new run stopped early and the old file was kept
        self._reserve = None
        self._sections = None  # readers of the file while it is written (runfile.lock.WriteSections)
        #: the per-particle fields each frame stores (output.fields; a resumed file's own)
        self.fields = tuple(f for f in FRAME_FIELDS if f in scene["output"].get("fields", FRAME_FIELDS))
        self._n_tracers = len(tracer_ids)
        self._frame_bytes = frame_bytes(state.n, self._n_tracers, self.steps_per_frame, self.fields)
        self._checkpoint_bytes = state_bytes(state)
        if not append and self.path.exists() and not overwrite:
            raise RunFileError(f"{self.path}: exists already; choose another --out or pass --overwrite")
        if not append:
            try:
                self.path.parent.mkdir(parents=True, exist_ok=True)
            except OSError as e:
                raise RunWriteError(f"{self.path.parent}: cannot create the output folder: "
                                    f"{failure_cause(e)}") from None
        self._lock.acquire()  # one writer per run file, whatever HDF5's own locking does (runfile.lock)
        try:
            remove_stale_new_files(self.path)
            if append:
                self._open_append(state)
            else:
                self._create(scene, state, tracer_ids, overwrite)
        except BaseException:
            self._lock.release()  # (a no-op after close(), which releases it too)
            raise

    def _create(self, scene, state, tracer_ids, overwrite: bool) -> None:
        """Make a new run file (exclusively: a file that appeared meanwhile is never truncated)."""
        if self.path.exists() and not overwrite:  # again, now that we hold the lock
            raise RunFileError(f"{self.path}: exists already; choose another --out or pass --overwrite")
        self._file = self.path  # the file actually written
        if self.path.exists():  # --overwrite: the old file stays until the new run has a checkpoint
            self._replaces = self.path
            self._file = self.path.with_name(f".{self.path.name}.new-{os.getpid()}")
        self._check_room("the first frame and checkpoint", self._frame_bytes + self._checkpoint_bytes)
        try:
            # "x": fails if it exists, never truncates; without HDF5's lock, which would keep every reader out
            # (ours keeps other writers out; readers wait for our write sections instead: runfile.lock)
            self.h5 = h5py.File(self._file, "x", rdcc_nbytes=0, locking=False)
        except FileExistsError:
            raise RunFileError(f"{self._file}: exists already (made by another process meanwhile); "
                               f"nothing was written") from None
        except OSError as e:
            if self._file.exists():
                raise RunFileError(f"{self._file}: exists already (made by another process meanwhile); "
                                   f"nothing was written") from None
            raise RunWriteError(f"{self._file}: cannot create: {failure_cause(e)}") from None
        self._reserve = self._make_reserve()
        self._sections = WriteSections(self._file)
        try:
            with self._section():
                self._create_layout(scene, state, tracer_ids)
                self.h5.flush()
        except Exception as e:
            self._fail("the file's layout", e)
            self.close("failed: cannot write the file's layout")
            raise RunWriteError(self.failed) from None

    def _open_append(self, state) -> None:
        """Open an existing run to continue it: drop what follows the checkpoint's step, mark it running."""
        self._file = self.path
        self.checkpoint_step = state.step  # a resume starts from the file's checkpoint
        # the frames after the checkpoint are dropped and computed again: refuse, before any is dropped,
        # a resume that has not the room to write them all again (nothing written is ever lost)
        again = self._frames_after(state.step)
        what = (f"the {again} frames after the checkpoint (step {state.step}) again, and a checkpoint" if again
                else "the next frame and checkpoint")
        self._check_room(what, max(1, again) * self._frame_bytes + self._checkpoint_bytes)
        try:
            self.h5 = h5py.File(self.path, "r+", rdcc_nbytes=0, locking=False)  # (as in _create)
        except OSError as e:
            raise RunFileError(f"{self.path}: cannot open to append ({e})") from None
        if self._expect_frames is not None:
            try:
                now = recorded_frames(self.h5, self.path)
            except RunFileError:
                now = None
            if now != self._expect_frames:
                _quietly(self.h5.close)
                self.h5 = None
                raise RunFileError(f"{self.path}: changed since its checkpoint was read ({self._expect_frames} "
                                   f"frames then, {now} now: another process continued it); resume again")
        self._reserve = self._make_reserve()
        self._sections = WriteSections(self._file)
        self.fields = frame_fields(self.h5)
        self._frame_bytes = frame_bytes(state.n, self._n_tracers, self.steps_per_frame, self.fields)
        try:  # read, before anything is changed, what the truncation needs: damage there is the input's,
            keep = self._kept_after(state.step)  # not a failed write, and leaves the file's status alone
        except RunFileError:
            _quietly(self.h5.close)
            self.h5 = None
            self._release_reserve()
            self._sections.close()
            raise
        try:
            with self._section():
                self._truncate_after(keep)
                if "analysis" in self.h5:  # it describes the frames before the resume
                    del self.h5["analysis"]
                self.h5.attrs["status"] = "running"
                if self.target_step is not None:
                    self.h5.attrs["target_step"] = self.target_step
                self.h5.flush()
        except Exception as e:
            self._fail("the resumed file's frames", e)
            self.close("failed: cannot truncate the frames after the checkpoint")
            raise RunWriteError(self.failed) from None

    def _frames_after(self, step: int) -> int:
        """Recorded frames of the file after ``step`` (0 if it cannot tell: the open then says why)."""
        try:
            with h5py.File(self.path, "r", locking=False) as h:
                n = int(h.attrs.get("frames_written", h["particles/all/position/step"].shape[0]))
                steps = h["particles/all/position/step"][:n]
        except (OSError, KeyError, ValueError):
            return 0
        return int(np.count_nonzero(steps > step))

    def _create_layout(self, scene, state, tracer_ids) -> None:
        """The groups, attributes and empty frame datasets of a new run file (``docs/file-layout.md``)."""
        import taichi as ti

        h = self.h5
        h.attrs["status"] = "running"
        h.attrs["schema"] = SCHEMA
        hm = h.create_group("h5md")
        hm.attrs["version"] = np.array([1, 1])
        # H5MD asks for fixed-length strings here
        hm.create_group("creator").attrs.update({"name": _fixed_string("taichi_gran"),
                                                 "version": _fixed_string(__version__)})
        hm.create_group("author").attrs["name"] = _fixed_string(author_name())
        units = hm.create_group("modules/units")
        units.attrs["version"] = np.array([1, 0])
        units.attrs["system"] = "reduced: d = small-disk diameter, T = time unit (driving period at omega = 2 pi)"
        part = h.create_group("particles/all")
        part.attrs["fields"] = np.array([f.encode() for f in self.fields])
        box = part.create_group("box")
        box.attrs["dimension"] = 2
        box.attrs["boundary"] = np.array([b"periodic", b"periodic"])
        box.create_dataset("edges", data=np.array(state.box, dtype=np.float64),
                           **CHECKSUM).attrs["unit"] = UNITS["length"]
        n = state.n
        for name in self.fields:
            shape = (n,) + FIELD_SHAPES[name]
            g = part.create_group(name)
            g.create_dataset("step", shape=(0,), maxshape=(None,), dtype=np.int64, chunks=(256,), **CHECKSUM)
            g.create_dataset("time", shape=(0,), maxshape=(None,), dtype=np.float64, chunks=(256,),
                             **CHECKSUM).attrs["unit"] = UNITS["time"]
            g.create_dataset("value", shape=(0,) + shape, maxshape=(None,) + shape, dtype=np.float64,
                             chunks=(1,) + shape, **CHECKSUM).attrs["unit"] = UNITS[name]  # one chunk a frame
            # frames are not compressed: float64 coordinates of a disordered packing shrink by 11-12 % only,
            # for +1.2 % of the run time (docs/file-layout.md); the tracer samples below shrink by 36 %
        part["position"].attrs["unwrapped"] = 1
        part.create_dataset("species", data=state.species_by_id(), **CHECKSUM)  # (checked like the frames)
        part.create_dataset("radius", data=state.radii(), **CHECKSUM).attrs["unit"] = UNITS["length"]
        p = h.create_group("parameters/taichi_gran")
        p.attrs["scene_yaml"] = scene.to_yaml()
        p.attrs["package_version"] = __version__
        p.attrs["taichi_version"] = ".".join(str(v) for v in ti.__version__)
        p.attrs["species_names"] = [sp["name"] for sp in scene["species"]]
        p.attrs["driven"] = np.array([int(sp["driven"]) for sp in scene["species"]])
        p.attrs["dt"] = scene["integration"]["dt"]
        p.attrs["period"] = 2 * math.pi / scene["drive"]["omega"]
        p.attrs["steps_per_frame"] = self.steps_per_frame
        # what a resume and the analysis trust, with its checksum: damage is named, never run with
        p.attrs["sha256"] = json.dumps({k: parameter_digest(p.attrs[k]) for k in CHECKED_PARAMETERS})
        h.attrs["frames_written"] = 0  # its presence marks a file whose frames readers can verify
        h.attrs["last_frame_step"] = -1
        if self.target_step is not None:  # where the run ends: resume continues to it, complete means reached
            h.attrs["target_step"] = self.target_step
        if len(tracer_ids):
            self._create_tracers(np.asarray(tracer_ids, dtype=np.int64))

    def _create_tracers(self, tracer_ids: np.ndarray) -> None:
        """``/particles/tracers``: an H5MD particles group of K particles sampled every step.

        ``id`` (time-independent) names the particle of each column; ``position`` and
        ``velocity`` are time-dependent elements with their own step and time; ``box`` is a
        hard link to ``/particles/all/box`` (H5MD wants a box in every particles group, and
        it is the same box).
        """
        h = self.h5
        k = len(tracer_ids)
        t = h.create_group(TRACERS)
        t["box"] = h["particles/all/box"]  # a hard link: the same group under two names
        t.create_dataset("id", data=tracer_ids)
        rows = _tracer_chunk_rows(k, self.steps_per_frame)
        for name in ("position", "velocity"):
            g = t.create_group(name)
            g.create_dataset("step", shape=(0,), maxshape=(None,), dtype=np.int64, chunks=(rows,), **COMPRESSED)
            g.create_dataset("time", shape=(0,), maxshape=(None,), dtype=np.float64, chunks=(rows,),
                             **COMPRESSED).attrs["unit"] = UNITS["time"]
            g.create_dataset("value", shape=(0, k, 2), maxshape=(None, k, 2), dtype=np.float64,
                             chunks=(rows, k, 2), **COMPRESSED).attrs["unit"] = UNITS[name]
        t["position"].attrs["unwrapped"] = 1
        t.attrs["samples_written"] = 0

    # ------------------------------------------------------------------ checked writing
    def _check_room(self, what: str, nbytes: int) -> None:
        """Refuse a write that would not fit in the free space of the run's file system, or that would
        take the file past a file-size limit (where HDF5 could not even close it: a file cut short)."""
        directory = self.path.parent if self.path.parent.exists() else Path.cwd()
        try:
            free = free_bytes(directory)
        except OSError:
            free = None  # no way to ask (an odd file system): the write itself is still checked
        if free is not None and free < nbytes:
            if self.failed is None:
                self.failed = (f"{self.path}: cannot write {what}: not enough free space (it needs about "
                               f"{_mib(nbytes)}, the file system has {_mib(free)} free)")
            raise RunWriteError(self.failed)
        limit = file_size_limit(directory)
        if limit is not None:
            size = self._file_size()
            if size + nbytes + LIMIT_MARGIN > limit[0]:
                if self.failed is None:
                    self.failed = (f"{self.path}: cannot write {what}: the file would grow past {limit[1]}, "
                                   f"{_mib(limit[0])} (it is {_mib(size)} and needs about {_mib(nbytes)} more, "
                                   f"with {_mib(LIMIT_MARGIN)} kept for closing it)")
                raise RunWriteError(self.failed)

    def _file_size(self) -> int:
        """The bytes the run file takes now (0 before it exists): HDF5's own end of file while open."""
        if self.h5 is not None:
            try:
                return int(self.h5.id.get_filesize())
            except Exception:
                pass
        target = getattr(self, "_file", None) or self.path
        try:
            return os.stat(target).st_size
        except OSError:
            return 0

    def _fail(self, what: str, exc: BaseException) -> RunWriteError:
        """Record the first failed write (later ones only repeat it) and return the error to raise."""
        if self.failed is None:
            self.failed = f"{self.path}: cannot write {what}: {failure_cause(exc)}"
        return RunWriteError(self.failed)

    def _section(self):
        """A change of the file, up to its flush, that readers must not see half-way (runfile.lock)."""
        return self._sections.section() if self._sections is not None else contextlib.nullcontext()

    def _checked(self, what: str, write) -> None:
        """Run ``write()``; any failure stops this writer with one message naming the file and the cause."""
        if self.failed is not None:
            raise RunWriteError(self.failed)
        try:
            with self._section():
                write()
        except Exception as e:
            raise self._fail(what, e) from None

    def _make_reserve(self):
        """A small file beside the run, deleted on a failed write so that the file can still be closed."""
        reserve = self._file.with_name(f".{self._file.name}.reserve")
        try:
            fd = os.open(reserve, os.O_CREAT | os.O_WRONLY | os.O_TRUNC, 0o600)
            try:
                os.posix_fallocate(fd, 0, RESERVE_BYTES)
            finally:
                os.close(fd)
        except (OSError, AttributeError):  # no room or no fallocate: go on without
            try:
                reserve.unlink()
            except OSError:
                pass
            return None
        return reserve

    def _release_reserve(self) -> None:
        if getattr(self, "_reserve", None) is not None:
            try:
                self._reserve.unlink()
            except OSError:
                pass
            self._reserve = None

    def _sample_groups(self) -> list:
        """The groups whose datasets (all but ``id``) run along the frame or sample axis, each
        with the count the writer records for it: frames, then the tracer elements."""
        h = self.h5
        groups = [(h[f"particles/all/{n}"], "frames") for n in FRAME_FIELDS if f"particles/all/{n}" in h]
        tracers = tracer_datasets(h)
        if tracers is not None:
            groups += [(g, "samples") for g in tracers.sample_groups]
        return groups

    @staticmethod
    def _cut(group: h5py.Group, keep: int) -> None:
        """Cut the datasets of a frame or sample group (all but ``id``) to their first ``keep`` entries."""
        for name, ds in group.items():
            if name != "id" and isinstance(ds, h5py.Dataset) and ds.shape[0] > keep:
                ds.resize(keep, axis=0)

    def _kept_after(self, step: int) -> list:
        """For each frame and sample group: (group, entries up to ``step``, their steps), read checked.

        Raises:
            RunFileError: a step dataset is damaged (named).
        """
        from .reader import CheckedDataset

        plan = []
        for g, kind in self._sample_groups():
            steps = np.asarray(CheckedDataset(g["step"], self.path)[...])
            plan.append((g, int(np.searchsorted(steps, step, side="right")), steps))
        return plan

    def _truncate_after(self, plan: list) -> None:
        """Drop the frames and tracer samples after the checkpoint (``plan`` from :meth:`_kept_after`)."""
        h = self.h5
        for g, keep, steps in plan:
            self._cut(g, keep)
            if g.name == "/particles/all/position" and "frames_written" in h.attrs:
                h.attrs["frames_written"] = keep
                h.attrs["last_frame_step"] = int(steps[keep - 1]) if keep else -1
        tracers = tracer_datasets(h)
        if tracers is not None and "samples_written" in tracers.holder.attrs:
            tracers.holder.attrs["samples_written"] = tracers.step.shape[0]

    def _rollback(self) -> None:
        """After a failed write: cut every frame and tracer dataset back to what the writer recorded."""
        h = self.h5
        tracers = tracer_datasets(h)
        recorded = {"frames": h.attrs.get("frames_written"),
                    "samples": None if tracers is None else tracers.holder.attrs.get("samples_written")}
        for g, kind in self._sample_groups():
            if recorded[kind] is None:  # a file of an older writer: nothing recorded to go back to
                continue
            keep = int(recorded[kind])
            self._cut(g, keep)

    @staticmethod
    def _append(ds, values):
        m = ds.shape[0]
        ds.resize(m + len(values), axis=0)
        ds[m:] = values

    def append_frame(self, state, dt: float) -> None:
        """Append the current state as one frame (id order, unwrapped), record it and flush.

        Raises:
            RunWriteError: the frame would not fit on the disk, or a write failed.
        """
        h = self.h5
        frame = h["particles/all/position/value"].shape[0]
        self._check_room(f"frame {frame} (step {state.step})", self._frame_bytes)

        values = {"position": state.unwrapped_positions, "velocity": state.velocities,
                  "angular_velocity": state.angular_velocities}

        def write():
            part = h["particles/all"]
            for name in self.fields:
                val = values[name]()
                g = part[name]
                self._append(g["step"], [state.step])
                self._append(g["time"], [state.step * dt])
                self._append(g["value"], val[None])
            h.flush()  # the data first, then the record that it is there
            if "frames_written" in h.attrs:  # (a file of an older writer is not started on a record)
                h.attrs["frames_written"] = frame + 1
                h.attrs["last_frame_step"] = int(state.step)
                if self.steps_per_s is not None:  # for taichi-gran info's time left
                    h.attrs["steps_per_s"] = float(self.steps_per_s)
                h.flush()

        self._checked(f"frame {frame} (step {state.step})", write)

    def append_tracers(self, steps, buf: np.ndarray, dt: float) -> None:
        """Append tracer samples: ``buf`` (S, K, 4) = unwrapped x, y, v_x, v_y per step.

        Into the file's own tracer layout: ``/particles/tracers`` (position and velocity
        elements, a step and time each), or ``/observables/tracers`` in a resumed file of the
        previous writer (one step and time for both).
        """
        t = tracer_datasets(self.h5)
        what = f"tracer samples up to step {steps[-1]}"
        self._check_room(what, int(buf.shape[0]) * 2 * (16 * int(buf.shape[1]) + 16) + FRAME_OVERHEAD)
        steps = np.asarray(steps, dtype=np.int64)
        values = {"position": buf[:, :, :2].astype(np.float64), "velocity": buf[:, :, 2:].astype(np.float64)}

        def write():
            if t.legacy:
                g = t.holder
                self._append(g["step"], steps)
                self._append(g["time"], steps * dt)
                for name, val in values.items():
                    self._append(g[name], val)
            else:
                for name, val in values.items():
                    g = t.holder[name]
                    self._append(g["step"], steps)
                    self._append(g["time"], steps * dt)
                    self._append(g["value"], val)
            if "samples_written" in t.holder.attrs:
                t.holder.attrs["samples_written"] = t.step.shape[0]

        self._checked(what, write)

    def write_checkpoint(self, state) -> None:
        """Point ``/checkpoint`` at a fresh copy of the complete state (bit-identical resume).

        Two slots, ``/checkpoint_slots/0`` and ``/1``, take turns: the new state is written into
        the slot ``/checkpoint`` does not point at, marked complete, and only then does the (soft)
        link move. A writer killed mid-way leaves the previous checkpoint intact, and the slots are
        overwritten in place, so a long run's file does not grow with every checkpoint.

        With ``--overwrite``, the first checkpoint after step 0 replaces the old file with this one.

        Raises:
            RunWriteError: the checkpoint would not fit on the disk, or a write failed.
        """
        self._check_room(f"the checkpoint at step {state.step}", self._checkpoint_bytes)
        self._checked(f"the checkpoint at step {state.step}", lambda: self._write_checkpoint(state))
        self.checkpoint_step = state.step
        if self._replaces is not None and state.step > 0:
            self._replace_old()

    def _replace_old(self) -> None:
        """Move the new file over the old one (``--overwrite``); the open file follows its inode."""
        try:
            os.replace(self._file, self._replaces)
        except OSError as e:
            raise self._fail(f"over the old file {self._replaces}", e) from None
        self._release_reserve()
        self._file, self._replaces = self._replaces, None
        self._reserve = self._make_reserve()

    def _write_checkpoint(self, state) -> None:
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

    def close(self, status: str = "complete") -> None:
        """Set the status attribute and close the file; never raises.

        After a failed write the status becomes ``failed: <that write's message>`` (whatever the
        caller passed), the datasets are cut back to the recorded frames and the reserve is given
        back first, so that closing has room. With ``--overwrite``, a new file that never reached a
        checkpoint after step 0 replaces the old one only if it is complete (or interrupted with a
        checkpoint, so resumable); otherwise it is deleted and the old file stays as it was.
        """
        if self.h5 is None:  # never opened (or closed already)
            self._release_reserve()
            if self._replaces is not None:
                self._finish_overwrite("failed")
            self._lock.release()
            return
        h = self.h5

        def set_status():
            h.attrs["status"] = status

        with self._section():
            if self.failed is not None:
                status = f"failed: {self.failed}"
                self._release_reserve()  # first: closing the file needs a little room
                _quietly(self._rollback)
            # a file that cannot take its status any more keeps the frames it recorded: nothing to raise
            _quietly(set_status)
            _quietly(h.close)
        self.h5 = None
        if self._sections is not None:
            self._sections.close()
        self._release_reserve()
        if self._replaces is not None:
            self._finish_overwrite(status)
        self._lock.release()  # last: the file is closed (and in place) before another writer may open it

    def _finish_overwrite(self, status: str) -> None:
        """The end of an ``--overwrite`` run that wrote no checkpoint after step 0."""
        try:
            resumable = status.startswith("interrupted") and self.checkpoint_step is not None
            if (status == "complete" or resumable) and self.failed is None:
                os.replace(self._file, self._replaces)
            else:
                self._file.unlink(missing_ok=True)
                self.kept_old = True
        except OSError:
            pass
        self._replaces = None

