"""Paired (noise-cancelling) speed comparison of taichi_gran and LAMMPS on the paper's workload.

The host's speed swings by up to 1.5 x within minutes, so two numbers measured minutes apart
cannot be divided. Every ratio here is taken between runs made at the same moment, or between
neighbouring runs, and the spread over many such pairs is reported.

Workload: as bench_lammps.py (N = 2500, φ = 0.82, μ = 1, F0 = 50, γ_v = 50, Δt = 0.001,
float64, skin 0.3), both engines from one LAMMPS data file written by taichi_gran after 2000
driven steps; every run first does ``--warmup`` untimed steps from that file (LAMMPS: a
``run`` before the timed ``run``, whose "Loop time" is the timed figure; taichi_gran: a fresh
``Simulation`` advanced that far, the JIT compile done once per worker process before).

1. one core each, at the same moment: ours (serial structure, 1 thread) pinned to core A and
   LAMMPS serial pinned to core B start together, then the cores are swapped; ``--repeats``
   times both orientations. Ours keeps stepping (in chunks of one driving period, as
   ``Simulation.run`` does) for as long as LAMMPS runs; its rate is taken over LAMMPS's timed
   loop (the step count at its start and end interpolated within our chunks), so both rates
   cover the same seconds.
2. two cores, alternating: LAMMPS ``mpiexec -np 2``, ours ``engine.structure: split`` (2
   threads), LAMMPS, ours, ..., LAMMPS; each of our runs divided by the mean of the LAMMPS runs
   just before and after it.
3. sweep shape, alternating: two LAMMPS serial runs side by side (one per core), two of ours
   side by side, ..., two LAMMPS; system-steps/s = 2 / (seconds per step of the slower of the
   two, as in bench_lammps.py), each of ours against the mean of its LAMMPS neighbours.

Per comparison: every pair's ratio (our steps/s ÷ LAMMPS steps/s), their median, min, max and a
bootstrap 95 % interval of the median. Run it on an otherwise idle machine; the CPU-use
columns (below 100 % per process: something else had the core) and the load averages tell.

Usage (repository root; LAMMPS from .lammps-venv or LAMMPS_VENV, see benchmarks/README.md):
    .venv/bin/python benchmarks/bench_paired.py            # ~8-10 min on an idle 2-core machine
    .venv/bin/python benchmarks/bench_paired.py --quick    # ~1 min smoke run (_smoke outputs)
Outputs: benchmarks/bench_paired_results.json (every raw timing, machine) and .md (the table).
"""
from __future__ import annotations

import argparse
import json
import os
import select
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as C  # noqa: E402
import bench_lammps as B  # noqa: E402  (its "prepare" worker writes the initial state)

SCRIPT = Path(__file__).resolve()
N, PHI = 2500, 0.82

# Steps of each kind of run as a multiple of --steps (a LAMMPS serial run): roughly the speeds of
# the README's table (ours 1 thread ~2.2 x, split ~3 x, LAMMPS -np 2 ~2 x LAMMPS serial), so that
# every run lasts about as long. Only the run lengths depend on these, never a ratio.
STEPS_FACTOR = {"lmp_serial": 1, "lmp_mpi2": 2, "tg_serial": 2, "tg_split": 3}


