"""``taichi-gran reproduce FIG``: every figure of Möbius & Heussinger as one command.

For each figure this module knows which shipped scenes to run (one run, or a series through
the Dask sweep of :mod:`taichi_gran.sweep`), runs what is missing, continues what is
unfinished from its checkpoint, skips what is complete, then analyses the runs and writes

* ``<figures>/<fig>/<table>.csv``: the figure's data (per-cycle or log-spaced values, small
  enough to commit), from which the PNG is drawn;
* ``<figures>/<fig>/<fig>.png``: the figure (drawn from the CSV files only, so
  ``--replot`` redraws it without the runs);
* ``<figures>/<fig>/summary.json``: the numbers that decide the claim's verdict
  (REPRODUCTION.md quotes them).

``--quick`` is the same pipeline on small systems (N = 80, 12 cycles) in its own folders,
for tests and a first look; the verdicts need the full runs.
"""
from __future__ import annotations

import copy
import csv
import functools
import json
import logging
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .scene import Scene, SceneError
from .storage import checked_read, open_run
from .sweep import _jsonable as jsonable  # NaN/inf -> null, numpy -> Python: the sweep's summaries do the same

log = logging.getLogger(__name__)

QUICK_N = 80  # disks in --quick mode
QUICK_CYCLES = 12  # driving periods in --quick mode
CYCLE_FRAMES = 100  # frames per period of the finely sampled cycle (Figs. 2, 3)
_POSITIONS = "particles/all/position/value"


# ------------------------------------------------------------------------------------ what to run
@dataclass(frozen=True)
class Runs:
    """One run (``settings`` empty) or one sweep of a shipped scene, in ``<out>/<folder>``."""

    scene: str
    folder: str
    settings: dict = field(default_factory=dict)


FIG_RUNS: dict[str, list[Runs]] = {
    "fig2": [Runs("viscous_phi082_mu0", "fig2")],
    "fig3": [Runs("viscous_phi082_mu1", "fig3")],
    "fig4": [Runs("surface_fig4_phi0825", "fig4", {"drive.F0": [1.047198, 2.094395, 4.18879]})],
    "fig5": [Runs("scan_viscous_F0", "scan", {"drive.F0": [50, 100, 150, 200], "system.phi": [0.76, 0.775, 0.79]}),
             Runs("viscous_density_series", "fig5", {"system.phi": [0.74, 0.76, 0.79, 0.81]}),
             Runs("viscous_phi0775_mu1_stripes", "fig6")],
    "fig6": [Runs("viscous_phi0775_mu1_stripes", "fig6"),
             Runs("scan_stripes_F0", "stripe_scan", {"drive.F0": [200]})],
    "fig7": [Runs("viscous_phi0775_mu1_stripes", "fig6")],
    "fig8": [Runs("surface_density_series", "fig9", {"system.phi": [0.77, 0.795, 0.80, 0.805, 0.83]})],
    "fig9": [Runs("surface_density_series", "fig9_low", {"system.phi": [0.70, 0.74, 0.755]}),
             Runs("surface_density_series", "fig9", {"system.phi": [0.77, 0.795, 0.80, 0.805, 0.83]}),
             Runs("surface_density_series", "fig9_seed2", {"system.phi": [0.795, 0.80, 0.805], "system.seed": [2]}),
             Runs("surface_density_series", "fig9_phistar", {"system.phi": [0.74, 0.755, 0.77], "system.seed": [2]})],
    "claim7": [Runs("viscous_gaussian_stripes", "claim7"), Runs("surface_low_omega_stripes", "claim7")],
}
FIG_RUNS["fig10"] = FIG_RUNS["fig9"]
FIGURES = ("fig2", "fig3", "fig4", "fig5", "fig6", "fig7", "fig8", "fig9", "fig10", "claim7")


def shipped_scene(name: str) -> Scene:
    """A scene shipped with the package, by file stem (never a file of the same name in the working folder)."""
    from importlib import resources

    from .shipped_scenes import shipped_scenes

    scenes = shipped_scenes()
    if name not in scenes:
        raise SceneError(f"scene {name!r}: not shipped with this installation (reinstall the package)")
    with resources.as_file(scenes[name]) as p:
        return Scene.from_yaml(p)


