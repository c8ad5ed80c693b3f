"""Regenerate the LAMMPS reference trajectories in this folder.

Run from the repository root with the LAMMPS venv's Python (LAMMPS is never needed by the
tests; see docs/lammps.md for the install)::

    python3 -m venv .lammps-venv && .lammps-venv/bin/pip install lammps mpich numpy
    .lammps-venv/bin/python tests/data/lammps/make_reference.py

What it does:

1. Builds the initial state (seed ``SEED``): N = 200 bidisperse disks (100 of R = 0.5,
   type 1, driven; 100 of R = 0.7, type 2), density 1, square periodic box at
   phi = sum(pi R^2)/L^2 = 0.80. Random placement, then NumPy steepest descent on a
   harmonic overlap energy until the largest overlap is below ``MAX_OVERLAP``; then random
   velocities (N(0, 0.3^2) per component) and spins (N(0, 0.5^2)). Written with
   ``taichi_gran.lammps_io.write_data`` to ``initial_n200.data``.
2. Runs ``in.reference.lmp`` (serial ``lmp``, one ``run`` command) for each case in
   ``CASES``, 2000 steps, dump every 100 steps at full precision.
3. Converts each dump to ``ref_<case>.npz`` (step, x_unwrapped, v, omega, f; id order)
   and writes ``ref_<case>.json`` (all parameters, the LAMMPS version, and the agreement
   of ``numpy_oracle.py`` with LAMMPS). Keeps the LAMMPS log as ``log_<case>.lammps`` and,
   for ``mu1``, the final state as LAMMPS wrote it (``final_mu1.data``, to test
   ``read_data`` on a genuine LAMMPS file).

Options: ``--reuse-initial`` keeps the existing ``initial_n200.data``; ``--lmp PATH``
selects the LAMMPS executable (default: the one inside the ``lammps`` wheel).
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[2]

SEED = 20240611
N_SMALL, N_LARGE = 100, 100
R_SMALL, R_LARGE = 0.5, 0.7
PHI = 0.80
MAX_OVERLAP = 2e-3
V_STD, W_STD = 0.3, 0.5

COMMON = dict(kn=1000.0, kt="NULL", kt_value=1000.0 * 2.0 / 7.0, gamma_n=0.5, dampflag=1,
              dt=0.001, skin=0.3, steps=2000, dump_every=100, omega_drive=2.0 * math.pi,
              drive="fix addforce 0.0 v_f 0.0 on type 1, v_f = F0*sin(2*PI*time)",
              inertia="fix nve/sphere default: I = 0.4 m R^2",
              mass="atom_style sphere: m = 4/3 pi R^3 rho, rho = 1")
CASES = {
    "mu1": dict(mu=1.0, gamma_t=0.0, gamma_v=50.0, f0=50.0),
    "mu1_gt": dict(mu=0.5, gamma_t=2.0, gamma_v=5.0, f0=20.0),
    "mu0": dict(mu=0.0, gamma_t=0.0, gamma_v=50.0, f0=50.0),
}


def _load(name, path):
    """Import a module from a file (avoids importing the taichi_gran package / Taichi)."""
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


lammps_io = _load("lammps_io", REPO / "taichi_gran" / "lammps_io.py")
numpy_oracle = _load("numpy_oracle", HERE / "numpy_oracle.py")


# ----------------------------------------------------------------------------- initial state

def build_initial(path):
    """Random bidisperse packing at phi = 0.80 with small overlaps, random v and omega."""
    rng = np.random.default_rng(SEED)
    n = N_SMALL + N_LARGE
    radius = np.r_[np.full(N_SMALL, R_SMALL), np.full(N_LARGE, R_LARGE)]
    types = np.r_[np.ones(N_SMALL, np.int64), np.full(N_LARGE, 2, np.int64)]
    L = math.sqrt(float(np.sum(np.pi * radius**2)) / PHI)
    x = rng.uniform(0.0, L, (n, 2))
    radsum = radius[:, None] + radius[None, :]
    np.fill_diagonal(radsum, 0.0)
    for it in range(200000):
        d = x[:, None, :] - x[None, :, :]
        d -= L * np.round(d / L)
        r = np.sqrt((d**2).sum(-1))
        np.fill_diagonal(r, 1.0)
        ov = np.clip(radsum - r, 0.0, None)
        if ov.max() < MAX_OVERLAP:
            break
        x += 0.2 * ((ov / r)[:, :, None] * d).sum(1)
        x %= L
    else:
        raise RuntimeError("relaxation did not converge")
    x = np.where(x >= L, x - L, x)
    v = rng.normal(0.0, V_STD, (n, 2))
    omega = rng.normal(0.0, W_STD, n)
    lammps_io.write_data(path, x, radius, (0.0, 0.0), (L, L), types=types, density=1.0,
                         v=v, omega=omega, n_types=2,
                         title=f"taichi_gran LAMMPS reference: N={n} bidisperse disks, phi={PHI}, "
                               f"seed={SEED} (make_reference.py)")
    print(f"initial state: {it} descent iterations, max overlap {ov.max():.2e}, "
          f"{int((ov > 0).sum() // 2)} overlapping pairs, L = {L!r}")


# ----------------------------------------------------------------------------- LAMMPS

def find_lmp():
    import lammps  # noqa: F401 (the wheel ships the executable next to the module)
    return str(Path(lammps.__file__).parent / "lmp")


def run_lammps(lmp, case, prm, workdir, data_path):
    dump = workdir / f"dump_{case}.txt"
    log = workdir / f"log_{case}.lammps"
    final = workdir / f"final_{case}.data"
    variables = dict(data=data_path.name, dump=dump.name, final=final.name, mu=repr(prm["mu"]),
                     gt=repr(prm["gamma_t"]), gv=repr(prm["gamma_v"]), f0=repr(prm["f0"]),
                     nsteps=str(COMMON["steps"]), every=str(COMMON["dump_every"]))
    shutil.copy(HERE / "in.reference.lmp", workdir / "in.reference.lmp")
    cmd = [lmp, "-nocite", "-in", "in.reference.lmp", "-log", log.name,
           "-screen", "none"]
    for k, val in variables.items():
        cmd += ["-var", k, val]
    env = dict(os.environ)
    env["LD_LIBRARY_PATH"] = os.pathsep.join(
        [str(Path(sys.prefix) / "lib"), env.get("LD_LIBRARY_PATH", "")]).rstrip(os.pathsep)
    env["OMP_NUM_THREADS"] = "1"
    subprocess.run(cmd, check=True, env=env, cwd=workdir)
    return dump, log, final, cmd


def parse_dump(path):
    """Custom text dump -> dict of (S, N, ...) arrays in id order."""
    steps, frames = [], []
    with open(path) as fh:
        lines = fh.read().splitlines()
    i = 0
    while i < len(lines):
        assert lines[i].startswith("ITEM: TIMESTEP"), lines[i]
        steps.append(int(lines[i + 1]))
        n = int(lines[i + 3])
        cols = lines[i + 8].split()[2:]
        rows = [ln.split() for ln in lines[i + 9:i + 9 + n]]
        frames.append({c: np.array([r[k] for r in rows], dtype=np.int64 if c in
                                   ("id", "ix", "iy") else np.float64)
                       for k, c in enumerate(cols)})
        i += 9 + n
    for fr in frames:
        assert np.all(np.diff(fr["id"]) > 0)
    stack = {c: np.stack([fr[c] for fr in frames]) for c in frames[0]}
    return np.array(steps, dtype=np.int64), stack


def lammps_version(log):
    first = Path(log).read_text().splitlines()[0]
    m = re.match(r"LAMMPS \((.*)\)", first)
    return m.group(1) if m else first


def count_rebuilds(log):
    m = re.search(r"Neighbor list builds = (\d+)", Path(log).read_text())
    return int(m.group(1)) if m else None


# ----------------------------------------------------------------------------- main

def compare(ref, out):
    res = {}
    for s in (100, 300, 1000, 2000):
        if s not in ref["step"]:
            continue
        a = int(np.searchsorted(ref["step"], s))
        b = int(np.searchsorted(out["step"], s))
        dx = np.abs(out["x_unwrapped"][b] - ref["x_unwrapped"][a]).max()
        rel = {k: float(np.abs(out[k][b] - ref[k][a]).max() / np.abs(ref[k][a]).max())
               for k in ("v", "omega", "f")}
        res[str(s)] = dict(max_abs_dx=float(dx), **{f"max_rel_d{k}": val for k, val in rel.items()})
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reuse-initial", action="store_true")
    ap.add_argument("--lmp", default=None)
    ap.add_argument("--cases", nargs="*", default=list(CASES))
    args = ap.parse_args(argv)

    data_path = HERE / "initial_n200.data"
    if not (args.reuse_initial and data_path.exists()):
        build_initial(data_path)
    state = lammps_io.read_data(data_path)
    lmp = args.lmp or find_lmp()

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        # copy so that the run does not depend on the path (and the data file stays read-only)
        shutil.copy(data_path, tmp / data_path.name)
        for case in args.cases:
            prm = CASES[case]
            dump, log, final, cmd = run_lammps(lmp, case, prm, tmp, tmp / data_path.name)
            steps, d = parse_dump(dump)
            L = state.box_length
            ref = dict(step=steps,
                       x_unwrapped=np.stack([d["x"] + d["ix"] * L[0], d["y"] + d["iy"] * L[1]], -1),
                       v=np.stack([d["vx"], d["vy"]], -1), omega=d["omegaz"],
                       f=np.stack([d["fx"], d["fy"]], -1))
            assert np.array_equal(d["id"][0], state.ids)
            np.savez_compressed(HERE / f"ref_{case}.npz", **ref)
            shutil.copy(log, HERE / f"log_{case}.lammps")
            if case == "mu1" and final.exists():
                shutil.copy(final, HERE / "final_mu1.data")

            params = numpy_oracle.Params(mu=prm["mu"], gamma_t=prm["gamma_t"],
                                         gamma_v=prm["gamma_v"], f0=prm["f0"])
            out = numpy_oracle.run(state, params, COMMON["steps"], COMMON["dump_every"])
            agree = compare(ref, out)
            meta = dict(case=case, **COMMON, **prm, n_atoms=state.n, box_length=float(L[0]),
                        phi=state.packing_fraction, seed=SEED,
                        lammps_version=lammps_version(log),
                        lammps_neighbor_builds=count_rebuilds(log),
                        pair_style=f"gran/hooke/history 1000.0 NULL 0.5 {prm['gamma_t']!r} "
                                   f"{prm['mu']!r} 1",
                        fixes=["nve/sphere", f"viscous {prm['gamma_v']!r}",
                               f"addforce 0.0 v_f 0.0 (type 1), v_f = {prm['f0']!r}*sin(2*PI*time)",
                               "enforce2d"],
                        input="in.reference.lmp", initial="initial_n200.data",
                        lammps_vars={cmd[k + 1]: cmd[k + 2] for k in range(len(cmd))
                                     if cmd[k] == "-var" and cmd[k + 1] not in ("data", "dump", "final")},
                        arrays="step (S,), x_unwrapped (S,N,2) = x + image*L, v (S,N,2), "
                               "omega (S,N) = omegaz, f (S,N,2) total force; id order",
                        numpy_oracle=dict(agreement=agree, contact_evaluations=out["n_contacts"],
                                          capped_evaluations=out["n_capped"],
                                          capped_fraction=out["n_capped"] / max(out["n_contacts"], 1),
                                          neighbor_builds=out["n_rebuilds"]))
            (HERE / f"ref_{case}.json").write_text(json.dumps(meta, indent=2) + "\n")
            print(f"{case}: LAMMPS {meta['lammps_version']}; oracle |dx| at 1000 = "
                  f"{agree['1000']['max_abs_dx']:.2e}, at 2000 = {agree['2000']['max_abs_dx']:.2e}; "
                  f"capped {out['n_capped']}/{out['n_contacts']} contact evaluations; "
                  f"neighbour builds LAMMPS {meta['lammps_neighbor_builds']} / oracle "
                  f"{out['n_rebuilds']}")


if __name__ == "__main__":
    main()
