"""The figures' tables, measured from the run files.

Activity A(n), stationary MSD, stripe order, structure factors, the loops of the last cycle and tracer paths:
each collector returns the CSV columns (log-spaced where a run is long) and the numbers that go into the
figure's ``summary.json``.
"""
from __future__ import annotations

import copy
import functools
import math
import os
from pathlib import Path

import numpy as np

from ..scene import SceneError
from ..runfile import checked_read, open_run
from .tables import local_slope, log_indices

CYCLE_FRAMES = 100  # frames per period of the finely sampled cycle (Figs. 2, 3)
_POSITIONS = "particles/all/position/value"


def scene_of(path: Path) -> dict:
    """The resolved scene a run file stores (read once per version of the file)."""
    return copy.deepcopy(_stored_scene(str(path), os.stat(path).st_mtime_ns))


@functools.lru_cache(maxsize=None)
def _stored_scene(path: str, mtime_ns: int) -> dict:
    import yaml

    from ..runfile import RunFile

    with RunFile(path) as run:  # only the scene: no frames or tracers read
        return yaml.safe_load(run.scene_yaml)


def activity_table(path: Path) -> tuple[dict, dict]:
    """A(n) and Δ²(n, 1) at log-spaced n, plus the run's Δ²(0, 1) and late-time values."""
    from ..analysis import Activity, read_run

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
    from ..analysis import compute_analysis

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
    """Stripe order Ψ, anisotropy and S peaks of the driven species at log-spaced cycles, and the composition
    measures of :class:`~taichi_gran.analysis.demixing.DemixingOrder` (a1, Q2, ℓ, S_cc peak, slab anisotropy)
    with the classifier's verdict at the last frame (the activity over the last 10 % of the cycles)."""
    from ..analysis import Activity, read_run
    from ..analysis.demixing import DemixingOrder, classify
    from ..analysis.stripes import StripeOrder

    run = read_run(path, load_frames=False)  # checks the frames against the writer's record
    nf = run.frames_shape[0]
    frames = np.unique(np.round(np.logspace(0, math.log10(max(nf - 1, 1)), n_times)).astype(int))
    frames = np.unique(np.concatenate([[0], frames[frames < nf], [nf - 1]]))
    driven = np.asarray(run.driven)[run.species].astype(bool)
    ratio, anis, sy, sx, qpk = [], [], [], [], []
    comp = {k: [] for k in ("a1", "Q2", "domain_size", "peak", "slab_anisotropy")}
    with open_run(path) as h:
        for f in frames:
            pos = checked_read(h, _POSITIONS, int(f), path)
            so = StripeOrder().compute(pos, run.box, driven)
            ratio.append(so.ratio)
            anis.append(so.anisotropy)
            sy.append(so.s_y.max())
            sx.append(so.s_x.max())
            qpk.append(so.peak_qy)
            dm = DemixingOrder().compute(pos, run.box, driven)
            for k in comp:
                comp[k].append(getattr(dm, k))
    act = np.asarray(Activity().compute(read_run(path).frames).activity)
    a_end = float(np.mean(act[-max(10, act.size // 10):]))
    cyc = run.step[frames] * run.dt / run.period
    f0 = np.full(len(frames), float(scene_of(path)["drive"]["F0"]))
    table = {"cycle": cyc, "ratio": ratio, "anisotropy": anis, "S_y_peak": sy, "S_x_peak": sx, "peak_qy": qpk,
             "F0": f0, **{f"comp_{k}": v for k, v in comp.items()}}
    return table, {"final_ratio": float(ratio[-1]), "final_anisotropy": float(anis[-1]),
                   "max_ratio": float(np.max(ratio)), "final_cycle": float(cyc[-1]),
                   "class": classify(dm, a_end), "A_end": a_end, "final_composition": dm.summary()}


def structure_factor_tables(path: Path, frames: list[int], k_max: int = 20) -> tuple[dict, dict]:
    """S(0, q_y) of the driven species at ``frames`` and the 2D S(q) maps (low q)."""
    from ..analysis import StructureFactor, read_run
    from ..analysis.stripes import StructureFactor2D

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
    from ..analysis import read_run
    from ..analysis.loops import sample_cycles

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
    from ..analysis import read_run

    return int(read_run(path, load_frames=False).step[-1])


def loop_summary(run_path: Path, quick: bool) -> tuple[dict, dict]:
    """Loop areas, closure and persistent contacts of the run's last cycle, per species."""
    from ..analysis import read_run
    from ..analysis.loops import CycleLoops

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
    from ..analysis import read_run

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
