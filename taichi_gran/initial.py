"""Initial states: a packing at the target φ, a LAMMPS data file, or a frame of a run file."""
from __future__ import annotations

import math

import numpy as np

from .scene import Scene, SceneError
from .state import State
from .storage import open_run


def initial_state(scene: Scene) -> State:
    """The scene's initial state: a packing at φ, a LAMMPS data file or a run-file frame."""
    ini, sysc, species = scene["initial"], scene["system"], scene["species"]
    skin = scene["integration"]["skin"]
    dtype = np.float64 if scene["integration"]["precision"] == "float64" else np.float32
    cap = scene["integration"]["neighbor_capacity"]
    rmax = max(s["radius"] for s in species)
    cutoff = 2 * rmax + skin
    if ini["source"] == "packing":
        from .packing import make_packing

        n = sysc["n"]
        counts = [int(math.floor(n * s["fraction"] + 0.5)) for s in species]
        counts[-1] = n - sum(counts[:-1])
        if min(counts) < 0:
            raise SceneError(f"species fractions {[s['fraction'] for s in species]} do not fit system.n = {n}")
        spec = np.repeat(np.arange(len(species)), counts)
        radius = np.array([species[k]["radius"] for k in spec], dtype=np.float64)
        density = np.array([species[k]["density"] for k in spec], dtype=np.float64)
        if sysc["box"] is not None:
            box = tuple(sysc["box"])
        else:
            area = float(np.sum(np.pi * radius ** 2)) / sysc["phi"]
            lx = math.sqrt(area / sysc["aspect"])
            box = (lx, area / lx)
        check_box(box, cutoff, scene)
        x = make_packing(radius, box, seed=sysc["seed"], overlap_tol=ini["overlap_tol"])
        image = np.zeros((n, 2), np.int64)
        v = np.zeros((n, 2))
        w = np.zeros(n)
    elif ini["source"] == "lammps":
        from .lammps_io import read_data

        d = read_data(ini["path"])
        spec = d.types - 1
        if spec.max() >= len(species):
            raise SceneError(f"initial.path = {ini['path']}: atom type {spec.max() + 1} has no species "
                             f"(the scene defines {len(species)})")
        for k, s in enumerate(species):
            rk = d.radius[spec == k]
            if len(rk) and not np.allclose(rk, s["radius"], rtol=1e-12, atol=0):
                raise SceneError(f"species[{k}].radius = {s['radius']}: the LAMMPS file has radius "
                                 f"{rk[0]} for type {k + 1}")
        box = tuple(float(h - l) for l, h in zip(d.box_lo, d.box_hi))
        x = np.asarray(d.x, np.float64) - np.asarray(d.box_lo)[None, :] if np.any(d.box_lo) else d.x
        image, radius, density = d.image, d.radius, d.density
        v, w = d.v, d.omega
    else:
        with open_run(ini["path"]) as h:
            part = h["particles/all"]
            nf = part["position/value"].shape[0]
            fr = ini["frame"]
            if not -nf <= fr < nf:
                raise SceneError(f"initial.frame = {fr}: {ini['path']} has {nf} frames (0..{nf - 1}, or -1)")
            xu = part["position/value"][fr]
            v, w = part["velocity/value"][fr], part["angular_velocity/value"][fr]
            radius, spec = part["radius"][...], part["species"][...]
            box = tuple(float(b) for b in part["box/edges"][...])
        if spec.max() >= len(species):
            raise SceneError(f"initial.path = {ini['path']}: species {spec.max()} has no entry in the scene")
        density = np.array([species[k]["density"] for k in spec], dtype=np.float64)
        for k, s in enumerate(species):
            rk = radius[spec == k]
            if len(rk) and not np.allclose(rk, s["radius"], rtol=1e-12, atol=0):
                raise SceneError(f"species[{k}].radius = {s['radius']}: {ini['path']} has radius {rk[0]} "
                                 f"for species {k}")
        L = np.array(box)
        image = np.floor(xu / L).astype(np.int64)
        x = xu - image * L
        over = x >= L  # xu − image·L rounded up onto L: that point belongs to the next image
        image += over
        x = np.where(over, x - L, x)
    if ini["velocity"] == "zero":
        v, w = np.zeros((len(radius), 2)), np.zeros(len(radius))
    return State.from_id_order(box, x, image, v, w, radius, density, spec, cutoff, dtype=dtype, capacity=cap,
                               skin=skin)


def check_box(box, cutoff: float, scene: Scene) -> None:
    """Refuse a box whose side is not above twice the largest pair cutoff (minimum image)."""
    if min(box) <= 2 * cutoff:
        src = scene["initial"]["source"]
        origin = ("system.box" if scene["system"]["box"] is not None else "system.n and system.phi") \
            if src == "packing" else f"initial.path ({src})"
        raise SceneError(f"box {box[0]:g} x {box[1]:g} (from {origin}): each side must exceed "
                         f"2 x (2 R_max + skin) = {2 * cutoff:g} for the minimum image; use more particles "
                         f"or a larger box")
