"""The Δt check: do the paper's observables move between Δt = 0.001 and a larger Δt?

Reads sweep folders whose points differ only in ``integration.dt`` and the seed, and reports, per observable and
Δt, the mean over seeds, the seed-to-seed spread σ and the deviation of each Δt from Δt = 0.001 in units of the
combined standard error, |Δ| / √(σ₁²/n₁ + σ₂²/n₂). An observable passes at a Δt when that is below 2.

    python benchmarks/dt_check.py runs/dt_check/stripe runs/dt_check/phistar --json benchmarks/dt_check.json
"""
from __future__ import annotations

import argparse
import json
import math
from collections import defaultdict
from pathlib import Path

import numpy as np
import yaml

from taichi_gran.analysis import Activity, read_run
from taichi_gran.analysis.demixing import DemixingOrder


def observables(path: Path) -> dict[str, float]:
    """The run's activity, order parameter and demixing measures (last frame)."""
    run = read_run(path)
    act = Activity().compute(run.frames)
    a, d2 = np.asarray(act.activity), np.asarray(act.delta2)
    n = a.size
    out = {"A(10-30)": float(np.mean(a[10:31])), "A(100-300)": float(np.mean(a[100:301])),
           "A late (last 20 %)": float(np.mean(a[int(0.8 * n):])), "OP = <D2(n,1)> 2nd half": float(np.mean(d2[n // 2:]))}
    driven = np.asarray(run.driven)[run.species].astype(bool)
    dm = DemixingOrder().compute(run.frames[-1], run.box, driven)
    out.update({"a1": dm.a1, "Q2": dm.Q2, "domain size": dm.domain_size, "S_cc peak": dm.peak,
                "slab anisotropy": dm.slab_anisotropy})
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    groups: dict[tuple, dict[float, list[dict]]] = defaultdict(lambda: defaultdict(list))
    for folder in args.folders:
        for p in sorted(Path(folder).glob("*.h5")):
            run = read_run(p, load_frames=False)
            if run.status != "complete":
                continue
            sc = yaml.safe_load(run.scene_yaml)
            key = (sc["name"].split("__")[0], sc["system"]["phi"], sc["drive"]["F0"], sc["drive"]["omega"])
            groups[key][sc["integration"]["dt"]].append(observables(p))
    report = []
    for key, by_dt in groups.items():
        ref = by_dt.get(0.001)
        for dt in sorted(by_dt):
            rows = by_dt[dt]
            for obs in rows[0]:
                vals = np.array([r[obs] for r in rows])
                entry = {"folder": key[0], "phi": key[1], "F0": key[2], "omega": key[3], "dt": dt,
                         "observable": obs, "values": vals.tolist(), "mean": float(vals.mean()),
                         "sd": float(vals.std(ddof=1)) if vals.size > 1 else float("nan")}
                if ref is not None and dt != 0.001:
                    rv = np.array([r[obs] for r in ref])
                    se = math.sqrt(rv.var(ddof=1) / rv.size + vals.var(ddof=1) / vals.size)
                    entry["deviation_sigma"] = abs(vals.mean() - rv.mean()) / se if se > 0 else float("inf")
                report.append(entry)
    for e in report:
        dev = f"  {e['deviation_sigma']:.2f} sigma" if "deviation_sigma" in e else ""
        print(f"{Path(e['folder']).name:8s} phi={e['phi']:<6g} F0={e['F0']:<9g} dt={e['dt']:<6g} "
              f"{e['observable']:24s} {e['mean']:.4g} +- {e['sd']:.2g}  {['%.4g' % v for v in e['values']]}{dev}")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
