"""Scene files: YAML → a validated, fully resolved :class:`Scene`.

A scene says everything a run needs: the particles (species, φ, N, box), the contact
law (k_n, k_t, γ_n, γ_t, μ as in LAMMPS ``gran/hooke/history``), dissipation (Stokes drag
γ_v per species; optional frictional plate), the drive F0 sin(ωt) ŷ, the integration
settings and the output. Every key is checked on load; a bad value gives one
:class:`SceneError` whose message names the key path, the value and what is allowed.

The resolved scene (every default filled in) is what a run stores in its HDF5 file, so
a run file alone says how it was made.
"""
from __future__ import annotations

import copy
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import yaml

from .skin import chosen_skin


class SceneError(ValueError):
    """A scene file or scene dictionary is invalid (message names key, value, allowed)."""


# --------------------------------------------------------------------------- schema
@dataclass(frozen=True)
class Key:
    """One scene key: its type, default and allowed range."""

    kind: type | tuple
    default: Any = None
    check: Callable[[Any], bool] | None = None
    allowed: str = ""
    nullable: bool = False


def _pos(x):
    return x > 0


def _nonneg(x):
    return x >= 0


FLOAT = (int, float)
REQUIRED = object()
#: the largest magnitude of any number in a scene (squares and products of two stay finite)
MAX_MAGNITUDE = 1e30
#: the kernels count the steps of one frame interval in a 31-bit integer
MAX_STEPS_PER_FRAME = 2**31 - 1
#: above this many disks the packing generator would run for hours: build such states elsewhere
MAX_PACKING_N = 1_000_000
#: bytes per particle of state and engine scratch (README: 320 B + ~660 B), per neighbour-list
#: entry (index, history, scratch copies) and per cell of the grid
# per list entry: the table (partner, ξ), its rebuild copy, m_eff, the candidate (i, e, j, image shift,
# (R_i + R_j)²) and the touching pair (i, e, j, del, ξ): 128 B in float64
BYTES_PER_PARTICLE, BYTES_PER_LIST_ENTRY, BYTES_PER_CELL = 1000, 128, 16
#: a YAML scene nested deeper than this is not a scene
MAX_DEPTH = 16

