"""Critical Δt of each integrator, measured by bisection, against the analytic limits.

Cases (all with ``integration.allow_unstable_dt: true``; a run is *unstable* if it stops with
SimulationError or its largest energy (kinetic + normal spring, ~50 samples) grows to more than
100× that of the same run at 0.25 × the analytic Δt):

(a) undamped contact (γ_n = 0, no drag, no drive). Two free disks cannot stay in contact (they
    bounce apart within one contact time, too few steps to see an instability), so the contact
    is kept persistent in a periodic ring of 4 small disks, each touching its two neighbours
    (overlap 0.05 d, alternating displacement ±0.001 d; the contacts never open while stable).
    Analytic: velocity-Verlet (and semi-implicit Euler, the same map) on a harmonic mode is
    stable for Δt < 2/ω_max. For two disks ω₀ = sqrt(k_n/m_eff) gives 2/ω₀ = 0.0324 (what
    ``stability_limits`` reports); in the ring each disk has two springs, ω_max = 2 sqrt(k_n/m)
    = √2 ω₀, so Δt_c = sqrt(m/k_n) = 0.0229. Rows for μ = 0 and μ = 1 (tangential spring and
    rotation excited too). The analytic value is computed generally as 2/sqrt(λ_max(M⁻¹K)) from
    the contact network's stiffness matrix K (normal Hookean Hessian + tangential spring acting
    on v_t and R ω, I = 0.4 m R²).
(b) drag alone: one disk moving at 0.05 with Stokes drag γ_v = 50, no contacts, no drive.
    Analytic with the half-step velocity (LAMMPS nve/sphere + viscous): v ← (1 − Δt γ_v/m) v per
    step, stable for Δt γ_v/m < 2, i.e. Δt < 2m/γ_v = 0.0209 (small) and 0.0575 (large).
(c) the dense N = 200, φ = 0.80 system of tests/data/lammps/initial_n200.data: (c1) contacts
    only (γ_n = 0, no drag, no drive, zero start velocities), analytic 2/ω_max of the packing's
    contact network; (c2) the paper's viscous parameters (μ = 1, γ_n = 0.5, γ_v = 50, F0 = 50),
    compared with the smallest of the network and drag limits.

Usage:
    .venv/bin/python benchmarks/stability.py            # ~2 min
    .venv/bin/python benchmarks/stability.py --quick
Outputs: benchmarks/stability.csv and the printed table.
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

DATA200 = C.REPO / "tests" / "data" / "lammps" / "initial_n200.data"
KN = 1000.0
KT = 2.0 / 7.0 * KN
INERTIA = 0.4
#: energy growth (vs a run at 0.25 x the analytic limit) that counts as unstable. A real instability grows
#: exponentially, so 100 vs 10 moves the result little, but 100 ignores the O(1) factors by which the energy
#: computed from the *reported* velocity differs near the limit (full-step for velocity-Verlet, half-step for
#: semi-implicit Euler).
GROWTH = 100.0


def sphere_mass(r):
    return 4.0 * math.pi / 3.0 * r ** 3


# ----------------------------------------------------------------------------- analytic
def network_limit(x, radius, box, friction, kn=KN, kt=KT):
    """2/ω_max of the linearised contact network (normal Hookean Hessian + tangential springs)."""
    import numpy as np

    x = np.asarray(x, float)
    n = len(x)
    m = sphere_mass(np.asarray(radius))
    L = np.asarray(box, float)
    ndof = 3 * n if friction else 2 * n
    K = np.zeros((ndof, ndof))
    for i in range(n):
        for j in range(i + 1, n):
            d = x[i] - x[j]
            d -= L * np.round(d / L)
            r = math.sqrt(d @ d)
            delta = radius[i] + radius[j] - r
            if delta <= 0:
                continue
            nv = d / r
            # Hessian of ½ k_n δ² in (x_i, x_j): k_n [n nᵀ − (δ/r)(I − n nᵀ)]
            h = kn * (np.outer(nv, nv) - (delta / r) * (np.eye(2) - np.outer(nv, nv)))
            ii, jj = [3 * i, 3 * i + 1] if friction else [2 * i, 2 * i + 1], \
                     [3 * j, 3 * j + 1] if friction else [2 * j, 2 * j + 1]
            K[np.ix_(ii, ii)] += h
            K[np.ix_(jj, jj)] += h
            K[np.ix_(ii, jj)] -= h
            K[np.ix_(jj, ii)] -= h
            if friction:  # ξ̇ = (v_i − v_j)·t − (R_i ω_i + R_j ω_j), t = ẑ × n
                b = np.zeros(ndof)
                t = np.array([-nv[1], nv[0]])
                b[3 * i:3 * i + 2] = t
                b[3 * j:3 * j + 2] = -t
                b[3 * i + 2] = -radius[i]
                b[3 * j + 2] = -radius[j]
                K += kt * np.outer(b, b)
    if friction:
        minv = np.concatenate([[1 / mi, 1 / mi, 1 / (INERTIA * mi * ri * ri)] for mi, ri in zip(m, radius)])
    else:
        minv = np.repeat(1 / m, 2)
    s = np.sqrt(minv)
    lam = np.linalg.eigvalsh(s[:, None] * K * s[None, :])
    return 2.0 / math.sqrt(lam.max())


# ----------------------------------------------------------------------------- one trial
def make_ring(path, overlap=0.05, u0=0.001, friction=False):
    import numpy as np

    from taichi_gran.lammps_io import write_data

    a = 1.0 - overlap
    n = 4
    x = np.array([[(k + 0.5) * a + (u0 if k % 2 == 0 else -u0), 2.0] for k in range(n)])
    v = np.zeros((n, 2))
    w = np.zeros(n)
    if friction:
        # excite the tangential spring through a uniform spin (ω² = 10 k_t/m for this mode). A transverse (y)
        # kick would instead trigger buckling: the compressed ring has negative transverse stiffness −k_n δ/r,
        # and rolling motion does not load the tangential spring, so it converts the stored compression
        # energy into motion at any Δt (seen: |v| 0.02 → 1.7).
        w[:] = 0.5
    write_data(path, x, np.full(n, 0.5), (0.0, 0.0), (n * a, 4.0), types=np.ones(n, int), v=v, omega=w,
               n_types=2, title="4-disk ring (stability.py)")
    return x, np.full(n, 0.5), (n * a, 4.0)


def make_single(path, species):
    from taichi_gran.lammps_io import write_data

    r = 0.5 if species == "small" else 0.7
    write_data(path, [[5.0, 5.0]], [r], (0.0, 0.0), (10.0, 10.0), types=[1 if species == "small" else 2],
               v=[[0.05, 0.0]], omega=[0.0], n_types=2, title="single disk with drag (stability.py)")


def energy(sim, kn=KN):
    """Kinetic (translation + rotation) + normal spring energy Σ ½ k_n δ² of the current state."""
    import numpy as np

    st = sim.state
    x, v, w, r = st.unwrapped_positions(), st.velocities(), st.angular_velocities(), st.radii()
    m = sphere_mass(r)
    ke = 0.5 * float((m * (v ** 2).sum(1)).sum() + (INERTIA * m * r * r * w * w).sum())
    L = np.asarray(st.box)
    d = x[:, None, :] - x[None, :, :]
    d -= L * np.round(d / L)
    dist = np.sqrt((d ** 2).sum(-1))
    ov = np.clip(r[:, None] + r[None, :] - dist, 0.0, None)
    np.fill_diagonal(ov, 0.0)
    return ke + 0.25 * kn * float((ov ** 2).sum())  # each pair counted twice


def trial(case, dt, integrator, data, nsteps):
    """Largest energy over the run (initial state included, ~50 samples), or inf on SimulationError."""
    from taichi_gran import Scene, Simulation, SimulationError

    k = max(1, round(1.0 / dt)) if case["drive"] else 1000
    omega = 2 * math.pi / (k * dt)  # a driving period must be a whole number of steps
    d = C.paper_scene_dict(data=str(data), dt=dt, integrator=integrator, allow_unstable=True, omega=omega,
                           mu=case["mu"], gamma_n=case["gamma_n"], drag=case["drag"],
                           F0=50.0 if case["drive"] else 0.0)
    if case.get("zero_velocity"):
        d["initial"]["velocity"] = "zero"
    sim = Simulation(Scene.from_dict(d))
    chunk = max(1, nsteps // 50)
    emax = energy(sim)
    try:
        done = 0
        while done < nsteps:
            c = min(chunk, nsteps - done)
            sim.advance(c)
            done += c
            emax = max(emax, energy(sim))
            if not math.isfinite(emax):
                return math.inf
    except SimulationError:
        return math.inf
    return emax


def bisect(case, integrator, data, analytic, rel_tol):
    """Largest stable Δt: stable = no SimulationError and max energy ≤ GROWTH × that of a run at 0.25 × analytic."""
    lo, hi = 0.25 * analytic, 2.5 * analytic
    n_at = lambda dt: case.get("nsteps") or int(math.ceil(case["t_run"] / dt))  # noqa: E731
    eref = trial(case, lo, integrator, data, n_at(lo))
    if not math.isfinite(eref):
        raise RuntimeError(f"{case['name']}: unstable at 0.25 x analytic ({lo:g})")
    stable = lambda dt: trial(case, dt, integrator, data, n_at(dt)) <= GROWTH * eref  # noqa: E731
    if stable(hi):
        return dict(measured=float("nan"), note=f"still stable at {hi:g}", trials=2)
    trials = 2
    while (hi - lo) / lo > rel_tol:
        mid = 0.5 * (lo + hi)
        trials += 1
        if stable(mid):
            lo = mid
        else:
            hi = mid
    return dict(measured=0.5 * (lo + hi), lo=lo, hi=hi, trials=trials, eref=eref)


def combined_limit(omega0, c):
    """VV (half-step velocity in damping) on ü = −ω₀² u − c u̇ is stable for h²ω₀² + 2hc < 4."""
    return (-c + math.sqrt(c * c + 4 * omega0 * omega0)) / (omega0 * omega0)


T_C0 = math.pi / math.sqrt(KN / (sphere_mass(0.5) / 2))  # undamped small–small contact time


def collision_heating(dts, nphase):
    """Energy ratio e² of an undamped head-on collision vs Δt, over impact phases (the gap at the start)."""
    import numpy as np

    from taichi_gran import Scene, Simulation
    from taichi_gran.lammps_io import write_data

    out = []
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "pair.data"
        for dt in dts:
            ratios = []
            for g in (np.arange(nphase) + 0.5) / nphase * dt + 0.01:  # relative speed 1: gap g closes in g
                write_data(p, [[6 - 0.5 - g / 2, 6.0], [6 + 0.5 + g / 2, 6.0]], [0.5, 0.5], (0.0, 0.0), (12.0, 12.0),
                           types=[1, 1], v=[[0.5, 0.0], [-0.5, 0.0]], omega=[0.0, 0.0], n_types=2)
                d = C.paper_scene_dict(data=str(p), dt=dt, allow_unstable=True, omega=2 * math.pi / (1000 * dt),
                                       mu=0.0, gamma_n=0.0, drag=0.0, F0=0.0)
                sim = Simulation(Scene.from_dict(d))
                sim.advance(int(math.ceil((0.03 + 3 * T_C0) / dt)))
                v = sim.state.velocities()
                ratios.append(float((v[1, 0] - v[0, 0]) ** 2))
            out.append(dict(dt=dt, ratios=ratios, mean=float(np.mean(ratios)), min=float(np.min(ratios)),
                            max=float(np.max(ratios))))
    return out


def make_jammed(path, tmp, phi=0.86):
    """The N = 200 packing compressed affinely from φ = 0.80 to ``phi`` (> φ_J ≈ 0.843), then relaxed
    with drag (no drive) so that a persistent contact network remains; written with zero velocities."""
    import numpy as np

    from taichi_gran import Scene, Simulation
    from taichi_gran.lammps_io import read_data, write_data

    d = read_data(DATA200)
    s = math.sqrt(d.packing_fraction / phi)
    comp = tmp / "compressed.data"
    write_data(comp, d.x * s, d.radius, (0.0, 0.0), tuple(d.box_length * s), types=d.types, n_types=2,
               v=np.zeros_like(d.v), omega=np.zeros_like(d.omega))
    sim = Simulation(Scene.from_dict(C.paper_scene_dict(data=str(comp), mu=0.0, F0=0.0, drag=50.0)))
    sim.advance(5000)
    C.write_state_as_lammps(sim, path, f"N=200 packing compressed to phi={phi}, relaxed (stability.py)")
    dd = read_data(path)
    return dd.x, dd.radius, tuple(dd.box_length)


def main(argv=None):
    import numpy as np

    from taichi_gran.lammps_io import read_data

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--rel-tol", type=float, default=1e-3)
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    rel_tol = 1e-2 if args.quick else args.rel_tol
    m_s, m_l = sphere_mass(0.5), sphere_mass(0.7)
    two_disk = 2.0 / math.sqrt(KN / (m_s / 2))
    nsteps_ab = 2000 if args.quick else 10000
    rows = []
    with tempfile.TemporaryDirectory(prefix="stability_") as tmp:
        tmp = Path(tmp)
        cases = []
        for fr in (False, True):
            p = tmp / f"ring_{int(fr)}.data"
            x, r, box = make_ring(p, friction=fr)
            an = network_limit(x, r, box, friction=fr)
            cases.append(dict(name=f"(a) 4-disk ring, γ_n = 0, μ = {int(fr)}", data=p, mu=float(fr), gamma_n=0.0,
                              drag=0.0, drive=False, analytic=an, nsteps=nsteps_ab,
                              formula=f"2/ω_max of the ring = sqrt(m/k_n) (two free disks: 2/ω₀ = {two_disk:.5f})"))
        for sp, m in (("small", m_s), ("large", m_l)):
            p = tmp / f"single_{sp}.data"
            make_single(p, sp)
            an = 2 * m / 50.0
            cases.append(dict(name=f"(b) one {sp} disk, drag γ_v = 50", data=p, mu=0.0, gamma_n=0.5, drag=50.0,
                              drive=False, analytic=an, nsteps=nsteps_ab, formula="Δt γ_v/m < 2", mass=m))
        jam = tmp / "jammed.data"
        xj, rj, boxj = make_jammed(jam, tmp)
        net_n = network_limit(xj, rj, boxj, friction=False)
        net_t = network_limit(xj, rj, boxj, friction=True)
        t_c = 2.0 if args.quick else 10.0
        for mu, an in ((0.0, net_n), (1.0, net_t)):
            cases.append(dict(name=f"(c1) N = 200 jammed (φ = 0.86), contacts only, γ_n = 0, μ = {int(mu)}", data=jam,
                              mu=mu, gamma_n=0.0, drag=0.0, drive=False, zero_velocity=True, analytic=an, t_run=t_c,
                              formula="2/ω_max of the relaxed packing's contact network"
                                      + (" (normal + tangential + rotation)" if mu else " (normal)")))
        omega0 = math.sqrt(KN / (m_s / 2))
        comb = combined_limit(omega0, 50.0 / m_s + 0.5)
        d = read_data(DATA200)
        net200 = network_limit(d.x, d.radius, tuple(d.box_length), friction=True)
        cases.append(dict(name="(c2) N = 200 (φ = 0.80), paper viscous (μ = 1, γ_n = 0.5, γ_v = 50, F0 = 50)",
                          data=DATA200, mu=1.0, gamma_n=0.5, drag=50.0, drive=True, analytic=comb, t_run=t_c,
                          formula=f"small–small pair with drag: h²ω₀² + 2h(γ_v/m + γ_n) < 4 (drag alone "
                                  f"{2 * m_s / 50:.5f}, pair alone {two_disk:.5f}, start-network {net200:.5f})"))
        for case in cases:
            for integ in ("velocity_verlet", "euler"):
                t0 = time.perf_counter()
                res = bisect(case, integ, case["data"], case["analytic"], rel_tol)
                row = dict(case=case["name"], integrator=integ, measured_dt=res["measured"],
                           analytic_dt=case["analytic"], ratio=res["measured"] / case["analytic"],
                           formula=case["formula"], trials=res["trials"], seconds=time.perf_counter() - t0,
                           note=res.get("note", ""))
                if "mass" in case:
                    row["measured_dt_gamma_over_m"] = res["measured"] * 50.0 / case["mass"]
                rows.append(row)
                print(f"{case['name']:66s} {integ:16s} measured {res['measured']:.5f}  analytic "
                      f"{case['analytic']:.5f}  ratio {row['ratio']:.4f}", flush=True)
    heat = collision_heating([0.004, 0.008, 0.012, 0.014, 0.016, 0.018, 0.02, 0.025, 0.03], 4 if args.quick else 16)
    table = [[r["case"], "VV" if r["integrator"] == "velocity_verlet" else "semi-impl. Euler",
              f"{r['measured_dt']:.5f}", f"{r['analytic_dt']:.5f}", f"{r['ratio']:.3f}",
              (f"Δt γ/m = {r['measured_dt_gamma_over_m']:.3f}; " if "measured_dt_gamma_over_m" in r else "")
              + r["formula"]] for r in rows]
    print("\n" + C.fmt_table(table, ["case", "integrator", "measured Δt_c", "analytic Δt_c", "measured/analytic",
                                     "analytic from"]))
    print("\n(d) two small disks, head-on, γ_n = 0 (exact e = 1): energy after/before a collision, over "
          f"{len(heat[0]['ratios'])} impact phases (initial gap uniform in one step of travel)")
    print(C.fmt_table([[f"{h['dt']:.3f}", f"{h['dt'] / T_C0:.2f}", f"{h['mean']:.4f}", f"{h['min']:.4f}",
                        f"{h['max']:.4f}"] for h in heat],
                      ["Δt", "Δt / t_c", "mean e²", "min e²", "max e²"]))
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with open(C.HERE / "stability.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    print(f"\nwrote {C.HERE / 'stability.csv'} ({time.perf_counter() - t_start:.0f} s)")


if __name__ == "__main__":
    main()
