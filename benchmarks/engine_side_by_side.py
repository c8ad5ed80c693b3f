"""Paired speed of the step engine against another version, in two processes at the same moment.

``engine_ab.py`` alternates both versions in one process, so both run under one ``ti.init``; a
change of Taichi's compile options (``_taichi.ensure_init``, e.g. ``real_matrix_scalarize``) would
then apply to the baseline too, and a baseline from before 02ecfb3 does not even compile under the
current options (its vector negations abort Taichi 1.7's compiler). Here each version runs in a process of its own, the two pinned to
different cores and started at the same moment (once both are compiled and warm); after each round the cores are swapped. Each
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
from pathlib import Path
os.sched_setaffinity(0, {int(sys.argv[1])})
import taichi_gran
from taichi_gran import Scene, Simulation
from taichi_gran.shipped_scenes import resolve_scene_path
seconds, scene_name, n, tmp, name = float(sys.argv[2]), sys.argv[3], int(sys.argv[4]), Path(sys.argv[5]), sys.argv[6]
scene = Scene.from_yaml(resolve_scene_path(scene_name)).replace(system={"n": n}, output={"tracers": []},
                                                                engine={"structure": "serial"})
sim = Simulation(scene)
sim.advance(2000)  # compiled and warm before the clock starts
(tmp / f"{name}.ready").write_text("")
while not (tmp / "go").exists():  # the parent writes the common start time once both are ready
    time.sleep(0.002)
start = float((tmp / "go").read_text())
while time.time() < start:
    time.sleep(0.0005)
steps, t0 = 0, time.time()
while time.time() < start + seconds:
    sim.advance(1000)
    steps += 1000
t1 = time.time()
json.dump({"steps_per_s": steps / (t1 - t0), "t0": t0, "t1": t1, "package": taichi_gran.__file__},
          open(tmp / f"{name}.json", "w"))
'''


def round_rates(current: Path, baseline: Path, cores: tuple[int, int], seconds: float, scene: str, n: int,
                tmp: Path) -> dict:
    """One round, current on ``cores[0]`` and baseline on ``cores[1]``: each one's result (steps/s, its timed
    window, the package it imported)."""
    for f in tmp.iterdir():
        f.unlink()
    procs = {}
    for name, root, core in (("current", current, cores[0]), ("baseline", baseline, cores[1])):
        env = dict(os.environ, PYTHONPATH=str(root))
        procs[name] = subprocess.Popen([sys.executable, "-c", CHILD, str(core), str(seconds), scene, str(n), str(tmp),
                                        name], env=env, cwd=tmp, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 900  # a cold compile of both takes a minute or two
    while not all((tmp / f"{name}.ready").exists() for name in procs):
        failed = [name for name, p in procs.items() if p.poll() is not None]
        if failed or time.time() > deadline:
            for p in procs.values():
                p.kill()
            why = procs[failed[0]].stderr.read()[-2000:] if failed else "not ready after 900 s"
            raise SystemExit(f"engine_side_by_side: the {failed[0] if failed else ''} run failed:\n{why}")
        time.sleep(0.05)
    (tmp / "go").write_text(repr(time.time() + 1.0))
    for name, p in procs.items():
        if p.wait() != 0:
            raise SystemExit(f"engine_side_by_side: the {name} run failed:\n{p.stderr.read()[-2000:]}")
    out = {name: json.loads((tmp / f"{name}.json").read_text()) for name in procs}
    for name, root in (("current", current), ("baseline", baseline)):
        if not Path(out[name]["package"]).resolve().is_relative_to(root.resolve()):
            raise SystemExit(f"engine_side_by_side: the {name} run imported {out[name]['package']}, not {root}")
    # the ratio compares the same seconds only if the two timed windows overlap almost wholly
    overlap = min(out["current"]["t1"], out["baseline"]["t1"]) - max(out["current"]["t0"], out["baseline"]["t0"])
    if overlap < 0.9 * seconds:
        raise SystemExit(f"engine_side_by_side: the timed windows overlapped {overlap:.1f} s of {seconds} s")
    return out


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
            out = round_rates(args.current, args.baseline, cores, args.seconds, args.scene, args.n, Path(tmp))
            cur, base = out["current"]["steps_per_s"], out["baseline"]["steps_per_s"]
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