SYSTEM = {
    "n": Key(int, 400, _pos, "a positive integer"),
    "phi": Key(FLOAT, 0.82, lambda x: 0 < x < 1, "0 < phi < 1"),
    "aspect": Key(FLOAT, 1.0, _pos, "> 0 (L_y / L_x)"),
    "box": Key(list, None, lambda b: len(b) == 2 and all(isinstance(v, (int, float)) and v > 0 for v in b),
               "[L_x, L_y] with both > 0, or null to derive the box from phi", nullable=True),
    "seed": Key(int, 1, _nonneg, "an integer >= 0"),
}
SPECIES = {
    "name": Key(str, REQUIRED),
    "radius": Key(FLOAT, REQUIRED, _pos, "> 0 (the mean radius when radius_sd > 0)"),
    "radius_sd": Key(FLOAT, 0.0, _nonneg, ">= 0 (standard deviation sigma of a Gaussian radius distribution; "
                                          "0 = every disk of the species has the same radius)"),
    "radius_cut": Key(FLOAT, 3.0, lambda x: 0 < x <= 10, "0 < radius_cut <= 10 (the Gaussian is cut at "
                                                         "radius +- radius_cut * radius_sd)"),
    "density": Key(FLOAT, 1.0, _pos, "> 0"),
    "fraction": Key(FLOAT, None, lambda x: 0 < x <= 1, "0 < fraction <= 1", nullable=True),
    "driven": Key(bool, False),
    "drag": Key(FLOAT, 0.0, _nonneg, ">= 0 (Stokes drag gamma_v, force -gamma_v v)"),
    "plate": Key(bool, False),
}
CONTACT = {
    "kn": Key(FLOAT, 1000.0, _pos, "> 0"),
    "kt": Key(FLOAT, None, _nonneg, ">= 0, or null for 2/7 kn (LAMMPS default)", nullable=True),
    "gamma_n": Key(FLOAT, 0.5, _nonneg, ">= 0 (1/time: damping is m_eff gamma_n v_n, as LAMMPS)"),
    "gamma_t": Key(FLOAT, 0.0, _nonneg, ">= 0 (1/time: damping is m_eff gamma_t v_t)"),
    "mu": Key(FLOAT, 0.0, lambda x: 0 <= x <= 1e4, "0 <= mu <= 1e4"),
}
PLATE = {
    "kt": Key(FLOAT, None, _nonneg, ">= 0, or null for 2/7 kn", nullable=True),
    "kn": Key(FLOAT, 1000.0, _pos, "> 0 (only used for the overdamped-rest check)"),
    "gamma_n": Key(FLOAT, 100.0, _nonneg, ">= 0"),
    "gamma_t": Key(FLOAT, 5.0, _nonneg, ">= 0 (1/time: damping is m gamma_t v)"),
    "mu": Key(FLOAT, 1.0, _nonneg, ">= 0 (mu_s)"),
    "g": Key(FLOAT, 1.0, _pos, "> 0 (normal load m g)"),
}
DRIVE = {
    "F0": Key(FLOAT, 50.0, _nonneg, ">= 0"),
    "omega": Key(FLOAT, 2 * math.pi, _pos, "> 0"),
    "Fc": Key(FLOAT, 0.0, None, "a number (constant force along y on driven species, e.g. a tilted plate)"),
}
INTEGRATION = {
    "dt": Key(FLOAT, 0.001, _pos, "> 0"),
    "integrator": Key(str, "velocity_verlet", lambda s: s in ("velocity_verlet", "euler", "explicit_euler"),
                      "'velocity_verlet' (LAMMPS nve/sphere order), 'euler' (semi-implicit Euler) or "
                      "'explicit_euler' (forward Euler, for stability comparisons)"),
    "precision": Key(str, "float64", lambda s: s in ("float64", "float32"), "'float64' or 'float32'"),
    "skin": Key(FLOAT, None, _pos, "> 0 (Verlet skin, in units of d), or null: chosen for the run from the drive's "
                "excursion and dt (taichi_gran/skin.py)", nullable=True),
    "neighbor_capacity": Key(int, None, _pos, "a positive integer, or null for a geometric bound", nullable=True),
    "dt_safety": Key(FLOAT, 0.8, lambda x: 0 < x <= 1, "0 < dt_safety <= 1 (fraction of the analytic stability "
                     "limit refused above; the measured limits are >= 0.89 x the analytic one)"),
    "allow_unstable_dt": Key(bool, False),
    "max_overlap": Key(FLOAT, 0.5, lambda x: 0 < x < 2, "0 < max_overlap < 2 (fraction of the smaller radius)"),
    "resort_every": Key(int, 100, _nonneg, "an integer >= 0 (frames between spatial re-sorts; 0 = never)"),
}
#: Integration keys that do not make another run: the Δt acceptance keys (never the trajectory) and the
#: performance knobs (the skin, the history table's capacity, the re-sort interval) that, like the engine,
#: change the trajectory in round-off only. A sweep matches a stored run without them; legends leave them out.
NOT_THE_RUN = ("dt_safety", "allow_unstable_dt", "skin", "neighbor_capacity", "resort_every")
ENGINE = {
    "arch": Key(str, "cpu", lambda s: s in ("cpu", "gpu"), "'cpu' or 'gpu'"),
    "threads": Key(int, None, _pos, "a positive integer or null", nullable=True),
    "structure": Key(str, "auto", lambda s: s in ("auto", "serial", "split", "parallel"),
                     "'auto' (serial on cpu, parallel on gpu), 'serial' (one thread, many steps per launch, "
                     "half list), 'split' (cpu: one system on engine.threads threads, many steps per launch) "
                     "or 'parallel' (one launch per step, full list)"),
}
INITIAL = {
    "source": Key(str, "packing", lambda s: s in ("packing", "lammps", "hdf5"), "'packing', 'lammps' or 'hdf5'"),
    "path": Key(str, None, None, "", nullable=True),
    "frame": Key(int, -1),
    "overlap_tol": Key(FLOAT, 1e-3, lambda x: 0 < x < 1,
                       "0 < overlap_tol < 1 (largest overlap / smaller radius after packing)"),
    "velocity": Key(str, "zero", lambda s: s in ("zero", "keep"), "'zero' or 'keep' (from the source file)"),
}
OUTPUT = {
    "file": Key(str, None, None, "", nullable=True),
    "cycles": Key(int, 10, _nonneg, "an integer >= 0"),
    "frames_per_cycle": Key(int, 1, _pos, "a positive integer (1 = stroboscopic)"),
    "tracers": Key(list, [], lambda t: all(isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in t),
                   "a list of particle ids (integers >= 0)"),
    "fields": Key(list, ["position", "velocity", "angular_velocity"],
                  lambda f: all(x in ("position", "velocity", "angular_velocity") for x in f)
                  and len(f) == len(set(f)) and "position" in f,
                  "a list of the per-particle fields each frame stores, from position, velocity and "
                  "angular_velocity, each at most once; position is required (every analysis needs only it)"),
    "checkpoint": Key(bool, True),
    "checkpoint_every": Key(int, 100, _pos, "a positive integer (frames between checkpoints; one is also "
                                            "written at frame 0, on a signal and at the end)"),
    "checkpoint_seconds": Key(FLOAT, 300.0, _pos, "> 0 (wall-clock seconds between checkpoints, whichever of "
                                                  "this and checkpoint_every comes first)"),
}
SECTIONS: dict[str, dict[str, Key]] = {
    "system": SYSTEM, "contact": CONTACT, "drive": DRIVE, "integration": INTEGRATION,
    "engine": ENGINE, "initial": INITIAL, "output": OUTPUT,
}
DEFAULT_SPECIES = [
    {"name": "small", "radius": 0.5, "fraction": 0.5, "driven": True, "drag": 50.0},
    {"name": "large", "radius": 0.7, "fraction": 0.5, "driven": False, "drag": 50.0},
]


