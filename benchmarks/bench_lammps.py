"""taichi_gran vs LAMMPS on the paper's workload, from one identical initial state.

Workload: N = 2500 bidisperse disks, φ = 0.82, viscous system (γ_v = 50 on all), μ = 1,
F0 = 50 on the small disks, Δt = 0.001, float64 (LAMMPS gran/hooke/history + nve/sphere +
viscous + addforce + enforce2d; taichi_gran's default velocity-Verlet, which matches it).

1. ONE initial state: a taichi_gran packing (``Simulation(Scene)`` with ``initial.source:
   packing``), ``--warmup`` driven steps in taichi_gran (default 2000 = 2 cycles, so the drive
   phase at the start is sin(0) in both engines), written as a LAMMPS data file with
   velocities and spins (``taichi_gran.lammps_io.write_data``). Contact history is not in a
   data file, so both engines start history-free from it.
2. Both engines run ``--steps`` (default 20,000) steps from it, ``--repeats`` times
   (default 3), the configurations interleaved round-robin so that load drift on a shared
   machine hits all of them alike. Each run is a fresh process (peak RSS via getrusage).
   Timed figure: LAMMPS "Loop time" of the run; taichi_gran: perf_counter around the
   ``advance`` calls after a 1-step warm-up (JIT) call, in chunks of one driving period as
   ``Simulation.run`` does (row "1 launch": a single ``advance(steps)`` call).
   Configurations: taichi_gran engine.threads 1 and 2, engine.structure split (one system on
   both cores) and parallel; LAMMPS serial, ``-sf omp -pk omp 2``,
   ``mpiexec -np 2``; and the sweep shape: 2 processes side by side (each one serial system),
   throughput = 2 × steps / (the slower one's timed figure), in system-steps/s.
3. N-scaling: taichi_gran (and LAMMPS serial) at N = 2500, 10,000, 40,000 (same φ; fewer steps
   for larger N) → ns per atom-step.
4. "Model no more than a scene needs": μ = 0 vs μ = 1, drag on/off, plate on/off, drive
   off, and the Verlet skin (rebuild frequency), taichi_gran steps/s of each.

Usage (repository root):
    .venv/bin/python benchmarks/bench_lammps.py            # full (~8 min on 2 cores)
    .venv/bin/python benchmarks/bench_lammps.py --quick    # ~2 min smoke version
Outputs: benchmarks/bench_lammps.csv, bench_scaling.csv, bench_model.csv,
benchmarks/bench_lammps_results.md (the tables) and bench_lammps_results.json.
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as C  # noqa: E402

SCRIPT = Path(__file__).resolve()


# ============================================================================ workers (subprocess)
def worker_prepare(a):
    """Packing at φ, warm-up, write the LAMMPS data file."""
    from taichi_gran import Scene, Simulation

    t0 = time.perf_counter()
    scene = Scene.from_dict(C.paper_scene_dict(n=a["n"], phi=a["phi"], seed=a.get("seed", 1), threads=1))
    sim = Simulation(scene)
    t_pack = time.perf_counter() - t0
    spc = scene.steps_per_cycle
    done = 0
    t1 = time.perf_counter()
    while done < a["warmup"]:
        k = min(spc, a["warmup"] - done)
        sim.advance(k)
        done += k
    t_warm = time.perf_counter() - t1
    C.write_state_as_lammps(sim, a["data"], f"taichi_gran benchmark state: N={a['n']} phi={a['phi']} "
                                           f"after {a['warmup']} driven steps (bench_lammps.py)")
    C.emit(dict(n=sim.state.n, box=list(sim.state.box), t_packing=t_pack, t_warmup=t_warm,
                warmup_steps_per_s=done / t_warm if t_warm else None, step=sim.state.step))


def worker_taichi(a):
    """Time taichi_gran from the data file: ``repeats`` fresh Simulations in this process."""
    from taichi_gran import Scene, Simulation, SimulationError

    over = a.get("scene", {})
    d = C.paper_scene_dict(data=a["data"], threads=a.get("threads", 1), **over)
    scene = Scene.from_dict(d)
    spc = scene.steps_per_cycle
    chunk = a.get("chunk", spc) or a["steps"]
    results = []
    for rep in range(a.get("repeats", 1)):
        sim = Simulation(scene)
        sim.advance(1)  # setup + JIT compile (cached after the first Simulation of the process)
        if a.get("barrier") and rep == 0:
            C.emit({"ready": True})
            sys.stdin.readline()
        r0, w0 = sim.rebuilds, sim.wall_time
        err = None
        c0 = C.cpu_seconds()
        t0 = time.perf_counter()
        done = 0
        try:
            while done < a["steps"]:
                k = min(chunk, a["steps"] - done)
                sim.advance(k)
                done += k
        except SimulationError as e:
            err = str(e)
            done = sim.state.step - 1
        dt = time.perf_counter() - t0
        cpu = C.cpu_seconds() - c0
        contacts = None
        if a.get("count_contacts") and err is None:
            contacts = len(sim.state.contact_pairs()[0]) / sim.state.n
        results.append(dict(time=dt, kernel_time=sim.wall_time - w0, steps=done, rebuilds=sim.rebuilds - r0,
                            steps_per_s=done / dt if dt > 0 else float("nan"), error=err,
                            cpu_pct=100.0 * cpu / dt if dt > 0 else None, contacts_per_particle=contacts))
        n = sim.state.n
        cap = sim.state.capacity
        sbytes = C.state_bytes(sim.state)
        del sim
    C.emit(dict(results=results, n=n, capacity=cap, state_bytes=sbytes, bytes_per_particle=sbytes / n,
                peak_rss_mib=C.peak_rss_mib()))


# ============================================================================ orchestration
def run_lammps(mode, data, steps, work, tag, **model):
    inp = work / f"in.{tag}.lmp"
    log = work / f"log.{tag}.lammps"
    C.write_lammps_input(inp, Path(data).name, steps, **model)
    p = C.start_lammps(mode, inp, log, work)
    rc, rss = C.wait_rusage(p)
    if rc != 0:
        raise RuntimeError(f"LAMMPS {mode} failed (rc {rc}): {p.stderr.read().decode()[-2000:]}")
    r = C.parse_lammps_log(log)
    r.update(steps_per_s=r["steps"] / r["loop_time"], peak_rss_mib=rss, mode=mode,
             timed_out=r["steps"] < steps)
    if r["steps"] < steps:
        print(f"    (LAMMPS {mode}: stopped by the {C.LAMMPS_TIMEOUT_S} s timeout after {r['steps']} steps)",
              flush=True)
    return r


def run_lammps_pair(data, steps, work, tag):
    procs = []
    for k in range(2):
        inp, log = work / f"in.{tag}{k}.lmp", work / f"log.{tag}{k}.lammps"
        C.write_lammps_input(inp, Path(data).name, steps)
        procs.append((C.start_lammps("serial", inp, log, work), log))
    res = []
    for p, log in procs:
        rc, rss = C.wait_rusage(p)
        if rc != 0:
            raise RuntimeError(f"LAMMPS side-by-side run failed (rc {rc})")
        r = C.parse_lammps_log(log)
        r.update(peak_rss_mib=rss)
        res.append(r)
    slow = max(r["loop_time"] / r["steps"] for r in res)  # seconds per step of the slower one
    return dict(steps_per_s=2 / slow, each=[r["steps"] / r["loop_time"] for r in res],
                cpu_pct=sum(r["cpu_pct"] or 0 for r in res),
                rebuilds=res[0]["rebuilds"], peak_rss_mib=max(r["peak_rss_mib"] for r in res))


def run_taichi(data, steps, threads=1, chunk=None, repeats=1, scene=None, count_contacts=False):
    args = dict(kind="taichi", data=str(data), steps=steps, threads=threads, repeats=repeats, scene=scene or {},
                count_contacts=count_contacts)
    if chunk is not None:
        args["chunk"] = chunk
    return C.run_worker(SCRIPT, args)


def run_taichi_pair(data, steps):
    args = dict(kind="taichi", data=str(data), steps=steps, threads=1, repeats=1, barrier=True)
    procs = [C.start_worker(SCRIPT, args) for _ in range(2)]
    for p in procs:  # wait until both have compiled and are ready to start the timed section
        while True:
            line = p.stdout.readline()
            if not line:
                raise RuntimeError(f"taichi_gran side-by-side worker died: {p.stderr.read()[-3000:]}")
            if line.startswith('{"ready"'):
                break
    for p in procs:  # release both at once
        p.stdin.write("go\n")
        p.stdin.flush()
    res = []
    for p in procs:
        out, err = p.communicate()
        if p.returncode != 0:
            raise RuntimeError(f"taichi_gran side-by-side worker failed: {err[-3000:]}")
        res.append(json.loads(out.strip().splitlines()[-1]))
    times = [r["results"][0]["time"] for r in res]
    return dict(steps_per_s=2 * steps / max(times), each=[steps / t for t in times],
                cpu_pct=sum(r["results"][0]["cpu_pct"] for r in res),
                rebuilds=res[0]["results"][0]["rebuilds"], peak_rss_mib=max(r["peak_rss_mib"] for r in res),
                bytes_per_particle=res[0]["bytes_per_particle"])


def main_bench(args):
    out_dir = C.HERE
    t_start = time.perf_counter()
    notes = C.machine_notes()
    have_lmp = C.lammps_available() and not args.no_lammps
    if not have_lmp:
        print("LAMMPS not found (or --no-lammps): taichi_gran rows only", flush=True)
    results = {"machine": notes, "args": vars(args)}
    with tempfile.TemporaryDirectory(prefix="bench_lammps_") as tmp:
        work = Path(tmp)
        data = work / "state_n2500.data"
        prep = C.run_worker(SCRIPT, dict(kind="prepare", n=2500, phi=0.82, warmup=args.warmup, data=str(data)))
        print(f"initial state: N = {prep['n']}, box {prep['box'][0]:.4f}, packing {prep['t_packing']:.1f} s, "
              f"{args.warmup} warm-up steps at {prep['warmup_steps_per_s']:.0f} steps/s", flush=True)
        results["prepare"] = prep

        # ---------------------------------------------------------------- main comparison
        configs = [
            ("taichi_gran, 1 thread (per-cycle advance, as run())", "tg1", lambda: run_taichi(data, args.steps, 1)),
            ("taichi_gran, 1 thread, one advance() launch", "tg1L", lambda: run_taichi(data, args.steps, 1, chunk=0)),
            ("taichi_gran, engine.threads 2", "tg2", lambda: run_taichi(data, args.steps, 2)),
        ]
        if C.engine_has("structure"):
            # one system on both cores: the split structure (spin barriers, many steps per launch) and the
            # one-launch-per-step parallel structure
            configs.append(("taichi_gran, engine.structure split, threads 2", "tg2S",
                            lambda: run_taichi(data, args.steps, 2, scene={"structure": "split"})))
            configs.append(("taichi_gran, engine.structure parallel, threads 2", "tg2P",
                            lambda: run_taichi(data, args.steps, 2, scene={"structure": "parallel"})))
        if have_lmp:
            configs += [
                ("LAMMPS serial", "lmp_serial", lambda: run_lammps("serial", data, args.steps, work, "s")),
                ("LAMMPS -sf omp -pk omp 2", "lmp_omp2", lambda: run_lammps("omp2", data, args.steps, work, "o")),
                ("LAMMPS mpiexec -np 2", "lmp_mpi2", lambda: run_lammps("mpi2", data, args.steps, work, "m")),
                ("sweep: 2 LAMMPS serial side by side", "sweep_lmp", lambda: run_lammps_pair(data, args.steps, work,
                                                                                              "p")),
            ]
        configs += [("sweep: 2 taichi_gran (1 thread) side by side", "sweep_tg", lambda: run_taichi_pair(data,
                                                                                                       args.steps))]
        raw = {key: [] for _, key, _ in configs}
        load = []
        for rep in range(args.repeats):
            for label, key, fn in configs:
                load.append(C.loadavg())
                r = fn()
                if key.startswith("tg"):
                    rr = r["results"][0]
                    r = dict(steps_per_s=rr["steps_per_s"], rebuilds=rr["rebuilds"], peak_rss_mib=r["peak_rss_mib"],
                             cpu_pct=rr["cpu_pct"],
                             bytes_per_particle=r["bytes_per_particle"], kernel_time=rr["kernel_time"],
                             time=rr["time"], capacity=r["capacity"], error=rr["error"])
                raw[key].append(r)
                print(f"  repeat {rep + 1}/{args.repeats}  {label:52s} {r['steps_per_s']:9.0f} steps/s", flush=True)
        results["raw"] = raw
        results["loadavg_before_each_run"] = load
        N = 2500
        med = {k: C.median([r["steps_per_s"] for r in v]) for k, v in raw.items()}
        lmp_serial = med.get("lmp_serial", float("nan"))
        lmp_best2 = max(med.get("lmp_omp2", float("nan")), med.get("lmp_mpi2", float("nan"))) if have_lmp \
            else float("nan")
        rows, csv_rows = [], []
        for label, key, _ in configs:
            v = raw[key]
            s = med[key]
            reb = C.median([r.get("rebuilds") for r in v])
            rss = C.median([r.get("peak_rss_mib") for r in v])
            cpu = C.median([r.get("cpu_pct") for r in v])
            if key.startswith("tg") or key == "sweep_tg":
                mpp = f"{v[0]['bytes_per_particle']:.0f} B (State arrays)"
            elif v[0].get("mem_per_rank_mb") is not None:
                mpp = f"{v[0]['mem_per_rank_mb'] * 2**20 / N:.0f} B (LAMMPS alloc/rank)"
            else:
                mpp = "-"
            row = [label, f"{s:,.0f}", f"{s * N / 1e6:.2f}", f"{s / lmp_serial:.2f}", f"{s / lmp_best2:.2f}",
                   f"{reb:.0f}", f"{rss:.0f}", mpp, f"{cpu:.0f}%", f"{C.spread([r['steps_per_s'] for r in v]):.0f}%"]
            rows.append(row)
            csv_rows.append(dict(config=label, key=key, steps_per_s=s, M_atom_steps_per_s=s * N / 1e6,
                                 ratio_lammps_serial=s / lmp_serial, ratio_lammps_best_2core=s / lmp_best2,
                                 rebuilds=reb, peak_rss_mib=rss, memory_per_particle=mpp, cpu_pct=cpu,
                                 spread_pct=C.spread([r["steps_per_s"] for r in v]),
                                 all_steps_per_s=" ".join(f"{r['steps_per_s']:.1f}" for r in v)))
        hdr = ["configuration", "steps/s (or system-steps/s)", "M atom-steps/s", "÷ LAMMPS serial",
               "÷ LAMMPS best 2-core", "rebuilds", "peak RSS MiB", "memory / particle", "CPU use", "spread"]
        t_main = C.fmt_table(rows, hdr)
        print("\n" + t_main + "\n", flush=True)
        _write_csv(out_dir / "bench_lammps.csv", csv_rows)
        results["main_table"] = csv_rows
        if have_lmp:
            results["lammps_breakdown_serial"] = raw["lmp_serial"][-1]["breakdown_pct"]
        targets = {}
        if have_lmp:
            tg = med["tg1"]
            best1 = max(tg, med["tg2"], med.get("tg2S", 0.0))  # the fastest way to run one system
            targets = {
                "one system >= 1.5x LAMMPS serial": (best1 / lmp_serial, best1 / lmp_serial >= 1.5),
                "one system >= 1.0x LAMMPS best 2-core": (best1 / lmp_best2, best1 / lmp_best2 >= 1.0),
                "sweep >= 2x LAMMPS 2-at-a-time": (med["sweep_tg"] / med["sweep_lmp"],
                                                   med["sweep_tg"] / med["sweep_lmp"] >= 2.0),
            }
            t_targets = C.fmt_table([[k, f"{v[0]:.2f}", "met" if v[1] else "NOT met"] for k, v in targets.items()],
                                    ["target", "measured ratio", "status"])
            print(t_targets + "\n", flush=True)
        else:
            t_targets = "(no LAMMPS: targets not evaluated)"
        results["targets"] = {k: dict(ratio=v[0], met=v[1]) for k, v in targets.items()}

        # ---------------------------------------------------------------- N-scaling
        scal_rows, scal_csv = [], []
        for n in args.sizes:
            steps = max(args.min_steps, int(args.scaling_steps * 2500 / n))
            dfile = work / f"state_n{n}.data"
            if n == 2500:
                dfile = data
            else:
                C.run_worker(SCRIPT, dict(kind="prepare", n=n, phi=0.82, warmup=args.scaling_warmup,
                                          data=str(dfile)), timeout=3600)
            tg = run_taichi(dfile, steps, 1, repeats=args.repeats)
            sps = C.median([r["steps_per_s"] for r in tg["results"]])
            reb = C.median([r["rebuilds"] for r in tg["results"]])
            row = dict(n=n, steps=steps, taichi_steps_per_s=sps, taichi_ns_per_atom_step=1e9 / (sps * n),
                       taichi_rebuild_interval=steps / reb if reb else float("inf"),
                       taichi_bytes_per_particle=tg["bytes_per_particle"], taichi_peak_rss_mib=tg["peak_rss_mib"])
            if have_lmp and not args.no_lammps_scaling:
                lr = [run_lammps("serial", dfile, steps, work, f"n{n}_{k}") for k in range(args.repeats)]
                ls = C.median([r["steps_per_s"] for r in lr])
                row.update(lammps_steps_per_s=ls, lammps_ns_per_atom_step=1e9 / (ls * n),
                           lammps_rebuild_interval=steps / C.median([r["rebuilds"] for r in lr]),
                           lammps_peak_rss_mib=C.median([r["peak_rss_mib"] for r in lr]),
                           ratio=sps / ls)
            scal_csv.append(row)
            scal_rows.append([f"{n:,}", f"{steps:,}", f"{sps:,.0f}", f"{row['taichi_ns_per_atom_step']:.1f}",
                              f"{row['taichi_rebuild_interval']:.0f}", f"{row['taichi_bytes_per_particle']:.0f}",
                              f"{row['taichi_peak_rss_mib']:.0f}",
                              f"{row.get('lammps_ns_per_atom_step', float('nan')):.1f}",
                              f"{row.get('ratio', float('nan')):.2f}"])
            print(f"  N = {n}: taichi_gran {sps:.0f} steps/s, {row['taichi_ns_per_atom_step']:.1f} ns/atom-step"
                  + (f"; LAMMPS serial {row['lammps_ns_per_atom_step']:.1f} ns/atom-step" if "ratio" in row else ""),
                  flush=True)
        t_scal = C.fmt_table(scal_rows, ["N", "steps timed", "taichi_gran steps/s", "taichi_gran ns/atom-step",
                                         "steps per rebuild", "State B/particle", "peak RSS MiB",
                                         "LAMMPS serial ns/atom-step", "taichi_gran ÷ LAMMPS"])
        print("\n" + t_scal + "\n", flush=True)
        _write_csv(out_dir / "bench_scaling.csv", scal_csv)
        results["scaling"] = scal_csv

        # ---------------------------------------------------------------- model table
        # Each row keeps the same start and changes one thing. Without drag, F0 = 50 drives the small disks to
        # |v| ~ F0/(m ω) = 15 and the run blows up (overlap > R/2 within ~600 steps), so the dissipation-free
        # rows switch the drive off, and the surface row uses F0 = 2 (4x the sliding threshold μ_s m_s g).
        models = [
            ("viscous, μ = 1 (paper)", {}),
            ("viscous, μ = 0", {"mu": 0.0}),
            ("μ = 1, drive off (F0 = 0)", {"F0": 0.0}),
            ("μ = 1, drag off, drive off (contacts only)", {"drag": 0.0, "F0": 0.0}),
            ("μ = 0, drag off, drive off (contacts only)", {"mu": 0.0, "drag": 0.0, "F0": 0.0}),
            ("μ = 1, drag + plate on all", {"plate": True}),
            ("surface (§3.2.2): μ = 0, plate on small, drag on large, F0 = 2",
             {"mu": 0.0, "plate": (True, False), "drag": (0.0, 50.0), "F0": 2.0}),
            ("μ = 1, skin 0.15 (more rebuilds)", {"skin": 0.15}),
            ("μ = 1, skin 0.6 (fewer rebuilds)", {"skin": 0.6}),
        ]
        mod_rows, mod_csv = [], []
        base = None
        for label, over in models:
            tg = run_taichi(data, args.model_steps, 1, repeats=args.repeats, scene=over, count_contacts=True)
            rs = tg["results"]
            sps = C.median([r["steps_per_s"] for r in rs])
            reb = C.median([r["rebuilds"] for r in rs])
            errs = [r["error"] for r in rs if r["error"]]
            zc = C.median([r["contacts_per_particle"] for r in rs])
            base = sps if base is None else base
            mod_csv.append(dict(model=label, overrides=json.dumps(over), steps=args.model_steps, steps_per_s=sps,
                                relative_to_paper=sps / base, rebuilds=reb, contacts_per_particle_at_end=zc,
                                us_per_step=1e6 / sps, error=errs[0] if errs else ""))
            mod_rows.append([label, f"{sps:,.0f}", f"{1e6 / sps:.0f}", f"{sps / base:.2f}", f"{reb:.0f}", f"{zc:.2f}",
                             ("blew up: " + errs[0][:60]) if errs else ""])
            print(f"  {label:50s} {sps:8.0f} steps/s  rebuilds {reb:.0f}" + (f"  ERROR {errs[0]}" if errs else ""),
                  flush=True)
        t_mod = C.fmt_table(mod_rows, ["model (N = 2500, φ = 0.82, same start)", "steps/s", "µs/step",
                                       "÷ paper model", f"rebuilds / {args.model_steps} steps",
                                       "contacts / particle (end)", "note"])
        print("\n" + t_mod + "\n", flush=True)
        _write_csv(out_dir / "bench_model.csv", mod_csv)
        results["model"] = mod_csv
        # rebuild cost from the skin rows: t/step = a + b * (rebuilds/step), a few points
        results["elapsed_s"] = time.perf_counter() - t_start

    md = [f"# bench_lammps.py results ({time.strftime('%Y-%m-%d %H:%M')}, {results['elapsed_s']:.0f} s)", "",
          f"machine: {json.dumps(notes)}", f"args: {json.dumps(vars(args))}",
          f"1-min load average before each run of the main table: min {min(results['loadavg_before_each_run']):.2f}, "
          f"median {C.median(results['loadavg_before_each_run']):.2f}, max {max(results['loadavg_before_each_run']):.2f} "
          "(2 cores; includes the benchmark's own processes)", "",
          "## One system and the sweep shape", "", t_main, "", t_targets, ""]
    if have_lmp:
        md += [f"LAMMPS serial timing breakdown (% of loop time): {results['lammps_breakdown_serial']}", ""]
    md += ["## N-scaling", "", t_scal, "", "## Model no more than a scene needs", "", t_mod, ""]
    (out_dir / "bench_lammps_results.md").write_text("\n".join(md))
    (out_dir / "bench_lammps_results.json").write_text(json.dumps(results, indent=1, default=str))
    print(f"wrote {out_dir / 'bench_lammps_results.md'} ({results['elapsed_s']:.0f} s in all)")


def _write_csv(path, rows):
    if not rows:
        return
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--worker"]:
        a = json.loads(argv[1])
        {"prepare": worker_prepare, "taichi": worker_taichi}[a["kind"]](a)
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000, help="timed steps per run (default 20000)")
    ap.add_argument("--warmup", type=int, default=2000, help="driven taichi_gran steps before the data file")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--sizes", type=int, nargs="*", default=[2500, 10000, 40000])
    ap.add_argument("--scaling-steps", type=int, default=10000, help="steps at N = 2500 (scaled by 2500/N)")
    ap.add_argument("--scaling-warmup", type=int, default=1000)
    ap.add_argument("--min-steps", type=int, default=1000)
    ap.add_argument("--model-steps", type=int, default=10000)
    ap.add_argument("--no-lammps", action="store_true")
    ap.add_argument("--no-lammps-scaling", action="store_true")
    ap.add_argument("--quick", action="store_true", help="5000 steps, 2 repeats, N up to 10,000, short model rows")
    args = ap.parse_args(argv)
    if args.quick:
        args.steps, args.repeats, args.sizes = 5000, 2, [2500, 10000]
        args.scaling_steps, args.model_steps, args.min_steps = 4000, 3000, 1000
    main_bench(args)


if __name__ == "__main__":
    main()
