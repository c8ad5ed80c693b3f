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
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import yaml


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
    "radius": Key(FLOAT, REQUIRED, _pos, "> 0"),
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
    "skin": Key(FLOAT, 0.3, _pos, "> 0 (Verlet skin, in units of d)"),
    "neighbor_capacity": Key(int, None, _pos, "a positive integer, or null for a geometric bound", nullable=True),
    "dt_safety": Key(FLOAT, 0.1, lambda x: 0 < x <= 1, "0 < dt_safety <= 1 (fraction of the stability limit)"),
    "allow_unstable_dt": Key(bool, False),
    "max_overlap": Key(FLOAT, 0.5, lambda x: 0 < x < 2, "0 < max_overlap < 2 (fraction of the smaller radius)"),
    "resort_every": Key(int, 100, _nonneg, "an integer >= 0 (frames between spatial re-sorts; 0 = never)"),
}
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
    "tracers": Key(list, [], lambda t: all(isinstance(i, int) and i >= 0 for i in t),
                   "a list of particle ids (integers >= 0)"),
    "checkpoint": Key(bool, True),
    "checkpoint_every": Key(int, 100, _pos, "a positive integer (frames between checkpoints; one is also "
                                            "written at the end)"),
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
        value = float(value)
        if not math.isfinite(value):
            errors.append(f"{path} = {value!r}: must be finite")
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
    for sec, schema in SECTIONS.items():
        out[sec] = _resolve_section(sec, raw.get(sec), schema, errors)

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


def _cross_checks(s: dict, errors: list[str]) -> None:
    names = [sp["name"] for sp in s["species"]]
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
    if s["plate"] is not None and s["plate"]["kt"] is None:
        s["plate"]["kt"] = 2.0 / 7.0 * s["plate"]["kn"]
    if s["system"]["box"] is not None:
        s["system"]["box"] = [float(v) for v in s["system"]["box"]]
    dt, period = s["integration"]["dt"], 2 * math.pi / s["drive"]["omega"]
    steps = period / dt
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


class Scene:
    """A validated scene.

    Create with :meth:`from_yaml` or :meth:`from_dict`; every default is filled in and
    available as the plain mapping :attr:`data` (also via item access, ``scene["contact"]``).
    """

    def __init__(self, data: dict, source: str = "scene"):
        self._raw = copy.deepcopy(data) if data is not None else {}  # as written: replace() re-resolves it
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
            text = p.read_text()
        except OSError as e:
            raise SceneError(f"{path}: cannot read scene file ({e.strerror})") from None
        try:
            raw = yaml.safe_load(text)
        except yaml.YAMLError as e:
            raise SceneError(f"{path}: not valid YAML: {e}") from None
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