# ============================================================================ worker (subprocess)
def worker_server(a):
    """A long-lived taichi_gran process: compile once, then time runs on the parent's commands.

    Commands (one JSON line each on stdin): {"cmd": "prepare", "warmup": W} builds a fresh
    Simulation from the data file and advances it W steps, then answers {"ready": true};
    {"cmd": "go", "steps": S} steps S more (or, with S null, until a "stop" line arrives) and
    answers with the end time and cumulative step count of every chunk; {"cmd": "quit"}.
    """
    if a.get("cpus"):
        os.sched_setaffinity(0, a["cpus"])  # before Taichi starts its threads, which inherit the mask
    import taichi_gran
    from taichi_gran import Scene, Simulation, SimulationError

    scene = Scene.from_dict(C.paper_scene_dict(n=N, phi=PHI, data=a["data"], threads=a["threads"],
                                               structure=a.get("structure")))
    spc = scene.steps_per_cycle
    Simulation(scene).advance(1)  # JIT compile (kept by this process for every later Simulation)
    C.emit({"ready": "compiled", "taichi_gran": str(Path(taichi_gran.__file__).parent),
            "affinity": sorted(os.sched_getaffinity(0))})
    sim = None
    while True:
        line = sys.stdin.readline()
        cmd = json.loads(line) if line else {"cmd": "quit"}
        if cmd["cmd"] == "quit":
            break
        if cmd["cmd"] == "prepare":
            sim = Simulation(scene)
            _advance(sim, cmd["warmup"], spc)
            C.emit({"ready": True})
            continue
        # "go": the timed stepping
        steps = cmd.get("steps")
        r0 = sim.rebuilds
        ends, done, err = [], [], None
        with warnings.catch_warnings(record=True) as caught:  # e.g. split falling back to serial
            warnings.simplefilter("always")
            c0 = C.cpu_seconds()
            t0 = time.perf_counter()
            total = 0
            try:
                while steps is None or total < steps:
                    k = spc if steps is None else min(spc, steps - total)
                    sim.advance(k)
                    total += k
                    ends.append(time.perf_counter())
                    done.append(total)
                    if steps is None and select.select([sys.stdin], [], [], 0)[0]:
                        sys.stdin.readline()  # "stop"
                        break
            except SimulationError as e:
                err = str(e)
            cpu = C.cpu_seconds() - c0
        C.emit(dict(t0=t0, ends=ends, done=done, rebuilds=sim.rebuilds - r0, error=err,
                    cpu_pct=100.0 * cpu / (ends[-1] - t0) if ends else None,
                    warnings=[str(w.message) for w in caught]))


def _advance(sim, steps, chunk):
    done = 0
    while done < steps:
        k = min(chunk, steps - done)
        sim.advance(k)
        done += k


# ============================================================================ orchestration
class Ours:
    """The parent's handle on one worker_server process."""

    def __init__(self, name, data, work, threads=1, structure="serial", cpus=None):
        self.name = name
        self.err = open(work / f"worker_{name}.err", "w")
        self.proc = C.start_worker(SCRIPT, dict(kind="server", data=str(data), threads=threads,
                                                structure=structure, cpus=cpus), stderr=self.err)
        self.info = None

    def _send(self, obj):
        self.proc.stdin.write(json.dumps(obj) + "\n")
        self.proc.stdin.flush()

    def _recv(self):
        line = self.proc.stdout.readline()
        if not line:
            self.err.flush()
            raise RuntimeError(f"taichi_gran worker {self.name} died:\n"
                               f"{Path(self.err.name).read_text()[-3000:]}")
        return json.loads(line)

    def wait_compiled(self):
        self.info = self._recv()
        return self.info

    def prepare(self, warmup):
        self._send({"cmd": "prepare", "warmup": warmup})
        self._recv()

    def go(self, steps=None):
        self._send({"cmd": "go", "steps": steps})

    def stop(self):
        self._send({"cmd": "stop"})

    def result(self):
        r = self._recv()
        if r["error"]:
            raise RuntimeError(f"taichi_gran worker {self.name}: {r['error']}")
        r["time"] = r["ends"][-1] - r["t0"]
        r["steps"] = r["done"][-1]
        r["steps_per_s"] = r["steps"] / r["time"]
        return r

    def close(self):
        """Quit (a worker still stepping takes the quit line as its stop first); kill it if it does not."""
        try:
            if self.proc.poll() is None:
                self._send({"cmd": "quit"})
                self.proc.wait(timeout=30)
        except (OSError, subprocess.TimeoutExpired):
            self.proc.kill()
            self.proc.wait()
        self.err.close()


