"""Shared helpers for the benchmark scripts (scenes, LAMMPS invocation, subprocess workers).

Only the public taichi_gran API is used (Scene, Simulation, SimulationError, sim.advance,
sim.rebuilds, sim.wall_time, sim.state, taichi_gran.lammps_io), so the scripts keep working
while the engine changes underneath them.
"""
from __future__ import annotations

import json
import math
import os
import re
import resource
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
LAMMPS_VENV = Path(os.environ.get("LAMMPS_VENV", REPO / ".lammps-venv"))
PAPER = dict(kn=1000.0, gamma_n=0.5, gamma_t=0.0, mu=1.0, F0=50.0, gamma_v=50.0, dt=0.001, skin=0.3)


# ----------------------------------------------------------------------------- scenes
def paper_scene_dict(n=2500, phi=0.82, mu=1.0, drag=50.0, F0=50.0, dt=0.001, precision="float64",
                     integrator="velocity_verlet", threads=1, data=None, seed=1, plate=False, skin=0.3,
                     gamma_n=0.5, allow_unstable=False, omega=2 * math.pi, structure=None):
    """The paper's viscous system as a scene mapping (a LAMMPS data file as initial state if ``data``).

    ``drag`` and ``plate`` may be one value for both species or a pair (small, large).
    """
    ds, dl = (drag, drag) if not isinstance(drag, (list, tuple)) else drag
    ps, pl = (plate, plate) if not isinstance(plate, (list, tuple)) else plate
    d = {
        "name": "bench",
        "system": {"n": n, "phi": phi, "seed": seed},
        "species": [{"name": "small", "radius": 0.5, "fraction": 0.5, "driven": True, "drag": ds,
                     "plate": bool(ps)},
                    {"name": "large", "radius": 0.7, "fraction": 0.5, "driven": False, "drag": dl,
                     "plate": bool(pl)}],
        "contact": {"kn": 1000.0, "gamma_n": gamma_n, "gamma_t": 0.0, "mu": mu},
        "drive": {"F0": F0, "omega": omega},
        "integration": {"dt": dt, "skin": skin, "precision": precision, "integrator": integrator,
                        "allow_unstable_dt": bool(allow_unstable)},
        "engine": {"threads": threads},
        "output": {"checkpoint": False},
    }
    if ps or pl:
        d["plate"] = {}
    if structure is not None:  # engine.structure (serial/parallel), where this version of the engine has it
        d["engine"]["structure"] = structure
    if data is not None:  # the data file sets N, the box and the particles: no system keys (they are refused)
        d["initial"] = {"source": "lammps", "path": str(data), "velocity": "keep"}
        del d["system"]
    return d


def write_state_as_lammps(sim, path, title):
    """Write a Simulation's state (id order, wrapped x + image flags, v, ω) as a LAMMPS data file."""
    import numpy as np

    from taichi_gran.lammps_io import write_data

    st = sim.state

    def by_id(a):
        out = np.empty_like(a)
        out[st.tag] = a
        return out

    dens = np.array([sim.scene["species"][k]["density"] for k in st.species_by_id()])
    write_data(path, by_id(st.x.astype(np.float64)), st.radii(), (0.0, 0.0), st.box,
               types=st.species_by_id() + 1, density=dens, image=by_id(st.image.astype(np.int64)),
               v=st.velocities(), omega=st.angular_velocities(), n_types=len(sim.scene["species"]),
               title=title)


def state_bytes(state):
    """Sum of nbytes of every NumPy array held by the State (dynamic + static arrays)."""
    import numpy as np

    return int(sum(v.nbytes for v in vars(state).values() if isinstance(v, np.ndarray)))


def cpu_seconds():
    """User + system CPU seconds of this process so far (all threads)."""
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