def _typename(kind) -> str:
    if kind is FLOAT:
        return "a number"
    names = {int: "an integer", str: "a string", bool: "true/false", list: "a list", dict: "a mapping"}
    return names.get(kind, str(kind))


def _check_value(path: str, value, key: Key, errors: list[str]):
    if value is None:
        if key.nullable:
            return None
        errors.append(f"{path} = null: must be {key.allowed or _typename(key.kind)}")
        return None
    kind = key.kind
    ok_type = isinstance(value, kind) and not (isinstance(value, bool) and kind in (int, FLOAT))
    if kind is bool:
        ok_type = isinstance(value, bool)
    if not ok_type:
        errors.append(f"{path} = {value!r}: must be {_typename(kind)}"
                      + (f" ({key.allowed})" if key.allowed else ""))
        return None
    if kind is FLOAT:
        try:
            value = float(value)
        except OverflowError:  # an integer beyond any float
            value = math.inf
        if not math.isfinite(value):
            errors.append(f"{path} = {value!r}: must be finite")
            return None
        if abs(value) > MAX_MAGNITUDE:  # beyond this, products in the force law and Δt limit overflow
            errors.append(f"{path} = {value!r}: must be at most {MAX_MAGNITUDE:g} in magnitude"
                          + (f" ({key.allowed})" if key.allowed else ""))
            return None
    if kind is int and abs(value) > 2**63 - 1:  # every count and seed is a 64-bit integer in the engine
        errors.append(f"{path} = {value!r}: must fit in a 64-bit integer" + (f" ({key.allowed})" if key.allowed else ""))
        return None
    if key.check is not None and not key.check(value):
        errors.append(f"{path} = {value!r}: allowed is {key.allowed}")
        return None
    return value


def _resolve_section(path: str, given, schema: dict[str, Key], errors: list[str]) -> dict:
    if given is None:
        given = {}
    if not isinstance(given, dict):
        errors.append(f"{path} = {given!r}: must be a mapping of keys")
        return {}
    out = {}
    for name in given:
        if name not in schema:
            errors.append(f"{path}.{name}: unknown key; allowed keys are {', '.join(schema)}")
    for name, key in schema.items():
        if name in given:
            out[name] = _check_value(f"{path}.{name}", given[name], key, errors)
        elif key.default is REQUIRED:
            errors.append(f"{path}.{name}: missing (required)")
        else:
            out[name] = copy.deepcopy(key.default)
    return out