def rate_in_window(r, w0, w1):
    """Our steps/s over the wall-clock window [w0, w1], and the steps in it (None if the run did not cover it).

    The step count at w0 and w1 is interpolated linearly inside the chunk that holds each (one driving
    period, ~0.1 s on an idle core), so the figure does not depend on where the chunk boundaries fall.
    """
    t = [r["t0"]] + r["ends"]
    n = [0] + r["done"]
    if not (t[0] <= w0 < w1 <= t[-1]):
        return None, 0
    steps = float(np.interp(w1, t, n) - np.interp(w0, t, n))
    return steps / (w1 - w0), steps


class Lammps:
    """One LAMMPS run (started now, timed by its own Loop time of the run after the warm-up run)."""

    count = 0

    def __init__(self, mode, data, steps, warmup, work, cpus=None):
        Lammps.count += 1
        tag = f"{mode}_{Lammps.count}"
        self.inp, self.log = work / f"in.{tag}.lmp", work / f"log.{tag}.lammps"
        self.steps = steps
        # the cap only stops a run that hangs or crawls (a shared machine); the rate still comes from the steps done
        C.write_lammps_input(self.inp, Path(data).name, steps, warmup=warmup,
                             timeout=max(C.LAMMPS_TIMEOUT_S, 20 * (steps + warmup) / 5000))
        self.mode = mode
        self.proc = C.start_lammps(mode, self.inp, self.log, work, cpus=cpus)

    def result(self):
        rc, _ = C.wait_rusage(self.proc)
        t_exit = time.perf_counter()
        if rc != 0:
            raise RuntimeError(f"LAMMPS {self.mode} failed (rc {rc}): {self.proc.stderr.read().decode()[-2000:]}")
        r = C.parse_lammps_log(self.log)
        r.update(mode=self.mode, t_exit=t_exit, steps_per_s=r["steps"] / r["loop_time"],
                 timed_out=r["steps"] < self.steps)
        return r


def one_core_pair(ours, lmp_cpu, data, steps, warmup, work):
    """Ours (already pinned) and LAMMPS serial pinned to ``lmp_cpu``, at the same moment."""
    ours.prepare(warmup)
    ours.go(None)  # runs until stopped: busy through LAMMPS's start-up and warm-up
    lmp = Lammps("serial", data, steps, warmup, work, cpus=[lmp_cpu])
    lr = lmp.result()
    ours.stop()
    tr = ours.result()
    # LAMMPS's timed loop ends just before it exits (its teardown takes milliseconds)
    w1 = lr["t_exit"]
    w0 = w1 - lr["loop_time"]
    sps, n_in = rate_in_window(tr, w0, w1)
    return dict(ours_cpu=ours.info["affinity"], lammps_cpu=[lmp_cpu], ours_steps_per_s=sps, ours_steps_in_window=n_in,
                ours_cpu_pct=tr["cpu_pct"], ours_rebuilds=tr["rebuilds"], ours_warnings=tr["warnings"],
                ours_chunks=dict(t0=tr["t0"], ends=tr["ends"], done=tr["done"]),
                lammps=_lmp_record(lr), window=[w0, w1],
                ratio=sps / lr["steps_per_s"] if sps else None)


def _lmp_record(lr):
    keep = ("steps", "loop_time", "steps_per_s", "cpu_pct", "rebuilds", "procs", "timed_out", "t_exit")
    return {k: lr[k] for k in keep}


def ours_record(r):
    return dict(steps=r["steps"], time=r["time"], steps_per_s=r["steps_per_s"], cpu_pct=r["cpu_pct"],
                rebuilds=r["rebuilds"], warnings=r["warnings"], t0=r["t0"])


def alternate(run_lammps, run_ours, repeats, label):
    """L, T, L, T, ..., L: each T divided by the mean of the L before and after it."""
    lmp, ours, ratios = [run_lammps()], [], []
    for k in range(repeats):
        ours.append(run_ours())
        lmp.append(run_lammps())
        ref = 0.5 * (lmp[-2]["steps_per_s"] + lmp[-1]["steps_per_s"])
        ratios.append(ours[-1]["steps_per_s"] / ref)
        print(f"  {label} {k + 1}/{repeats}: ours {ours[-1]['steps_per_s']:8.0f}, LAMMPS before/after "
              f"{lmp[-2]['steps_per_s']:.0f}/{lmp[-1]['steps_per_s']:.0f} -> ratio {ratios[-1]:.3f}", flush=True)
    return dict(lammps_runs=lmp, ours_runs=ours, ratios=ratios)


