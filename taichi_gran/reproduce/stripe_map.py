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
    row = {"series": Path(path).parent.name, "file": Path(path).name, "drag": drag_reading(sc), "F0": sc["drive"]["F0"], "omega": omega,
           "f": omega / (2 * math.pi), "phi": sc["system"]["phi"], "excursion": drive_excursion(sc) / 2,
           "seed": sc["system"]["seed"], "N": int(frames.shape[1]), "Lx": float(run.box[0]), "Ly": float(run.box[1]),
           "dt": sc["integration"]["dt"], "cycles": n, "target": sc["output"]["cycles"], "status": run.status,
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


def point_key(row: dict) -> tuple:
    return (row["drag"], row["F0"], round(row["omega"], 9), row["phi"], row["N"], round(row["Lx"] / row["Ly"], 3),
            row["dt"])


class StripeMap(Figure):
    name, title = "stripe-map", "Claim 5: the stripe map (viscous system, mu = 1)"
    panels = (1, 4)

    def _runs(self):
        return [p for folder, paths in sorted(self.runs.items()) if folder.startswith("stripe_map") for p in paths]

    def collect(self):
        from ..analysis.demixing import classify_seeds

        rows, unread = [], []
        for p in self._runs():
            r = run_row(p)
            (rows.append(r) if isinstance(r, dict) else unread.append(f"{Path(p).name}: {r}"))
        cols = {k: np.asarray([r[k] for r in rows]) for k in (rows[0] if rows else {})}
        points = defaultdict(list)
        for r in rows:
            points[point_key(r)].append(r)
        pt = {k: [] for k in ("drag", "F0", "omega", "f", "phi", "excursion", "N", "seeds", "min_cycles", "class",
                               "seed_classes", "a1_mean", "Q2_mean", "peak_mean", "ell_over_L_mean")}
        for key, rs in sorted(points.items()):
            stopped = [r["class"] for r in rs if r["class"] in (OVERLAP_LIMIT, FAILED)]
            if stopped:
                cls = OVERLAP_LIMIT if OVERLAP_LIMIT in stopped else FAILED
            else:
                cls = classify_seeds([r["class"] for r in rs], [r["wavelength_ratio"] for r in rs])
            for k in ("drag", "F0", "omega", "f", "phi", "excursion", "N"):
                pt[k].append(rs[0][k])
            pt["seeds"].append(len(rs))
            pt["min_cycles"].append(min(r["cycles"] for r in rs))
            pt["class"].append(cls)
            pt["seed_classes"].append("/".join(r["class"] for r in rs))
            for m in ("a1", "Q2", "peak", "ell_over_L"):
                pt[f"{m}_mean"].append(float(np.mean([r[m] for r in rs])))
        counts = {c: int(sum(1 for c2 in pt["class"] if c2 == c)) for c in CLASS_MARKERS}
        info = {"runs": len(rows), "points": len(pt["class"]), "classes": counts, "not_readable_now": unread,
                "stripes_found": [dict(drag=d, F0=f, omega=w, phi=ph) for d, f, w, ph, c in
                                  zip(pt["drag"], pt["F0"], pt["omega"], pt["phi"], pt["class"]) if c == "bands"],
                "unfinished_runs": int(sum(1 for r in rows if r["cycles"] < r["target"]))}
        info["plateau"] = {f"F0={r['F0']:g},phi={r['phi']:g},seed={r['seed']}": {
            "level": r["plateau_A"], "end": r["plateau_end"], "cycles": r["cycles"], "A_end": r["A_end"]}
            for r in rows if r["drag"] == "gamma_v" and math.isclose(r["f"], 1.0)}
        self._snapshot_grid(rows)
        return {"stripe_map": cols, "points": {k: np.asarray(v) for k, v in pt.items()}}, info

    def draw(self, t, fig):
        from matplotlib import colormaps

        _, ax = fig
        p = t["points"]
        cmap = colormaps["coolwarm"]
        panels = [(ax[0, 0], (p["drag"] == "gamma_v") & np.isclose(p["f"], 1.0), "(a) γ_v on every disk, ω = 2π"),
                  (ax[0, 1], p["drag"] == "m_gamma_v", "(b) drag m γ_v (LAMMPS reading), ω = 2π"),
                  (ax[0, 2], (p["drag"] == "gamma_v") & ~np.isclose(p["f"], 1.0), "(c) other ω: A against f")]
        sc = None
        for a, sel, title in panels:
            for cls, mk in CLASS_MARKERS.items():
                s = sel & (p["class"] == cls)
                if not np.any(s):
                    continue
                x = p["phi"][s] if a is not ax[0, 2] else p["f"][s]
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
            a.legend(fontsize=6)
        if sc is not None:
            fig[0].colorbar(sc, ax=ax[0, 2], label="Q2 (+1 bands ⊥ drive, −1 lanes ∥ drive)")
        self._draw_plateau(t.get("stripe_map"), ax[0, 3])

    @staticmethod
    def _draw_plateau(r: dict | None, a) -> None:
        """(d) claim 4: where the quasi-plateau of A(n) ends, against F0, one line per φ (ω = 2π, γ_v on every
        disk); a run whose plateau outlasts it is drawn at its length with an open marker (a lower bound)."""
        from matplotlib import colormaps

        if r is None or "plateau_end" not in r:
            return
        sel = (r["drag"] == "gamma_v") & np.isclose(r["f"], 1.0) & np.isfinite(r["plateau_A"])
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