def resolve(raw: dict, source: str = "scene") -> dict:
    """Validate a raw scene mapping and fill every default.

    Args:
        raw: the mapping read from YAML.
        source: a name for messages (the file name).

    Returns:
        dict: the resolved scene (plain Python types, safe to dump to YAML).

    Raises:
        SceneError: listing every problem found, one per line.
    """
    errors: list[str] = []
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise SceneError(f"{source}: the scene must be a YAML mapping, got {type(raw).__name__}")
    allowed_top = list(SECTIONS) + ["species", "plate", "name"]
    for name in raw:
        if name not in allowed_top:
            errors.append(f"{name}: unknown key; allowed top-level keys are {', '.join(allowed_top)}")
    out: dict[str, Any] = {"name": raw.get("name", Path(source).stem if source else "scene")}
    if not isinstance(out["name"], str):
        errors.append(f"name = {out['name']!r}: must be a string")
    elif not out["name"].strip() or any(c in out["name"] for c in "/\\\0") or out["name"] in (".", ".."):
        errors.append(f"name = {out['name']!r}: must be a non-empty name without '/', '\\' or NUL "
                      f"(it names the run file)")
    for sec, schema in SECTIONS.items():
        out[sec] = _resolve_section(sec, raw.get(sec), schema, errors)
    _refuse_system_with_file(raw, out, errors)

    species_raw = raw.get("species", DEFAULT_SPECIES)
    species = []
    if not isinstance(species_raw, list) or not species_raw:
        errors.append(f"species = {species_raw!r}: must be a non-empty list of species mappings")
    else:
        for k, sp in enumerate(species_raw):
            species.append(_resolve_section(f"species[{k}]", sp, SPECIES, errors))
    out["species"] = species
    uses_plate = any(sp.get("plate") for sp in species)
    if raw.get("plate") is not None or uses_plate:
        out["plate"] = _resolve_section("plate", raw.get("plate"), PLATE, errors)
    else:
        out["plate"] = None

    if not errors:
        _cross_checks(out, errors)
    if errors:
        raise SceneError(f"{source}: invalid scene:\n  " + "\n  ".join(errors))
    return out


def _refuse_system_with_file(raw: dict, out: dict, errors: list[str]) -> None:
    """A state read from a file (initial.source hdf5 or lammps) brings its own N, box and particles, and
    nothing in a run from it is random: every ``system`` key would be ignored, so one given is refused
    (a sweep over system.phi of such a scene would make identical runs). A key equal to its default is
    accepted: the resolved scene a run file stores holds every default, and is read back as a scene."""
    source = out["initial"].get("source")
    given = raw.get("system")
    if source not in ("hdf5", "lammps") or not isinstance(given, dict):
        return
    for name, value in given.items():
        if name in SYSTEM and value != SYSTEM[name].default:
            errors.append(f"system.{name} = {value!r}: not used when initial.source is '{source}' (the initial "
                          f"file, initial.path, sets N, the box and every particle; nothing in the run is "
                          f"random); remove system.{name}")


def radius_range(species: dict) -> tuple[float, float]:
    """(R_min, R_max) a species' disks can have: radius ∓ radius_cut × radius_sd (equal for a monodisperse one)."""
    half = species["radius_cut"] * species["radius_sd"]
    return species["radius"] - half, species["radius"] + half


