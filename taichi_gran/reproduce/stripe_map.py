"""The stripe map (``taichi-gran reproduce stripe-map``, REPRODUCTION.md claim 5).

Every run of the map's series (``STRIPE_MAP_RUNS``: F0, ω, φ and the two readings of the paper's drag) is
classified from its last frame by :func:`taichi_gran.analysis.demixing.classify` — absorbing, mixed, isotropic
domains, bands ⊥ drive (the paper's stripes) or lanes ∥ drive — with the activity at the end of the run
A_end = ⟨A(n)⟩ over its last 10 % of cycles; the seeds of a state point are combined by
:func:`~taichi_gran.analysis.demixing.classify_seeds` (stripes only where every seed agrees and the wavelength is
at most 3/4 of the box). A run that is still going is classified at the cycles it has reached (its row says how
many, and its target) once it has ``MIN_CYCLES``; files an older writer holds under HDF5's lock are listed in the
summary as not readable now.

The excursion A = F0/(ω √(γ_s² + m_s² ω²)) is the driven (small) disk's free amplitude (half the peak-to-peak
X of :func:`taichi_gran.skin.drive_excursion`), the variable of Wysocki & Löwen's band window.
"""
from __future__ import annotations

import json
import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from ..skin import drive_excursion
from .collectors import scene_of
from .figures import Figure

CLASS_MARKERS = {"absorbing": "x", "mixed": "P", "isotropic domains": "o", "bands": "s", "lanes": "D",
                 "overlap limit": "v", "failed": "*"}
OVERLAP_LIMIT = "overlap limit"  # stopped by integration.max_overlap at a stable Δt: the contacts too soft for the drive
FAILED = "failed"  # stopped for another reason (an instability, a failed write): no physical class
END_FRACTION = 0.1  # A_end: the mean activity over the last 10 % of the cycles run (at least 10)
MIN_CYCLES = 10  # a run is classified once it has this many cycles (--quick runs 12)
TREND_FRAMES = 8  # log-spaced frames at which the domain size ℓ(n) is followed


def drag_reading(scene: dict) -> str:
    """'gamma_v' (the same γ_v on every disk, the paper's text) or 'm_gamma_v' (γ_v ∝ m, LAMMPS's reading)."""
    drags = [sp["drag"] for sp in scene["species"]]
    return "gamma_v" if len(set(drags)) == 1 else "m_gamma_v"


