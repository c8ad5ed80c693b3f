"""Error vs cost: Δt from well below to beyond the stability limit, float32 vs float64,
velocity-Verlet vs semi-implicit and explicit Euler (``integration.integrator: euler | explicit_euler``).

Three tests, each against a converged reference (float64 velocity-Verlet at a small Δt):

(i)   binary head-on collision of two small disks (k_n = 1000, γ_n = 0.5, no drag, relative
      speed 1): restitution coefficient e = −Δv_after/Δv_before; also against the analytic
      e = exp(−βπ/ω), β = γ_n/2, ω = sqrt(k_n/m_eff − β²) (0.98741 for small–small).
(ii)  positions after ``--pos-cycles`` driving cycles (default 2) of the N = 200, φ = 0.80, μ = 1
      viscous system from tests/data/lammps/initial_n200.data (random v, ω), compared at equal
      physical time: RMS over particles of |x(Δt) − x_ref| (unwrapped). Reference Δt = 1e-5;
      its own uncertainty is estimated from the Δt = 2e-5 run.
(iii) the paper's order parameter OP = Δ_s²(1), the stroboscopic one-cycle MSD of the x
      coordinate (taichi_gran.analysis.OrderParameter), same N = 200 system, ``--op-cycles``
      (default 100) cycles, the first 20 skipped. Reference Δt = 1e-4, the mean of the run from the
      file and ``--op-ensemble`` (3) runs from starts moved by ±L·6e-8. The trajectories are
      chaotic, so below some Δt the difference is only statistical: the figure shows the
      spread of those reference runs (the statistical floor of this test).

Cost = wall-clock seconds of ``advance`` (``sim.wall_time``) per simulated time unit (one driving
cycle), on this machine. Runs that stop with SimulationError are drawn as "x" markers at the top
of each panel. The float32 floor is L·6e-8 (half an ulp at the box side L).

Each precision runs in its own subprocess (float32 needs another ``ti.init``).

Usage:
    .venv/bin/python benchmarks/speed_accuracy.py            # ~6 min
    .venv/bin/python benchmarks/speed_accuracy.py --quick    # ~2 min
Outputs: benchmarks/speed_accuracy.png, benchmarks/speed_accuracy.csv.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as C  # noqa: E402

SCRIPT = Path(__file__).resolve()
DATA200 = C.REPO / "tests" / "data" / "lammps" / "initial_n200.data"
KN, GN = 1000.0, 0.5
M_S = 4.0 * math.pi / 3.0 * 0.5 ** 3
MEFF_SS = M_S / 2
BETA = GN / 2
OMEGA_D = math.sqrt(KN / MEFF_SS - BETA ** 2)
E_ANALYTIC = math.exp(-BETA * math.pi / OMEGA_D)
T_CONTACT = math.pi / OMEGA_D
NAMES = {"velocity_verlet": "velocity-Verlet", "euler": "semi-implicit Euler", "explicit_euler": "explicit Euler"}
METHODS = [("velocity_verlet", "float64"), ("velocity_verlet", "float32"), ("euler", "float64"),
           ("euler", "float32"), ("explicit_euler", "float64")]
STYLE = {("velocity_verlet", "float64"): dict(color="C0", marker="o", ls="-"),
         ("velocity_verlet", "float32"): dict(color="C0", marker="s", ls="--", mfc="none"),
         ("euler", "float64"): dict(color="C3", marker="^", ls="-"),
         ("euler", "float32"): dict(color="C3", marker="v", ls="--", mfc="none"),
         ("explicit_euler", "float64"): dict(color="C2", marker="D", ls="-.")}


def inv(k):
    """Δt = 1/k: a driving period T = 1 is then a whole number of steps (required by a scene)."""
    return 1.0 / k


# ============================================================================ worker side
def _collision_file(path):
    from taichi_gran.lammps_io import write_data

    g = 0.02  # gap; relative speed 1 → contact after 0.02
    x = [[6.0 - 0.5 - g / 2, 6.0], [6.0 + 0.5 + g / 2, 6.0]]
    write_data(path, x, [0.5, 0.5], (0.0, 0.0), (12.0, 12.0), types=[1, 1], v=[[0.5, 0.0], [-0.5, 0.0]],
               omega=[0.0, 0.0], n_types=2, title="head-on collision (speed_accuracy.py)")


def _scene(data, dt, integrator, precision, **kw):
    from taichi_gran import Scene

    return Scene.from_dict(C.paper_scene_dict(data=data, dt=dt, integrator=integrator, precision=precision,
                                              allow_unstable=True, threads=1, **kw))


def collision(path, dt, integrator, precision):
    from taichi_gran import Simulation, SimulationError

    sim = Simulation(_scene(path, dt, integrator, precision, mu=0.0, drag=0.0, F0=0.0))
    nsteps = int(math.ceil(0.12 / dt))
    try:
        sim.advance(nsteps)
    except SimulationError as e:
        return dict(error=str(e), steps=sim.state.step)
    v = sim.state.velocities()
    return dict(e=float(v[1, 0] - v[0, 0]), steps=nsteps, wall=sim.wall_time)  # relative speed before = 1


def positions(dt, integrator, precision, cycles, data=DATA200):
    from taichi_gran import Simulation, SimulationError

    sim = Simulation(_scene(str(data), dt, integrator, precision))
    nsteps = int(round(cycles / dt))
    try:
        sim.advance(1)  # setup + JIT compile, not timed
        w0 = sim.wall_time
        sim.advance(nsteps - 1)
    except SimulationError as e:
        return dict(error=str(e), steps=sim.state.step), None
    return (dict(steps=nsteps, timed_steps=nsteps - 1, wall=sim.wall_time - w0, rebuilds=sim.rebuilds),
            sim.state.unwrapped_positions())


def order_parameter(dt, integrator, precision, cycles, transient, data=DATA200):
    import numpy as np

    from taichi_gran import Simulation, SimulationError
    from taichi_gran.analysis import OrderParameter

    sim = Simulation(_scene(str(data), dt, integrator, precision))
    spc = sim.scene.steps_per_cycle
    frames = [sim.state.unwrapped_positions()]
    try:
        sim.advance(1)  # setup + JIT compile, not timed
        w0 = sim.wall_time
        sim.advance(spc - 1)
        frames.append(sim.state.unwrapped_positions())
        for _ in range(cycles - 1):
            sim.advance(spc)
            frames.append(sim.state.unwrapped_positions())
    except SimulationError as e:
        return dict(error=str(e), steps=sim.state.step)
    op = OrderParameter(transient=transient, component="x").compute(np.asarray(frames))
    return dict(op=op.op, op_sem=op.op_sem, steps=cycles * spc, timed_steps=cycles * spc - 1, wall=sim.wall_time - w0)


def _perturbed(tmp, job):
    """The N = 200 start with every coordinate moved by a random ±``perturb`` (L·6e-8: float32 rounding)."""
    import numpy as np

    from taichi_gran.lammps_io import read_data, write_data

    d = read_data(DATA200)
    rng = np.random.default_rng(job.get("seed", 7))
    d.x = d.x + rng.uniform(-1, 1, d.x.shape) * job["perturb"]
    path = Path(tmp) / f"perturbed_{job.get('seed', 7)}.data"
    write_data(path, d)
    return path


def worker(a):
    import numpy as np

    tmp = Path(a["tmp"])
    cfile = tmp / "collision.data"
    if not cfile.exists():
        _collision_file(cfile)
    out = []
    for job in a["jobs"]:
        test, dt, integ, prec = job["test"], job["dt"], job["integrator"], job["precision"]
        t0 = time.perf_counter()
        if test == "collision":
            r = collision(str(cfile), dt, integ, prec)
        elif test == "positions":
            data = _perturbed(tmp, job) if job.get("perturb") else DATA200
            r, x = positions(dt, integ, prec, a["pos_cycles"], data)
            if x is not None:
                if job.get("save"):
                    np.save(tmp / job["save"], x)
                ref = tmp / "pos_ref.npy"
                if ref.exists():
                    d = x - np.load(ref)
                    r["rms_dx"] = float(np.sqrt((d ** 2).sum(1).mean()))
                    r["max_dx"] = float(np.abs(d).max())
        else:
            data = _perturbed(tmp, job) if job.get("perturb") else DATA200
            r = order_parameter(dt, integ, prec, a["op_cycles"], a["op_transient"], data)
        r.update(job)
        r["elapsed"] = time.perf_counter() - t0
        out.append(r)
        print(json.dumps({"progress": f"{test} {integ} {prec} dt={dt:.3g}"}), file=sys.stderr, flush=True)
    C.emit(out)


# ============================================================================ main side
def main_run(args):
    t_start = time.perf_counter()
    L200 = _box_of(DATA200)
    with tempfile.TemporaryDirectory(prefix="speed_acc_") as tmp:
        common = dict(tmp=tmp, pos_cycles=args.pos_cycles, op_cycles=args.op_cycles, op_transient=args.op_transient)
        # ---- references (float64, velocity-Verlet)
        ref_jobs = [dict(test="collision", dt=args.ref_dt_collision, integrator="velocity_verlet",
                         precision="float64"),
                    dict(test="positions", dt=args.ref_dt_pos, integrator="velocity_verlet", precision="float64",
                         save="pos_ref.npy"),
                    dict(test="positions", dt=2 * args.ref_dt_pos, integrator="velocity_verlet",
                         precision="float64"),
                    dict(test="positions", dt=args.ref_dt_pos, integrator="velocity_verlet", precision="float64",
                         perturb=6e-8 * L200),
                    dict(test="op", dt=args.ref_dt_op, integrator="velocity_verlet", precision="float64")]
        # statistically equivalent copies of the OP reference: the start moved by ±L·6e-8 (different seeds)
        ref_jobs += [dict(test="op", dt=args.ref_dt_op, integrator="velocity_verlet", precision="float64",
                          perturb=6e-8 * L200, seed=100 + k) for k in range(args.op_ensemble)]
        print("references ...", flush=True)
        ref = C.run_worker(SCRIPT, dict(kind="w", jobs=ref_jobs[:2], **common), timeout=3600)
        ref += C.run_worker(SCRIPT, dict(kind="w", jobs=ref_jobs[2:], **common), timeout=3600)
        e_ref = ref[0]["e"]
        pos_ref_unc = ref[2]["rms_dx"]
        chaos_floor = ref[3]["rms_dx"]
        ops = [r["op"] for r in ref[4:]]
        op_ref = sum(ops) / len(ops)
        op_ref_sem = ref[4]["op_sem"]  # from one run's Δ²(n,1) spread, correlations ignored
        op_spread = (sum((o - op_ref) ** 2 for o in ops) / (len(ops) - 1)) ** 0.5 / op_ref if len(ops) > 1 \
            else float("nan")
        print(f"  e_ref = {e_ref:.8f} (analytic {E_ANALYTIC:.8f}); position reference uncertainty "
              f"(RMS, Δt = {2 * args.ref_dt_pos:g} vs {args.ref_dt_pos:g}) = {pos_ref_unc:.2e}; "
              f"start perturbed by ±L·6e-8 → RMS {chaos_floor:.2e} after {args.pos_cycles} cycles; "
              f"OP_ref = {op_ref:.4g} (mean of {len(ops)} runs {['%.3g' % o for o in ops]}; their relative spread "
              f"{op_spread:.2f}, one run's s.e.m. {op_ref_sem / op_ref:.2f})", flush=True)
        # ---- the methods, one subprocess per precision
        rows = []
        for prec in ("float64", "float32"):
            jobs = []
            for integ in sorted({m[0] for m in METHODS if m[1] == prec}):
                jobs += [dict(test="collision", dt=dt, integrator=integ, precision=prec) for dt in args.dts_collision]
                jobs += [dict(test="positions", dt=dt, integrator=integ, precision=prec) for dt in args.dts_pos]
                jobs += [dict(test="op", dt=dt, integrator=integ, precision=prec) for dt in args.dts_op]
            print(f"{prec}: {len(jobs)} runs ...", flush=True)
            rows += C.run_worker(SCRIPT, dict(kind="w", jobs=jobs, **common), timeout=3600)
    for r in rows:
        r["blew_up"] = bool(r.get("error"))
        if r["test"] == "collision" and not r["blew_up"]:
            r["err"] = abs(r["e"] - e_ref) / e_ref
            r["err_analytic"] = abs(r["e"] - E_ANALYTIC) / E_ANALYTIC
        elif r["test"] == "positions" and not r["blew_up"]:
            r["err"] = r["rms_dx"]
        elif r["test"] == "op" and not r["blew_up"]:
            r["err"] = abs(r["op"] - op_ref) / op_ref
        r["cost_s_per_cycle"] = (r["wall"] / (r["timed_steps"] * r["dt"]) if r.get("wall") and r.get("timed_steps")
                                 else float("nan"))
    # a blown-up run has no meaningful cost of its own: place it at its method's median cost per step / Δt
    for test in ("positions", "op"):
        for m in METHODS:
            sel = [r for r in rows if r["test"] == test and (r["integrator"], r["precision"]) == m]
            per_step = [r["cost_s_per_cycle"] * r["dt"] for r in sel if not r["blew_up"]]
            for r in sel:
                if r["blew_up"] and per_step:
                    r["cost_s_per_cycle"] = C.median(per_step) / r["dt"]
    meta = dict(e_ref=e_ref, e_analytic=E_ANALYTIC, pos_ref_uncertainty=pos_ref_unc, chaos_floor=chaos_floor,
                op_ref=op_ref, op_ensemble=ops, op_spread=op_spread,
                op_ref_sem=op_ref_sem, L=L200, float32_floor=L200 * 6e-8, references=ref,
                elapsed_s=time.perf_counter() - t_start, machine=C.machine_notes(), args=vars(args))
    _write(rows, meta, args)
    _plot(rows, meta, args)
    _summary(rows, meta)
    print(f"done in {time.perf_counter() - t_start:.0f} s")


def _box_of(path):
    from taichi_gran.lammps_io import read_data  # pure NumPy, no Taichi

    return float(read_data(path).box_length[0])


def _write(rows, meta, args):
    keys = ["test", "integrator", "precision", "dt", "steps", "timed_steps", "wall", "cost_s_per_cycle", "blew_up", "err", "e",
            "err_analytic", "rms_dx", "max_dx", "op", "op_sem", "error"]
    with open(C.HERE / "speed_accuracy.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in keys})
    (C.HERE / "speed_accuracy_meta.json").write_text(json.dumps(meta, indent=1, default=str))


def _plot(rows, meta, args):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    lim_contact = 2.0 / math.sqrt(KN / MEFF_SS)
    lim_drag = 2.0 * M_S / 50.0
    fig, axes = plt.subplots(2, 3, figsize=(16, 9.5))
    titles = {"collision": "(i) head-on collision: |e − e_ref| / e_ref",
              "positions": f"(ii) N=200 positions after {args.pos_cycles} cycles: RMS |Δx|",
              "op": f"(iii) OP = Δ_s²(1), {args.op_cycles} cycles: |OP − OP_ref| / OP_ref"}
    for col, test in enumerate(("collision", "positions", "op")):
        for row, xkey in enumerate(("dt", "cost_s_per_cycle")):
            ax = axes[row, col]
            if test == "collision" and row == 1:
                continue
            top = []
            for m in METHODS:
                sel = sorted([r for r in rows if r["test"] == test and (r["integrator"], r["precision"]) == m],
                             key=lambda r: r["dt"])
                ok = [r for r in sel if not r["blew_up"] and r["err"] > 0]
                bad = [r for r in sel if r["blew_up"]]
                lab = f"{NAMES[m[0]]}, {m[1]}"
                st = STYLE[m]
                ax.plot([r[xkey] for r in ok], [r["err"] for r in ok], label=lab, color=st["color"],
                        marker=st["marker"], ls=st["ls"], mfc=st.get("mfc", st["color"]), ms=5)
                top.append((bad, st["color"]))
            ax.set_xscale("log")
            ax.set_yscale("log")
            ymin, ymax = ax.get_ylim()
            ytop = ymax * 3
            for k, (bad, color) in enumerate(top):
                xs = [r[xkey] for r in bad if not math.isnan(r[xkey])]
                if xs:
                    ax.plot(xs, [ytop * (1.25 ** k)] * len(xs), "x", color=color, ms=8, mew=2,
                            label="blew up (SimulationError)" if k == 0 else None)
            if test == "positions":
                ax.axhline(meta["float32_floor"], color="gray", ls=":", label=f"float32 floor L·6e-8 = "
                                                                               f"{meta['float32_floor']:.1e}")
                ax.axhline(meta["chaos_floor"], color="m", ls="--", lw=0.8,
                           label=f"f64 ref from a start moved by ±L·6e-8: {meta['chaos_floor']:.1e}")
                ax.axhline(meta["pos_ref_uncertainty"], color="k", ls="-.", lw=0.8,
                           label=f"reference uncertainty {meta['pos_ref_uncertainty']:.1e}")
            if test == "op":
                band = meta["op_spread"]
                ax.axhline(band, color="k", ls="-.", lw=0.8,
                           label=f"spread (1σ) of {len(meta['op_ensemble'])} reference runs from starts\n"
                                 f"moved by ±L·6e-8: {band:.2f} (statistical floor)")
            if test == "collision":
                ax.axhline(6e-8, color="gray", ls=":", label="float32 ε/2")
                an = sorted([r for r in rows if r["test"] == "collision" and not r["blew_up"]
                             and (r["integrator"], r["precision"]) == METHODS[0]], key=lambda r: r["dt"])
                ax.plot([r["dt"] for r in an], [r["err_analytic"] for r in an], color="C0", lw=0.8, ls=":",
                        label="VV f64 vs analytic e")
            if xkey == "dt":
                ax.axvline(lim_contact, color="C2", lw=0.8, ls="--", label=f"2/ω₀ (s–s pair) = {lim_contact:.4f}")
                if test != "collision":
                    ax.axvline(lim_drag, color="C1", lw=0.8, ls="--", label=f"drag 2m/γ_v = {lim_drag:.4f}")
                ax.axvline(0.001, color="gray", lw=0.6)
                ax.set_xlabel("Δt")
            else:
                ax.set_xlabel("cost: wall-clock s per simulated cycle (this machine)")
            ax.set_title(titles[test], fontsize=10)
            ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
            ax.grid(True, which="both", alpha=0.25)
            ax.legend(fontsize=7, loc="best")
    # bottom-left: the restitution coefficient itself
    ax = axes[1, 0]
    for m in METHODS:
        sel = sorted([r for r in rows if r["test"] == "collision" and (r["integrator"], r["precision"]) == m
                      and not r["blew_up"]], key=lambda r: r["dt"])
        st = STYLE[m]
        ax.plot([r["dt"] for r in sel], [r["e"] for r in sel], color=st["color"], marker=st["marker"], ls=st["ls"],
                mfc=st.get("mfc", st["color"]), ms=5,
                label=f"{NAMES[m[0]]} {m[1]}")
    ax.axhline(E_ANALYTIC, color="k", lw=0.8, label=f"analytic e = {E_ANALYTIC:.5f}")
    ax.axvline(2.0 / math.sqrt(KN / MEFF_SS), color="C2", lw=0.8, ls="--", label="2/ω₀")
    ax.set_xscale("log")
    ax.set_xlabel("Δt")
    ax.set_ylabel("e")
    ax.set_title("(i) restitution coefficient vs Δt", fontsize=10)
    ax.grid(True, which="both", alpha=0.25)
    ax.legend(fontsize=7)
    fig.suptitle("taichi_gran: error vs Δt and cost (references: float64 velocity-Verlet; e_ref at Δt = "
                 f"{args.ref_dt_collision:g}, positions at {args.ref_dt_pos:g}, OP at {args.ref_dt_op:g})",
                 fontsize=11)
    fig.tight_layout()
    fig.savefig(C.HERE / "speed_accuracy.png", dpi=110)


def _summary(rows, meta):
    print(f"\nreferences: e_ref = {meta['e_ref']:.8f} (analytic {meta['e_analytic']:.8f}), OP_ref = "
          f"{meta['op_ref']:.4g} (relative spread of the reference runs {meta['op_spread']:.2f}), float32 floor {meta['float32_floor']:.2e} at t = 0, "
          f"{meta['chaos_floor']:.2e} after the position test's cycles (chaotic amplification)")
    for test in ("collision", "positions", "op"):
        dts = sorted({r["dt"] for r in rows if r["test"] == test})
        table = []
        for dt in dts:
            line = [f"{dt:.4g}"]
            for m in METHODS:
                r = next((r for r in rows if r["test"] == test and r["dt"] == dt
                          and (r["integrator"], r["precision"]) == m), None)
                if r is None:
                    line.append("")
                elif r["blew_up"]:
                    line.append("blew up")
                else:
                    line.append(f"{r['err']:.2e}" + (f" ({r['cost_s_per_cycle']:.3f} s/T)" if test != "collision"
                                                     else f" (e={r['e']:.5f})"))
            table.append(line)
        what = {"collision": "rel. error of e", "positions": "RMS |Δx|", "op": "rel. error of OP"}[test]
        print(f"\n{test}: {what} (cost in wall s per cycle)")
        print(C.fmt_table(table, ["Δt", "VV f64", "VV f32", "Euler f64", "Euler f32", "explicit Euler f64"]))


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--worker"]:
        worker(json.loads(argv[1]))
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--pos-cycles", type=int, default=2)
    ap.add_argument("--op-cycles", type=int, default=100)
    ap.add_argument("--op-transient", type=int, default=20)
    ap.add_argument("--ref-dt-collision", type=float, default=1e-6)
    ap.add_argument("--ref-dt-pos", type=float, default=1e-5)
    ap.add_argument("--ref-dt-op", type=float, default=1e-4)
    ap.add_argument("--op-ensemble", type=int, default=3, help="extra perturbed OP reference runs")
    args = ap.parse_args(argv)
    ks_coll = [100000, 50000, 20000, 10000, 5000, 2000, 1000, 500, 200, 100, 75, 60, 50, 40, 35, 32, 30, 25]
    ks_pos = [10000, 5000, 2000, 1000, 500, 250, 200, 100, 75, 60, 50, 48, 45, 40, 30]
    ks_op = [10000, 5000, 2000, 1000, 500, 250, 200, 100, 75, 60, 50, 48, 45, 40]
    if args.quick:
        args.op_cycles, args.op_transient = 16, 4
        args.ref_dt_pos, args.ref_dt_op, args.op_ensemble = 2e-5, 2e-4, 2
        ks_coll = [10000, 1000, 200, 100, 50, 35, 30, 25]
        ks_pos = [5000, 1000, 200, 100, 50, 45, 40]
        ks_op = [2000, 1000, 200, 100, 50, 45]
    args.dts_collision = [inv(k) for k in ks_coll]
    args.dts_pos = [inv(k) for k in ks_pos]
    args.dts_op = [inv(k) for k in ks_op]
    main_run(args)


if __name__ == "__main__":
    main()
