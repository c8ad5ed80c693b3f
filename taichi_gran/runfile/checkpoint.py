"""Reading a run file's checkpoint: the engine's complete state, for a bit-identical resume.

The writer (:meth:`~taichi_gran.runfile.writer.RunWriter.write_checkpoint`) keeps two slots,
``/checkpoint_slots/0`` and ``/1``, written in turn behind the soft link ``/checkpoint``; a slot
is marked ``complete`` only after its last dataset.
"""
from __future__ import annotations

import warnings
from typing import TYPE_CHECKING

import h5py

from ..errors import RunFileError
from ..state import State

if TYPE_CHECKING:
    from ..scene import Scene


def checkpoint_groups(h: h5py.File) -> list:
    """The checkpoints to try, best first: the one ``/checkpoint`` links to, then the other complete
    slots newest first (a writer killed while relinking leaves no link)."""
    link = h.get("checkpoint", getlink=True)
    target = link.path if isinstance(link, h5py.SoftLink) else None
    linked = h["checkpoint"] if "checkpoint" in h else None
    slots = [g for g in h["checkpoint_slots"].values() if g.attrs.get("complete", 0)] if "checkpoint_slots" in h \
        else []
    slots.sort(key=lambda g: int(g.attrs.get("step", -1)), reverse=True)
    return ([linked] if linked is not None else []) + [g for g in slots if g.name != target]


def read_checkpoint(h: h5py.File, path, scene: Scene) -> State:
    """The state of the newest readable checkpoint; a damaged one is named, and an older one used.

    Args:
        h: the open run file.
        path: its name, for the messages.
        scene: the run's stored scene (says why a file has no checkpoint).

    Raises:
        RunFileError: no checkpoint (with the reason), or none that can be read.
    """
    groups = checkpoint_groups(h)
    if not groups:
        if not scene["output"]["checkpoint"]:
            why = "it was run with output.checkpoint: false"
        else:
            why = f"the run stopped before its first checkpoint (status {str(h.attrs.get('status', '?'))!r})"
        raise RunFileError(f"{path}: has no checkpoint to resume from: {why}; start it again with "
                           f"taichi-gran run (--overwrite replaces this file)")
    errors = []
    for g in groups:
        try:
            state = State.from_group(g)
        except ValueError as e:
            errors.append(str(e))
            continue
        if errors:  # stacklevel 3: the warning names the line that called our caller (from_checkpoint)
            warnings.warn(f"{errors[0]}; resuming from the older checkpoint at step {state.step}", RuntimeWarning,
                          stacklevel=3)
        return state
    raise RunFileError(f"{path}: no readable checkpoint: " + "; ".join(errors))
