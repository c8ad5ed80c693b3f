"""Claim 3's open questions (``taichi-gran reproduce fig4-long``): the fluid's terminal diffusion and the
passive disks' rests (Fig. 4).

* **Δt check.** The low- and high-F0 points of Fig. 4 (F0 = 2 and 8 μ_s m_s g, φ = 0.825), 2500 cycles at
  Δt = 0.004 with two seeds, against the Δt = 0.001 curves that ``reproduce fig4`` wrote
  (``renders/fig4/msd_F0_*.csv``, seed 1): Δ_s²(m) at m = 1, 10, 100, 1000 and the fitted slopes, with the
  two seeds' spread as the yardstick.
* **The long run.** F0 = 2 μ_s m_s g for 10⁴ cycles at Δt = 0.004: Δ_s²(m) over time origins after a 100-cycle
  transient, its local slope, how many time origins stand behind each lag (overlapping, and independent:
  ⌊window/m⌋), and the first lag from which the slope stays within 1 ± 0.15 (diffusive) up to the lags that have
  ≥ 10 independent windows.
* **Rests against γ_v.** The passive (large) disks feel only Stokes drag in this set-up and the paper gives no
  γ_v: for γ_v = 5, 20, 50 (300 cycles, tracers at every step) the fraction of time a large tracer's speed is
  below 1 % and 10 % of its peak, and the flatness ⟨v⁴⟩/⟨v²⟩² of its speed, at low and high F0.
"""
from __future__ import annotations

import numpy as np

from .collectors import scene_of, msd_table, tracer_table
from .figures import Figure, _n_small
from .runs import MU_S_M_S_G
from .tables import fit_slope, read_table

REFERENCE = "fig4"  # beside this figure's folder: the Δt = 0.001 curves of `reproduce fig4`
LAGS = (1, 10, 100, 1000)
WINDOWS = ((1, 10), (10, 100), (100, 300), (300, 1200))
DIFFUSIVE = 0.15  # |slope − 1| below this counts as diffusive
MIN_INDEPENDENT = 10  # lags with fewer independent windows are drawn grey and not used for the verdict


def _at(m: np.ndarray, y: np.ndarray, lag: float) -> float:
    """y at the lag nearest ``lag`` (the MSD tables are log-spaced)."""
    return float(y[np.argmin(np.abs(np.log(m) - np.log(lag)))]) if m.size else float("nan")