def summarize(ratios):
    x = np.asarray([r for r in ratios if r is not None], dtype=float)
    if len(x) == 0:
        return dict(n=0)
    boot = np.median(np.random.default_rng(0).choice(x, size=(10_000, len(x))), axis=1)
    return dict(n=len(x), median=float(np.median(x)), min=float(x.min()), max=float(x.max()),
                ci95=[float(q) for q in np.percentile(boot, [2.5, 97.5])])


def machine_info():
    info = C.machine_notes()
    info["nproc"] = int(subprocess.run(["nproc"], capture_output=True, text=True).stdout.strip() or 0)
    info["affinity"] = sorted(os.sched_getaffinity(0))
    try:
        info["git_commit"] = subprocess.run(["git", "-C", str(C.REPO), "rev-parse", "HEAD"], capture_output=True,
                                            text=True).stdout.strip()
        info["git_dirty"] = bool(subprocess.run(["git", "-C", str(C.REPO), "status", "--porcelain", "--",
                                                 "taichi_gran"], capture_output=True, text=True).stdout.strip())
    except OSError:
        pass
    for pkg in ("lammps", "mpich"):  # the wheels' versions, from their metadata folders
        found = sorted(C.LAMMPS_VENV.glob(f"lib/python3*/site-packages/{pkg}-*.dist-info"))
        info[f"{pkg}_wheel"] = found[-1].name[len(pkg) + 1:-len(".dist-info")] if found else None
    return info


