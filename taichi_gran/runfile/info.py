"""What a run file says about itself, at a glance: ``taichi-gran info RUN.h5 [...] [--json]``.

:func:`run_info` reads only attributes and the checkpoint's step (never the frames), read-only,
and works on a file another process is writing: where HDF5's file lock refuses a reader it looks
without the lock (it changes nothing), and where even that fails it says who writes the file, from
the run's own lock file (:mod:`taichi_gran.runfile.lock`), instead of failing.
"""
from __future__ import annotations

import math
import os

import h5py
import yaml

from ..errors import RunFileError
from .checkpoint import checkpoint_groups
from .lock import holder
from .reader import checked_read, decoded, open_h5, parameters, recorded_frames, stored_scene

__all__ = ["run_info", "info_line"]

#: the scene keys info shows: (label, section, key)
SCENE_KEYS = (("n", "system", "n"), ("phi", "system", "phi"), ("F0", "drive", "F0"), ("omega", "drive", "omega"),
              ("dt", "integration", "dt"), ("mu", "contact", "mu"))


def run_info(path) -> dict:
    """The state of one run file as plain values (JSON-ready).

    Returns:
        dict with ``path``, ``status`` (the file's, or None if it cannot be read), ``writer`` (who
        holds the run's lock: 'pid P on host H since T', or None), ``size_bytes``, ``cycles_done``
        (the last recorded frame's cycle), ``target_cycles`` and ``target_from`` ('file': stored
        when the run started or was last resumed with --cycles; 'scene': a file written before
        that, the scene's output.cycles), ``steps_per_s`` (kernel speed the writer recorded, if
        any), ``time_left_s`` (at that speed, while not complete), ``checkpoint_step`` and
        ``checkpoint_cycle``, ``frames``, ``scene`` (name) and ``parameters`` (n, phi, F0, omega,
        dt, mu), and ``error`` (why the file cannot be read, else None).
    """
    p = os.fspath(path)
    info = {"path": p, "status": None, "writer": holder(p), "size_bytes": None, "frames": None,
            "cycles_done": None, "target_cycles": None, "target_from": None, "steps_per_s": None,
            "time_left_s": None, "checkpoint_step": None, "checkpoint_cycle": None, "scene": None,
            "parameters": None, "error": None}
    try:
        info["size_bytes"] = os.stat(p).st_size
    except OSError as e:
        info["error"] = f"{p}: {'no such file' if isinstance(e, FileNotFoundError) else e.strerror}"
        return info
    try:
        with open_h5(p) as h:  # (under the read lock: never a file half-way through a write)
            _read(h, p, info)
    except (RunFileError, OSError, KeyError, ValueError, yaml.YAMLError) as e:
        if info["writer"] is not None:  # a file mid-write may not be readable now: say who writes it
            info["status"] = info["status"] or "running"
        else:
            info["error"] = str(e) if isinstance(e, RunFileError) else f"{p}: cannot read: {e}"
    return info


def _read(h: h5py.File, path: str, info: dict) -> None:
    info["status"] = str(decoded(h.attrs.get("status", "")))
    par = parameters(h, path)  # checked against their SHA-256: damage is named, never shown as facts
    scene = stored_scene(h, path) if "scene_yaml" in par else {}
    info["scene"] = scene.get("name")
    info["parameters"] = {label: scene.get(sec, {}).get(key) for label, sec, key in SCENE_KEYS}
    spc = int(round(float(par["period"]) / float(par["dt"])))
    n = recorded_frames(h, path)
    info["frames"] = n
    last = int(checked_read(h, "particles/all/position/step", n - 1, path)) if n else 0
    info["cycles_done"] = last / spc
    if "target_step" in h.attrs:
        target, info["target_from"] = int(h.attrs["target_step"]), "file"
    elif scene.get("output", {}).get("cycles") is not None:
        target, info["target_from"] = int(scene["output"]["cycles"]) * spc, "scene"
    else:
        target = None
    if target is not None:
        info["target_cycles"] = target / spc
    if "steps_per_s" in h.attrs:
        rate = float(h.attrs["steps_per_s"])
        info["steps_per_s"] = rate
        if target is not None and rate > 0 and info["status"] != "complete":
            info["time_left_s"] = max(0, target - last) / rate
    groups = checkpoint_groups(h)
    if groups:
        step = int(groups[0].attrs.get("step", -1))
        if step >= 0:
            info["checkpoint_step"], info["checkpoint_cycle"] = step, step / spc


def _number(x) -> str:
    return "?" if x is None else f"{x:g}"


def _size(nbytes: int) -> str:
    for unit in ("B", "kB", "MB", "GB"):
        if nbytes < 1000 or unit == "GB":
            return f"{nbytes:.3g} {unit}" if unit != "B" else f"{nbytes} B"
        nbytes /= 1000
    return f"{nbytes:.3g} TB"


def info_line(info: dict) -> str:
    """One line: status (and writer), cycles done / target, speed, time left, checkpoint, size, scene."""
    from ..progress import _duration

    if info["error"] is not None:  # (the message names the file)
        return info["error"]
    status = info["status"] or "?"
    if info["writer"] is not None:
        status += f" (being written by {info['writer']})"
    elif status == "running":
        status += " (no process holds its lock: killed? then taichi-gran resume it)"
    parts = [f"{info['path']}: {status}"]
    if info["cycles_done"] is not None:
        target = _number(info["target_cycles"])
        if info["target_from"] == "scene":
            target += " (the scene's output.cycles)"
        parts.append(f"cycle {_number(info['cycles_done'])} of {target}")
    if info["steps_per_s"] is not None:
        parts.append(f"{info['steps_per_s']:,.0f} steps/s")
    if info["time_left_s"] is not None and math.isfinite(info["time_left_s"]):
        parts.append(f"{_duration(info['time_left_s'])} left")
    if info["checkpoint_step"] is not None:
        parts.append(f"checkpoint at step {info['checkpoint_step']} (cycle {_number(info['checkpoint_cycle'])})")
    elif info["cycles_done"] is not None:
        parts.append("no checkpoint")
    parts.append(_size(info["size_bytes"]))
    if info["scene"] is not None or info["parameters"]:
        params = " ".join(f"{k}={_number(v) if isinstance(v, (int, float)) else v}"
                          for k, v in (info["parameters"] or {}).items())
        parts.append(f"scene {info['scene']}: {params}")
    return ", ".join(parts)