def run_row(path: Path) -> dict | str:
    """One row of the map: the run's parameters, cycles, class and measures; or, for a run that cannot be
    classified now, why ('not readable now: …' — e.g. written by a version whose writer holds HDF5's lock —,
    or 'too short: n cycles')."""
    from ..analysis import Activity, read_run
    from ..analysis.demixing import DemixingOrder, classify
    from ..errors import RunFileError

    try:
        run = read_run(path)
    except RunFileError as e:  # being written by an older writer that holds HDF5's lock, or damaged
        return f"not readable now: {str(e).splitlines()[0][:160]}"
    sc = scene_of(path)
    frames = run.frames
    n = frames.shape[0] - 1
    failed = run.status.startswith("failed")
    if n < (1 if failed else MIN_CYCLES):
        if not failed:
            return f"too short: {n} cycles"
        frames = np.concatenate([frames, frames[-1:]])  # stopped in its first cycle: classified by its status
        n = 1
    act = np.asarray(Activity().compute(frames).activity)
    a_end = float(np.mean(act[-max(10, int(END_FRACTION * act.size)):]))
    driven = np.asarray(run.driven)[run.species].astype(bool)
    dm = DemixingOrder().compute(frames[-1], run.box, driven)
    trend = np.unique(np.round(np.logspace(0, math.log10(n), TREND_FRAMES)).astype(int)) if n > 1 else np.array([1])
    ell = [DemixingOrder().compute(frames[k], run.box, driven).domain_size for k in trend]
    half = DemixingOrder().compute(frames[n // 2], run.box, driven)
    omega = sc["drive"]["omega"]
    row = {"series": Path(path).parent.name, "file": Path(path).name, **scene_parameters(sc),
           "excursion": drive_excursion(sc) / 2, "N": int(frames.shape[1]), "Lx": float(run.box[0]),
           "Ly": float(run.box[1]), "cycles": n, "status": run.status, "source": "run file",
           "class": (OVERLAP_LIMIT if "too soft" in run.status else FAILED) if failed else classify(dm, a_end),
           "A_end": a_end, "A_100": float(act[100]) if act.size > 100 else float("nan")}
    row["plateau_A"], row["plateau_end"] = plateau(act)
    row.update({k: v for k, v in dm.summary().items() if k not in ("mean_label", "slab_baseline", "q1")})
    row["ell_over_L"] = dm.domain_size / float(min(run.box))
    # d ln ℓ / d ln n over the second half of the run: > 0 while the domains still coarsen
    row["ell_growth"] = math.log(dm.domain_size / half.domain_size) / math.log(2) if n >= 2 else float("nan")
    row["ell_trend"] = ";".join(f"{k}:{v:.3g}" for k, v in zip(trend, ell))
    return row


def plateau(act: np.ndarray) -> tuple[float, float]:
    """Claim 4's quasi-plateau of A(n): its level, the median A over n = 100-300, and its end, the first cycle
    n > 300 at which the median of A over the centred window [n/1.12, 1.12 n] falls below half that level (NaN:
    not within the run; both NaN for runs shorter than 300 cycles). Found on a log grid of n, then refined cycle
    by cycle between the last grid point above and the first below."""
    if act.size <= 300:
        return float("nan"), float("nan")
    level = float(np.median(act[100:301]))

    def below(n: int) -> bool:
        return bool(np.median(act[int(n / 1.12):min(act.size, int(1.12 * n) + 1)]) < 0.5 * level)

    grid = np.unique(np.round(np.logspace(math.log10(301), math.log10(act.size - 1), 120)).astype(int))
    prev = 300
    for n in grid:
        if below(n):
            return level, float(next(m for m in range(prev + 1, n + 1) if below(m)))
        prev = int(n)
    return level, float("nan")


def scene_parameters(sc: dict) -> dict:
    """The map's coordinates of a run: everything its series vary, read from its scene."""
    omega = sc["drive"]["omega"]
    small, large = sc["species"][0], sc["species"][1]
    return {"drag": drag_reading(sc), "gamma_small": small["drag"], "gamma_large": large["drag"],
            "mu": sc["contact"]["mu"], "kn": sc["contact"]["kn"], "F0": sc["drive"]["F0"], "omega": omega,
            "f": omega / (2 * math.pi), "phi": sc["system"]["phi"], "seed": sc["system"]["seed"],
            "dt": sc["integration"]["dt"], "target": sc["output"]["cycles"]}


#: the columns that make a state point (its seeds share them)
POINT_COLUMNS = ("drag", "gamma_small", "gamma_large", "mu", "kn", "F0", "omega", "phi", "N", "aspect", "dt",
                 "target")


def point_key(row: dict) -> tuple:
    """The state point of a row: every coordinate but the seed (ω rounded to 1e-6: it is 2π × f in floating point,
    and the CSV keeps 10 digits)."""
    return tuple(round(float(row["omega"]), 6) if k == "omega" else
                 round(float(row["Ly"]) / float(row["Lx"]), 3) if k == "aspect" else row[k] for k in POINT_COLUMNS)


#: the small disk's drag of the two base readings: γ_v = 50 on every disk, or 50 m (LAMMPS's mass-scaled reading)
BASE_DRAGS = (50.0, 26.18)


def is_base_point(row: dict) -> bool:
    """A point of the map's base plane (panels a-c): μ = 1, N = 2500, a square box, 5000 cycles, a drag of
    :data:`BASE_DRAGS`; any k_n (the stiff points are labelled)."""
    return (float(row["mu"]) == 1.0 and int(row["N"]) == 2500 and math.isclose(float(row["Lx"]), float(row["Ly"]))
            and int(row["target"]) == 5000 and float(row["gamma_small"]) in BASE_DRAGS)


def carried_rows(previous: Path, present: set[tuple[str, str]], quick: bool) -> tuple[list[dict], list[str]]:
    """The rows of the map's earlier CSV (``previous``) whose run files are not readable here, so that the map
    accumulates across machines and sessions (run files stay out of git; the CSV is committed): a row is kept
    when its run is in the run table and no run file of it was read now. Rows of an earlier CSV lacking a
    coordinate column get it from the run table's scene of that file. Never in --quick mode (a quick table is
    not carried into a full one, nor the other way round). Returns the rows and what was dropped, and why."""
    from .runs import STRIPE_MAP_RUNS, run_paths
    from .tables import read_table

    summary = previous.parent / "summary.json"
    if quick or not previous.exists() or not summary.exists():
        return [], []
    if json.loads(summary.read_text()).get("quick", True):
        return [], []
    table = read_table(previous)
    scenes = {(Path(spec.folder).name, path.name): sc for spec in STRIPE_MAP_RUNS
              for _, sc, path in run_paths(spec, Path("."), False)[1]}
    rows, dropped = [], []
    for i in range(len(table["file"])):
        r = {k: (v[i].item() if hasattr(v[i], "item") else v[i]) for k, v in table.items()}
        key = (str(r["series"]), str(r["file"]))
        if key in present:
            continue
        if key not in scenes:
            dropped.append(f"{key[0]}/{key[1]}: not in the run table")
            continue
        for k, v in scene_parameters(scenes[key].data).items():
            r.setdefault(k, v)
        r["source"] = "earlier table"
        rows.append(r)
    return rows, dropped


class StripeMap(Figure):
    name, title = "stripe-map", "Claim 5: the stripe map (viscous system, mu = 1)"
    panels = (1, 5)

    def _runs(self):
        return [p for folder, paths in sorted(self.runs.items()) if folder.startswith("stripe_map") for p in paths]

    def collect(self):
        from ..analysis.demixing import classify_seeds

        rows, unread = [], []
        for p in self._runs():
            r = run_row(p)
            (rows.append(r) if isinstance(r, dict) else unread.append(f"{Path(p).name}: {r}"))
        fresh = {(r["series"], r["file"]) for r in rows}
        earlier, dropped = carried_rows(self.out_dir / "stripe_map.csv", fresh, self.quick) \
            if getattr(self, "out_dir", None) is not None else ([], [])
        columns = list(rows[0]) if rows else list(earlier[0]) if earlier else []
        rows += [{k: r.get(k, float("nan")) for k in columns} for r in earlier]
        rows.sort(key=lambda r: (r["series"], r["file"]))
        for r in rows:  # the plateau panel and the point table select by it
            r["base"] = int(is_base_point(r))
        columns += [] if "base" in columns else ["base"]
        cols = {k: np.asarray([r[k] for r in rows]) for k in columns}
        points = defaultdict(list)
        for r in rows:
            points[point_key(r)].append(r)
        pt = {k: [] for k in ("drag", "gamma_small", "mu", "kn", "F0", "omega", "f", "phi", "excursion", "N",
                               "aspect", "dt", "target", "base", "seeds", "min_cycles", "class", "seed_classes",
                               "a1_mean", "Q2_mean", "Q2_std", "peak_mean", "slab_anisotropy_mean",
                               "ell_over_L_mean")}
        for key, rs in sorted(points.items(), key=lambda kv: tuple(map(str, kv[0]))):
            stopped = [r["class"] for r in rs if r["class"] in (OVERLAP_LIMIT, FAILED)]
            if stopped:
                cls = OVERLAP_LIMIT if OVERLAP_LIMIT in stopped else FAILED
            else:
                cls = classify_seeds([r["class"] for r in rs], [r["wavelength_ratio"] for r in rs])
            for k in ("drag", "gamma_small", "mu", "kn", "F0", "omega", "f", "phi", "excursion", "N", "dt",
                      "target"):
                pt[k].append(rs[0][k])
            pt["aspect"].append(round(float(rs[0]["Ly"]) / float(rs[0]["Lx"]), 3))
            pt["base"].append(rs[0]["base"])
            pt["seeds"].append(len(rs))
            pt["min_cycles"].append(min(r["cycles"] for r in rs))
            pt["class"].append(cls)
            pt["seed_classes"].append("/".join(r["class"] for r in rs))
            # the measures of the seeds that ran (a seed stopped at cycle 116 has no pattern to average in)
            ran = [r for r in rs if r["class"] not in (OVERLAP_LIMIT, FAILED)] or rs
            for m in ("a1", "Q2", "peak", "slab_anisotropy", "ell_over_L"):
                pt[f"{m}_mean"].append(float(np.mean([r[m] for r in ran])))
            pt["Q2_std"].append(float(np.std([r["Q2"] for r in ran], ddof=1)) if len(ran) > 1 else float("nan"))
        counts = {c: int(sum(1 for c2 in pt["class"] if c2 == c)) for c in CLASS_MARKERS}
        info = {"runs": len(rows), "points": len(pt["class"]), "classes": counts, "not_readable_now": unread,
                "rows_from_earlier_table": len(earlier), "earlier_rows_dropped": dropped,
                "stripes_found": [dict(drag=d, F0=f, omega=w, phi=ph) for d, f, w, ph, c in
                                  zip(pt["drag"], pt["F0"], pt["omega"], pt["phi"], pt["class"]) if c == "bands"],
                "unfinished_runs": int(sum(1 for r in rows if r["cycles"] < r["target"]))}
        info["plateau"] = {f"F0={r['F0']:g},phi={r['phi']:g},seed={r['seed']}": {
            "level": r["plateau_A"], "end": r["plateau_end"], "cycles": r["cycles"], "A_end": r["A_end"]}
            for r in rows if r["drag"] == "gamma_v" and math.isclose(r["f"], 1.0) and r["base"]}
        self._snapshot_grid([r for r in rows if r["source"] == "run file"])
        return {"stripe_map": cols, "points": {k: np.asarray(v) for k, v in pt.items()}}, info

    def draw(self, t, fig):
        from matplotlib import colormaps

        _, ax = fig
        p = t["points"]
        cmap = colormaps["coolwarm"]
        base = p["base"].astype(bool)
        panels = [(ax[0, 0], base & (p["drag"] == "gamma_v") & np.isclose(p["f"], 1.0),
                   "(a) γ_v on every disk, ω = 2π"),
                  (ax[0, 1], base & (p["drag"] == "m_gamma_v"), "(b) drag m γ_v (LAMMPS reading), ω = 2π"),
                  (ax[0, 2], base & (p["drag"] == "gamma_v") & ~np.isclose(p["f"], 1.0),
                   "(c) other ω: A against f (φ = 0.70 … 0.80 left to right)")]
        sc = None
        for a, sel, title in panels:
            for cls, mk in CLASS_MARKERS.items():
                s = sel & (p["class"] == cls)
                if not np.any(s):
                    continue
                # (c): the φ of a frequency side by side, 0.70 … 0.80 from left to right (factor 2^(±0.1))
                x = p["phi"][s] if a is not ax[0, 2] else p["f"][s] * 2.0 ** (2 * (p["phi"][s] - 0.75))
                if cls in ("absorbing", OVERLAP_LIMIT, FAILED):  # no pattern to colour by its Q2
                    a.scatter(x, p["excursion"][s], c="k" if cls == "absorbing" else "0.6", marker=mk, s=40,
                              linewidths=1.0, label=cls)
                    continue
                sc = a.scatter(x, p["excursion"][s], c=p["Q2_mean"][s], cmap=cmap, vmin=-1, vmax=1, marker=mk, s=40,
                               edgecolors="k", linewidths=0.5, label=cls)
            a.set(xlabel="φ" if a is not ax[0, 2] else "f = ω/2π", ylabel="excursion A = F0/(ω√(γ²+m²ω²))  [d]",
                  title=title, yscale="log")
            if a is ax[0, 2]:
                a.set_xscale("log", base=2)
            for i in np.flatnonzero(sel & (p["kn"] != 1000)):  # hypothesis 3's stiff contacts
                a.annotate(f"k_n = {p['kn'][i]:g}", (p["phi"][i], p["excursion"][i]), fontsize=5,
                           xytext=(4, 2), textcoords="offset points")
            if a.get_legend_handles_labels()[0]:  # a panel can be empty (e.g. in --quick)
                a.legend(fontsize=6)
        if sc is not None:
            fig[0].colorbar(sc, ax=ax[0, 2], label="Q2 (+1 bands ⊥ drive, −1 lanes ∥ drive)")
        self._draw_plateau(t.get("stripe_map"), ax[0, 3])
        self._draw_departures(p, ax[0, 4])

    @staticmethod
    def _draw_departures(p: dict, a) -> None:
        """(e) the points off the base plane (friction, drag strength, box size and shape, length): Q2 (mean ±
        seed spread) beside the base point they depart from — same f, φ, drag reading and k_n, and the same F0 or
        the same excursion within 2 % (grey bar: its seeds' mean ± spread). Points without a pattern (absorbing,
        overlap limit, failed) are drawn at their class's marker in black or grey."""
        off = np.flatnonzero(~p["base"].astype(bool))
        if off.size == 0:
            return
        base = p["base"].astype(bool)
        labels = []
        for y, i in enumerate(off):
            parts = [f"F0 = {p['F0'][i]:g}, f = {p['f'][i]:g}, φ = {p['phi'][i]:g}"]
            parts += [f"μ = {p['mu'][i]:g}"] if p["mu"][i] != 1 else []
            parts += [f"γ_v = {p['gamma_small'][i]:g}"] if p["gamma_small"][i] not in BASE_DRAGS else []
            parts += [f"N = {p['N'][i]:g}"] if p["N"][i] != 2500 else []
            parts += [f"box {p['aspect'][i]:g}:1"] if p["aspect"][i] != 1 else []
            parts += [f"{p['target'][i]:g} cycles"] if p["target"][i] != 5000 else []
            labels.append(", ".join(parts) + f" (n = {p['seeds'][i]:g})")
            same = (base & np.isclose(p["f"], p["f"][i]) & (p["phi"] == p["phi"][i]) & (p["drag"] == p["drag"][i])
                    & (p["kn"] == p["kn"][i]))
            ref = np.flatnonzero(same & ((p["F0"] == p["F0"][i]) | np.isclose(p["excursion"], p["excursion"][i],
                                                                                rtol=0.02)))
            for j in ref:
                err = 0.0 if not np.isfinite(p["Q2_std"][j]) else p["Q2_std"][j]
                a.barh(y, 2 * err, left=p["Q2_mean"][j] - err, height=0.6, color="0.85", zorder=0)
                a.vlines(p["Q2_mean"][j], y - 0.3, y + 0.3, color="0.5")
            cls = str(p["class"][i])
            mk = CLASS_MARKERS.get(cls, "*")
            if cls in ("absorbing", OVERLAP_LIMIT, FAILED):
                a.plot(p["Q2_mean"][i], y, mk, color="k" if cls == "absorbing" else "0.5", ms=6)
            else:
                a.errorbar(p["Q2_mean"][i], y, xerr=np.nan_to_num(p["Q2_std"][i]), fmt=mk, color="C3", ms=6)
        a.set_yticks(range(off.size), labels, fontsize=5)
        a.axvline(0, color="k", lw=0.5)
        a.set(xlabel="Q2 (mean ± seed spread)", title="(e) off the base plane (grey: the base point)")

    @staticmethod
    def _draw_plateau(r: dict | None, a) -> None:
        """(d) claim 4: where the quasi-plateau of A(n) ends, against F0, one line per φ (ω = 2π, γ_v on every
        disk, a base point with Table 1's k_n); a run whose plateau outlasts it is drawn at its length with an
        open marker (a lower bound)."""
        from matplotlib import colormaps

        if r is None or "plateau_end" not in r:
            return
        sel = (r["drag"] == "gamma_v") & np.isclose(r["f"], 1.0) & np.isfinite(r["plateau_A"]) & (r["kn"] == 1000) \
            & r["base"].astype(bool)
        phis = np.unique(r["phi"][sel])
        for k, ph in enumerate(phis):
            col = colormaps["viridis"](k / max(len(phis) - 1, 1))
            s = sel & (r["phi"] == ph)
            order = np.argsort(r["F0"][s])
            f0, end, cyc = r["F0"][s][order], r["plateau_end"][s][order], r["cycles"][s][order]
            ended = np.isfinite(end)
            a.semilogy(f0[ended], end[ended], "o-", color=col, label=f"φ = {ph:g}")
            a.semilogy(f0[~ended], cyc[~ended], "^", color=col, mfc="none")
        a.set(xlabel="F0", ylabel="end of the A(n) plateau [cycles]",
              title="(d) plateau end (open: not ended in the run)")
        if phis.size:
            a.legend(fontsize=6)

    def _snapshot_grid(self, rows: list[dict]) -> None:
        """renders/stripe-map/snapshots.png: the last frame of a representative run of each class found (the run
        with the largest |Q2| of that class), and of the most band-like and the most lane-like patterned runs."""
        if not rows or getattr(self, "out_dir", None) is None:
            return
        from ..analysis import read_run
        from ..render import render_frame
        from .figures import _axes

        picks = {}
        for r in rows:
            c = r["class"]
            if c not in picks or abs(r["Q2"]) > abs(picks[c]["Q2"]):
                picks[c] = r
        patterned = [r for r in rows if r["class"] not in ("absorbing", OVERLAP_LIMIT, FAILED)] or rows
        picks.setdefault("most band-like (largest Q2)", max(patterned, key=lambda r: r["Q2"]))
        picks.setdefault("most lane-like (smallest Q2)", min(patterned, key=lambda r: r["Q2"]))
        fig, ax = _axes(1, len(picks), size=(3.2, 3.5))
        for a, (label, r) in zip(ax[0], picks.items()):
            path = next(p for p in self._runs() if Path(p).parent.name == r["series"] and Path(p).name == r["file"])
            run = read_run(path)
            img = render_frame(run.frames[-1], run.radius, run.species, run.box, size=360)
            a.imshow(img, origin="upper")
            a.set_axis_off()
            a.set_title(f"{label}\nF0 = {r['F0']:g}, f = {r['f']:g}, φ = {r['phi']:g}, {r['drag']}\n"
                        f"n = {r['cycles']}, a1 = {r['a1']:.2f}, Q2 = {r['Q2']:.2f}", fontsize=6)
        fig.suptitle("drive along y (vertical); black: driven, orange: passive", fontsize=7)
        fig.savefig(self.out_dir / "snapshots.png", dpi=130)
