"""The paper's longest run, timed: 10⁴ cycles at N = 2500 of a shipped scene (default the viscous stripe system,
φ = 0.775, μ = 1, F0 = 100, `scenes/viscous_phi0775_mu1_stripes.yaml`; `--scene surface_fig4_long` is claim 3's
10⁴-cycle run) at a Δt from the frontier table (`docs/dt-frontier.md`), the skin chosen for that Δt, positions
stored every cycle (all the stroboscopic analysis needs), on one system.

    python benchmarks/longest_run.py --dt 0.008 --structure split --json benchmarks/longest_run.json
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="viscous_phi0775_mu1_stripes", help="a shipped scene's name")
    ap.add_argument("--dt", type=float, default=0.008)
    ap.add_argument("--cycles", type=int, default=10000)
    ap.add_argument("--structure", default="split", choices=("serial", "split"))
    ap.add_argument("--out", default="runs/bench/longest_run.h5")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    from taichi_gran import Scene, Simulation

    sc = Scene.from_yaml(HERE.parent / "scenes" / f"{args.scene}.yaml")
    sc = sc.replace(integration={"dt": args.dt, "skin": None}, engine={"structure": args.structure},
                    output={"cycles": args.cycles, "fields": ["position"]})
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    sim = Simulation(sc)
    sim.run(out=args.out, overwrite=True)
    wall = time.perf_counter() - t0
    res = {"scene": args.scene, "dt": args.dt, "cycles": args.cycles, "structure": sim.structure, "skin": sc["integration"]["skin"],
           "wall_s": wall, "kernel_s": sim.wall_time, "steps": int(sim.state.step), "rebuilds": sim.rebuilds,
           "cycles_per_s": args.cycles / wall, "loadavg_before": load0, "loadavg_after": os.getloadavg()}
    print(json.dumps(res, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