def _cross_checks(s: dict, errors: list[str]) -> None:
    names = [sp["name"] for sp in s["species"]]
    for k, sp in enumerate(s["species"]):
        if radius_range(sp)[0] <= 0:
            errors.append(f"species[{k}].radius_sd = {sp['radius_sd']}: the Gaussian cut at radius - radius_cut * "
                          f"radius_sd = {radius_range(sp)[0]:g} must stay > 0 (lower radius_sd or radius_cut)")
    if len(set(names)) != len(names):
        errors.append(f"species names = {names}: must be unique")
    fr = [sp["fraction"] for sp in s["species"]]
    if s["initial"]["source"] == "packing":
        if any(f is None for f in fr):
            if len(fr) == 1:
                s["species"][0]["fraction"] = 1.0
            else:
                errors.append("species[*].fraction: required for every species when initial.source is 'packing'")
        elif abs(sum(fr) - 1.0) > 1e-9:
            errors.append(f"species fractions = {fr}: must add up to 1")
    elif not s["initial"]["path"]:
        errors.append(f"initial.path = null: required when initial.source is '{s['initial']['source']}'")
    eng = s["engine"]
    if eng["structure"] == "split":
        if eng["arch"] != "cpu":
            errors.append(f"engine.structure = 'split': runs on the cpu only (engine.arch = '{eng['arch']}')")
        elif eng["threads"] == 1:
            errors.append("engine.structure = 'split': needs engine.threads >= 2 or null (all cores), got 1; "
                          "use 'serial' for one thread")
    if s["contact"]["kt"] is None:
        s["contact"]["kt"] = 2.0 / 7.0 * s["contact"]["kn"]
    if s["integration"]["skin"] is None:
        s["integration"]["skin"] = chosen_skin(s)
    if s["plate"] is not None and s["plate"]["kt"] is None:
        s["plate"]["kt"] = 2.0 / 7.0 * s["plate"]["kn"]
    if s["system"]["box"] is not None:
        s["system"]["box"] = [float(v) for v in s["system"]["box"]]
    dt, period = s["integration"]["dt"], 2 * math.pi / s["drive"]["omega"]
    steps = period / dt
    if steps / s["output"]["frames_per_cycle"] > MAX_STEPS_PER_FRAME:
        errors.append(f"drive.omega = {s['drive']['omega']:g}: a frame interval of {steps / s['output']['frames_per_cycle']:.4g} "
                      f"steps (2 pi/omega/dt/frames_per_cycle) is more than the {MAX_STEPS_PER_FRAME} the step "
                      f"counter holds; raise drive.omega, integration.dt or output.frames_per_cycle")
        return
    if abs(steps - round(steps)) > 1e-6 * steps:
        errors.append(f"integration.dt = {dt}: the driving period 2 pi/omega = {period:g} must be an integer "
                      f"number of time steps (it is {steps:g})")
    elif round(steps) % s["output"]["frames_per_cycle"]:
        errors.append(f"output.frames_per_cycle = {s['output']['frames_per_cycle']}: must divide the "
                      f"{round(steps)} steps per cycle")
    if s["contact"]["mu"] > 0 and s["contact"]["kt"] <= 0:
        errors.append(f"contact.kt = {s['contact']['kt']}: must be > 0 when contact.mu > 0 (the Coulomb rescale "
                      f"divides by kt)")
    if s["plate"] is not None and s["plate"]["kt"] <= 0:
        errors.append(f"plate.kt = {s['plate']['kt']}: must be > 0")
    _check_masses(s, errors)
    if s["initial"]["source"] == "packing" and not errors:
        _check_counts(s, errors)
        _check_tracers(s, errors)
        _check_size(s, errors)


def _check_tracers(s: dict, errors: list[str]) -> None:
    """A packing has ids 0..n-1: a tracer id beyond is refused with the scene (a sweep before any run
    starts); a file's N is known when the run reads it (Simulation refuses the ids then)."""
    n, tracers = s["system"]["n"], s["output"]["tracers"]
    bad = [t for t in tracers if t >= n]
    if bad:
        errors.append(f"output.tracers = {tracers}: ids {bad} do not exist; allowed are ids 0..{n - 1} "
                      f"(system.n = {n})")


def _check_masses(s: dict, errors: list[str]) -> None:
    """Every disk mass (4π/3) ρ R³ must be an ordinary number: the kicks divide by it."""
    for k, sp in enumerate(s["species"]):
        r_min = radius_range(sp)[0]
        mass = 4.0 / 3.0 * math.pi * sp["density"] * r_min**3
        if not 1e-30 <= mass <= 1e30:
            errors.append(f"species[{k}].radius = {sp['radius']:g} and species[{k}].density = {sp['density']:g}: "
                          f"the disk mass (4 pi/3) density R^3 = {mass:.3g} must be between 1e-30 and 1e30")


