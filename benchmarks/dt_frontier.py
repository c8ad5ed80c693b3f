"""The Δt frontier on the paper's observables (issue: time to a verdict).

Reads sweep folders whose runs differ only in ``integration.dt`` and the seed (made by ``runs/`` sweeps, see
``docs/dt-frontier.md`` for the commands), and for every system, observable and Δt reports the mean over seeds,
the seed-to-seed standard deviation σ, and the change from Δt = 0.001 in units of σ (σ of the reference Δt):
an observable's **frontier** is the largest Δt whose change stays within 2σ, with every smaller Δt also within.
It also gives the z-score of the change against its standard error √(σ₁²/n₁ + σ₂²/n₂) (stricter with many seeds),
the largest relative change of one seed's value (the same seed starts from the same packing, so this paired change
is free of the seed spread)
and the cost, cycles per wall-second of one run on one core (from the sweeps' steps/s; the runs shared the
2 cores with one other run). With ``--json``, the systems of an existing JSON that none of the folders holds are
kept (run files are not committed; the JSON is), so the table grows across sessions.

    python benchmarks/dt_frontier.py runs/dt_check/* --json benchmarks/dt_frontier.json \
        --figure docs/dt_frontier.png --markdown docs/dt_frontier_table.md
"""
from __future__ import annotations

import argparse
import json
import math
from collections import defaultdict
from pathlib import Path

import numpy as np
import yaml

from taichi_gran.analysis import Activity, StroboscopicMSD, read_run
from taichi_gran.errors import RunFileError
from taichi_gran.analysis.demixing import DemixingOrder, classify
from taichi_gran.reproduce.phi_star import TAU_THRESHOLDS, first_below

