"""The φ* scan of the surface system (``taichi-gran reproduce phi-star``, REPRODUCTION.md claim 6).

The paper puts the absorbing transition of the surface system at φ* ≈ 0.80 and gives no F0. Our series at
F0 = 4 μ_s m_s g has it at ≈ 0.76. This figure scans F0 × φ (``PHI_STAR_RUNS``) and reads, for every run,

* the activity A(n) = Δ²(n, 1)/Δ²(0, 1) over **every** cycle (not the log-spaced CSV grid), its late mean
  ⟨A⟩ over the last 20 % of the run and its log-log slope over the last decade, and whether the run is active —
  ⟨A⟩ ≥ ``ACTIVE_A`` on a plateau (slope > ``PLATEAU_SLOPE``) — or absorbing (still decaying, or already tiny);
* OP = Δ²(n, 1) averaged over the second half of the run, in d²;
* τ at two thresholds of the activity, A(τ) = 0.1 (our reading of the paper's Δ²(τ, 1) = 10⁻¹, which no run of
  this system reaches in d²) and A(τ) = 0.01, so that the reader sees how much the choice matters: the first cycle
  at which A falls to the threshold, or the run's length as a lower bound;

and per F0 the transition φ*(F0): midway between the densest absorbing φ below the loosest active φ (with half
the gap as its uncertainty; every seed of a φ must agree, otherwise that φ counts as the transition itself). The F0
at which φ* = 0.80 is interpolated linearly in F0 between the two scanned drives that bracket it.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .collectors import scene_of
from .figures import Figure
from .runs import MU_S_M_S_G

ACTIVE_A = 0.05  # ⟨A⟩ over the last 20 % at or above this, and
PLATEAU_SLOPE = -0.25  # d log A / d log n over the last decade above this: active (a plateau, not a slow decay)
TAU_THRESHOLDS = (0.1, 0.01)
PHI_STAR_TARGET = 0.80


def _status(path) -> str:
    """The run file's status, or why it cannot be read now (being written by the campaign, damaged)."""
    from ..errors import RunFileError
    from ..runfile import RunFile

    try:
        with RunFile(path) as run:
            return run.status
    except RunFileError as e:
        return f"not readable now ({str(e).splitlines()[0][:120]})"


def full_activity(path) -> tuple[np.ndarray, np.ndarray]:
    """A(n) and Δ²(n, 1) at every cycle n of a run."""
    from ..analysis import Activity, read_run

    act = Activity().compute(read_run(path).frames)
    return np.asarray(act.activity), np.asarray(act.delta2)


