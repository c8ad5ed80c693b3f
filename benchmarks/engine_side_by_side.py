"""Paired speed of the step engine against another version, in two processes at the same moment.

``engine_ab.py`` alternates both versions in one process, so both run under one ``ti.init``; a
change of Taichi's compile options (``_taichi.ensure_init``, e.g. ``real_matrix_scalarize``) would
then apply to the baseline too. Here each version runs in a process of its own, the two pinned to
different cores and started at the same moment; after each round the cores are swapped. Each
process steps the scene (N = 2,500 of ``viscous_phi082_mu1``, serial structure) for ``--seconds``
and reports its steps/s; the ratio per round is current ÷ baseline (> 1: the current version is
faster), and the host's drifts hit both alike.

    git worktree add /tmp/baseline <commit>
    python benchmarks/engine_side_by_side.py /tmp/baseline --rounds 4 --seconds 20

Needs two cores and a quiet machine. Bits are not compared here (each process makes its own number
of steps): ``benchmarks/engine_fingerprint.py`` is the bit gate.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CHILD = r'''
import json, os, sys, time
os.sched_setaffinity(0, {int(sys.argv[1])})
from taichi_gran import Scene, Simulation
from taichi_gran.shipped_scenes import resolve_scene_path
start, seconds, scene_name, n, out = float(sys.argv[2]), float(sys.argv[3]), sys.argv[4], int(sys.argv[5]), sys.argv[6]
scene = Scene.from_yaml(resolve_scene_path(scene_name)).replace(system={"n": n}, output={"tracers": []},
                                                                engine={"structure": "serial"})
sim = Simulation(scene)
sim.advance(2000)  # compiled and warm before the clock starts
while time.time() < start:
    time.sleep(0.002)
steps, t0 = 0, time.time()
while time.time() < start + seconds:
    sim.advance(1000)
    steps += 1000
json.dump({"steps_per_s": steps / (time.time() - t0)}, open(out, "w"))
'''


def round_rates(current: Path, baseline: Path, cores: tuple[int, int], seconds: float, scene: str, n: int,
                tmp: Path) -> tuple[float, float]:
    """(current, baseline) steps/s of one round, current on ``cores[0]`` and baseline on ``cores[1]``."""
    start = time.time() + 15.0  # both have imported, compiled and warmed up by then
    procs = []
    for name, root, core in (("current", current, cores[0]), ("baseline", baseline, cores[1])):
        env = dict(os.environ, PYTHONPATH=str(root))
        procs.append(subprocess.Popen([sys.executable, "-c", CHILD, str(core), str(start), str(seconds), scene, str(n),
                                       str(tmp / f"{name}.json")], env=env, cwd=tmp, stderr=subprocess.DEVNULL))
    if any(p.wait() != 0 for p in procs):
        raise SystemExit("engine_side_by_side: a child run failed")
    return tuple(json.loads((tmp / f"{name}.json").read_text())["steps_per_s"] for name in ("current", "baseline"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("baseline", type=Path, help="checkout of the version to compare with")
    ap.add_argument("--current", type=Path, default=Path(__file__).resolve().parents[1],
                    help="checkout of the current version (default: this repository)")
    ap.add_argument("--scene", default="viscous_phi082_mu1")
    ap.add_argument("--n", type=int, default=2500)
    ap.add_argument("--rounds", type=int, default=4, help="rounds; the cores are swapped after each")
    ap.add_argument("--seconds", type=float, default=20.0, help="timed seconds per round")
    ap.add_argument("--cores", type=int, nargs=2, default=(0, 1), metavar=("A", "B"))
    ap.add_argument("--json", type=Path, help="write the result here")
    args = ap.parse_args(argv)
    if len(os.sched_getaffinity(0)) < 2:
        print("engine_side_by_side: needs two cores", file=sys.stderr)
        return 2
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            cores = tuple(args.cores) if r % 2 == 0 else tuple(reversed(args.cores))
            cur, base = round_rates(args.current, args.baseline, cores, args.seconds, args.scene, args.n, Path(tmp))
            rows.append(dict(current_core=cores[0], current_steps_per_s=cur, baseline_steps_per_s=base,
                             ratio=cur / base))
            print(f"round {r + 1}: current on core {cores[0]} {cur:7.0f} steps/s, baseline {base:7.0f} -> "
                  f"{cur / base:.3f}", flush=True)
    ratios = [row["ratio"] for row in rows]
    result = dict(scene=args.scene, n=args.n, seconds_per_round=args.seconds, rounds=rows,
                  median_ratio_current_over_baseline=float(np.median(ratios)), ratio_range=[min(ratios), max(ratios)],
                  baseline=str(args.baseline), date=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                  loadavg=list(os.getloadavg()))
    print(f"median current/baseline {result['median_ratio_current_over_baseline']:.3f} "
          f"(range {min(ratios):.3f}-{max(ratios):.3f})")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