def quick_scene(scene: Scene) -> Scene:
    """The same scene on N = QUICK_N disks for QUICK_CYCLES periods (tracers kept inside N)."""
    n = QUICK_N
    tracers = scene["output"]["tracers"]
    if tracers:
        tracers = [0, 1, n // 2, n // 2 + 1]  # the species are packed in id order: small first
    return scene.replace(system={"n": n}, output={"cycles": QUICK_CYCLES, "tracers": tracers})


# ------------------------------------------------------------------------------------ running
def _single_status(path: Path, scene: Scene) -> str:
    from .sweep import _existing_status

    state, _ = _existing_status(path, scene.data, scene["output"]["cycles"])
    return state


def ensure_single(scene: Scene, path: Path, progress: bool = False) -> Path:
    """Run ``scene`` into ``path`` unless it is complete there; continue it if it is unfinished."""
    from .simulation import Simulation

    state = _single_status(path, scene)
    if state == "complete":
        log.info("%s: complete, skipped", path)
        return path
    if state == "different":
        raise SceneError(f"{path}: holds a complete run of a different scene or length; move it away or use "
                         f"another --out folder")
    path.parent.mkdir(parents=True, exist_ok=True)
    if state == "resumable":
        sim = Simulation.from_checkpoint(path)
        log.info("%s: continuing from step %d (%d steps left)", path, sim.state.step, sim.steps_left())
        sim.run(steps=sim.steps_left(), out=path, append=True, progress=progress)
    else:
        log.info("%s: running %s", path, scene["name"])
        Simulation(scene).run(out=path, overwrite=path.exists(), progress=progress)
    return path


def run_paths(spec: Runs, out: Path, quick: bool) -> tuple[Scene, list[tuple[str, Scene, Path]]]:
    """The base scene and the (label, scene, path) of each run of ``spec``."""
    from .sweep import expand_grid

    base = shipped_scene(spec.scene)
    if quick:
        base = quick_scene(base)
    folder = out / spec.folder
    if not spec.settings:
        return base, [(base["name"], base, folder / f"{base['name']}.h5")]
    return base, [(label, sc, folder / f"{label}.h5") for label, sc in expand_grid(base, spec.settings)]


def ensure_runs(specs: list[Runs], out: Path, quick: bool, workers: int, client=None) -> dict[str, list[Path]]:
    """Make every run of ``specs`` complete; returns folder → run files (sweep order)."""
    from .sweep import run_sweep

    done: dict[str, list[Path]] = {}
    for spec in specs:
        base, runs = run_paths(spec, out, quick)
        if not spec.settings:
            ensure_single(base, runs[0][2])
        else:
            summaries = run_sweep(base, spec.settings, out_dir=out / spec.folder, n_workers=workers,
                                  client=client, analyze=False)
            bad = [s for s in summaries if s["status"] != "complete"]
            if bad:
                raise SceneError(f"sweep {spec.scene} in {out / spec.folder}: {len(bad)} point(s) did not complete; "
                                 f"first: {bad[0]['label']}: {bad[0]['status']}")
        done.setdefault(spec.folder, []).extend(p for _, _, p in runs)
    return done


# ------------------------------------------------------------------------------------ tables
def write_table(path: Path, columns: dict[str, Any]) -> Path:
    """Write equal-length columns as CSV (numbers with 10 significant digits, NaN as 'nan')."""
    names = list(columns)
    cols = [np.asarray(columns[k]).ravel() for k in names]
    n = len(cols[0]) if cols else 0
    if any(len(c) != n for c in cols):
        raise ValueError(f"{path.name}: columns of unequal length {[len(c) for c in cols]}")
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for i in range(n):
            w.writerow([_fmt(c[i]) for c in cols])
    return path


def _fmt(v) -> str:
    if isinstance(v, (str, np.str_)):
        return str(v)
    if isinstance(v, (bool, np.bool_)):
        return str(int(v))
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return f"{float(v):.10g}"


def read_table(path: Path) -> dict[str, np.ndarray]:
    """Read a CSV written by :func:`write_table` (numeric columns as float arrays)."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise ValueError(f"{path}: empty table")
    out = {}
    for j, name in enumerate(rows[0]):
        vals = [r[j] for r in rows[1:]]
        try:
            out[name] = np.array([float(v) for v in vals])
        except ValueError:
            out[name] = np.array(vals)
    return out


def log_indices(n: int, per_decade: int = 20) -> np.ndarray:
    """Indices 0..n−1: all up to 10, then ~``per_decade`` per decade (log-spaced values for the CSVs)."""
    if n <= 0:
        return np.zeros(0, int)
    dense = np.arange(min(n, 11))
    if n <= 11:
        return dense
    logs = np.unique(np.round(np.logspace(1, math.log10(n - 1), int(per_decade * math.log10(n - 1)))).astype(int))
    return np.unique(np.concatenate([dense, logs, [n - 1]]))


def local_slope(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """d log y / d log x by centred differences on the log-log points (NaN where undefined)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        lx, ly = np.log(x), np.log(y)
        s = np.full(x.size, np.nan)
        if x.size >= 3:
            s[1:-1] = (ly[2:] - ly[:-2]) / (lx[2:] - lx[:-2])
    return s


def fit_slope(x, y, lo: float, hi: float) -> float:
    """Least-squares log-log slope of y(x) over lo ≤ x ≤ hi (NaN with fewer than 3 points)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    sel = (x >= lo) & (x <= hi) & (y > 0) & np.isfinite(y)
    if sel.sum() < 3:
        return float("nan")
    return float(np.polyfit(np.log(x[sel]), np.log(y[sel]), 1)[0])


# ------------------------------------------------------------------------------------ analysis
def _scene_of(path: Path) -> dict:
    """The resolved scene a run file stores (read once per version of the file)."""
    return copy.deepcopy(_stored_scene(str(path), os.stat(path).st_mtime_ns))


@functools.lru_cache(maxsize=None)
def _stored_scene(path: str, mtime_ns: int) -> dict:
    import yaml

    from .analysis import read_run

    return yaml.safe_load(read_run(path, load_frames=False).scene_yaml)


def activity_table(path: Path) -> tuple[dict, dict]:
    """A(n) and Δ²(n, 1) at log-spaced n, plus the run's Δ²(0, 1) and late-time values."""
    from .analysis import Activity, read_run

    run = read_run(path)
    act = Activity().compute(run.frames)
    a, d = np.asarray(act.activity), np.asarray(act.delta2)
    idx = log_indices(a.size)
    late = slice(max(0, int(0.8 * a.size)), a.size)
    info = {"delta2_0": float(d[0]) if d.size else float("nan"), "cycles": int(a.size),
            "A_late_mean": float(np.mean(a[late])) if a.size else float("nan"),
            "A_at": {int(n): float(a[n]) for n in (10, 100, 500, 1000, 3000, 10000) if n < a.size}}
    return {"n": idx, "A": a[idx], "delta2": d[idx]}, info


def msd_table(path: Path, transient: int | None = None) -> tuple[dict, dict]:
    """Δ_s²(m) at log-spaced lags with local log-log slopes (stationary window after ``transient``)."""
    from .analysis import compute_analysis

    res = compute_analysis(path, transient=transient, n_sq_frames=1)
    lag, msd = np.asarray(res["msd"]["lag"]), np.asarray(res["msd"]["all"])
    keep = lag > 0
    lag, msd = lag[keep], msd[keep]
    idx = log_indices(lag.size)
    lag, msd = lag[idx], msd[idx]
    n_orig = np.asarray(res["msd"]["n_origins"])[keep][idx]
    return ({"m": lag, "msd": msd, "slope": local_slope(lag, msd), "n_origins": n_orig},
            {"op": res["attrs"]["op"], "tau": res["attrs"]["tau"], "tau_status": res["attrs"]["tau_status"],
             "transient_cycles": res["attrs"]["transient_cycles"], "window_cycles": res["attrs"]["window_cycles"]})


def stripe_series(path: Path, n_times: int = 12) -> tuple[dict, dict]:
    """Stripe order Ψ, anisotropy and S peaks of the driven species at log-spaced cycles."""
    from .analysis import read_run
    from .stripes import StripeOrder

    run = read_run(path, load_frames=False)  # checks the frames against the writer's record
    nf = run.frames_shape[0]
    frames = np.unique(np.round(np.logspace(0, math.log10(max(nf - 1, 1)), n_times)).astype(int))
    frames = np.unique(np.concatenate([[0], frames[frames < nf], [nf - 1]]))
    driven = np.asarray(run.driven)[run.species].astype(bool)
    ratio, anis, sy, sx, qpk = [], [], [], [], []
    with open_run(path) as h:
        for f in frames:
            so = StripeOrder().compute(checked_read(h, _POSITIONS, int(f), path), run.box, driven)
            ratio.append(so.ratio)
            anis.append(so.anisotropy)
            sy.append(so.s_y.max())
            sx.append(so.s_x.max())
            qpk.append(so.peak_qy)
    cyc = run.step[frames] * run.dt / run.period
    f0 = np.full(len(frames), float(_scene_of(path)["drive"]["F0"]))
    table = {"cycle": cyc, "ratio": ratio, "anisotropy": anis, "S_y_peak": sy, "S_x_peak": sx, "peak_qy": qpk,
             "F0": f0}
    return table, {"final_ratio": float(ratio[-1]), "final_anisotropy": float(anis[-1]),
                   "max_ratio": float(np.max(ratio)), "final_cycle": float(cyc[-1])}


def structure_factor_tables(path: Path, frames: list[int], k_max: int = 20) -> tuple[dict, dict]:
    """S(0, q_y) of the driven species at ``frames`` and the 2D S(q) maps (low q)."""
    from .analysis import StructureFactor, read_run
    from .stripes import StructureFactor2D

    run = read_run(path, load_frames=False)
    driven = np.asarray(run.driven)[run.species].astype(bool)
    sf = StructureFactor(k_max)
    line = {"k": np.arange(1, k_max + 1), "q_y": 2 * np.pi * np.arange(1, k_max + 1) / run.box[1]}
    maps = {}
    with open_run(path) as h:
        for f in frames:
            p = checked_read(h, _POSITIONS, int(f), path)
            cyc = int(round(run.step[f] * run.dt / run.period))
            line[f"S_cycle_{cyc}"] = sf.compute(p, run.box, driven).S
            m = StructureFactor2D(12).compute(p, run.box, driven).full_map
            kx, ky = np.meshgrid(np.arange(-12, 13), np.arange(-12, 13))
            m = m.copy()
            m[12, 12] = np.nan  # q = 0 is N_s, not structure
            maps[f"S2d_cycle_{cyc}"] = {"k_x": kx.ravel(), "k_y": ky.ravel(), "S": m.ravel()}
    return line, maps


def _ensure_cycle_sample(run_path: Path, quick: bool) -> Path:
    """The finely sampled last cycle of a run (a file beside it; made once)."""
    from .analysis import read_run
    from .loops import sample_cycles

    out = run_path.with_name(run_path.stem + "__cycle.h5")
    fpc = 20 if quick else CYCLE_FRAMES
    if out.exists():
        try:
            r = read_run(out, load_frames=False)
            if r.status == "complete" and r.frames_shape[0] == fpc + 1 and int(r.step[0]) == _last_step(run_path):
                return out
        except Exception:  # an unreadable leftover: make it again
            pass
    return sample_cycles(run_path, out, cycles=1, frames_per_cycle=fpc, overwrite=True)


def _last_step(path: Path) -> int:
    from .analysis import read_run

    return int(read_run(path, load_frames=False).step[-1])


def loop_summary(run_path: Path, quick: bool) -> tuple[dict, dict]:
    """Loop areas, closure and persistent contacts of the run's last cycle, per species."""
    from .analysis import read_run
    from .loops import CycleLoops

    cyc = read_run(_ensure_cycle_sample(run_path, quick))
    fpc = cyc.frames_shape[0] - 1
    loops = CycleLoops().compute(cyc.frames, fpc, cyc.radius, cyc.box)
    area = np.abs(loops.area)
    bins = np.logspace(-8, 0, 33)
    table = {"abs_area_lo": bins[:-1], "abs_area_hi": bins[1:]}
    info = {"contacts_start": loops.contacts_start, "contacts_persistent": loops.contacts_persistent,
            "particles_in_persistent_contact": loops.particles_in_persistent_contact,
            "n_particles": int(cyc.frames_shape[1])}
    for s, name in enumerate(cyc.species_names):
        sel = cyc.species == s
        table[f"count_{name}"] = np.histogram(np.clip(area[sel], bins[0], bins[-1]), bins)[0]
        info[f"median_abs_area_{name}"] = float(np.median(area[sel]))
        info[f"median_extent_{name}"] = float(np.median(loops.extent[sel]))
        info[f"median_closure_{name}"] = float(np.median(loops.closure[sel]))
    return table, info


def tracer_table(path: Path, cycles: float, count: int = 3, every: int = 10) -> dict:
    """Tracer coordinates over the last ``cycles`` periods, every ``every``-th sample."""
    from .analysis import read_run

    run = read_run(path, load_frames=False)
    tr = run.tracers
    if tr is None or tr["position"].shape[0] == 0:
        raise SceneError(f"{path}: no tracer data (the scene's output.tracers is empty)")
    t = np.asarray(tr["time"], float) / run.period
    sel = np.nonzero(t >= t[-1] - cycles)[0][::every]
    out = {"t": t[sel]}
    for c in range(min(count, tr["id"].size)):
        i = int(tr["id"][c])
        out[f"x_{i}"] = tr["position"][sel, c, 0]
        out[f"y_{i}"] = tr["position"][sel, c, 1]
        if "velocity" in tr:
            out[f"vx_{i}"] = tr["velocity"][sel, c, 0]
            out[f"vy_{i}"] = tr["velocity"][sel, c, 1]
    return out


# ------------------------------------------------------------------------------------ figures
class Figure:
    """One figure: ``collect`` analyses the runs into CSV tables and a summary; ``draw`` plots the CSVs."""

    name = ""
    title = ""

    def __init__(self, runs: dict[str, list[Path]], quick: bool):
        self.runs, self.quick = runs, quick

    def _series(self) -> list[Path]:
        """The surface system's φ series (Figs. 9, 10): every folder of it, both seeds."""
        return [p for folder in ("fig9_low", "fig9", "fig9_seed2", "fig9_phistar") for p in self.runs.get(folder, [])]

    def collect(self) -> tuple[dict[str, dict], dict]:  # pragma: no cover - abstract
        raise NotImplementedError

    def draw(self, tables: dict[str, dict], fig) -> None:  # pragma: no cover - abstract
        raise NotImplementedError


def _axes(nrows: int, ncols: int, size=(4.6, 3.6)):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure as MplFigure

    fig = MplFigure(figsize=(size[0] * ncols, size[1] * nrows), layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, squeeze=False)


class Fig2(Figure):
    name, title = "fig2", "Fig. 2: mu = 0, phi = 0.82: loop-reversible absorbing state"
    panels = (1, 4)

    def collect(self):
        path = self.runs["fig2"][0]
        act, a_info = activity_table(path)
        loops, l_info = loop_summary(path, self.quick)
        return ({"activity": act, "tracers": tracer_table(path, 3), "loop_areas": loops},
                {"run": path.name, "activity": a_info, "last_cycle": l_info})

    def draw(self, t, fig):
        _, ax = fig
        tr = t["tracers"]
        ids = [k[2:] for k in tr if k.startswith("x_")]
        for i in ids:
            ax[0, 0].plot(tr["t"], tr[f"x_{i}"] - tr[f"x_{i}"][0], lw=1, label=f"particle {i}")
            ax[0, 1].plot(tr[f"x_{i}"] - tr[f"x_{i}"][0], tr[f"y_{i}"] - tr[f"y_{i}"][0], lw=1)
        ax[0, 0].set(xlabel="t / T", ylabel="x(t) - x(t_0)  [d]", title="(a) last 3 cycles")
        ax[0, 0].legend(fontsize=7)
        ax[0, 1].set(xlabel="x  [d]", ylabel="y  [d]", title="(b) loops")
        ax[0, 1].set_aspect("equal", adjustable="datalim")
        a = t["activity"]
        ax[0, 2].loglog(a["n"][1:], a["A"][1:], "k-")
        ax[0, 2].set(xlabel="cycle n", ylabel="A(n)", title="(c) activity")
        la = t["loop_areas"]
        mid = np.sqrt(la["abs_area_lo"] * la["abs_area_hi"])
        for k in la:
            if k.startswith("count_"):
                ax[0, 3].semilogx(mid, la[k], drawstyle="steps-mid", label=k[6:])
        ax[0, 3].set(xlabel="|loop area|  [d^2]", ylabel="particles", title="(d) loop areas, last cycle")
        ax[0, 3].legend(fontsize=7)


class Fig3(Figure):
    name, title = "fig3", "Fig. 3: mu = 1, phi = 0.82: open loops, diffusion"
    panels = (1, 3)

    def collect(self):
        path = self.runs["fig3"][0]
        msd, m_info = msd_table(path, transient=None if self.quick else 100)
        act, a_info = activity_table(path)
        _, l_info = loop_summary(path, self.quick)
        m, y = msd["m"], msd["msd"]
        last = m.max()
        slopes = {f"{lo:g}-{hi:g}": fit_slope(m, y, lo, hi) for lo, hi in
                  ((1, 10), (10, 100), (100, 1000), (last / 10, last / 2))}
        return ({"msd": msd, "activity": act, "tracer": tracer_table(path, 300 if not self.quick else 10, 1, every=50)},
                {"run": path.name, "msd": m_info, "slopes": slopes, "activity": a_info, "last_cycle": l_info})

    def draw(self, t, fig):
        _, ax = fig
        tr = t["tracer"]
        i = [k[2:] for k in tr if k.startswith("x_")][0]
        ax[0, 0].plot(tr[f"x_{i}"], tr[f"y_{i}"], lw=0.3)
        ax[0, 0].set(xlabel="x  [d]", ylabel="y  [d]", title=f"(a) particle {i}, last cycles")
        ax[0, 0].set_aspect("equal", adjustable="datalim")
        m = t["msd"]
        ax[0, 1].loglog(m["m"], m["msd"], "k-")
        ref = m["msd"][-1] * m["m"] / m["m"][-1]
        ax[0, 1].loglog(m["m"], ref, "k:", lw=0.8, label="slope 1")
        ax[0, 1].set(xlabel="lag m [cycles]", ylabel="Δ_s²(m)  [d²]", title="(b) stationary MSD")
        ax[0, 1].legend(fontsize=7)
        ax[0, 2].semilogx(m["m"], m["slope"], "k.-")
        ax[0, 2].axhline(1, color="gray", lw=0.8)
        ax[0, 2].set(xlabel="lag m", ylabel="d log Δ_s² / d log m", title="(c) local slope", ylim=(0, 2))


class Fig4(Figure):
    name, title = "fig4", "Fig. 4: surface system, phi = 0.825: F0 series"
    panels = (1, 3)

    def collect(self):
        paths = self.runs["fig4"]
        tables, info = {}, {"runs": {}}
        msd_cols = {}
        for p in paths:
            f0 = _scene_of(p)["drive"]["F0"]
            msd, m_info = msd_table(p, transient=None if self.quick else 100)
            msd_cols[f0] = msd
            m = msd["m"]
            info["runs"][f"F0={f0:g}"] = dict(m_info, slopes={f"{lo:g}-{hi:g}": fit_slope(m, msd["msd"], lo, hi)
                                                            for lo, hi in ((1, 10), (10, 100), (100, 300),
                                                                           (300, 1200))})
            tables[f"msd_F0_{f0:g}"] = msd
        f0s = sorted(msd_cols)
        lo, hi = msd_cols[f0s[0]], msd_cols[f0s[-1]]
        n = min(lo["m"].size, hi["m"].size)
        diff = np.sign(hi["msd"][:n] - lo["msd"][:n])
        flips = np.nonzero(diff[1:] != diff[:-1])[0]
        info["crossing_lowest_vs_highest_F0"] = float(lo["m"][flips[0] + 1]) if flips.size else None
        info["sign_at_short_lag"] = float(diff[0])
        for p, tag in ((paths[0], "low"), (paths[-1], "high")):
            tr = tracer_table(p, 20 if not self.quick else 5, count=5, every=1)
            big = [k[3:] for k in tr if k.startswith("vx_") and int(k[3:]) >= _n_small(p)]
            i = big[0]
            speed = np.hypot(tr[f"vx_{i}"], tr[f"vy_{i}"])
            tables[f"velocity_{tag}_F0"] = {"t": tr["t"][::5], f"vx_{i}": tr[f"vx_{i}"][::5],
                                            f"vy_{i}": tr[f"vy_{i}"][::5]}
            scale = float(np.max(speed)) if speed.size else float("nan")
            # intermittency: how often the undriven disk is (nearly) at rest between kicks, and the flatness
            # <v^4>/<v^2>^2 of its speed (bursts separated by quiet spells make it large)
            info[f"undriven_tracer_{tag}_F0"] = {
                "id": int(i), "max_speed": scale, "rms_speed": float(np.sqrt(np.mean(speed**2))),
                "fraction_below_1pct_of_max": float(np.mean(speed < 0.01 * scale)),
                "fraction_below_10pct_of_max": float(np.mean(speed < 0.1 * scale)),
                "flatness": float(np.mean(speed**4) / np.mean(speed**2) ** 2)}
        return tables, info

    def draw(self, t, fig):
        _, ax = fig
        for k in sorted((k for k in t if k.startswith("msd_F0_")), key=lambda s: float(s.split("_")[-1])):
            m = t[k]
            ax[0, 0].loglog(m["m"], m["msd"], label=f"F0 = {k.split('_')[-1]}")
        ax[0, 0].set(xlabel="lag m [cycles]", ylabel="Δ_s²(m)  [d²]", title="(a) stationary MSD")
        ax[0, 0].legend(fontsize=7)
        for j, tag in ((1, "low"), (2, "high")):
            v = t[f"velocity_{tag}_F0"]
            kx = [k for k in v if k.startswith("vx_")][0]
            ax[0, j].plot(v["t"] - v["t"][0], v[kx], lw=0.6, label="v_x")
            ax[0, j].plot(v["t"] - v["t"][0], v["vy_" + kx[3:]], lw=0.6, label="v_y")
            ax[0, j].set(xlabel="t / T", ylabel="v  [d/T]", title=f"({'b' if j == 1 else 'c'}) undriven particle "
                                                                  f"{kx[3:]}, {tag} F0")
            ax[0, j].legend(fontsize=7)


def _n_small(path: Path) -> int:
    from .analysis import read_run

    r = read_run(path, load_frames=False)
    return int(np.sum(np.asarray(r.driven)[r.species] == 1))


class Fig5(Figure):
    name, title = "fig5", "Fig. 5: viscous, mu = 1: activity A(n) for a phi series"
    panels = (1, 2)

    def collect(self):
        series = self.runs["fig5"] + self.runs["fig6"]
        series = sorted(series, key=lambda p: _scene_of(p)["system"]["phi"])
        tables, info = {}, {"series": {}, "scan": {}}
        for p in series:
            phi = _scene_of(p)["system"]["phi"]
            act, a_info = activity_table(p)
            tables[f"activity_phi_{phi:g}"] = act
            info["series"][f"phi={phi:g}"] = a_info
        scan = {"F0": [], "phi": [], "A_100": [], "A_last50": [], "delta2_0": []}
        for p in self.runs["scan"]:
            d = _scene_of(p)
            _, a_info = activity_table(p)
            scan["F0"].append(d["drive"]["F0"])
            scan["phi"].append(d["system"]["phi"])
            scan["A_100"].append(a_info["A_at"].get(100, float("nan")))
            scan["A_last50"].append(a_info["A_late_mean"])
            scan["delta2_0"].append(a_info["delta2_0"])
        tables["scan"] = scan
        info["scan"] = {f"F0={f:g},phi={ph:g}": a for f, ph, a in zip(scan["F0"], scan["phi"], scan["A_last50"])}
        return tables, info

    def draw(self, t, fig):
        _, ax = fig
        for k in sorted((k for k in t if k.startswith("activity_phi_")), key=lambda s: float(s.split("_")[-1])):
            a = t[k]
            ax[0, 0].loglog(a["n"][1:], a["A"][1:], label=f"φ = {k.split('_')[-1]}")
        ax[0, 0].set(xlabel="cycle n", ylabel="A(n)", title="(a) activity")
        ax[0, 0].legend(fontsize=7)
        s = t["scan"]
        for phi in np.unique(s["phi"]):
            sel = s["phi"] == phi
            ax[0, 1].semilogy(s["F0"][sel], np.maximum(s["A_last50"][sel], 1e-8), "o-", label=f"φ = {phi:g}")
        ax[0, 1].set(xlabel="F0", ylabel="A, late-time mean", title="(b) F0 scan (Δt = 0.004, 500 cycles)")
        ax[0, 1].legend(fontsize=7)


def _snapshot_frames(path: Path, quick: bool) -> list[int]:
    from .analysis import read_run

    nf = read_run(path, load_frames=False).frames_shape[0]
    if quick:
        return [0, nf // 2, nf - 1]
    return sorted({min(100, nf - 1), min(1000, nf - 1), nf - 1})


class Fig6(Figure):
    name, title = "fig6", "Fig. 6: viscous, mu = 1, phi = 0.775: stripe order (snapshots in snapshots/)"
    panels = (1, 1)
    folder = "fig6"

    def collect(self):
        from .render import render_run

        path = self.runs[self.folder][0]
        frames = _snapshot_frames(path, self.quick)
        self.images = render_run(path, frames=",".join(map(str, frames)), out_dir=self.out_dir / "snapshots",
                                 size=240 if self.quick else 900)
        order, o_info = stripe_series(path)
        tables = {"stripe_order": order}
        info = {"run": path.name, "snapshots": [Path(i).name for i in self.images], "stripe_order": o_info}
        for p in self.runs.get("stripe_scan", []):  # larger drives (Fig. 6 only)
            f0 = _scene_of(p)["drive"]["F0"]
            tables[f"stripe_order_F0_{f0:g}"], info[f"stripe_scan_F0={f0:g}"] = stripe_series(p)
            nf = _snapshot_frames(p, self.quick)[-1]
            render_run(p, frames=str(nf), out_dir=self.out_dir / f"snapshots_F0_{f0:g}", size=240 if self.quick else 900)
        return tables, info

    def draw(self, t, fig):
        _, ax = fig
        o = t["stripe_order"]
        f0 = f", F0 = {o['F0'][0]:g}"
        ax[0, 0].semilogx(o["cycle"][1:], o["ratio"][1:], "ko-", label=f"Ψ{f0}")
        ax[0, 0].semilogx(o["cycle"][1:], 1 + o["anisotropy"][1:], "s--", color="tab:blue",
                          label=f"1 + a{f0}")
        for k in sorted(k for k in t if k.startswith("stripe_order_F0_")):
            ax[0, 0].semilogx(t[k]["cycle"][1:], t[k]["ratio"][1:], "o-", ms=3,
                              label=f"Ψ, F0 = {k.split('_')[-1]} (Δt = 0.004)")
        ax[0, 0].axhline(1, color="gray", lw=0.8)
        ax[0, 0].axhline(10, color="gray", lw=0.8, ls=":")
        ax[0, 0].set(xlabel="cycle n", ylabel="Ψ = max S(0,q_y) / max S(q_x,0);  1 + a",
                     title="stripe order of the driven species (stripes: Ψ > 10)")
        ax[0, 0].legend(fontsize=7)


class Fig7(Figure):
    name, title = "fig7", "Fig. 7: S(q_x = 0, q_y) and 2D S(q) of the driven species (phi = 0.775)"

    def collect(self):
        path = self.runs["fig6"][0]
        frames = _snapshot_frames(path, self.quick)
        line, maps = structure_factor_tables(path, frames)
        order, o_info = stripe_series(path)
        tables = {"structure_factor": line, "stripe_order": order}
        tables.update(maps)
        return tables, {"run": path.name, "stripe_order": o_info}

    panels = (1, 4)

    def draw(self, t, fig):
        _, ax = fig
        sf = t["structure_factor"]
        cols = [k for k in sf if k.startswith("S_cycle_")]
        for k in cols:
            ax[0, 0].plot(sf["q_y"], sf[k], "o-", ms=3, label=f"cycle {k.split('_')[-1]}")
        ax[0, 0].set(xlabel="q_y", ylabel="S(0, q_y)", title="(a) driven species")
        ax[0, 0].legend(fontsize=7)
        maps = sorted((k for k in t if k.startswith("S2d_cycle_")), key=lambda s: int(s.split("_")[-1]))
        for j, k in enumerate(maps[-3:]):
            m = t[k]
            K = int(m["k_x"].max())
            img = m["S"].reshape(2 * K + 1, 2 * K + 1)
            im = ax[0, 1 + j].imshow(np.log10(np.maximum(img, 1e-3)), origin="lower", extent=(-K - .5, K + .5,
                                                                                              -K - .5, K + .5),
                                     cmap="magma")
            ax[0, 1 + j].set(xlabel="k_x", ylabel="k_y", title=f"log10 S(q), cycle {k.split('_')[-1]}")
            fig[0].colorbar(im, ax=ax[0, 1 + j], shrink=0.8)


class Fig8(Fig6):
    name, title = "fig8", "Fig. 8: surface system, phi = 0.795: stripe order (snapshots in snapshots/)"
    folder = "fig9"

    def collect(self):
        self.runs = {"fig9": [p for p in self.runs["fig9"] if abs(_scene_of(p)["system"]["phi"] - 0.795) < 1e-9]}
        return super().collect()


class Fig9(Figure):
    name, title = "fig9", "Fig. 9: surface system: activity A(n) for a phi series"
    panels = (1, 1)

    def collect(self):
        tables, info = {}, {}
        for p in sorted(self._series(), key=lambda p: (_scene_of(p)["system"]["phi"],
                                                                                 _scene_of(p)["system"]["seed"])):
            d = _scene_of(p)
            act, a_info = activity_table(p)
            key = f"activity_phi_{d['system']['phi']:g}_seed_{d['system']['seed']}"
            tables[key] = act
            info[key] = a_info
        return tables, info

    def draw(self, t, fig):
        from matplotlib import colormaps

        _, ax = fig
        phis = sorted({float(k.split("_")[2]) for k in t})
        cmap = colormaps["viridis"]
        for k in sorted(t, key=lambda k: (float(k.split("_")[2]), k.split("_")[4])):
            a = t[k]
            _, _, phi, _, seed = k.split("_")
            colour = cmap(phis.index(float(phi)) / max(len(phis) - 1, 1))
            ax[0, 0].loglog(a["n"][1:], a["A"][1:], ls="-" if seed == "1" else "--", color=colour,
                            label=f"φ = {phi}, seed {seed}")
        ax[0, 0].set(xlabel="cycle n", ylabel="A(n)", title="surface system")
        ax[0, 0].legend(fontsize=6, ncol=2)


class Fig10(Figure):
    name, title = "fig10", "Fig. 10: surface system: OP = Δ_s²(1) and τ against phi"
    panels = (1, 1)

    def collect(self):
        cols = {"phi": [], "seed": [], "op": [], "tau": [], "tau_crossed": [], "tau_A": [], "tau_A_reached": [],
                "A_final": []}
        for p in self._series():
            d = _scene_of(p)
            _, m_info = msd_table(p, transient=None)
            act, a_info = activity_table(p)
            cols["phi"].append(d["system"]["phi"])
            cols["seed"].append(d["system"]["seed"])
            cols["op"].append(m_info["op"])
            cols["tau"].append(m_info["tau"])
            cols["tau_crossed"].append(int(m_info["tau_status"] == "crossed"))
            # the paper's Δ²(τ, 1) = 10⁻¹ read as A(τ) = 0.1 (Δ² itself is ~10⁻³ d² here): the first cycle at
            # which the activity falls to a tenth, or the run's length as a lower bound
            below = np.nonzero(act["A"][1:] <= 0.1)[0]
            cols["tau_A"].append(float(act["n"][1 + below[0]]) if below.size else float(a_info["cycles"]))
            cols["tau_A_reached"].append(int(below.size > 0))
            cols["A_final"].append(a_info["A_late_mean"])
        order = np.lexsort((cols["seed"], cols["phi"]))
        cols = {k: np.asarray(v)[order] for k, v in cols.items()}
        info = {f"phi={ph:g},seed={s}": {"op": float(o), "tau": float(tau), "tau_crossed": bool(c), "tau_A": float(ta),
                                         "tau_A_reached": bool(r), "A_late_mean": float(af)}
                for ph, s, o, tau, c, ta, r, af in zip(cols["phi"], cols["seed"], cols["op"], cols["tau"],
                                                      cols["tau_crossed"], cols["tau_A"], cols["tau_A_reached"],
                                                      cols["A_final"])}
        return {"order_parameter": cols}, info

    def draw(self, t, fig):
        _, ax = fig
        c = t["order_parameter"]
        ax2 = ax[0, 0].twinx()
        ok = c["tau_A_reached"] > 0
        ax[0, 0].semilogy(c["phi"][ok], c["tau_A"][ok], "bs", label="τ: A(τ) = 0.1")
        ax[0, 0].semilogy(c["phi"][~ok], c["tau_A"][~ok], "b^", mfc="none", label="τ > run length")
        ax2.semilogy(c["phi"], np.maximum(c["op"], 1e-12), "ro", label="OP = Δ_s²(1)")
        # separate ranges on the two axes, so τ's markers and OP's do not sit on top of each other
        ax[0, 0].set(xlabel="φ", ylabel="τ [cycles]", title="surface system (both seeds)",
                     ylim=(0.5 * max(np.nanmin(c["tau_A"]), 1), 3 * np.nanmax(c["tau_A"])))
        ax2.set_ylim(1e-3 * max(np.nanmin(c["op"]), 1e-12), 10 * np.nanmax(c["op"]))
        ax2.set_ylabel("OP  [d²]")
        ax[0, 0].legend(loc="upper left", fontsize=7)
        ax2.legend(loc="upper right", fontsize=7)


class Claim7(Figure):
    name, title = "claim7", "Claim 7: stripes with Gaussian radii; surface system at lower omega"
    panels = (1, 1)

    def collect(self):
        from .render import render_run

        tables, info = {}, {}
        for p in self.runs["claim7"]:
            frames = _snapshot_frames(p, self.quick)
            render_run(p, frames=",".join(map(str, frames)), out_dir=self.out_dir / p.stem,
                       size=240 if self.quick else 900)
            order, o_info = stripe_series(p)
            tables[f"stripe_order_{p.stem}"] = order
            info[p.stem] = o_info
        return tables, info

    def draw(self, t, fig):
        _, ax = fig
        for k, o in t.items():
            ax[0, 0].semilogx(o["cycle"][1:], o["ratio"][1:], "o-", label=k[len("stripe_order_"):])
        ax[0, 0].axhline(1, color="gray", lw=0.8)
        ax[0, 0].set(xlabel="cycle n", ylabel="Ψ = max S(0,q_y) / max S(q_x,0)", title="stripe order")
        ax[0, 0].legend(fontsize=7)


FIGURE_CLASSES: dict[str, type[Figure]] = {c.name: c for c in (Fig2, Fig3, Fig4, Fig5, Fig6, Fig7, Fig8, Fig9,
                                                                Fig10, Claim7)}


# ------------------------------------------------------------------------------------ driver
def make_figure(name: str, runs: dict[str, list[Path]], figures_dir: Path, quick: bool = False,
                replot: bool = False) -> Path:
    """Analyse ``runs`` into ``figures_dir/name/*.csv`` + ``summary.json`` and draw ``name.png`` from the CSVs."""
    cls = FIGURE_CLASSES[name]
    fig = cls(runs, quick)
    fig.out_dir = figures_dir / name
    fig.out_dir.mkdir(parents=True, exist_ok=True)
    if not replot:
        tables, summary = fig.collect()
        for stale in fig.out_dir.glob("*.csv"):
            stale.unlink()
        for tname, cols in tables.items():
            write_table(fig.out_dir / f"{tname}.csv", cols)
        summary = dict(summary, figure=name, quick=bool(quick))
        (fig.out_dir / "summary.json").write_text(json.dumps(jsonable(summary), indent=1) + "\n")
    tables = {p.stem: read_table(p) for p in sorted(fig.out_dir.glob("*.csv"))}
    if not tables:
        raise SceneError(f"{fig.out_dir}: no CSV tables to plot (run without --replot first)")
    nrows, ncols = fig.panels
    mfig = _axes(nrows, ncols)
    fig.draw(tables, mfig)
    mfig[0].suptitle(cls.title + ("  [--quick: N = 80, 12 cycles]" if quick else ""), fontsize=9)
    out = fig.out_dir / f"{name}.png"
    mfig[0].savefig(out, dpi=110)
    return out


def reproduce(figs: list[str], out: str | os.PathLike = "runs/reproduce", figures: str | os.PathLike = "renders",
              quick: bool = False, workers: int = 2, replot: bool = False,
              report: Callable[[str], None] | None = None) -> list[Path]:
    """Run (or continue, or skip) what ``figs`` need, then write their CSVs, summaries and PNGs.

    Args:
        figs: figure names (``FIGURES``) or ``["all"]``.
        out: folder of the run files (per figure sub-folders).
        figures: folder of the figure outputs (``<figures>/<fig>/``).
        quick: small systems and few cycles (``QUICK_N``, ``QUICK_CYCLES``).
        workers: Dask local-cluster workers for the series.
        replot: only redraw the PNGs from the CSVs already written.

    Returns:
        the PNG files written.
    """
    names = list(FIGURES) if figs == ["all"] or "all" in figs else list(dict.fromkeys(figs))
    bad = [f for f in names if f not in FIGURE_CLASSES]
    if bad:
        raise SceneError(f"figure {bad[0]!r}: unknown; allowed are {', '.join(FIGURES)} or all")
    if not isinstance(workers, int) or workers < 1:
        raise SceneError(f"--workers = {workers!r}: must be an integer >= 1")
    out, figures = Path(out), Path(figures)
    report = report or (lambda msg: log.info(msg))
    pngs = []
    client = None
    try:
        for name in names:
            if replot:
                runs = {}
            else:
                specs = FIG_RUNS[name]
                if client is None and any(s.settings for s in specs):
                    client = _local_client(workers)
                report(f"{name}: runs in {out}")
                runs = ensure_runs(specs, out, quick, workers, client)
            png = make_figure(name, runs, figures, quick=quick, replot=replot)
            report(f"{name}: wrote {png}")
            pngs.append(png)
    finally:
        if client is not None:
            cluster = client.cluster
            client.close()
            if cluster is not None:
                cluster.close()
    return pngs


def _local_client(workers: int):
    """One local Dask cluster for every series of this invocation (workers keep their compiled kernels)."""
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
    return Client(cluster)


def add_parser(sub) -> None:
    """The ``reproduce`` subcommand."""
    p = sub.add_parser("reproduce", help="run, analyse and plot one of the paper's figures (or all)")
    p.add_argument("figs", nargs="+", metavar="FIG", help=f"{', '.join(FIGURES)} or all")
    p.add_argument("--out", default=None, help="folder of the run files (default runs/reproduce, "
                                               "runs/reproduce-quick with --quick)")
    p.add_argument("--figures", default=None, help="folder of the PNG/CSV outputs (default renders/, "
                                                   "renders/quick with --quick)")
    p.add_argument("--quick", action="store_true", help=f"N = {QUICK_N}, {QUICK_CYCLES} cycles: the same pipeline "
                                                         "in minutes")
    p.add_argument("--workers", type=int, default=2, help="local Dask workers for the series (default 2)")
    p.add_argument("--replot", action="store_true", help="redraw the PNGs from the CSVs only (no runs)")
    p.set_defaults(func=_cli)


def _cli(args) -> int:
    import sys

    out = args.out or ("runs/reproduce-quick" if args.quick else "runs/reproduce")
    figures = args.figures or ("renders/quick" if args.quick else "renders")
    reproduce(args.figs, out=out, figures=figures, quick=args.quick, workers=args.workers, replot=args.replot,
              report=lambda msg: print(f"taichi-gran: {msg}", file=sys.stderr))
    return 0


__all__ = ["FIGURES", "FIG_RUNS", "reproduce", "make_figure", "shipped_scene", "quick_scene", "write_table",
           "read_table", "log_indices", "local_slope", "fit_slope"]
