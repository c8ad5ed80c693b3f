"""The φ* scan of the surface system (``taichi-gran reproduce phi-star``, REPRODUCTION.md claim 6).

The paper puts the absorbing transition of the surface system at φ* ≈ 0.80 and gives no F0. Our series at
F0 = 4 μ_s m_s g has it at ≈ 0.76. This figure scans F0 × φ (``PHI_STAR_RUNS``) and reads, for every run,

* the activity A(n) = Δ²(n, 1)/Δ²(0, 1) over **every** cycle (not the log-spaced CSV grid), its late mean
  ⟨A⟩ over the last 20 % of the run, and whether the run is active (⟨A⟩ ≥ ``ACTIVE_A``) or absorbing;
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

from .collectors import _scene_of
from .figures import Figure

MU_S_M_S_G = 4.0 / 3.0 * math.pi * 0.5**3 * 1.0 * 1.0  # μ_s m_s g of the paper's small disk (μ_s = 1, ρ = g = 1)
ACTIVE_A = 0.05  # ⟨A⟩ late at or above: active (the scans give either ≳ 0.3 or ≲ 10⁻³; docs in the class)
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


def first_below(a: np.ndarray, threshold: float) -> tuple[float, bool]:
    """(τ, reached): the first n ≥ 1 with A(n) ≤ threshold, or (len(a), False) if it never falls that far."""
    below = np.nonzero(a[1:] <= threshold)[0]
    return (float(1 + below[0]), True) if below.size else (float(a.size), False)


def transition(phis: np.ndarray, active: np.ndarray) -> tuple[float, float, str]:
    """(φ*, half-width, how) from the φ of each run and whether it is active (several seeds per φ allowed)."""
    by_phi = {}
    for ph, ac in zip(phis, active):
        by_phi.setdefault(float(ph), []).append(bool(ac))
    ordered = sorted(by_phi)
    state = {ph: ("active" if all(v) else "absorbing" if not any(v) else "both") for ph, v in by_phi.items()}
    if all(s == "active" for s in state.values()):
        return float("nan"), float("nan"), f"below {ordered[0]:g} (all active)"
    if all(s == "absorbing" for s in state.values()):
        return float("nan"), float("nan"), f"above {ordered[-1]:g} (all absorbing)"
    both = [ph for ph in ordered if state[ph] == "both"]
    if both:
        return float(np.mean(both)), float((max(both) - min(both)) / 2), "seeds disagree at " + "; ".join(
            f"{b:g}" for b in both)
    act_min = min(ph for ph in ordered if state[ph] == "active")
    abs_below = [ph for ph in ordered if state[ph] == "absorbing" and ph < act_min]
    if not abs_below:
        return float("nan"), float("nan"), f"below {act_min:g} (absorbing only above)"
    lo = max(abs_below)
    reentrant = [ph for ph in ordered if ph > act_min and state[ph] == "absorbing"]
    how = "bracketed" + (f"; absorbing again at {' '.join(f'{r:g}' for r in reentrant)}" if reentrant else "")
    return (lo + act_min) / 2, (act_min - lo) / 2, how


class PhiStar(Figure):
    name, title = "phi-star", "Claim 6: where is phi*? The surface system's transition against F0"
    panels = (2, 2)

    def _runs(self):
        return [p for folder, paths in sorted(self.runs.items()) if folder.startswith("phi_star") for p in paths]

    def collect(self):
        cols = {k: [] for k in ("F0", "F0_over_mu_m_g", "phi", "seed", "cycles", "A_late", "active", "op",
                                "tau_A_0.1", "tau_A_0.1_reached", "tau_A_0.01", "tau_A_0.01_reached")}
        curves, pending = {}, []
        for p in self._runs():
            status = _status(p)
            if status != "complete":  # 1000 cycles are cheap: only finished runs enter the scan
                pending.append(f"{Path(p).name}: {status}")
                continue
            d = _scene_of(p)
            a, d2 = full_activity(p)
            n = a.size
            f0, phi, seed = d["drive"]["F0"], d["system"]["phi"], d["system"]["seed"]
            cols["F0"].append(f0)
            cols["F0_over_mu_m_g"].append(round(f0 / MU_S_M_S_G, 3))
            cols["phi"].append(phi)
            cols["seed"].append(seed)
            cols["cycles"].append(n)
            cols["A_late"].append(float(np.mean(a[int(0.8 * n):])))
            cols["active"].append(int(cols["A_late"][-1] >= ACTIVE_A))
            cols["op"].append(float(np.mean(d2[n // 2:])))
            for thr in TAU_THRESHOLDS:
                tau, ok = first_below(a, thr)
                cols[f"tau_A_{thr:g}"].append(tau)
                cols[f"tau_A_{thr:g}_reached"].append(int(ok))
            idx = np.unique(np.round(np.logspace(0, math.log10(max(n - 1, 1)), 60)).astype(int))
            curves[f"activity_F0_{cols['F0_over_mu_m_g'][-1]:g}_phi_{phi:g}_seed_{seed}"] = {"n": idx, "A": a[idx]}
        order = np.lexsort((cols["seed"], cols["phi"], cols["F0"]))
        cols = {k: np.asarray(v)[order] for k, v in cols.items()}
        star = {"F0_over_mu_m_g": [], "phi_star": [], "half_width": [], "how": []}
        info = {"active_threshold_A": ACTIVE_A, "per_F0": {}}
        for f in np.unique(cols["F0_over_mu_m_g"]):
            sel = cols["F0_over_mu_m_g"] == f
            ps, hw, how = transition(cols["phi"][sel], cols["active"][sel] > 0)
            star["F0_over_mu_m_g"].append(float(f))
            star["phi_star"].append(ps)
            star["half_width"].append(hw)
            star["how"].append(how)
            info["per_F0"][f"{f:g}"] = {"phi_star": ps, "half_width": hw, "how": how}
        info["F0_at_phi_star_0.80"] = _crossing(np.asarray(star["F0_over_mu_m_g"]), np.asarray(star["phi_star"]))
        info["runs"] = int(cols["phi"].size)
        info["pending"] = pending
        star = {k: np.asarray(v) for k, v in star.items()}
        return {"scan": cols, "phi_star": star, **curves}, info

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
        ax[1, 1].errorbar(s["F0_over_mu_m_g"][ok], s["phi_star"][ok], yerr=s["half_width"][ok], fmt="ko-", capsize=3)
        ax[1, 1].axhline(PHI_STAR_TARGET, color="r", ls="--", lw=0.8, label="paper: φ* ≈ 0.80")
        ax[1, 1].set(xlabel="F0 / μ_s m_s g", ylabel="φ*", title="(d) transition φ*(F0)")
        ax[1, 1].legend(fontsize=7)


def _crossing(f0: np.ndarray, phi_star: np.ndarray) -> float | None:
    """F0 at which φ*(F0) crosses PHI_STAR_TARGET (linear between bracketing drives), None if not bracketed."""
    ok = np.isfinite(phi_star)
    f0, ps = f0[ok], phi_star[ok]
    for k in range(len(f0) - 1):
        a, b = ps[k] - PHI_STAR_TARGET, ps[k + 1] - PHI_STAR_TARGET
        if a == 0:
            return float(f0[k])
        if a * b < 0:
            return float(f0[k] + (f0[k + 1] - f0[k]) * a / (a - b))
    return None