REF_DT = 0.001
MSD_LAGS = (1, 10, 100)  # cycles
TAU_NAMES = {f"τ (A = {thr:g})": thr for thr in TAU_THRESHOLDS}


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
    # Δ_s²(m) of Figs. 3 and 4 (x, all disks) over the second half of the run, at the lags it can hold
    lags = [m for m in MSD_LAGS if m < n - n // 2]
    if lags:
        msd = StroboscopicMSD().compute(run.frames, n_min=n // 2, lags=lags)
        out.update({f"Δ_s²(m = {m})": float(v) for m, v in zip(msd.lags, msd.msd)})
    # τ of Fig. 10 (the first cycle with A(τ) below each threshold of the φ* scan); NaN where the run never falls
    # that far. Only systems that end below the threshold at Δt = 0.001 are compared (collect): in an active run
    # A dips below it by chance.
    for name, thr in TAU_NAMES.items():
        tau, reached = first_below(a, thr)
        out[name] = tau if reached else float("nan")
    out["class"] = classify(dm, float(np.mean(a[-max(10, n // 10):])))
    return out


def _rates(folders) -> dict[str, float]:
    """run file name → steps/s, from the sweeps' sweep.json."""
    rates = {}
    for folder in folders:
        sj = Path(folder) / "sweep.json"
        if sj.exists():
            for p in json.loads(sj.read_text()).get("points", []):
                if p.get("steps_per_s"):
                    rates[Path(p["path"]).name] = p["steps_per_s"]
    return rates


def collect(folders) -> list[dict]:
    rates = _rates(folders)
    groups: dict[tuple, dict[float, list[dict]]] = defaultdict(lambda: defaultdict(list))
    seen = set()
    failed: dict[tuple, int] = defaultdict(int)
    for folder in folders:
        for p in sorted(Path(folder).glob("*.h5")):
            try:
                run = read_run(p, load_frames=False)
            except RunFileError:  # being written (an older writer holds HDF5's lock) or damaged
                continue
            sc = yaml.safe_load(run.scene_yaml)
            system = f"{sc['name'].split('__')[0]}: phi = {sc['system']['phi']:g}, F0 = {sc['drive']['F0']:g}"
            if run.status != "complete":  # a Δt at which a seed stops (e.g. on the speed guard) is past the frontier
                if run.status.startswith("failed"):
                    failed[(system, sc["integration"]["dt"])] += 1
                continue
            key = (sc["name"].split("__")[0], sc["system"]["phi"], sc["drive"]["F0"], sc["integration"]["dt"],
                   sc["system"]["seed"])
            if key in seen:  # the same seed in two folders must not shrink σ
                continue
            seen.add(key)
            obs = observables(p)
            obs["_seed"] = sc["system"]["seed"]
            obs["_cycles_per_s"] = rates.get(p.name, float("nan")) * sc["integration"]["dt"] * sc["drive"]["omega"] / (2 * math.pi)
            groups[system][sc["integration"]["dt"]].append(obs)
    return compare(groups, failed)


A_LATE = "A late (last 20 %)"


def compare(groups: dict, failed: dict | None = None) -> list[dict]:
    """The report from ``groups`` (system → Δt → one dict of observables per seed, with ``_seed`` and
    ``_cycles_per_s``) and ``failed`` ((system, Δt) → seeds that stopped): one entry per system, Δt and observable."""
    failed = failed or {}
    report = []
    for system, by_dt in groups.items():
        ref = by_dt.get(REF_DT)
        for dt in sorted(by_dt):
            rows = by_dt[dt]
            head = {"system": system, "dt": dt, "seeds": len(rows), "failed_runs": failed.get((system, dt), 0),
                    "cycles_per_s": float(np.nanmedian([r["_cycles_per_s"] for r in rows]))}
            for obs in (k for k in rows[0] if not k.startswith("_")):
                e = _compare_one(obs, rows, ref, dt)
                if e is not None:
                    report.append({**head, "observable": obs, "values": [r[obs] for r in rows], **e})
    return report


def _compare_one(obs: str, rows: list[dict], ref: list[dict] | None, dt: float) -> dict | None:
    """One observable at one Δt against the reference seeds ``ref``; None where there is nothing to compare
    (τ of a system that stays active at Δt = 0.001)."""
    if obs == "class":
        return {"same_as_reference": ref is not None and {r[obs] for r in rows} == {r[obs] for r in ref}}
    v = np.asarray([r[obs] for r in rows], float)
    e = {}
    if obs in TAU_NAMES:
        if ref is None or np.mean([r[A_LATE] for r in ref]) > TAU_NAMES[obs] or np.isnan(v).all():
            return None
        e["not_reached"] = int(np.isnan(v).sum())  # seeds still above the threshold at the run's end
        v = v[~np.isnan(v)]
    e.update(mean=float(v.mean()), sd=float(v.std(ddof=1)) if v.size > 1 else float("nan"))
    if ref is None:
        return e
    rv = np.asarray([r[obs] for r in ref], float)
    rv = rv[~np.isnan(rv)]
    sd_ref = rv.std(ddof=1) if rv.size > 1 else float("nan")
    change = abs(v.mean() - rv.mean())  # an integer τ can be the same in every seed: σ = 0
    e["change_in_sd"] = change / sd_ref if sd_ref > 0 else (0.0 if change == 0 else float("inf"))
    se = math.sqrt(rv.var(ddof=1) / rv.size + (v.var(ddof=1) / v.size if v.size > 1 else 0.0))
    e["z"] = change / se if se > 0 else (0.0 if change == 0 else float("inf"))
    # the same seed starts from the same packing: the largest change of one seed's value
    paired = [(r[obs], q[obs]) for r in rows for q in ref
              if q["_seed"] == r["_seed"] and not (np.isnan(r[obs]) or np.isnan(q[obs]))]
    if paired and dt != REF_DT:
        e["paired_max_rel_change"] = max(abs(a - b) / abs(b) if b else float("inf") for a, b in paired)
    return e


def frontiers(report: list[dict]) -> dict[str, dict[str, float]]:
    """system → observable → the largest Δt with every Δt up to it within 2σ (the class: unchanged)."""
    out: dict[str, dict[str, float]] = defaultdict(dict)
    by = defaultdict(list)
    for e in report:
        by[(e["system"], e["observable"])].append(e)
    for (system, obs), es in by.items():
        best = REF_DT
        for e in sorted(es, key=lambda e: e["dt"]):
            if e["dt"] == REF_DT:
                continue
            ok = e.get("same_as_reference") if obs == "class" else e.get("change_in_sd", math.inf) <= 2
            if not ok or e.get("failed_runs", 0) or e.get("not_reached", 0):
                break
            best = e["dt"]
        out[system][obs] = best
    return dict(out)


def markdown(report, front) -> str:
    lines = ["| system | observable | " + " | ".join(f"Δt = {dt:g}" for dt in _dts(report)) + " | frontier |",
             "|---|---|" + "---|" * (len(_dts(report)) + 1)]
    by = defaultdict(dict)
    for e in report:
        by[(e["system"], e["observable"])][e["dt"]] = e
    for (system, obs), es in by.items():
        cells = []
        for dt in _dts(report):
            e = es.get(dt)
            if e is None:
                cells.append("")
                continue
            stopped = (f"**{e['failed_runs']} of {e['failed_runs'] + e['seeds']} seeds stopped**; "
                       if e.get("failed_runs") else "")
            if e.get("not_reached"):
                stopped += f"**{e['not_reached']} of {e['seeds']} seeds never fell that far**; "
            if obs == "class":
                text = ("/".join(sorted(set(e["values"]))) + f" (n = {e['seeds']})"
                        + ("" if dt == REF_DT or e["same_as_reference"] else " ≠"))
            elif dt == REF_DT:
                text = f"{e['mean']:.3g} ± {e['sd']:.2g} (n = {e['seeds']})"
            else:
                paired = e.get("paired_max_rel_change")
                text = (f"{e['mean']:.3g} ± {e['sd']:.2g} ({e['change_in_sd']:.1f} σ, z = {e['z']:.1f}"
                        + (f", paired ≤ {100 * paired:.2g} %" if paired is not None else "") + ")")
            cells.append(stopped + text)
        lines.append(f"| {system} | {obs} | " + " | ".join(cells) + f" | {front[system][obs]:g} |")
    costs = {}
    for e in report:
        costs.setdefault((e["system"], e["dt"]), e["cycles_per_s"])
    lines += ["", "| system | " + " | ".join(f"Δt = {dt:g}" for dt in _dts(report)) + " |",
              "|---|" + "---|" * len(_dts(report))]
    for system in sorted({s for s, _ in costs}):
        lines.append(f"| {system}: cycles per wall-second (one run per core, 2 runs on 2 cores) | " +
                     " | ".join(f"{costs.get((system, dt), float('nan')):.1f}" for dt in _dts(report)) + " |")
    return "\n".join(lines) + "\n"


def _dts(report):
    return sorted({e["dt"] for e in report})


def figure(report, path: Path) -> None:
    """The speed–accuracy chart on the paper's observables: change (in σ) against cycles per wall-second."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    systems = sorted({e["system"] for e in report})
    ncols = min(3, len(systems))
    nrows = -(-len(systems) // ncols)
    fig = Figure(figsize=(5.2 * ncols, 4.0 * nrows), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    for ax in axes[len(systems):]:
        ax.set_axis_off()
    for ax, system in zip(axes, systems):
        obs_names = sorted({e["observable"] for e in report if e["system"] == system and e["observable"] != "class"})
        for k, obs in enumerate(obs_names):
            es = sorted((e for e in report if e["system"] == system and e["observable"] == obs and "change_in_sd" in e),
                        key=lambda e: e["dt"])
            ax.plot([e["cycles_per_s"] for e in es], [e["change_in_sd"] for e in es], "o-", color=f"C{k % 10}",
                    label=obs, ms=4)
            for e in es:
                ax.annotate(f"{e['dt']:g}", (e["cycles_per_s"], e["change_in_sd"]), fontsize=5)
        ax.axhline(2, color="k", ls="--", lw=0.8)
        ax.set(xscale="log", yscale="symlog", xlabel="cycles per wall-second (one core)",
               ylabel="|change from Δt = 0.001| / σ(seeds)", title=system)
        ax.legend(fontsize=6)
    fig.savefig(path, dpi=110)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+")
    ap.add_argument("--json", default=None)
    ap.add_argument("--figure", default=None)
    ap.add_argument("--markdown", default=None)
    args = ap.parse_args(argv)
    report = collect(args.folders)
    if args.json and Path(args.json).exists():  # run files stay out of git: keep the systems not read now
        now = {e["system"] for e in report}
        report += [e for e in json.loads(Path(args.json).read_text())["report"] if e["system"] not in now]
    front = frontiers(report)
    table = markdown(report, front)
    print(table)
    if args.json:
        Path(args.json).write_text(json.dumps({"report": report, "frontier": front}, indent=1) + "\n")
    if args.markdown:
        Path(args.markdown).write_text(table)
    if args.figure:
        figure(report, Path(args.figure))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