class Fig4Long(Figure):
    name, title = "fig4-long", "Claim 3: the fluid's terminal diffusion and the passive disks' rests"
    panels = (1, 3)

    def _readable(self, folder: str) -> list:
        """The runs of ``folder`` that can be read now (an older writer may hold one under HDF5's lock)."""
        from ..errors import RunFileError
        from ..runfile import RunFile

        ok = []
        for p in self.runs.get(folder, []):
            try:
                with RunFile(p):
                    ok.append(p)
            except RunFileError as e:
                self._unread.append(f"{p.name}: {str(e).splitlines()[0][:160]}")
        return ok

    def collect(self):
        self._unread = []
        tables, info = {}, {"dt_check": {}, "long": {}, "rest": {}, "not_readable_now": self._unread}
        # --- Δt check against the Δt = 0.001 curves of Fig. 4
        for p in self._readable("fig4_long/dt_check"):
            d = scene_of(p)
            f = round(d["drive"]["F0"] / MU_S_M_S_G, 3)
            msd, _ = msd_table(p, transient=None if self.quick else 100)
            tables[f"msd_dt0.004_F0_{f:g}_seed_{d['system']['seed']}"] = msd
            info["dt_check"][f"F0={f:g},seed={d['system']['seed']}"] = {
                "msd_at": {str(m): _at(msd["m"], msd["msd"], m) for m in LAGS},
                "slopes": {f"{lo}-{hi}": fit_slope(msd["m"], msd["msd"], lo, hi) for lo, hi in WINDOWS}}
        for ref in sorted((self.out_dir.parent / REFERENCE).glob("msd_F0_*.csv")):
            f0 = float(ref.stem.split("_")[-1])
            f = round(f0 / MU_S_M_S_G, 3)
            if not any(k.startswith(f"F0={f:g},") for k in info["dt_check"]):
                continue
            r = read_table(ref)
            tables[f"msd_dt0.001_F0_{f:g}_seed_1"] = {"m": r["m"], "msd": r["msd"], "slope": r["slope"],
                                                      "n_origins": r["n_origins"]}
            info["dt_check"][f"F0={f:g},dt=0.001 (renders/fig4)"] = {
                "msd_at": {str(m): _at(r["m"], r["msd"], m) for m in LAGS},
                "slopes": {f"{lo}-{hi}": fit_slope(r["m"], r["msd"], lo, hi) for lo, hi in WINDOWS}}
        # --- the long run
        for p in self._readable("fig4_long/long"):
            transient = None if self.quick else 100
            msd, m_info = msd_table(p, transient=transient)
            m, slope, n_or = msd["m"], msd["slope"], msd["n_origins"]
            # the origins overlap: a lag m over a window of W cycles has only ⌊W/m⌋ independent ones
            window = int(m_info["window_cycles"]) if m_info.get("window_cycles") else int(n_or[0] + m[0])
            msd["n_independent"] = np.floor(window / m).astype(int)
            tables["msd_long"] = msd
            ok = (np.abs(slope - 1) < DIFFUSIVE) & (msd["n_independent"] >= MIN_INDEPENDENT)
            trusted = msd["n_independent"] >= MIN_INDEPENDENT
            # the first lag from which every trusted lag is diffusive
            start = None
            for k in range(m.size):
                if trusted[k] and np.all(ok[k:][trusted[k:]]):
                    start = float(m[k])
                    break
            info["long"] = {"cycles": int(read_cycles(p)), "window_cycles": window, "diffusive_from_lag": start,
                            f"largest_lag_with_{MIN_INDEPENDENT}_independent_windows":
                                float(m[trusted].max()) if np.any(trusted) else None,
                            "slope_range_trusted_lags_above_100": [float(np.nanmin(slope[trusted & (m >= 100)])),
                                                                   float(np.nanmax(slope[trusted & (m >= 100)]))]
                            if np.any(trusted & (m >= 100)) else None,
                            "slopes": {f"{lo}-{hi}": fit_slope(m, msd["msd"], lo, hi)
                                       for lo, hi in WINDOWS + ((1000, 3000), (3000, 9000))},
                            "origins_at": {str(int(x)): {"overlapping": int(n_or[k]), "independent": int(window // m[k])}
                                           for x in (10, 100, 1000, 3000, 9000) if m.size
                                           for k in [int(np.argmin(np.abs(m - x)))]}}
        # --- rests against the passive disks' drag
        rest = {k: [] for k in ("F0_over_mu_m_g", "drag_large", "tracer", "below_1pct", "below_10pct", "flatness",
                                "rms_speed")}
        for p in self._readable("fig4_long/rest"):
            d = scene_of(p)
            tr = tracer_table(p, 100, count=5, every=1)
            big = [k[3:] for k in tr if k.startswith("vx_") and int(k[3:]) >= _n_small(p)]
            for i in big:
                speed = np.hypot(tr[f"vx_{i}"], tr[f"vy_{i}"])
                peak = float(np.max(speed))
                rest["F0_over_mu_m_g"].append(round(d["drive"]["F0"] / MU_S_M_S_G, 3))
                rest["drag_large"].append(d["species"][1]["drag"])
                rest["tracer"].append(int(i))
                rest["below_1pct"].append(float(np.mean(speed < 0.01 * peak)))
                rest["below_10pct"].append(float(np.mean(speed < 0.1 * peak)))
                rest["flatness"].append(float(np.mean(speed**4) / np.mean(speed**2) ** 2))
                rest["rms_speed"].append(float(np.sqrt(np.mean(speed**2))))
        if rest["tracer"]:
            tables["rest"] = rest
            for f in sorted(set(rest["F0_over_mu_m_g"])):
                for g in sorted(set(rest["drag_large"])):
                    sel = [k for k in range(len(rest["tracer"])) if rest["F0_over_mu_m_g"][k] == f
                           and rest["drag_large"][k] == g]
                    info["rest"][f"F0={f:g},drag={g:g}"] = {
                        c: float(np.mean([rest[c][k] for k in sel])) for c in ("below_1pct", "below_10pct",
                                                                              "flatness", "rms_speed")}
        return tables, info

    def draw(self, t, fig):
        _, ax = fig
        for k in sorted(k for k in t if k.startswith("msd_dt")):
            m = t[k]
            dt, f, seed = k.split("_")[1][2:], k.split("_")[3], k.split("_")[5]
            ax[0, 0].loglog(m["m"], m["msd"], ls="-" if dt == "0.001" else "--",
                            color="C0" if float(f) < 4 else "C3", label=f"F0 = {f}, Δt = {dt}, seed {seed}")
        ax[0, 0].set(xlabel="lag m [cycles]", ylabel="Δ_s²(m)  [d²]", title="(a) Δt check (solid: renders/fig4)")
        ax[0, 0].legend(fontsize=6)
        if "msd_long" in t:
            m = t["msd_long"]
            ax[0, 1].loglog(m["m"], m["msd"], "k-", label="Δ_s²(m)")
            ax[0, 1].set(xlabel="lag m [cycles]", ylabel="Δ_s²(m)  [d²]",
                         title="(b) F0 = 2 μ_s m_s g, 10⁴ cycles; right: slope")
            a2 = ax[0, 1].twinx()
            few = m["n_independent"] < MIN_INDEPENDENT
            a2.semilogx(m["m"][~few], m["slope"][~few], "b.", ms=3, label=f"slope (≥ {MIN_INDEPENDENT} independent windows)")
            a2.semilogx(m["m"][few], m["slope"][few], ".", color="0.7", ms=3, label="slope (fewer)")
            a2.axhline(1, color="b", lw=0.6, ls=":")
            a2.set_ylabel("d ln Δ_s² / d ln m", color="b")
            a2.legend(fontsize=6, loc="lower right")
        if "rest" in t:
            r = t["rest"]
            for f, mk in zip(sorted(set(r["F0_over_mu_m_g"])), ("o", "s")):
                sel = r["F0_over_mu_m_g"] == f
                ax[0, 2].semilogx(r["drag_large"][sel], r["below_10pct"][sel], mk, color="C1",
                                  label=f"F0 = {f:g}: speed < 10 % of peak")
                ax[0, 2].semilogx(r["drag_large"][sel], r["below_1pct"][sel], mk, color="C2", mfc="none",
                                  label=f"F0 = {f:g}: < 1 %")
            ax[0, 2].set(xlabel="γ_v of the passive disks", ylabel="fraction of time",
                         title="(c) passive disks at rest (3 tracers)")
            ax[0, 2].legend(fontsize=6)


def read_cycles(path) -> int:
    from ..analysis import read_run

    return int(read_run(path, load_frames=False).frames_shape[0] - 1)
