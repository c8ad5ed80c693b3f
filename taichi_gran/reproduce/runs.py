"""What ``taichi-gran reproduce`` runs for each figure, and running it.

The run table (:data:`FIG_RUNS`: which shipped scenes, one run or a series, in which folder), the shipped and
``--quick`` scenes, and making every run complete: a missing run is run, an unfinished one continued from its
checkpoint, a complete one skipped (a series goes through the Dask sweep of :mod:`taichi_gran.sweep`).
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

from ..scene import Scene, SceneError

log = logging.getLogger(__name__)

QUICK_N = 80  # disks in --quick mode
QUICK_CYCLES = 12  # driving periods in --quick mode


# ------------------------------------------------------------------------------------ what to run
@dataclass(frozen=True)
class Runs:
    """One run (``settings`` empty) or one sweep of a shipped scene, in ``<out>/<folder>``."""

    scene: str
    folder: str
    settings: dict = field(default_factory=dict)


#: μ_s m_s g, the sliding threshold of the paper's small disk (μ_s = 1, R = 0.5, ρ = g = 1): the surface system's
#: drives are multiples of it (rounded to 6 digits, as the run labels spell them).
MU_S_M_S_G = 4.0 / 3.0 * math.pi * 0.5**3


def _mu_m_g(k: float) -> float:
    return round(k * MU_S_M_S_G, 6)


FIG_RUNS: dict[str, list[Runs]] = {
    "fig2": [Runs("viscous_phi082_mu0", "fig2")],
    "fig3": [Runs("viscous_phi082_mu1", "fig3")],
    "fig4": [Runs("surface_fig4_phi0825", "fig4", {"drive.F0": [_mu_m_g(2), _mu_m_g(4), _mu_m_g(8)]})],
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

# The stripe map (REPRODUCTION.md claim 5): the excursion A = F0/(ω √(γ_v² + m²ω²)) scanned by F0 and by ω, at four
# φ, for the two readings of the paper's drag (γ_v on every disk, or m γ_v: 26.18 on the small, 71.84 on the large
# disks). ω = 8π needs Δt = 0.0025 (a whole number of steps per period). Order: cheapest and most telling first.
_PI = 3.141592653589793
_BEST = {"drive.omega": [16 * _PI], "integration.dt": [0.00125], "system.phi": [0.80]}
STRIPE_MAP_BEST_POINT_RUNS = [
    Runs("stripe_map", "stripe_map/omega_16pi_seeds", {"drive.omega": [16 * _PI], "integration.dt": [0.00125],
                                                       "drive.F0": [200, 250], "system.phi": [0.775, 0.80],
                                                       "system.seed": [2, 3]}),
    Runs("stripe_map", "stripe_map/best_mu03", {**_BEST, "drive.F0": [250], "contact.mu": [0.3],
                                                "system.seed": [1, 2, 3]}),
    Runs("stripe_map", "stripe_map/best_gamma10", {**_BEST, "drive.F0": [125, 250], "species.small.drag": [10.0],
                                                   "species.large.drag": [10.0], "system.seed": [1, 2, 3]}),
    Runs("stripe_map", "stripe_map/best_box_2to1", {**_BEST, "drive.F0": [250], "system.aspect": [2.0],
                                                    "system.seed": [1, 2]}),
    Runs("stripe_map", "stripe_map/best_n10000", {**_BEST, "drive.F0": [250], "system.n": [10000]}),
    Runs("stripe_map", "stripe_map/best_long", {**_BEST, "drive.F0": [250], "output.cycles": [20000],
                                                "system.seed": [1, 2]}),
    # the third seed of each test at the most band-like point (issue 17: >= 3 seeds wherever the order is not plain)
    Runs("stripe_map", "stripe_map/best_box_2to1_seed3", {**_BEST, "drive.F0": [250], "system.aspect": [2.0],
                                                          "system.seed": [3]}),
    Runs("stripe_map", "stripe_map/best_long_seed3", {**_BEST, "drive.F0": [250], "output.cycles": [20000],
                                                      "system.seed": [3]}),
    Runs("stripe_map", "stripe_map/best_n10000_seeds", {**_BEST, "drive.F0": [250], "system.n": [10000],
                                                        "system.seed": [2, 3]}),
    # seeds 2-3 of the two single-seed "mixed" points whose slab counts lie outside the random band
    Runs("stripe_map", "stripe_map/mixed_slab_seeds_4pi", {"drive.omega": [4 * _PI], "drive.F0": [100],
                                                           "system.phi": [0.75], "system.seed": [2, 3]}),
    Runs("stripe_map", "stripe_map/mixed_slab_seeds_2pi", {"drive.F0": [100], "system.phi": [0.70],
                                                           "system.seed": [2, 3]}),
    Runs("stripe_map", "stripe_map/omega_8pi_seeds", {"drive.omega": [8 * _PI], "integration.dt": [0.0025],
                                                      "drive.F0": [200, 250], "system.phi": [0.75, 0.775, 0.80],
                                                      "system.seed": [2, 3]}),
]
STRIPE_MAP_RUNS = [
    Runs("stripe_map", "stripe_map/omega_2pi", {"drive.F0": [50, 100, 150, 200, 250],
                                                "system.phi": [0.70, 0.75, 0.775, 0.80]}),
    # F0 = 75 (A = 0.24 d): between the absorbing F0 = 50 and the active F0 = 100 at φ = 0.775 (claim 4's plateau)
    Runs("stripe_map", "stripe_map/omega_2pi_F75", {"drive.F0": [75], "system.phi": [0.70, 0.75, 0.775, 0.80]}),
    Runs("stripe_map", "stripe_map/omega_4pi", {"drive.omega": [4 * _PI], "drive.F0": [100, 200, 250],
                                                "system.phi": [0.775]}),
    Runs("stripe_map", "stripe_map/omega_8pi", {"drive.omega": [8 * _PI], "integration.dt": [0.0025],
                                                "drive.F0": [200, 250], "system.phi": [0.775]}),
    # added after the first pass: the most band-like runs were at omega = 8 pi (Q2 = 0.21-0.24, a1 up to 0.99, slab
    # anisotropy +0.22): higher phi there, and omega = 16 pi (dt = 0.00125: 100 steps a period)
    Runs("stripe_map", "stripe_map/omega_8pi_phi", {"drive.omega": [8 * _PI], "integration.dt": [0.0025],
                                                    "drive.F0": [200, 250], "system.phi": [0.75, 0.80]}),
    Runs("stripe_map", "stripe_map/omega_16pi", {"drive.omega": [16 * _PI], "integration.dt": [0.00125],
                                                 "drive.F0": [200, 250], "system.phi": [0.775, 0.80]}),
    Runs("stripe_map", "stripe_map/mass_drag", {"species.small.drag": [26.18], "species.large.drag": [71.84],
                                                "drive.F0": [50, 100, 150, 200], "system.phi": [0.75, 0.775, 0.80]}),
    Runs("stripe_map", "stripe_map/omega_pi", {"drive.omega": [_PI], "drive.F0": [50, 100, 150, 200],
                                               "system.phi": [0.75, 0.775, 0.80]}),
    # the finite box at the most band-like points of the first pass (phi = 0.80, F0 = 75 and 100: Q2 = 0.2):
    # a 2:1 box (long along the drive, where bands are modulated) and N = 10^4 (L = 122 d)
    Runs("stripe_map", "stripe_map/box_2to1", {"drive.F0": [75, 100], "system.phi": [0.80], "system.aspect": [2.0]}),
    Runs("stripe_map", "stripe_map/n10000", {"drive.F0": [75, 100], "system.phi": [0.80], "system.n": [10000]}),
    # seeds 2 and 3 where the first seed demixes (isotropic domains at F0 >= 75, phi >= 0.75 in the first pass);
    # phi = 0.80 first (its band lean, Q2 = 0.15-0.20, is what another seed could overturn)
    Runs("stripe_map", "stripe_map/omega_2pi_seeds", {"drive.F0": [75, 100, 150, 200],
                                                      "system.phi": [0.80], "system.seed": [2, 3]}),
    Runs("stripe_map", "stripe_map/omega_2pi_seeds_phi", {"drive.F0": [75, 100, 150, 200],
                                                          "system.phi": [0.75, 0.775], "system.seed": [2, 3]}),
    # added in the third pass: the band-like micro-order of omega = 8 pi and 16 pi (Q2 up to 0.37, slab anisotropy
    # up to +0.31) tested as issue 17 asks: seeds 2 and 3, then at the best point (omega = 16 pi, phi = 0.80,
    # F0 = 250) friction mu = 0.3, drag gamma_v = 10 (at the same F0: twice the excursion; and at F0 = 125: the same
    # excursion), 2 x 10^4 cycles, N = 10^4 and a 2:1 box
    *STRIPE_MAP_BEST_POINT_RUNS,
    # the frequency series completed at every phi of hypothesis 1 (omega = pi, 4 pi, 8 pi at phi = 0.70-0.80)
    Runs("stripe_map", "stripe_map/omega_4pi_phi", {"drive.omega": [4 * _PI], "drive.F0": [100, 200, 250],
                                                    "system.phi": [0.70, 0.75, 0.80]}),
    Runs("stripe_map", "stripe_map/omega_8pi_phi070", {"drive.omega": [8 * _PI], "integration.dt": [0.0025],
                                                       "drive.F0": [200, 250], "system.phi": [0.70]}),
    Runs("stripe_map", "stripe_map/omega_pi_phi070", {"drive.omega": [_PI], "drive.F0": [50, 100, 150],
                                                      "system.phi": [0.70]}),
    # added in the fourth pass: seeds 2 and 3 at the other points whose first seed leans towards bands
    # (Q2 >= 0.15 at phi = 0.80: omega = pi at F0 = 50 and 100, the m gamma_v drag at F0 = 50 and 100)
    Runs("stripe_map", "stripe_map/omega_pi_seeds", {"drive.omega": [_PI], "drive.F0": [50, 100],
                                                     "system.phi": [0.80], "system.seed": [2, 3]}),
    Runs("stripe_map", "stripe_map/mass_drag_seeds", {"species.small.drag": [26.18], "species.large.drag": [71.84],
                                                      "drive.F0": [50, 100], "system.phi": [0.80],
                                                      "system.seed": [2, 3]}),
    # seeds 2 and 3 at the lane-like points of omega = 2 pi (phi = 0.70: Q2 = -0.17 and -0.31, slab -0.40 and -0.50)
    Runs("stripe_map", "stripe_map/omega_2pi_lane_seeds", {"drive.F0": [150, 200], "system.phi": [0.70],
                                                           "system.seed": [2, 3]}),
    # the queue for the next passes: seeds 2 and 3 at the remaining single-seed points with a pattern (issue 17's
    # floor: >= 3 seeds wherever a point is not plainly mixed or absorbing), cheapest first
    Runs("stripe_map", "stripe_map/omega_2pi_F50_seeds", {"drive.F0": [50], "system.phi": [0.80],
                                                          "system.seed": [2, 3]}),
    Runs("stripe_map", "stripe_map/omega_4pi_seeds", {"drive.omega": [4 * _PI], "drive.F0": [200, 250],
                                                      "system.phi": [0.75, 0.775, 0.80], "system.seed": [2, 3]}),
    *[Runs("stripe_map", f"stripe_map/omega_4pi_seeds_F{f0}", {"drive.omega": [4 * _PI], "drive.F0": [f0],
                                                               "system.phi": [phi], "system.seed": [2, 3]})
      for f0, phi in ((100, 0.80), (250, 0.70))],
    Runs("stripe_map", "stripe_map/mass_drag_seeds_phi", {"species.small.drag": [26.18],
                                                          "species.large.drag": [71.84], "drive.F0": [50, 100],
                                                          "system.phi": [0.75, 0.775], "system.seed": [2, 3]}),
    # the 2:1 box at the band-leaning phi = 0.80 (seed 1 carried from the first pass at 2342-2472 of 5000 cycles)
    Runs("stripe_map", "stripe_map/box_2to1_seeds", {"drive.F0": [75, 100], "system.phi": [0.80],
                                                     "system.aspect": [2.0], "system.seed": [2, 3]}),
    Runs("stripe_map", "stripe_map/omega_pi_seeds_phi", {"drive.omega": [_PI], "drive.F0": [50, 100, 150],
                                                         "system.phi": [0.75, 0.775], "system.seed": [2, 3]}),
    Runs("stripe_map", "stripe_map/stiff_F0_400_seeds", {"drive.F0": [400], "contact.kn": [4000.0],
                                                         "integration.dt": [0.002], "system.phi": [0.75],
                                                         "system.seed": [2, 3]}),
    # hypothesis 3: excursions beyond the overlap limit of k_n = 1000 (A = 1.3 d and 1.9 d at omega = 2 pi) with
    # k_n = 10 F0 and dt = 0.004 (1000/k_n)^(1/2) rounded down to a whole number of steps a period, a departure
    # from Table 1 (k_n = 1000)
    *[Runs("stripe_map", f"stripe_map/stiff_F0_{f0}", {"drive.F0": [f0], "contact.kn": [10.0 * f0],
                                                      "integration.dt": [dt], "system.phi": [0.75, 0.80]})
      for f0, dt in ((400, 0.002), (600, 0.0016))],
]
# The φ* scan (REPRODUCTION.md claim 6): F0 = 1.5, 2, 3 μ_s m_s g (μ_s m_s g = 0.5236) over φ = 0.74-0.83, and
# F0 = 1 μ_s m_s g (the sliding threshold of a lone small disk) at two φ.
PHI_STAR_RUNS = [
    Runs("phi_star_scan", "phi_star/scan", {"drive.F0": [_mu_m_g(1.5), _mu_m_g(2), _mu_m_g(3)],
                                            "system.phi": [0.74, 0.76, 0.77, 0.78, 0.79, 0.80, 0.81, 0.82, 0.83]}),
    Runs("phi_star_scan", "phi_star/F0_1", {"drive.F0": [_mu_m_g(1)], "system.phi": [0.78, 0.83]}),
    # added after the first scan: phi* = 0.76 at F0 = 4, 0.785 at F0 = 3, above 0.80 at F0 = 2
    Runs("phi_star_scan", "phi_star/F0_2.5", {"drive.F0": [_mu_m_g(2.5)],
                                              "system.phi": [0.77, 0.78, 0.79, 0.80, 0.81, 0.82, 0.83]}),
    # seeds 2 and 3 at the chosen drive, F0 = 2.5 mu_s m_s g (phi* = 0.80-0.81 in the first scan)
    Runs("phi_star_scan", "phi_star/F0_2.5_seed2", {"drive.F0": [_mu_m_g(2.5)], "system.seed": [2],
                                                    "system.phi": [0.77, 0.78, 0.79, 0.80, 0.81, 0.82, 0.83]}),
    Runs("phi_star_scan", "phi_star/F0_2.5_seed3", {"drive.F0": [_mu_m_g(2.5)], "system.seed": [3],
                                                    "system.phi": [0.80, 0.81]}),
    # F0 = 4 (Figs. 9, 10 at dt = 0.001: phi* = 0.76) again at the scan's dt
    Runs("phi_star_scan", "phi_star/F0_4", {"drive.F0": [_mu_m_g(4)], "system.phi": [0.74, 0.75, 0.76, 0.77, 0.78]}),
]
# Claim 3 (Fig. 4): the fluid's terminal diffusion (10⁴ cycles at Δt = 0.004, after a Δt check of Δ_s²(m) at the
# series' lowest and highest F0), and the passive disks' rests against their drag γ_v (Fig. 4b).
FIG4_LONG_RUNS = [
    Runs("surface_fig4_long", "fig4_long/dt_check", {"drive.F0": [_mu_m_g(2), _mu_m_g(8)], "output.cycles": [2500],
                                                     "system.seed": [1, 2]}),
    Runs("surface_fig4_long", "fig4_long/long"),
    Runs("surface_fig4_phi0825", "fig4_long/rest", {"drive.F0": [_mu_m_g(2), _mu_m_g(8)],
                                                    "species.large.drag": [5.0, 20.0, 50.0],
                                                    "output.cycles": [300]}),
]
FIG_RUNS["fig4-long"] = FIG4_LONG_RUNS
FIG_RUNS["stripe-map"] = STRIPE_MAP_RUNS
FIG_RUNS["phi-star"] = PHI_STAR_RUNS
#: The searches (days of runs on 2 cores): named on their own, never part of ``all``.
CAMPAIGNS = ("phi-star", "fig4-long", "stripe-map")
FIGURES = ("fig2", "fig3", "fig4", "fig5", "fig6", "fig7", "fig8", "fig9", "fig10", "claim7")


def shipped_scene(name: str) -> Scene:
    """A scene shipped with the package, by file stem (never a file of the same name in the working folder)."""
    from ..shipped_scenes import shipped_scene_path

    return Scene.from_yaml(shipped_scene_path(name))


def quick_scene(scene: Scene) -> Scene:
    """The same scene on N = QUICK_N disks for QUICK_CYCLES periods (tracers kept inside N)."""
    n = QUICK_N
    tracers = scene["output"]["tracers"]
    if tracers:
        tracers = [0, 1, n // 2, n // 2 + 1]  # the species are packed in id order: small first
    return scene.replace(system={"n": n}, output={"cycles": QUICK_CYCLES, "tracers": tracers})


# ------------------------------------------------------------------------------------ running
def _single_status(path: Path, scene: Scene) -> str:
    from ..sweep import _existing_status

    state, _ = _existing_status(path, scene.data, scene["output"]["cycles"])
    return state


def ensure_single(scene: Scene, path: Path, progress: bool = False) -> Path:
    """Run ``scene`` into ``path`` unless it is complete there; continue it if it is unfinished."""
    from ..simulation import Simulation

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


#: The settings ``--quick`` drops: its runs are QUICK_CYCLES long on QUICK_N disks.
QUICK_DROPS = ("output.cycles", "system.n")


def spec_settings(spec: Runs, quick: bool) -> dict:
    """The sweep settings of ``spec``; ``--quick`` drops those of :data:`QUICK_DROPS`."""
    return {k: v for k, v in spec.settings.items() if not (quick and k in QUICK_DROPS)}


def run_paths(spec: Runs, out: Path, quick: bool) -> tuple[Scene, list[tuple[str, Scene, Path]]]:
    """The base scene and the (label, scene, path) of each run of ``spec``."""
    from ..sweep import expand_grid

    base = shipped_scene(spec.scene)
    if quick:
        base = quick_scene(base)
    folder = out / spec.folder
    settings = spec_settings(spec, quick)
    if not settings:
        return base, [(base["name"], base, folder / f"{base['name']}.h5")]
    return base, [(label, sc, folder / f"{label}.h5") for label, sc in expand_grid(base, settings)]


def existing_runs(specs: list[Runs], out: Path, quick: bool) -> dict[str, list[Path]]:
    """folder → the run files of ``specs`` that exist now, finished or not (``reproduce --no-run``)."""
    done: dict[str, list[Path]] = {}
    for spec in specs:
        _, runs = run_paths(spec, out, quick)
        done.setdefault(spec.folder, []).extend(p for _, _, p in runs if p.exists())
    return done


def ensure_runs(specs: list[Runs], out: Path, quick: bool, workers: int, client=None,
                strict: bool = True) -> dict[str, list[Path]]:
    """Make every run of ``specs`` complete; returns folder → run files (sweep order).

    ``strict=False`` (the searches): a point that fails (e.g. on the overlap limit) is a result, not an error;
    it is logged and its file kept for the figure to report."""
    from ..sweep import run_sweep

    done: dict[str, list[Path]] = {}
    for spec in specs:
        base, runs = run_paths(spec, out, quick)
        if not spec_settings(spec, quick):
            ensure_single(base, runs[0][2])
        else:
            summaries = run_sweep(base, spec_settings(spec, quick), out_dir=out / spec.folder, n_workers=workers,
                                  client=client, analyze=False)
            bad = [s for s in summaries if s["status"] != "complete"]
            for s in bad if not strict else []:
                log.warning("%s: %s", s["label"], s["status"])
            if bad and strict:
                raise SceneError(f"sweep {spec.scene} in {out / spec.folder}: {len(bad)} point(s) did not complete; "
                                 f"first: {bad[0]['label']}: {bad[0]['status']}")
        done.setdefault(spec.folder, []).extend(p for _, _, p in runs)
    return done
