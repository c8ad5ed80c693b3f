"""Initial states: a packing at the target φ, a LAMMPS data file, or a frame of a run file."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .scene import Scene, SceneError, check_memory, radius_range
from .state import State
from .runfile import RunFile, missing_field


def initial_state(scene: Scene) -> State:
    """The scene's initial state: a packing at φ, a LAMMPS data file or a run-file frame."""
    ini, sysc, species = scene["initial"], scene["system"], scene["species"]
    skin = scene["integration"]["skin"]
    dtype = np.float64 if scene["integration"]["precision"] == "float64" else np.float32
    cap = scene["integration"]["neighbor_capacity"]
    rmax = max(radius_range(s)[1] for s in species)
    cutoff = 2 * rmax + skin
    if ini["source"] != "packing" and not Path(ini["path"]).is_file():
        raise SceneError(f"initial.path = {ini['path']!r}: no such file (initial.source is '{ini['source']}')")
    if ini["source"] == "packing":
        from .packing import remembered_packing

        n = sysc["n"]
        counts = [int(math.floor(n * s["fraction"] + 0.5)) for s in species]
        counts[-1] = n - sum(counts[:-1])
        if min(counts) < 0:
            raise SceneError(f"species fractions {[s['fraction'] for s in species]} do not fit system.n = {n}")
        spec = np.repeat(np.arange(len(species)), counts)
        radius = species_radii(species, counts, sysc["seed"])
        density = np.array([species[k]["density"] for k in spec], dtype=np.float64)
        if sysc["box"] is not None:
            box = tuple(sysc["box"])
        else:
            area = float(np.sum(np.pi * radius ** 2)) / sysc["phi"]
            lx = math.sqrt(area / sysc["aspect"])
            box = (lx, area / lx)
        check_box(box, cutoff, scene)
        x = remembered_packing(radius, box, seed=sysc["seed"], overlap_tol=ini["overlap_tol"])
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
        _check_radii(species, d.radius, spec, f"the LAMMPS file {ini['path']}", "type", 1)
        box = tuple(float(h - l) for l, h in zip(d.box_lo, d.box_hi))
        x = np.asarray(d.x, np.float64) - np.asarray(d.box_lo)[None, :] if np.any(d.box_lo) else d.x
        image, radius, density = d.image, d.radius, d.density
        v, w = d.v, d.omega
    else:
        with RunFile(ini["path"]) as run:
            nf = run.n_frames  # the frames its writer recorded (all, for an older file)
            fr = ini["frame"]
            if not -nf <= fr < nf:
                raise SceneError(f"initial.frame = {fr}: {ini['path']} has {nf} frames (0..{nf - 1}, or -1)")
            if ini["velocity"] == "keep":  # a positions-only run (output.fields) has none to keep
                for field in ("velocity", "angular_velocity"):
                    if field not in run.fields:
                        raise SceneError(missing_field(ini["path"], run.h5, field, "initial.velocity = 'keep'")
                                         + "; or use initial.velocity: zero")
                frame = run.frame(fr)
                xu, v, w = frame.position, frame.velocity, frame.angular_velocity
            else:  # v, w: zeros below
                xu, v, w = np.asarray(run.positions[fr % nf], dtype=np.float64), None, None
            radius, spec = run.radius, run.species
            box = tuple(float(b) for b in run.box)
        if spec.max() >= len(species):
            raise SceneError(f"initial.path = {ini['path']}: species {spec.max()} has no entry in the scene")
        density = np.array([species[k]["density"] for k in spec], dtype=np.float64)
        _check_radii(species, radius, spec, ini["path"], "species", 0)
        L = np.array(box)
        image = np.floor(xu / L).astype(np.int64)
        x = xu - image * L
        over = x >= L  # xu − image·L rounded up onto L: that point belongs to the next image
        image += over
        x = np.where(over, x - L, x)
    if ini["source"] != "packing":  # (a packing's size was checked with the scene, before packing)
        check_memory(scene, len(radius), box, f"initial.path = {ini['path']!r}")
    if ini["velocity"] == "zero":
        v, w = np.zeros((len(radius), 2)), np.zeros(len(radius))
    return State.from_id_order(box, x, image, v, w, radius, density, spec, cutoff, dtype=dtype, capacity=cap,
                               skin=skin)


def species_radii(species: list, counts: list, seed: int) -> np.ndarray:
    """Radii species by species (``counts[k]`` disks of species k): the species radius, or draws from its
    cut Gaussian (``radius_sd`` > 0). The draws use their own stream of ``system.seed``, so adding
    polydispersity to one species leaves the packing's random stream, and every other species, as it was."""
    from .packing import gaussian_radii

    rng = np.random.default_rng([seed, 0x7AD11])  # [seed, tag]: independent of the packing's stream
    return np.concatenate([gaussian_radii(c, s["radius"], s["radius_sd"], s["radius_cut"], rng)
                           for s, c in zip(species, counts)]).astype(np.float64)


def _check_radii(species: list, radius: np.ndarray, spec: np.ndarray, source: str, what: str, base: int) -> None:
    """The radii of a file must be those the scene's species allow (equal, or inside the Gaussian's cut)."""
    for k, s in enumerate(species):
        rk = radius[spec == k]
        if not len(rk):
            continue
        lo, hi = radius_range(s)
        if s["radius_sd"] == 0:
            ok, allowed = np.allclose(rk, s["radius"], rtol=1e-12, atol=0), f"{s['radius']}"
        else:
            ok, allowed = bool(np.all((rk >= lo * (1 - 1e-12)) & (rk <= hi * (1 + 1e-12)))), f"in [{lo:g}, {hi:g}]"
        if not ok:
            bad = rk[0] if s["radius_sd"] == 0 else (rk.min() if rk.min() < lo else rk.max())
            raise SceneError(f"species[{k}].radius = {s['radius']} (radius_sd {s['radius_sd']}): {source} has "
                             f"radius {bad} for {what} {k + base}; the scene allows {allowed}")


def check_box(box, cutoff: float, scene: Scene) -> None:
    """Refuse a box whose side is not above twice the largest pair cutoff (minimum image)."""
    if min(box) <= 2 * cutoff:
        src = scene["initial"]["source"]
        origin = ("system.box" if scene["system"]["box"] is not None else "system.n and system.phi") \
            if src == "packing" else f"initial.path ({src})"
        raise SceneError(f"box {box[0]:g} x {box[1]:g} (from {origin}): each side must exceed "
                         f"2 x (2 R_max + skin) = {2 * cutoff:g} for the minimum image; use more particles "
                         f"or a larger box")