def _check_counts(s: dict, errors: list[str]) -> None:
    """Each species gets floor(n f + 1/2) disks (the last the rest), as the packing does: none may get 0."""
    n = s["system"]["n"]
    counts = [int(math.floor(n * sp["fraction"] + 0.5)) for sp in s["species"]]
    counts[-1] = n - sum(counts[:-1])
    for k, (sp, c) in enumerate(zip(s["species"], counts)):
        if c <= 0:
            errors.append(f"species[{k}].fraction = {sp['fraction']:g}: gives {c} of the system.n = {n} disks; "
                          f"every species needs at least one (raise system.n or the fraction)")


def machine_memory() -> int:
    """Bytes of memory this machine can give a new process (MemAvailable; else the physical memory)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (OSError, ValueError, AttributeError):
        return 2**63


def _check_size(s: dict, errors: list[str]) -> None:
    """Refuse, before anything is allocated or packed, a system this machine cannot hold or pack."""
    sysc = s["system"]
    n = sysc["n"]
    if n > MAX_PACKING_N:
        errors.append(f"system.n = {n}: packing more than {MAX_PACKING_N:,} disks would take hours; build the "
                      f"initial state elsewhere and load it with initial.source: hdf5 or lammps")
        return
    if sysc["box"] is not None:
        area, key = sysc["box"][0] * sysc["box"][1], "system.box"
    else:
        mean_area = sum(sp["fraction"] * math.pi * sp["radius"] ** 2 for sp in s["species"])
        area, key = n * mean_area / sysc["phi"], "system.phi"
    need = memory_needed(s, n, area, key)
    total, have = sum(need.values()), machine_memory()
    if total > have:
        worst = max(need, key=need.get)
        section, name = worst.split(".")
        errors.append(f"{worst} = {s[section][name]!r} (system.n = {n}): {_memory_text(need, have)}")


def memory_needed(s: dict, n: int, area: float, area_key: str = "system.box") -> dict:
    """Bytes a run of ``n`` disks in a box of ``area`` needs, by the scene key that drives each part:
    the particles (``system.n``), the neighbour list (``integration.neighbor_capacity``) and the
    cell grid (``area_key``)."""
    r_max = max(radius_range(sp)[1] for sp in s["species"])
    cut = 2 * r_max + s["integration"]["skin"]
    entries = s["integration"]["neighbor_capacity"] or 12
    return {"system.n": n * BYTES_PER_PARTICLE, "integration.neighbor_capacity": n * entries * BYTES_PER_LIST_ENTRY,
            area_key: area / (cut * cut) * BYTES_PER_CELL}


def _memory_text(need: dict, have: int) -> str:
    parts = ", ".join(f"{k} {v / 2**30:.3g} GiB" for k, v in need.items())
    return (f"the run needs about {sum(need.values()) / 2**30:.3g} GiB of memory ({parts}), more than the "
            f"{have / 2**30:.3g} GiB this machine has available")


def check_memory(scene, n: int, box, origin: str) -> None:
    """Refuse a state read from a file (``origin`` names it) that this machine cannot hold.

    Raises:
        SceneError: naming ``origin``, the sizes and the memory available.
    """
    need = memory_needed(scene.data, n, float(box[0]) * float(box[1]), "box")
    have = machine_memory()
    if sum(need.values()) > have:
        raise SceneError(f"{origin} (N = {n}, box {float(box[0]):g} x {float(box[1]):g}): {_memory_text(need, have)}")


class _SceneLoader(yaml.SafeLoader):
    """YAML's safe loader, but numbers in exponent form without a dot (``1e-3``, which YAML 1.1
    reads as a string) are floats, as YAML 1.2 and every user expects."""


_SceneLoader.yaml_implicit_resolvers = {k: list(v) for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()}
_SceneLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$|^[-+]?\.[0-9_]+[eE][-+]?[0-9]+$"""),
    list("-+0123456789."))
# YAML 1.1 reads 1:30 as the base-60 number 90 (and 1:30.5 as 90.5): a scene key given that way is a
# typo or a time, never a count, so such a value stays the string it looks like (and is refused as one)
_SEXAGESIMAL = re.compile(r"^[-+]?[0-9][0-9_]*(?::[0-5]?[0-9])+(?:\.[0-9_]*)?$")
for _first in "-+0123456789":
    _SceneLoader.yaml_implicit_resolvers.setdefault(_first, []).insert(0, ("tag:yaml.org,2002:str", _SEXAGESIMAL))


