"""Run files: the one module that writes them and the one that reads them.

* :mod:`~taichi_gran.runfile.layout` — where a file keeps what (``docs/file-layout.md``);
* :mod:`~taichi_gran.runfile.writer` — :class:`RunWriter`, every write checked;
* :mod:`~taichi_gran.runfile.reader` — :class:`RunFile`, the checked reader every tool uses;
* :mod:`~taichi_gran.runfile.checkpoint` — the engine state stored for a bit-identical resume;
* :mod:`~taichi_gran.runfile.lock` — one writer per run file (``RUN.h5.lock``).

Every problem with a run file raises :class:`RunFileError` (a failed write :class:`RunWriteError`);
see :mod:`taichi_gran.errors`. What a file promises: ``docs/run-files.md``.
"""
from ..errors import RunFileError, RunWriteError
from .checkpoint import checkpoint_groups, read_checkpoint
from .lock import RunLockedError, WriterLock, holder, lock_path
from .layout import (FIELD_SHAPES, FRAME_FIELDS, LEGACY_TRACERS, REQUIRED, SCHEMA, TRACERS, UNITS,
                     TracerDatasets, frame_datasets, frame_fields, tracer_datasets)
from .reader import (CheckedDataset, Frame, RunFile, checked_read, decoded, missing_field, open_run, parameters,
                     read_frame, read_tracers, recorded_frames, stored_scene)
from .writer import (CHECKSUM, COMPRESSED, FRAME_OVERHEAD, RESERVE_BYTES, TRACER_CHUNK_BYTES, RunWriter,
                     author_name, frame_bytes, free_bytes, run_file_path, state_bytes)

__all__ = [
    "RunFileError", "RunWriteError", "RunLockedError",
    # one writer per file
    "WriterLock", "holder", "lock_path",
    # layout
    "SCHEMA", "REQUIRED", "FRAME_FIELDS", "FIELD_SHAPES", "UNITS", "TRACERS", "LEGACY_TRACERS",
    "frame_fields", "frame_datasets", "TracerDatasets", "tracer_datasets",
    # writing
    "RunWriter", "run_file_path", "author_name", "free_bytes", "state_bytes", "frame_bytes", "CHECKSUM",
    "COMPRESSED", "TRACER_CHUNK_BYTES", "RESERVE_BYTES", "FRAME_OVERHEAD",
    # reading
    "RunFile", "Frame", "CheckedDataset", "open_run", "recorded_frames", "checked_read", "missing_field",
    "read_tracers", "read_frame", "decoded", "parameters", "stored_scene",
    # checkpoints
    "checkpoint_groups", "read_checkpoint",
]
