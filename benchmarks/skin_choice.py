"""The skin chosen for the run against the old fixed 0.3 d: rebuilds per step and cycles per second, paired.

For each case (the stripe map's system, φ = 0.775, μ = 1, γ_v = 50, N = 2500, at F0 and Δt), two runs start
from the same packing at the same moment, one per core (pinned): skin 0.3 on core 0 and the chosen skin on
core 1, then swapped; the ratio of their cycles/s is taken within each pair, so the host's speed swings (1.5 ×
within minutes here) cancel. Every run first advances ``--warm`` cycles (compile, transient), then is timed
over ``--cycles`` cycles (``Simulation.wall_time``: the stepping only).

    python benchmarks/skin_choice.py --repeats 3 --json benchmarks/skin_choice.json
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
CASES = [(100.0, 0.001), (100.0, 0.004), (200.0, 0.004)]


def one_run(f0: float, dt: float, skin: float | None, warm: int, cycles: int) -> dict:
    """Run in this process (the child): rebuilds per step and cycles/s of the timed part."""
    from taichi_gran import Scene, Simulation

    sc = Scene.from_yaml(HERE.parent / "scenes" / "stripe_map.yaml")
    sc = sc.replace(drive={"F0": f0}, integration={"dt": dt, "skin": skin}, output={"cycles": 1})
    sim = Simulation(sc)
    spc = sc.steps_per_cycle
    sim.advance(warm * spc)
    w0, r0 = sim.wall_time, sim.rebuilds
    sim.advance(cycles * spc)
    w, r = sim.wall_time - w0, sim.rebuilds - r0
    return {"F0": f0, "dt": dt, "skin": sc["integration"]["skin"], "cycles_per_s": cycles / w,
            "rebuilds_per_step": r / (cycles * spc), "rebuilds_per_cycle": r / cycles}


def _spawn(core: int, f0, dt, skin, warm, cycles) -> subprocess.Popen:
    code = (f"import json, os, sys; sys.path.insert(0, {str(HERE)!r}); os.sched_setaffinity(0, {{{core}}}); "
            f"from skin_choice import one_run; print(json.dumps(one_run({f0}, {dt}, {skin}, {warm}, {cycles})))")
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                            env=dict(os.environ, TI_NUM_THREADS="1", PYTHONWARNINGS="ignore"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--warm", type=int, default=10)
    ap.add_argument("--cycles", type=int, default=40)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    results = []
    for f0, dt in CASES:
        ratios, rows = [], []
        for rep in range(args.repeats):
            for fixed_core in (0, 1):  # the swap
                procs = [_spawn(fixed_core, f0, dt, 0.3, args.warm, args.cycles),
                         _spawn(1 - fixed_core, f0, dt, None, args.warm, args.cycles)]
                fixed, chosen = (json.loads(p.communicate()[0].strip().splitlines()[-1]) for p in procs)
                rows.append({"fixed": fixed, "chosen": chosen})
                ratios.append(chosen["cycles_per_s"] / fixed["cycles_per_s"])
        res = {"F0": f0, "dt": dt, "chosen_skin": rows[0]["chosen"]["skin"],
               "rebuilds_per_step": {"0.3": rows[0]["fixed"]["rebuilds_per_step"],
                                     "chosen": rows[0]["chosen"]["rebuilds_per_step"]},
               "cycles_per_s_median": {"0.3": statistics.median(r["fixed"]["cycles_per_s"] for r in rows),
                                       "chosen": statistics.median(r["chosen"]["cycles_per_s"] for r in rows)},
               "paired_ratio_median": statistics.median(ratios), "paired_ratio_min": min(ratios),
               "paired_ratio_max": max(ratios), "pairs": rows}
        results.append(res)
        print(f"F0 = {f0:g}, dt = {dt:g}: skin 0.3 -> {res['chosen_skin']:g}; rebuilds/step "
              f"{res['rebuilds_per_step']['0.3']:.4f} -> {res['rebuilds_per_step']['chosen']:.4f}; cycles/s "
              f"{res['cycles_per_s_median']['0.3']:.1f} -> {res['cycles_per_s_median']['chosen']:.1f}; paired ratio "
              f"{res['paired_ratio_median']:.2f} ({res['paired_ratio_min']:.2f}-{res['paired_ratio_max']:.2f}, "
              f"{len(ratios)} pairs)", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps({"results": results, "nproc": os.cpu_count(),
                                               "loadavg": os.getloadavg()}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
