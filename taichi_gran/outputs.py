"""Output files that never replace an input, or an existing file by surprise.

Every tool that writes a file a user names (``export``, ``plot``, ``render``) checks the name with
:func:`check_output` first: an output that is one of the inputs is refused always (``export
--out RUN.h5`` once left the run at 0 bytes), one that exists only with ``--overwrite``. It then
writes through :func:`atomic_output`: into a temporary file in the same folder, renamed over the
name only when it is complete, so a failed or interrupted write leaves the old file (or no file)
and never half of one.
"""
from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Iterable, Iterator

__all__ = ["same_file", "check_output", "atomic_output"]


def same_file(a, b) -> bool:
    """Whether two paths name one file (hard links and symlinks included; by resolved path when
    one of them does not exist yet)."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return Path(a).resolve() == Path(b).resolve()


def check_output(out, inputs: Iterable = (), overwrite: bool = False, option: str = "--out",
                 error: type[Exception] = ValueError) -> Path:
    """Refuse an output name before anything is read or written.

    Args:
        out: the output file.
        inputs: the files the tool reads (an output that is one of them is refused, ``overwrite`` or not).
        overwrite: replace an existing file (else it is refused).
        option: the option that named it, for the message.
        error: the exception type to raise (the tool's own, e.g. ExportError).

    Raises:
        error: an empty name, a folder, one of the inputs, or an existing file without ``overwrite``.
    """
    text = os.fspath(out)
    if not text.strip():
        raise error(f"{option} = {text!r}: give a file name")
    out = Path(text)
    for given in inputs:
        if same_file(out, given):
            raise error(f"{option} {out}: is the input {given}; writing it would destroy the input, so choose "
                        f"another output file")
    if out.is_dir():
        raise error(f"{option} {out}: is a folder; give a file name")
    if out.exists() and not overwrite:
        raise error(f"{option} {out}: exists already; pass --overwrite to replace it")
    return out


@contextlib.contextmanager
def atomic_output(out) -> Iterator[Path]:
    """Yield a temporary path beside ``out`` (same folder, same suffix, so format-by-extension
    writers still work); on success it is renamed over ``out``, on any failure deleted."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.stem}.tmp-{os.getpid()}{out.suffix}")
    try:
        yield tmp
        os.replace(tmp, out)
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()