def late_slope(a: np.ndarray) -> float:
    """d log A / d log n fitted over the last decade of cycles (n from N/10 to N; A ≤ 0 entries left out)."""
    n = np.arange(a.size)
    sel = (n >= max(1, a.size // 10)) & (a > 0)
    if np.count_nonzero(sel) < 3:
        return float("nan")
    return float(np.polyfit(np.log(n[sel]), np.log(a[sel]), 1)[0])


def first_below(a: np.ndarray, threshold: float) -> tuple[float, bool]:
    """(τ, reached): the first n ≥ 1 with A(n) ≤ threshold, or (len(a), False) if it never falls that far."""
    below = np.nonzero(a[1:] <= threshold)[0]
    return (float(1 + below[0]), True) if below.size else (float(a.size), False)


def transition(phis: np.ndarray, active: np.ndarray) -> tuple[float, float, str]:
    """(φ*, half-width, how) from the φ of each run and whether it is active (several seeds per φ allowed).

    Each φ is active (every seed), absorbing (every seed) or "both" (seeds disagree). φ* lies just above the densest
    absorbing φ below the loosest φ that is not absorbing: midway to it when that φ is active (half the gap as the
    uncertainty), at it when its seeds disagree (half the larger gap to its neighbours). Absorbing φ above φ* are
    reported as re-entrance."""
    by_phi: dict[float, list[bool]] = {}
    for ph, ac in zip(phis, active):
        by_phi.setdefault(float(ph), []).append(bool(ac))
    ordered = sorted(by_phi)
    state = {ph: ("active" if all(v) else "absorbing" if not any(v) else "both") for ph, v in by_phi.items()}
    if all(state[ph] == "active" for ph in ordered):
        return float("nan"), float("nan"), f"below {ordered[0]:g} (all active)"
    if all(state[ph] == "absorbing" for ph in ordered):
        return float("nan"), float("nan"), f"above {ordered[-1]:g} (all absorbing)"
    # the loosest φ above the densest absorbing φ of the low-density side that is not absorbing
    first_abs = next(k for k, ph in enumerate(ordered) if state[ph] == "absorbing")
    k = next((j for j in range(first_abs, len(ordered)) if state[ordered[j]] != "absorbing"), None)
    if k is None:
        return float("nan"), float("nan"), f"above {ordered[-1]:g} (absorbing from {ordered[first_abs]:g} on)"
    lo, up = ordered[k - 1], ordered[k]
    notes = [f"active at {', '.join(f'{ph:g}' for ph in ordered[:first_abs])} below"] if first_abs > 0 else []
    reentrant = [ph for ph in ordered[k + 1:] if state[ph] == "absorbing"]
    if reentrant:
        notes.append(f"absorbing again at {' '.join(f'{r:g}' for r in reentrant)}")
    if state[up] == "both":
        gaps = [up - lo] + ([ordered[k + 1] - up] if k + 1 < len(ordered) else [])
        return up, max(gaps) / 2, "; ".join([f"seeds disagree at {up:g}"] + notes)
    return (lo + up) / 2, (up - lo) / 2, "; ".join(["bracketed"] + notes)


class PhiStar(Figure):
    name, title = "phi-star", "Claim 6: where is phi*? The surface system's transition against F0"
    panels = (2, 3)

    def _runs(self):
        return [p for folder, paths in sorted(self.runs.items()) if folder.startswith("phi_star") for p in paths]

    def collect(self):
        cols = {k: [] for k in ("F0", "F0_over_mu_m_g", "phi", "seed", "cycles", "A_late", "A_slope_last_decade", "active", "op",
                                "tau_A_0.1", "tau_A_0.1_reached", "tau_A_0.01", "tau_A_0.01_reached")}
        curves, pending = {k: [] for k in ("F0_over_mu_m_g", "phi", "seed", "n", "A")}, []
        for p in self._runs():
            status = _status(p)
            if status != "complete":  # 1000 cycles are cheap: only finished runs enter the scan
                pending.append(f"{Path(p).name}: {status}")
                continue
            d = scene_of(p)
            a, d2 = full_activity(p)
            n = a.size
            f0, phi, seed = d["drive"]["F0"], d["system"]["phi"], d["system"]["seed"]
            cols["F0"].append(f0)
            cols["F0_over_mu_m_g"].append(round(f0 / MU_S_M_S_G, 3))
            cols["phi"].append(phi)
            cols["seed"].append(seed)
            cols["cycles"].append(n)
            cols["A_late"].append(float(np.mean(a[int(0.8 * n):])))
            cols["A_slope_last_decade"].append(late_slope(a))
            cols["active"].append(int(cols["A_late"][-1] >= ACTIVE_A and cols["A_slope_last_decade"][-1] > PLATEAU_SLOPE))
            cols["op"].append(float(np.mean(d2[n // 2:])))
            for thr in TAU_THRESHOLDS:
                tau, ok = first_below(a, thr)
                cols[f"tau_A_{thr:g}"].append(tau)
                cols[f"tau_A_{thr:g}_reached"].append(int(ok))
            idx = np.unique(np.round(np.logspace(0, math.log10(max(n - 1, 1)), 60)).astype(int))
            for k, v in (("F0_over_mu_m_g", cols["F0_over_mu_m_g"][-1]), ("phi", phi), ("seed", seed)):
                curves[k].extend([v] * idx.size)
            curves["n"].extend(idx.tolist())
            curves["A"].extend(a[idx].tolist())
        order = np.lexsort((cols["seed"], cols["phi"], cols["F0"]))
        cols = {k: np.asarray(v)[order] for k, v in cols.items()}
        star = {"F0_over_mu_m_g": [], "phi_star": [], "half_width": [], "how": [], "runs": []}
        info = {"active_threshold_A": ACTIVE_A, "plateau_slope": PLATEAU_SLOPE, "per_F0": {}}
        for f in np.unique(cols["F0_over_mu_m_g"]):
            sel = cols["F0_over_mu_m_g"] == f
            ps, hw, how = transition(cols["phi"][sel], cols["active"][sel] > 0)
            star["F0_over_mu_m_g"].append(float(f))
            star["phi_star"].append(ps)
            star["half_width"].append(hw)
            star["how"].append(how)
            star["runs"].append(int(np.count_nonzero(sel)))
            info["per_F0"][f"{f:g}"] = {"phi_star": ps, "half_width": hw, "how": how}
        info["F0_at_phi_star_0.80"] = _crossing(np.asarray(star["F0_over_mu_m_g"]), np.asarray(star["phi_star"]))
        info["runs"] = int(cols["phi"].size)
        info["pending"] = pending
        star = {k: np.asarray(v) for k, v in star.items()}
        focus = _focus_F0(star)
        info["focus_F0_over_mu_m_g"] = focus
        if focus is not None:
            ps = float(star["phi_star"][star["F0_over_mu_m_g"] == focus][0])
            info["tau_growth_fits"] = tau_fits(cols, focus, ps)
            info["op_across_phi_star"] = op_shape(cols, focus, ps)
        return {"scan": cols, "phi_star": star, "activity": {k: np.asarray(v) for k, v in curves.items()}}, info

    def draw(self, t, fig):
        from matplotlib import colormaps

        _, ax = fig
        c, s = t["scan"], t["phi_star"]
        fs = np.unique(c["F0_over_mu_m_g"])
        cmap = colormaps["plasma"]
        for k, f in enumerate(fs):
            col = cmap(k / max(len(fs), 1))
            sel = c["F0_over_mu_m_g"] == f
            ax[0, 0].semilogy(c["phi"][sel], np.maximum(c["op"][sel], 1e-14), "o", color=col, label=f"F0 = {f:g}")
            ax[0, 1].semilogy(c["phi"][sel], c["A_late"][sel], "o", color=col)
            for thr, mk in zip(TAU_THRESHOLDS, ("s", "^")):
                ok = c[f"tau_A_{thr:g}_reached"][sel] > 0
                ax[1, 0].semilogy(c["phi"][sel][ok], c[f"tau_A_{thr:g}"][sel][ok], mk, color=col,
                                  label=f"A(τ) = {thr:g}, F0 = {f:g}" if k == 0 else None)
        ax[0, 0].set(xlabel="φ", ylabel="OP = ⟨Δ²(n, 1)⟩, 2nd half  [d²]", title="(a) order parameter")
        ax[0, 0].legend(fontsize=6, title="F0 / μ_s m_s g", title_fontsize=6)
        ax[0, 1].axhline(ACTIVE_A, color="k", lw=0.6, ls=":")
        ax[0, 1].set(xlabel="φ", ylabel="⟨A⟩, last 20 %", title="(b) late activity (dotted: active threshold)")
        ax[1, 0].set(xlabel="φ", ylabel="τ  [cycles]", title="(c) τ: squares A = 0.1, triangles A = 0.01")
        ok = np.isfinite(s["phi_star"])
        focus = _focus_F0(s)
        if focus is not None:
            act = t["activity"]
            sel = act["F0_over_mu_m_g"] == focus
            phis = np.unique(act["phi"][sel])
            for k, ph in enumerate(phis):
                for seed in np.unique(act["seed"][sel & (act["phi"] == ph)]):
                    m = sel & (act["phi"] == ph) & (act["seed"] == seed)
                    ax[0, 2].loglog(act["n"][m], np.maximum(act["A"][m], 1e-12), ls="-" if seed == 1 else "--",
                                    color=colormaps["viridis"](k / max(len(phis) - 1, 1)),
                                    label=f"φ = {ph:g}" if seed == 1 else None)
            ax[0, 2].set(xlabel="cycle n", ylabel="A(n)", title=f"(e) A(n) at F0 = {focus:g} μ_s m_s g")
            ax[0, 2].legend(fontsize=6, ncol=2)
            ps = float(s["phi_star"][s["F0_over_mu_m_g"] == focus][0])
            for thr, mk in zip(TAU_THRESHOLDS, ("s", "^")):
                sel = (c["F0_over_mu_m_g"] == focus) & (c[f"tau_A_{thr:g}_reached"] > 0) & (c["phi"] < ps)
                ax[1, 2].semilogy(c["phi"][sel], c[f"tau_A_{thr:g}"][sel], "k" + mk, mfc="none" if thr < 0.1 else "k",
                                  label=f"τ: A(τ) = {thr:g}")
            fits = tau_fits(c, focus, ps)
            if "power_law" in fits:
                x = np.linspace(np.min(c["phi"][c["F0_over_mu_m_g"] == focus]), ps - 0.002, 100)
                pl, ex = fits["power_law"], fits["exponential"]
                ax[1, 2].semilogy(x, 10 ** pl["log10_a"] * (ps - x) ** (-pl["nu"]), "b-", lw=0.8,
                                  label=f"(φ* − φ)^−{pl['nu']:.2f}, rms {pl['rms_log10_residual']:.2f} dec")
                ax[1, 2].semilogy(x, 10 ** ex["log10_b"] * np.exp(x / ex["phi0"]), "r--", lw=0.8,
                                  label=f"exp(φ/{ex['phi0']:.3f}), rms {ex['rms_log10_residual']:.2f} dec")
            ax[1, 2].set(xlabel="φ", ylabel="τ  [cycles]", title=f"(f) τ below φ* = {ps:g} at F0 = {focus:g}")
            ax[1, 2].legend(fontsize=6)
        ax[1, 1].errorbar(s["F0_over_mu_m_g"][ok], s["phi_star"][ok], yerr=s["half_width"][ok], fmt="ko-", capsize=3)
        ax[1, 1].axhline(PHI_STAR_TARGET, color="r", ls="--", lw=0.8, label="paper: φ* ≈ 0.80")
        ax[1, 1].set(xlabel="F0 / μ_s m_s g", ylabel="φ*", title="(d) transition φ*(F0)")
        ax[1, 1].legend(fontsize=7)


def _focus_F0(star: dict) -> float | None:
    """The scanned F0 whose φ* lies nearest the paper's 0.80 (a tie: the one with more runs, i.e. seeds);
    None when no F0 brackets a transition."""
    ps = np.asarray(star["phi_star"], dtype=float)
    ok = np.isfinite(ps)
    if not np.any(ok):
        return None
    f0, runs = np.asarray(star["F0_over_mu_m_g"])[ok], np.asarray(star["runs"])[ok]
    dist = np.round(np.abs(ps[ok] - PHI_STAR_TARGET), 9)
    best = np.lexsort((-runs, dist))[0]
    return float(f0[best])


def tau_fits(cols: dict, f0: float, phi_star: float) -> dict:
    """τ(φ) below φ* at drive f0: a power law τ = a (φ* − φ)^−ν and an exponential τ = b exp(φ/φ₀), fitted
    by least squares in log τ (the runs where A(τ) = 0.1 was reached); each with its rms residual in log₁₀ τ."""
    sel = (cols["F0_over_mu_m_g"] == f0) & (cols["tau_A_0.1_reached"] > 0) & (cols["phi"] < phi_star)
    phi, tau = cols["phi"][sel].astype(float), cols["tau_A_0.1"][sel].astype(float)
    out = {"points": int(phi.size), "phi_star": phi_star}
    if np.unique(phi).size < 3:
        out["note"] = "fewer than 3 distinct phi below phi* with tau reached: no fit"
        return out
    lt = np.log10(tau)
    for name, x in (("power_law", np.log10(phi_star - phi)), ("exponential", phi)):
        coef = np.polyfit(x, lt, 1)
        res = lt - np.polyval(coef, x)
        rms = float(np.sqrt(np.mean(res**2)))
        out[name] = ({"nu": float(-coef[0]), "log10_a": float(coef[1]), "rms_log10_residual": rms}
                     if name == "power_law" else
                     {"phi0": float(1 / (coef[0] * math.log(10))), "log10_b": float(coef[1]), "rms_log10_residual": rms})
    return out


def op_shape(cols: dict, f0: float, phi_star: float) -> dict:
    """OP on both sides of φ* at drive f0 (seed means): the jump factor OP(first φ above)/OP(last φ below),
    and whether OP falls again towards close packing (its value at the largest φ against its maximum)."""
    sel = cols["F0_over_mu_m_g"] == f0
    phis = np.unique(cols["phi"][sel])
    mean = {float(ph): float(np.mean(cols["op"][sel & (cols["phi"] == ph)])) for ph in phis}
    below = [ph for ph in mean if ph < phi_star]
    above = [ph for ph in mean if ph > phi_star]
    out = {"op_mean_by_phi": mean}
    if below and above:
        out["jump_factor"] = mean[min(above)] / mean[max(below)] if mean[max(below)] > 0 else float("inf")
    if above:
        top = max(mean[ph] for ph in above)
        out["op_at_largest_phi_over_max"] = mean[max(above)] / top if top > 0 else float("nan")
    return out


def _crossing(f0: np.ndarray, phi_star: np.ndarray) -> float | None:
    """F0 at which φ*(F0) crosses PHI_STAR_TARGET (linear between bracketing drives; a scanned drive whose φ*
    equals it exactly is returned as it is), None if not bracketed."""
    ok = np.isfinite(phi_star)
    f0, ps = f0[ok], phi_star[ok] - PHI_STAR_TARGET
    exact = np.nonzero(np.isclose(ps, 0.0, atol=1e-12))[0]
    if exact.size:
        return float(f0[exact[0]])
    for k in range(len(f0) - 1):
        if ps[k] * ps[k + 1] < 0:
            return float(f0[k] + (f0[k + 1] - f0[k]) * ps[k] / (ps[k] - ps[k + 1]))
    return None
