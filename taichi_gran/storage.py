"""The former name of :mod:`taichi_gran.runfile` (run files: writer, reader), kept for existing imports.

New code imports from :mod:`taichi_gran.runfile`. To replace a function the writer calls (a test's
``free_bytes``), patch it in :mod:`taichi_gran.runfile.writer`: these are the same objects under a
second name, not the module the writer looks them up in.
"""
from .runfile import (CHECKSUM, COMPRESSED, FIELD_SHAPES, FRAME_DATASETS, FRAME_FIELDS, FRAME_OVERHEAD,
                      LEGACY_TRACERS, REQUIRED, RESERVE_BYTES, SCHEMA, TRACER_CHUNK_BYTES, TRACERS, UNITS,
                      RunFileError, RunWriteError, RunWriter, TracerDatasets, author_name, checked_read,
                      frame_bytes, frame_datasets, frame_fields, free_bytes, missing_field, open_run, read_frame,
                      read_tracers, recorded_frames, run_file_path, state_bytes, tracer_datasets)

__all__ = ["SCHEMA", "REQUIRED", "FRAME_FIELDS", "FIELD_SHAPES", "UNITS", "TRACERS", "LEGACY_TRACERS", "RunFileError",
           "RunWriteError", "CHECKSUM", "COMPRESSED", "TRACER_CHUNK_BYTES", "RESERVE_BYTES", "FRAME_OVERHEAD",
           "free_bytes", "state_bytes", "frame_bytes", "author_name", "frame_fields", "missing_field",
           "TracerDatasets", "tracer_datasets", "read_tracers", "run_file_path", "RunWriter", "open_run",
           "FRAME_DATASETS", "frame_datasets", "recorded_frames", "checked_read", "read_frame"]
