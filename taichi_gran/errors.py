"""The error types of run files and of the tools that read them.

Every problem with a run file — missing, not a run, damaged, truncated, frames other than the
recorded ones, a field or group it lacks — raises :class:`RunFileError`, whichever module reads
the file; a write that fails (or would not fit on the disk) raises its subclass
:class:`RunWriteError`.

The analysis, the renderer and the exporter each keep their own error type for their own bad
input (a window, a frame selection, a format): :class:`AnalysisError`, :class:`RenderError`,
:class:`ExportError`. A run file the tool cannot read has always been one of its errors too, so
RunFileError derives from all three: ``except RenderError`` around a rendering still catches a
damaged file, and ``except RunFileError`` catches it wherever it came from.
"""
from __future__ import annotations

import os

__all__ = ["AnalysisError", "RenderError", "ExportError", "RunFileError", "RunWriteError", "failure_cause"]


class AnalysisError(ValueError):
    """An analysis that is ill-posed (bad parameters, too few frames) — or a run file it cannot read."""


class RenderError(ValueError):
    """A frame selection or rendering option that cannot be rendered — or a run file it cannot read."""


class ExportError(ValueError):
    """A frame selection or format that cannot be exported — or a run file it cannot read."""


class RunFileError(AnalysisError, RenderError, ExportError):
    """A file is missing, is not a taichi_gran run, is damaged, or lacks what was asked for."""


class RunWriteError(RunFileError):
    """A write to a run file failed, or would not fit on the disk: a run stops there (keeping its
    recorded frames); an ``/analysis`` group that cannot be stored leaves the file as it was."""


def failure_cause(exc: BaseException) -> str:
    """The reason of a failed read or write in a few words: the OS error if there is one, else the
    exception's first line (h5py's errors carry no errno)."""
    errno = getattr(exc, "errno", None)
    if errno:
        return f"{os.strerror(errno)} (errno {errno})"
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".strip()