def main_bench(args):
    t_start = time.perf_counter()
    if not C.lammps_available():
        sys.exit(f"LAMMPS not found in {C.LAMMPS_VENV} (set LAMMPS_VENV; see benchmarks/README.md)")
    cpus = sorted(os.sched_getaffinity(0))
    # every worker times the checkout this script belongs to, not an installed taichi_gran
    os.environ["PYTHONPATH"] = os.pathsep.join([str(C.REPO)] + [p for p in [os.environ.get("PYTHONPATH")] if p])
    core_a, core_b = args.cores if args.cores else cpus[:2]
    info = machine_info()
    info["loadavg_before"] = Path("/proc/loadavg").read_text().split()[:3]
    S = {k: int(args.steps * f) for k, f in STEPS_FACTOR.items()}
    res = dict(machine=info, args=vars(args), steps_per_run=S, cores=[core_a, core_b])
    print(f"cores A = {core_a}, B = {core_b}; steps per run {S}; warm-up {args.warmup} steps; "
          f"load average {' '.join(info['loadavg_before'])}", flush=True)
    with tempfile.TemporaryDirectory(prefix="bench_paired_") as tmp:
        work = Path(tmp)
        data = work / "state_n2500.data"
        prep = C.run_worker(B.SCRIPT, dict(kind="prepare", n=N, phi=PHI, warmup=2000, data=str(data)))
        res["prepare"] = prep
        workers = {"A": Ours("A", data, work, cpus=[core_a]), "B": Ours("B", data, work, cpus=[core_b]),
                   "split": Ours("split", data, work, threads=2, structure="split")}
        try:
            for w in workers.values():
                w.wait_compiled()
            res["taichi_gran"] = workers["A"].info["taichi_gran"]
            print(f"initial state written, workers compiled ({time.perf_counter() - t_start:.0f} s)", flush=True)

            # ---------------------------------------------------------------- 1. one core each, same moment
            pairs = []
            for k in range(args.repeats):
                for ours, lcpu in ((workers["A"], core_b), (workers["B"], core_a)):
                    p = one_core_pair(ours, lcpu, data, S["lmp_serial"], args.warmup, work)
                    pairs.append(p)
                    print(f"  one core {k + 1}/{args.repeats}: ours on {p['ours_cpu']} "
                          f"{p['ours_steps_per_s'] or 0:8.0f}, LAMMPS on {p['lammps_cpu']} "
                          f"{p['lammps']['steps_per_s']:8.0f} -> ratio "
                          f"{p['ratio'] or float('nan'):.3f}", flush=True)
            res["one_core"] = dict(pairs=pairs, summary=summarize([p["ratio"] for p in pairs]),
                                   summary_ours_on_A=summarize([p["ratio"] for p in pairs[0::2]]),
                                   summary_ours_on_B=summarize([p["ratio"] for p in pairs[1::2]]))

            # ---------------------------------------------------------------- 2. two cores, alternating
            def lmp_mpi2():
                return _lmp_record(Lammps("mpi2", data, S["lmp_mpi2"], args.warmup, work).result())

            def ours_split():
                w = workers["split"]
                w.prepare(args.warmup)
                w.go(S["tg_split"])
                return ours_record(w.result())

            two = alternate(lmp_mpi2, ours_split, args.repeats, "two cores")
            two["summary"] = summarize(two["ratios"])
            res["two_core"] = two

            # ---------------------------------------------------------------- 3. sweep shape, alternating
            def lmp_pair():
                runs = [Lammps("serial", data, S["lmp_serial"], args.warmup, work, cpus=[c]) for c in (core_a, core_b)]
                each = [_lmp_record(r.result()) for r in runs]
                slow = max(e["loop_time"] / e["steps"] for e in each)
                return dict(steps_per_s=2 / slow, each=each)

            def ours_pair():
                ws = (workers["A"], workers["B"])
                for w in ws:
                    w.prepare(args.warmup)
                for w in ws:  # released together
                    w.go(S["tg_serial"])
                each = [ours_record(w.result()) for w in ws]
                return dict(steps_per_s=2 / max(e["time"] / e["steps"] for e in each), each=each)

            sweep = alternate(lmp_pair, ours_pair, args.repeats, "sweep")
            sweep["summary"] = summarize(sweep["ratios"])
            res["sweep"] = sweep
        finally:
            for w in workers.values():
                w.close()
        res["lammps_version"] = C.parse_lammps_log(sorted(work.glob("log.*.lammps"))[0])["version"]
    info["loadavg_after"] = Path("/proc/loadavg").read_text().split()[:3]
    res["elapsed_s"] = time.perf_counter() - t_start
    md = report(res)
    print("\n" + md, flush=True)
    out = Path(args.out) if args.out else C.HERE / ("bench_paired_results_smoke" if args.quick
                                                    else "bench_paired_results")
    out.with_suffix(".json").write_text(json.dumps(res, indent=1, default=str) + "\n")
    out.with_suffix(".md").write_text(md)
    print(f"wrote {out.with_suffix('.md')} and .json ({res['elapsed_s']:.0f} s in all)")


