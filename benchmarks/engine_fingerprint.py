"""Bit-identity fingerprints of the step engine: SHA-256 of the complete state after a fixed run.

One fingerprint per case (structure × force terms × integrator), computed from the shipped
scenes at N = 200 over 2,000 steps with two tracers. ``tests/test_fingerprint.py`` compares
the current engine with the values stored in ``tests/data/engine_fingerprints.json``; a change
of the engine that is meant to keep results bit-identical must leave every value unchanged.

    python benchmarks/engine_fingerprint.py            # print the fingerprints as JSON
    python benchmarks/engine_fingerprint.py --write    # store them (only after a deliberate change)

Run it with ``PYTHONPATH=<other checkout>`` to fingerprint another version of the package.
"""
from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path

import numpy as np

STORE = Path(__file__).resolve().parents[1] / "tests" / "data" / "engine_fingerprints.json"
N, STEPS, TRACERS = 200, 2000, (0, 7)

#: name: (shipped scene, scene overrides); every case runs serial, split and parallel
CASES = {
    "viscous_mu1": ("viscous_phi082_mu1", {}),
    "viscous_mu0": ("viscous_phi082_mu0", {}),
    "viscous_mu1_euler": ("viscous_phi082_mu1", {"integration": {"integrator": "euler"}}),
    "viscous_mu1_explicit_euler": ("viscous_phi082_mu1", {"integration": {"integrator": "explicit_euler"}}),
    "surface": ("surface_density_series", {}),
}
STRUCTURES = ("serial", "split", "parallel")


def case_scene(case: str, structure: str):
    from taichi_gran import Scene
    from taichi_gran.shipped_scenes import resolve_scene_path

    name, overrides = CASES[case]
    sc = Scene.from_yaml(resolve_scene_path(name))
    sections = {k: dict(v) for k, v in overrides.items()}
    sections.setdefault("system", {})["n"] = N
    sections.setdefault("output", {})["tracers"] = list(TRACERS)
    sections.setdefault("engine", {}).update(structure=structure, threads=2 if structure == "split" else None)
    return sc.replace(**sections)


ARRAYS = ("x", "image", "v", "w", "f", "tq", "x_ref", "nb_count", "nb_j", "nb_hist", "plate_hist")


def digests(state, tracer_samples: np.ndarray, rebuilds: int) -> dict[str, str]:
    """SHA-256 of every array the step reads or writes (the checkpoint's contents), of the step, the
    tracer samples and the rebuild count, each on its own (a failure names what changed), and of
    them all together (``all``, in this order)."""
    parts = {name: np.ascontiguousarray(getattr(state, name)).tobytes() for name in ARRAYS}
    parts.update(step=np.int64(state.step).tobytes(), tracers=np.ascontiguousarray(tracer_samples).tobytes(),
                 rebuilds=np.int64(rebuilds).tobytes())
    out = {name: hashlib.sha256(b).hexdigest() for name, b in parts.items()}
    out["all"] = hashlib.sha256(b"".join(parts.values())).hexdigest()
    return out


def fingerprint(case: str, structure: str) -> dict[str, str]:
    """The :func:`digests` of one case: setup, then 2,000 steps in chunks of 500 with tracers recorded."""
    from taichi_gran import Simulation

    sim = Simulation(case_scene(case, structure))
    samples = []
    for _ in range(STEPS // 500):
        buf = np.zeros((500, len(TRACERS), 4), sim.state.dtype)
        sim.advance(500, buf)
        samples.append(buf)
    return digests(sim.state, np.concatenate(samples), sim.rebuilds)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help=f"store the fingerprints in {STORE}")
    args = ap.parse_args(argv)
    import taichi_gran

    out = {f"{c}/{s}": fingerprint(c, s) for c in CASES for s in STRUCTURES}
    print(json.dumps(out, indent=1))
    print("package:", Path(taichi_gran.__file__).parent)
    if args.write:
        STORE.write_text(json.dumps({"made_by": "benchmarks/engine_fingerprint.py", "cases": out}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
