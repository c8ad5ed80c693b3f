"""Paired speed A/B of the step engine against another version of the package, in one process.

Both versions advance the same scene (N = 2,500 of ``viscous_phi082_mu1`` by default) from the
same state; they take turns chunk by chunk (one driving period each), so drifts of the machine
hit both alike. Reports the median of the per-pair time ratios (baseline / current: > 1 means the
current engine is faster) and checks that both end bit-identical.

    git worktree add /tmp/baseline <commit>
    python benchmarks/engine_ab.py /tmp/baseline --pairs 40

Run it on a quiet machine (nothing else on the cores). Both versions run under the current package's
``ti.init``: for a change of Taichi's compile options, or a baseline from before 02ecfb3 (whose vector
negations Taichi 1.7 cannot compile with ``real_matrix_scalarize`` off), use ``engine_side_by_side.py``.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import time
from pathlib import Path

import numpy as np


def load_package(root: Path, name: str = "taichi_gran_baseline"):
    """Import ``root/taichi_gran`` as a separate package ``name`` (its relative imports stay inside it)."""
    spec = importlib.util.spec_from_file_location(name, root / "taichi_gran" / "__init__.py",
                                                  submodule_search_locations=[str(root / "taichi_gran")])
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("baseline", type=Path, help="checkout of the version to compare with")
    ap.add_argument("--scene", default="viscous_phi082_mu1")
    ap.add_argument("--n", type=int, default=2500)
    ap.add_argument("--structure", default="serial", choices=("serial", "split", "parallel"))
    ap.add_argument("--pairs", type=int, default=40, help="chunks per version")
    ap.add_argument("--warmup", type=int, default=3, help="chunks per version before timing")
    ap.add_argument("--json", type=Path, help="write the result here")
    args = ap.parse_args(argv)

    import taichi_gran
    from taichi_gran import Scene, Simulation
    from taichi_gran._taichi import current
    from taichi_gran.shipped_scenes import resolve_scene_path

    scene = Scene.from_yaml(resolve_scene_path(args.scene)).replace(
        system={"n": args.n}, output={"tracers": []},
        engine={"structure": args.structure, "threads": 2 if args.structure == "split" else None})
    new = Simulation(scene)
    base_pkg = load_package(args.baseline)
    base_pkg._taichi._current = current()  # one ti.init for both: the baseline must not reset Taichi
    old = base_pkg.Simulation(base_pkg.Scene(scene.data))
    chunk = scene.steps_per_cycle if args.structure != "parallel" else 500  # (one launch per step)
    for _ in range(args.warmup):
        new.advance(chunk)
        old.advance(chunk)
    ratios, t_new, t_old = [], [], []
    for k in range(args.pairs):
        order = (new, old) if k % 2 == 0 else (old, new)  # alternate who goes first
        times = {}
        for sim in order:
            t0 = time.perf_counter()
            sim.advance(chunk)
            times[id(sim)] = time.perf_counter() - t0
        t_new.append(times[id(new)])
        t_old.append(times[id(old)])
        ratios.append(times[id(old)] / times[id(new)])
    same = all(np.array_equal(getattr(new.state, a), getattr(old.state, a))
               for a in ("x", "v", "w", "f", "tq", "nb_j", "nb_hist", "image"))
    # a 95 % bootstrap interval of the median ratio (the pairs resampled): the machine's noise, in one number
    boot = np.random.default_rng(0).choice(ratios, size=(10_000, len(ratios)))
    result = dict(scene=args.scene, n=args.n, structure=args.structure, steps_per_chunk=chunk, pairs=args.pairs,
                  median_ratio_baseline_over_current=float(np.median(ratios)),
                  median_ratio_95ci=[float(q) for q in np.percentile(np.median(boot, axis=1), [2.5, 97.5])],
                  ratio_quartiles=[float(np.percentile(ratios, 25)), float(np.percentile(ratios, 75))],
                  current_steps_per_s=float(chunk / np.median(t_new)),
                  baseline_steps_per_s=float(chunk / np.median(t_old)),
                  bit_identical=bool(same), current=str(Path(taichi_gran.__file__).parent),
                  baseline=str(args.baseline))
    print(json.dumps(result, indent=1))
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