def load_yaml(data: bytes | str, source: str = "scene"):
    """Parse scene YAML text strictly: UTF-8, not empty, no duplicate keys, at most MAX_DEPTH levels.

    Raises:
        SceneError: naming the file and, for a duplicate or too deep a nesting, the key path.
    """
    if isinstance(data, bytes):
        try:
            data = data.decode("utf-8")
        except UnicodeDecodeError as e:
            raise SceneError(f"{source}: not a UTF-8 text file (byte 0x{data[e.start]:02x} at offset {e.start}); "
                             f"a scene file is YAML text") from None
    if "\0" in data:
        raise SceneError(f"{source}: not a text file (it contains NUL bytes); a scene file is YAML text")
    loader = _SceneLoader(data)
    try:
        node = loader.get_single_node()
        if node is None:
            raise SceneError(f"{source}: the scene file is empty; it needs at least a name or one section "
                             f"(see scenes/quickstart.yaml)")
        _check_node(node, "", 0, source)
        return loader.construct_document(node)
    except yaml.YAMLError as e:
        raise SceneError(f"{source}: not valid YAML: {e}") from None
    except RecursionError:
        raise SceneError(f"{source}: nested far too deeply to be a scene (at most {MAX_DEPTH} levels)") from None
    finally:
        loader.dispose()


def _check_node(node, path: str, depth: int, source: str) -> None:
    """Refuse duplicate keys (YAML would keep the last silently) and nesting deeper than MAX_DEPTH."""
    where = path or "the scene"
    if depth > MAX_DEPTH:
        raise SceneError(f"{source}: {where}: nested deeper than {MAX_DEPTH} levels; not a scene")
    if isinstance(node, yaml.MappingNode):
        seen: dict = {}
        for key_node, value_node in node.value:
            key = key_node.value if isinstance(key_node, yaml.ScalarNode) else str(key_node.start_mark)
            sub = f"{path}.{key}" if path else str(key)
            if key in seen:
                raise SceneError(f"{source}: {sub}: duplicate key (lines {seen[key]} and "
                                 f"{key_node.start_mark.line + 1}); each key may appear once")
            seen[key] = key_node.start_mark.line + 1
            _check_node(value_node, sub, depth + 1, source)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _check_node(item, f"{path}[{i}]", depth + 1, source)


class Scene:
    """A validated scene.

    Create with :meth:`from_yaml` or :meth:`from_dict`; every default is filled in and
    available as the plain mapping :attr:`data` (also via item access, ``scene["contact"]``).
    """

    def __init__(self, data: dict, source: str = "scene"):
        try:
            self._raw = copy.deepcopy(data) if data is not None else {}  # as written: replace() re-resolves it
        except RecursionError:
            raise SceneError(f"{source}: nested far too deeply to be a scene") from None
        self.data = resolve(data, source)
        self.source = source

    @classmethod
    def from_yaml(cls, path: str | Path) -> "Scene":
        """Load and validate a scene file.

        Raises:
            SceneError: the file is missing, not YAML, or has invalid keys/values.
        """
        p = Path(path)
        try:
            data = p.read_bytes()
        except OSError as e:
            raise SceneError(f"{path}: cannot read scene file ({e.strerror})") from None
        raw = load_yaml(data, str(path))
        scene = cls(raw, source=str(path))
        # A relative initial.path is relative to the scene file.
        ip = scene.data["initial"]["path"]
        if ip and not Path(ip).is_absolute():
            scene.data["initial"]["path"] = str((p.parent / ip).resolve())
            scene._raw["initial"]["path"] = scene.data["initial"]["path"]
        return scene

    @classmethod
    def from_dict(cls, data: dict, source: str = "scene") -> "Scene":
        """Validate a scene given as a mapping (same keys as the YAML file)."""
        return cls(copy.deepcopy(data), source=source)

    def to_yaml(self) -> str:
        """str: the resolved scene as YAML (what run files store)."""
        return yaml.safe_dump(self.data, sort_keys=False)

    @property
    def as_written(self) -> dict:
        """dict: a copy of the scene as given (before defaults), from which variants are resolved."""
        return copy.deepcopy(self._raw)

    def replace(self, **sections) -> "Scene":
        """A copy with some keys changed: ``scene.replace(contact={'mu': 1.0})``.

        The change is applied to the scene as written and resolved again, so derived defaults
        follow (k_t = 2/7 k_n stays derived when k_n changes, unless k_t was given).
        """
        data = self.as_written
        for sec, vals in sections.items():
            if isinstance(vals, dict) and isinstance(data.get(sec), dict):
                data[sec].update(vals)
            else:
                data[sec] = vals
        return Scene(data, self.source)

    def __getitem__(self, key):
        return self.data[key]

    @property
    def steps_per_cycle(self) -> int:
        """int: time steps per driving period T = 2π/ω."""
        return int(round(2 * math.pi / self.data["drive"]["omega"] / self.data["integration"]["dt"]))