def report(res):
    """The markdown summary: one row per comparison, then the per-pair ratios and the machine."""
    def med(xs):
        return C.median(list(xs))

    oc, tc, sw = res["one_core"], res["two_core"], res["sweep"]
    rows = []

    def row(label, s, ours_sps, lmp_sps, ours_cpu, lmp_cpu):
        if not s.get("n"):
            rows.append([label, "0", "-", "-", "-", "-", "-", "-"])
            return
        rows.append([label, str(s["n"]), f"{s['median']:.3f}", f"{s['min']:.3f}–{s['max']:.3f}",
                     f"{s['ci95'][0]:.3f}–{s['ci95'][1]:.3f}", f"{ours_sps:,.0f}", f"{lmp_sps:,.0f}",
                     f"{ours_cpu:.0f}% / {lmp_cpu:.0f}%"])

    row("one core each, same moment: ours serial 1 thread ÷ LAMMPS serial", oc["summary"],
        med(p["ours_steps_per_s"] for p in oc["pairs"]), med(p["lammps"]["steps_per_s"] for p in oc["pairs"]),
        med(p["ours_cpu_pct"] for p in oc["pairs"]), med(p["lammps"]["cpu_pct"] for p in oc["pairs"]))
    row("two cores, alternating: ours split ÷ LAMMPS mpiexec -np 2", tc["summary"],
        med(r["steps_per_s"] for r in tc["ours_runs"]), med(r["steps_per_s"] for r in tc["lammps_runs"]),
        med(r["cpu_pct"] for r in tc["ours_runs"]), med(r["cpu_pct"] for r in tc["lammps_runs"]))
    row("sweep, 2 side by side, alternating: ours ÷ LAMMPS (system-steps/s)", sw["summary"],
        med(r["steps_per_s"] for r in sw["ours_runs"]), med(r["steps_per_s"] for r in sw["lammps_runs"]),
        med(e["cpu_pct"] for r in sw["ours_runs"] for e in r["each"]),
        med(e["cpu_pct"] for r in sw["lammps_runs"] for e in r["each"]))
    hdr = ["comparison", "pairs", "ratio median", "min–max", "95 % CI of median", "ours steps/s (median)",
           "LAMMPS steps/s (median)", "CPU use per process ours / LAMMPS"]
    m = res["machine"]
    warn = sorted({w for p in oc["pairs"] for w in p["ours_warnings"]}
                  | {w for r in tc["ours_runs"] for w in r["warnings"]})
    fmt = lambda xs: " ".join(f"{x:.3f}" if x is not None else "-" for x in xs)  # noqa: E731
    lines = [f"# bench_paired.py ({time.strftime('%Y-%m-%d %H:%M')}, {res['elapsed_s']:.0f} s"
             + (", --quick: a smoke run, not a measurement" if res["args"]["quick"] else "") + ")", "",
             C.fmt_table(rows, hdr), "",
             f"Per pair: one core {fmt(p['ratio'] for p in oc['pairs'])} (ours on A, B, A, B, ...; medians "
             f"{oc['summary_ours_on_A'].get('median', float('nan')):.3f} with ours on A, "
             f"{oc['summary_ours_on_B'].get('median', float('nan')):.3f} on B); two cores {fmt(tc['ratios'])}; "
             f"sweep {fmt(sw['ratios'])}.", "",
             f"Steps per run: {res['steps_per_run']} after {res['args']['warmup']} warm-up steps; cores A, B = "
             f"{res['cores']}. Machine: nproc {m.get('nproc')}, {m.get('cpu')}; load average before "
             f"{' '.join(m['loadavg_before'])}, after {' '.join(m['loadavg_after'])} (1, 5, 15 min). "
             f"Python {m.get('python')}, Taichi {m.get('taichi')}, LAMMPS {res.get('lammps_version')} "
             f"(wheel {m.get('lammps_wheel')}, mpich {m.get('mpich_wheel')}); taichi_gran "
             f"{m.get('git_commit', '')[:10]}{' (modified)' if m.get('git_dirty') else ''}.", ""]
    if warn:
        lines += ["Warnings from our runs: " + "; ".join(warn), ""]
    return "\n".join(lines)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--worker"]:
        worker_server(json.loads(argv[1]))
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=60000,
                    help="timed steps of a LAMMPS serial run (~12 s on an idle core; other runs scale by "
                         f"{STEPS_FACTOR})")
    ap.add_argument("--warmup", type=int, default=2000, help="untimed steps at the start of every run")
    ap.add_argument("--repeats", type=int, default=6,
                    help="R: one-core pairs in each orientation, our runs in the alternating comparisons")
    ap.add_argument("--cores", type=int, nargs=2, metavar=("A", "B"), help="the two CPUs (default: the first two)")
    ap.add_argument("--out", help="output path without suffix (default benchmarks/bench_paired_results)")
    ap.add_argument("--quick", action="store_true", help="smoke run (~1 min): 4000 steps, 500 warm-up, R = 2; "
                                                         "writes bench_paired_results_smoke.*")
    args = ap.parse_args(argv)
    if args.quick:
        args.steps, args.warmup, args.repeats = 4000, 500, 2
    main_bench(args)


if __name__ == "__main__":
    main()
