"""Critical Δt of each integrator, measured by bisection, against the analytic limits.

Cases (all with ``integration.allow_unstable_dt: true``; a run is *unstable* if it stops with
SimulationError or its largest kinetic energy (translation + rotation, ~50 samples) grows to more
than 100× that of the same run at 0.25 × the analytic Δt):

(a) undamped contact (γ_n = 0, no drag, no drive). Two free disks cannot stay in contact (they
    bounce apart within one contact time, too few steps to see an instability), so the contacts
    are kept persistent: (a1) a periodic ring of 4 small disks, each touching its two neighbours
    (overlap 0.05 d, alternating displacement ±0.001 d), μ = 0; (a2) a compressed periodic
    triangular crystal of 16 small disks (6 contacts each), μ = 0 and μ = 1 (spins excited).
    Analytic: velocity-Verlet (and semi-implicit Euler, the same recurrence) on a harmonic mode is
    stable for Δt < 2/ω_max. For two disks ω₀ = sqrt(k_n/m_eff) gives 2/ω₀ = 0.0324 (what
    ``stability_limits`` reports); in the ring each disk has two springs, ω_max = 2 sqrt(k_n/m)
    = √2 ω₀, so Δt_c = sqrt(m/k_n) = 0.0229. In general 2/sqrt(λ_max(M⁻¹K)) from the contact
    network's stiffness matrix K (normal Hookean Hessian + tangential spring acting on v_t and
    R ω, I = 0.4 m R²).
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
#: kinetic-energy growth (vs a run at 0.25 x the analytic limit) that counts as unstable. A real instability
#: grows exponentially, so 100 vs 10 moves the result little, but 100 ignores the O(1) factors by which the
#: energy computed from the *reported* velocity differs near the limit (full-step for velocity-Verlet,
#: half-step for semi-implicit Euler).
GROWTH = 100.0
RELAX_STEPS = int(__import__("os").environ.get("RELAX_STEPS", "30000"))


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
def make_ring(path, overlap=0.05, u0=0.001):
    """4 small disks in a periodic row, each compressed against both neighbours, alternating ±u0.

    Only for μ = 0: the compressed row has negative transverse stiffness (−k_n δ/r), so any transverse
    motion buckles it; with friction, a spin breaks the symmetry through round-off and rolling motion
    (which does not load the tangential spring) releases the stored compression (seen: |v| 0.02 → 1.7
    at any Δt). The triangular crystal (:func:`make_crystal`) is the frictional test instead.
    """
    import numpy as np

    from taichi_gran.lammps_io import write_data

    a = 1.0 - overlap
    n = 4
    x = np.array([[(k + 0.5) * a + (u0 if k % 2 == 0 else -u0), 2.0] for k in range(n)])
    v = np.zeros((n, 2))
    w = np.zeros(n)
    write_data(path, x, np.full(n, 0.5), (0.0, 0.0), (n * a, 4.0), types=np.ones(n, int), v=v, omega=w,
               n_types=2, title="4-disk ring (stability.py)")
    return x, np.full(n, 0.5), (n * a, 4.0)


def make_crystal(path, nx=4, ny=4, overlap=0.01, friction=False, seed=3):
    """A periodic triangular crystal of small disks, compressed (6 contacts each, stable under compression),
    with small random displacements, velocities (and spins if ``friction``) to seed every mode."""
    import numpy as np

    from taichi_gran.lammps_io import write_data

    rng = np.random.default_rng(seed)
    a = 1.0 - overlap
    h = a * math.sqrt(3.0) / 2.0
    x = np.array([[(i + 0.5 + 0.5 * (j % 2)) * a, (j + 0.5) * h] for j in range(ny) for i in range(nx)])
    x += rng.uniform(-1e-4, 1e-4, x.shape)
    n = len(x)
    v = rng.normal(0.0, 1e-3, (n, 2))
    w = rng.normal(0.0, 1e-2, n) if friction else np.zeros(n)
    box = (nx * a, ny * h)
    write_data(path, x, np.full(n, 0.5), (0.0, 0.0), box, types=np.ones(n, int), v=v, omega=w, n_types=2,
               title="triangular crystal (stability.py)")
    return x, np.full(n, 0.5), box


def make_single(path, species):
    from taichi_gran.lammps_io import write_data

    r = 0.5 if species == "small" else 0.7
    write_data(path, [[5.0, 5.0]], [r], (0.0, 0.0), (10.0, 10.0), types=[1 if species == "small" else 2],
               v=[[0.05, 0.0]], omega=[0.0], n_types=2, title="single disk with drag (stability.py)")


def kinetic_energy(sim):
    """Kinetic energy, translation + rotation (I = 0.4 m R²), of the current state.

    Kinetic only: the static compression energy of the ring/crystal would hide an instability that the
    Coulomb cap saturates (seen in the frictional crystal: |ω| grows 0.01 → 1.4 at Δt = 1.02 × the limit,
    then sliding bounds it while the total energy hardly changes).
    """
    st = sim.state
    v, w, r = st.velocities(), st.angular_velocities(), st.radii()
    m = sphere_mass(r)
    return 0.5 * float((m * (v ** 2).sum(1)).sum() + (INERTIA * m * r * r * w * w).sum())


def trial(case, dt, integrator, data, nsteps):
    """Largest kinetic energy over the run (initial state included, ~50 samples), or inf on SimulationError."""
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
    emax = kinetic_energy(sim)
    try:
        done = 0
        while done < nsteps:
            c = min(chunk, nsteps - done)
            sim.advance(c)
            done += c
            emax = max(emax, kinetic_energy(sim))
            if not math.isfinite(emax):
                return math.inf
    except SimulationError:
        return math.inf
    return emax


def bisect(case, integrator, data, analytic, rel_tol):
    """Largest stable Δt: no SimulationError and max kinetic energy ≤ GROWTH × that of a run at 0.25 × analytic."""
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
    sim.advance(RELAX_STEPS)
    C.write_state_as_lammps(sim, path, f"N=200 packing compressed to phi={phi}, relaxed (stability.py)")
    dd = read_data(path)
    return dd.x, dd.radius, tuple(dd.box_length)


def main(argv=None):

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
        p = tmp / "ring.data"
        x, r, box = make_ring(p)
        an = network_limit(x, r, box, friction=False)
        cases.append(dict(name="(a1) 4-disk ring, γ_n = 0, μ = 0", data=p, mu=0.0, gamma_n=0.0, drag=0.0,
                          drive=False, analytic=an, nsteps=nsteps_ab,
                          formula=f"2/ω_max = sqrt(m/k_n) (two free disks: 2/ω₀ = {two_disk:.5f})"))
        for fr in (False, True):
            p = tmp / f"crystal_{int(fr)}.data"
            x, r, box = make_crystal(p, friction=fr)
            an = network_limit(x, r, box, friction=fr)
            cases.append(dict(name=f"(a2) 16-disk triangular crystal, γ_n = 0, μ = {int(fr)}", data=p, mu=float(fr),
                              gamma_n=0.0, drag=0.0, drive=False, analytic=an, nsteps=nsteps_ab,
                              formula="2/ω_max of the crystal's contact network"
                                      + (" (normal + tangential + rotation)" if fr else " (normal)")))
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