# --------------------------------------------------------------------------- reference of the keys
#: the unit of each scene key that has one (reduced units, docs/physics.md: lengths in d, the small-disk
#: diameter; times in T, the scene's time unit; masses in rho d^3): for the reference of docs/scene-keys.md
KEY_UNITS = {
    "system.box": "d", "species.radius": "d", "species.radius_sd": "d", "species.density": "rho",
    "species.drag": "mass T-1", "contact.kn": "mass T-2", "contact.kt": "mass T-2", "contact.gamma_n": "T-1",
    "contact.gamma_t": "T-1", "plate.kn": "mass T-2", "plate.kt": "mass T-2", "plate.gamma_n": "T-1",
    "plate.gamma_t": "T-1", "plate.g": "d T-2", "drive.F0": "mass d T-2", "drive.omega": "rad T-1",
    "drive.Fc": "mass d T-2", "integration.dt": "T", "integration.skin": "d",
    "integration.max_overlap": "radius", "initial.overlap_tol": "d", "output.checkpoint_seconds": "s (wall clock)",
}


def _cell(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def scene_keys_markdown() -> str:
    """The reference of every scene key (type, default, unit, allowed values), from the schema: the
    text of ``docs/scene-keys.md`` (``python -m taichi_gran.scene --markdown`` prints it; a test
    checks that the committed file is this)."""
    lines = ["# Scene keys", "",
             "Generated from the schema in `taichi_gran/scene.py` by `python -m taichi_gran.scene --markdown > "
             "docs/scene-keys.md`; do not edit by hand (a test compares the two). Units are reduced (`docs/physics.md`): "
             "lengths in d (the small-disk diameter), times in T, masses in rho d^3.", "",
             "Top level: `name` (a string; default: the scene file's name), the sections below, `species` (a list of "
             "the species mappings; default: the paper's small driven and large disks) and `plate` (only with a "
             "species that has `plate: true`).", "",
             "The `system` keys describe a packing (`initial.source: packing`): with `initial.source: hdf5` or "
             "`lammps` the initial file sets N, the box and every particle, and a `system` key given with a "
             "value other than its default is refused. `output.tracers` are ids 0..N-1.", ""]
    sections = dict(SECTIONS)
    sections["species"] = SPECIES
    sections["plate"] = PLATE
    for sec, schema in sections.items():
        lines += [f"## `{sec}`" + (" (each entry of the list)" if sec == "species" else ""), "",
                  "| key | type | default | unit | allowed |", "|---|---|---|---|---|"]
        for name, key in schema.items():
            if key.default is REQUIRED:
                default = "required"
            else:
                default = "null" if key.default is None else f"`{yaml.safe_dump(key.default, default_flow_style=True).strip().removesuffix('...').strip()}`"
            kind = _typename(key.kind) + (", or null" if key.nullable else "")
            unit = KEY_UNITS.get(f"{sec}.{name}", "")
            lines.append(f"| `{name}` | {_cell(kind)} | {_cell(default)} | {_cell(unit)} | {_cell(key.allowed)} |")
        lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    import sys

    if sys.argv[1:] != ["--markdown"]:
        sys.exit("usage: python -m taichi_gran.scene --markdown   (prints docs/scene-keys.md)")
    sys.stdout.write(scene_keys_markdown())