def engine_has(key):
    """Whether this version of the engine's scene schema has ``engine.<key>``.

    Reads taichi_gran/scene.py on its own (no Taichi import), so that this process stays small: a child
    forked from it counts the parent's pages in its peak RSS until it execs (LAMMPS rows would show ~100 MiB).
    """
    import importlib.util

    spec = importlib.util.spec_from_file_location("_tg_scene_probe", REPO / "taichi_gran" / "scene.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look the module up
    try:
        spec.loader.exec_module(mod)
    finally:
        sys.modules.pop(spec.name, None)
    return key in getattr(mod, "ENGINE", {})


def loadavg():
    try:
        return float(Path("/proc/loadavg").read_text().split()[0])
    except OSError:
        return float("nan")


def peak_rss_mib():
    """Peak resident set size of this process in MiB (Linux ru_maxrss is in KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


# ----------------------------------------------------------------------------- LAMMPS
def lammps_paths():
    lmp = LAMMPS_VENV / "lib" / "python3.11" / "site-packages" / "lammps" / "lmp"
    if not lmp.exists():
        cands = sorted(LAMMPS_VENV.glob("lib/python3*/site-packages/lammps/lmp"))
        lmp = cands[0] if cands else lmp
    return lmp, LAMMPS_VENV / "bin" / "mpiexec"


def lammps_available():
    lmp, _ = lammps_paths()
    return lmp.exists()


def lammps_env(omp_threads=1):
    env = dict(os.environ)
    env["LD_LIBRARY_PATH"] = os.pathsep.join([str(LAMMPS_VENV / "lib"), env.get("LD_LIBRARY_PATH", "")]).rstrip(
        os.pathsep)
    env["OMP_NUM_THREADS"] = str(omp_threads)
    return env


LAMMPS_INPUT = """# taichi_gran benchmark: the paper's viscous system, from a data file written by taichi_gran
units           lj
dimension       2
boundary        p p p
atom_style      sphere
comm_modify     vel yes
read_data       {data}
neighbor        {skin} bin
neigh_modify    every 1 delay 0 check yes
timestep        {dt}
pair_style      gran/hooke/history {kn} NULL {gamma_n} 0.0 {mu} 1
pair_coeff      * *
group           driven type 1
variable        f equal {F0}*sin(2*PI*time)
fix             integ all nve/sphere
fix             drag all viscous {gamma_v}
fix             drive driven addforce 0.0 v_f 0.0
fix             twod all enforce2d
thermo          {thermo}
timer           timeout {timeout} every 100
{warmup_run}run             {nsteps}
"""


#: wall-clock cap of one LAMMPS run (s): `-sf omp` with 2 threads on a machine whose other core is busy
#: slowed to ~60 steps/s (spinning threads waiting at barriers); the run then stops early and its rate is
#: computed from the steps it did ("Loop time ... for N steps").
LAMMPS_TIMEOUT_S = 60


def write_lammps_input(path, data, nsteps, mu=1.0, F0=50.0, gamma_v=50.0, dt=0.001, skin=0.3, kn=1000.0,
                       gamma_n=0.5, timeout=None, warmup=0):
    """``warmup`` > 0: a first ``run warmup`` before the timed run (parse_lammps_log reads the last Loop time)."""
    warmup_run = f"run             {warmup}\n" if warmup else ""
    Path(path).write_text(LAMMPS_INPUT.format(data=data, skin=skin, dt=dt, kn=kn, gamma_n=gamma_n, mu=mu, F0=F0,
                                              gamma_v=gamma_v, nsteps=nsteps, thermo=max(nsteps, 1),
                                              timeout=int(timeout or LAMMPS_TIMEOUT_S), warmup_run=warmup_run))


def lammps_command(mode, infile, logfile):
    """argv and OMP thread count for 'serial', 'omp2' (-sf omp -pk omp 2) or 'mpi2' (mpiexec -np 2)."""
    lmp, mpiexec = lammps_paths()
    base = [str(lmp), "-nocite", "-screen", "none", "-in", str(infile), "-log", str(logfile)]
    if mode == "serial":
        return base, 1
    if mode == "omp2":
        return base + ["-sf", "omp", "-pk", "omp", "2"], 2
    if mode == "mpi2":
        return [str(mpiexec), "-np", "2"] + base, 1
    raise ValueError(mode)


def start_lammps(mode, infile, logfile, cwd, cpus=None):
    """Start LAMMPS; ``cpus``: pin it (and every process it starts) to these CPUs."""
    argv, nthr = lammps_command(mode, infile, logfile)
    pin = (lambda: os.sched_setaffinity(0, cpus)) if cpus else None
    return subprocess.Popen(argv, cwd=cwd, env=lammps_env(nthr), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, preexec_fn=pin)


def wait_rusage(proc):
    """Wait for a child and return (returncode, peak RSS in MiB of it or its largest descendant)."""
    _, status, ru = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    return proc.returncode, ru.ru_maxrss / 1024.0


def parse_lammps_log(logfile):
    """Loop time, steps, procs, threads, neighbour builds, timing breakdown, memory (MiB/rank)."""
    text = Path(logfile).read_text()
    loops = re.findall(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", text)
    if not loops:
        raise RuntimeError(f"{logfile}: no 'Loop time' line (LAMMPS failed?)\n{text[-2000:]}")
    t, procs, steps, atoms = loops[-1]
    out = dict(loop_time=float(t), procs=int(procs), steps=int(steps), atoms=int(atoms))
    m = re.search(r"^LAMMPS \((.+?)\)", text, flags=re.M)
    out["version"] = m.group(1) if m else None
    m = re.findall(r"Neighbor list builds = (\d+)", text)
    out["rebuilds"] = int(m[-1]) if m else None
    m = re.findall(r"Per MPI rank memory allocation \(min/avg/max\) = ([0-9.]+) \| ([0-9.]+) \| ([0-9.]+) Mbytes",
                   text)
    out["mem_per_rank_mb"] = float(m[-1][2]) if m else None
    m = re.search(r"(\d+) OpenMP thread\(s\) per MPI task", text)
    out["omp_threads"] = int(m.group(1)) if m else 1
    br = {}
    for name in ("Pair", "Neigh", "Comm", "Output", "Modify", "Other"):
        mm = re.findall(rf"^{name}\s*\|.*\|\s*([0-9.]+)\s*$", text, flags=re.M)
        if mm:
            br[name] = float(mm[-1])
    out["breakdown_pct"] = br
    m = re.findall(r"([0-9.]+)% CPU use with", text)
    out["cpu_pct"] = float(m[-1]) if m else None
    return out


# ----------------------------------------------------------------------------- workers
def run_worker(script, args, timeout=1800, stdin_text=None):
    """Run ``python script --worker ...`` in a fresh process; return the JSON it prints last."""
    cmd = [sys.executable, str(script), "--worker", json.dumps(args)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, input=stdin_text)
    if p.returncode != 0:
        raise RuntimeError(f"worker {args.get('kind')} failed (rc {p.returncode}):\n{p.stderr[-4000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def start_worker(script, args, stderr=subprocess.PIPE):
    """``stderr``: a file for long-lived workers (a PIPE nobody reads blocks the worker once full)."""
    cmd = [sys.executable, str(script), "--worker", json.dumps(args)]
    return subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=stderr, text=True)


def emit(obj):
    print(json.dumps(obj), flush=True)


def median(xs):
    xs = [x for x in xs if x is not None and not (isinstance(x, float) and math.isnan(x))]
    return statistics.median(xs) if xs else float("nan")


def spread(xs):
    """(min, max) / median - 1 in percent, as a rough noise indicator."""
    xs = [x for x in xs if x is not None]
    if len(xs) < 2:
        return 0.0
    m = statistics.median(xs)
    return 100.0 * (max(xs) - min(xs)) / m


def fmt_table(rows, headers):
    """A Markdown table (also readable on a terminal)."""
    cols = [[str(h)] + [str(r[i]) for r in rows] for i, h in enumerate(headers)]
    w = [max(len(c) for c in col) for col in cols]
    line = lambda cells: "| " + " | ".join(str(c).ljust(w[i]) for i, c in enumerate(cells)) + " |"
    out = [line(headers), "|" + "|".join("-" * (x + 2) for x in w) + "|"]
    out += [line(r) for r in rows]
    return "\n".join(out)


def machine_notes():
    import platform

    info = {"python": platform.python_version(), "cpus": os.cpu_count()}
    try:
        for ln in Path("/proc/cpuinfo").read_text().splitlines():
            if ln.startswith("model name"):
                info["cpu"] = ln.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        info["loadavg_at_start"] = Path("/proc/loadavg").read_text().split()[:3]
    except OSError:
        pass
    try:
        from importlib.metadata import version

        info["taichi"] = version("taichi")
    except Exception:  # noqa: BLE001
        pass
    return info
