"""The paper's figures, one class each: ``collect`` analyses the runs into CSV tables and a summary,
``draw`` plots the figure from those tables alone (so ``--replot`` needs no runs)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .collectors import (scene_of, activity_table, loop_summary, msd_table, stripe_series, structure_factor_tables,
                         tracer_table)
from .tables import fit_slope


class Figure:
    """One figure: ``collect`` analyses the runs into CSV tables and a summary; ``draw`` plots the CSVs."""

    name = ""
    title = ""

    def __init__(self, runs: dict[str, list[Path]], quick: bool):
        self.runs, self.quick = runs, quick

    def _series(self) -> list[Path]:
        """The surface system's φ series (Figs. 9, 10): every folder of it, both seeds."""
        return [p for folder in ("fig9_low", "fig9", "fig9_seed2", "fig9_phistar") for p in self.runs.get(folder, [])]

    def collect(self) -> tuple[dict[str, dict], dict]:  # pragma: no cover - abstract
        raise NotImplementedError

    def draw(self, tables: dict[str, dict], fig) -> None:  # pragma: no cover - abstract
        raise NotImplementedError


def _axes(nrows: int, ncols: int, size=(4.6, 3.6)):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure as MplFigure

    fig = MplFigure(figsize=(size[0] * ncols, size[1] * nrows), layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, squeeze=False)


class Fig2(Figure):
    name, title = "fig2", "Fig. 2: mu = 0, phi = 0.82: loop-reversible absorbing state"
    panels = (1, 4)

    def collect(self):
        path = self.runs["fig2"][0]
        act, a_info = activity_table(path)
        loops, l_info = loop_summary(path, self.quick)
        return ({"activity": act, "tracers": tracer_table(path, 3), "loop_areas": loops},
                {"run": path.name, "activity": a_info, "last_cycle": l_info})

    def draw(self, t, fig):
        _, ax = fig
        tr = t["tracers"]
        ids = [k[2:] for k in tr if k.startswith("x_")]
        for i in ids:
            ax[0, 0].plot(tr["t"], tr[f"x_{i}"] - tr[f"x_{i}"][0], lw=1, label=f"particle {i}")
            ax[0, 1].plot(tr[f"x_{i}"] - tr[f"x_{i}"][0], tr[f"y_{i}"] - tr[f"y_{i}"][0], lw=1)
        ax[0, 0].set(xlabel="t / T", ylabel="x(t) - x(t_0)  [d]", title="(a) last 3 cycles")
        ax[0, 0].legend(fontsize=7)
        ax[0, 1].set(xlabel="x  [d]", ylabel="y  [d]", title="(b) loops")
        ax[0, 1].set_aspect("equal", adjustable="datalim")
        a = t["activity"]
        ax[0, 2].loglog(a["n"][1:], a["A"][1:], "k-")
        ax[0, 2].set(xlabel="cycle n", ylabel="A(n)", title="(c) activity")
        la = t["loop_areas"]
        mid = np.sqrt(la["abs_area_lo"] * la["abs_area_hi"])
        for k in la:
            if k.startswith("count_"):
                ax[0, 3].semilogx(mid, la[k], drawstyle="steps-mid", label=k[6:])
        ax[0, 3].set(xlabel="|loop area|  [d^2]", ylabel="particles", title="(d) loop areas, last cycle")
        ax[0, 3].legend(fontsize=7)


class Fig3(Figure):
    name, title = "fig3", "Fig. 3: mu = 1, phi = 0.82: open loops, diffusion"
    panels = (1, 3)

    def collect(self):
        path = self.runs["fig3"][0]
        msd, m_info = msd_table(path, transient=None if self.quick else 100)
        act, a_info = activity_table(path)
        _, l_info = loop_summary(path, self.quick)
        m, y = msd["m"], msd["msd"]
        last = m.max()
        slopes = {f"{lo:g}-{hi:g}": fit_slope(m, y, lo, hi) for lo, hi in
                  ((1, 10), (10, 100), (100, 1000), (last / 10, last / 2))}
        return ({"msd": msd, "activity": act, "tracer": tracer_table(path, 300 if not self.quick else 10, 1, every=50)},
                {"run": path.name, "msd": m_info, "slopes": slopes, "activity": a_info, "last_cycle": l_info})

    def draw(self, t, fig):
        _, ax = fig
        tr = t["tracer"]
        i = [k[2:] for k in tr if k.startswith("x_")][0]
        ax[0, 0].plot(tr[f"x_{i}"], tr[f"y_{i}"], lw=0.3)
        ax[0, 0].set(xlabel="x  [d]", ylabel="y  [d]", title=f"(a) particle {i}, last cycles")
        ax[0, 0].set_aspect("equal", adjustable="datalim")
        m = t["msd"]
        ax[0, 1].loglog(m["m"], m["msd"], "k-")
        ref = m["msd"][-1] * m["m"] / m["m"][-1]
        ax[0, 1].loglog(m["m"], ref, "k:", lw=0.8, label="slope 1")
        ax[0, 1].set(xlabel="lag m [cycles]", ylabel="Δ_s²(m)  [d²]", title="(b) stationary MSD")
        ax[0, 1].legend(fontsize=7)
        ax[0, 2].semilogx(m["m"], m["slope"], "k.-")
        ax[0, 2].axhline(1, color="gray", lw=0.8)
        ax[0, 2].set(xlabel="lag m", ylabel="d log Δ_s² / d log m", title="(c) local slope", ylim=(0, 2))


class Fig4(Figure):
    name, title = "fig4", "Fig. 4: surface system, phi = 0.825: F0 series"
    panels = (1, 3)

    def collect(self):
        paths = self.runs["fig4"]
        tables, info = {}, {"runs": {}}
        msd_cols = {}
        for p in paths:
            f0 = scene_of(p)["drive"]["F0"]
            msd, m_info = msd_table(p, transient=None if self.quick else 100)
            msd_cols[f0] = msd
            m = msd["m"]
            info["runs"][f"F0={f0:g}"] = dict(m_info, slopes={f"{lo:g}-{hi:g}": fit_slope(m, msd["msd"], lo, hi)
                                                            for lo, hi in ((1, 10), (10, 100), (100, 300),
                                                                           (300, 1200))})
            tables[f"msd_F0_{f0:g}"] = msd
        f0s = sorted(msd_cols)
        lo, hi = msd_cols[f0s[0]], msd_cols[f0s[-1]]
        n = min(lo["m"].size, hi["m"].size)
        diff = np.sign(hi["msd"][:n] - lo["msd"][:n])
        flips = np.nonzero(diff[1:] != diff[:-1])[0]
        info["crossing_lowest_vs_highest_F0"] = float(lo["m"][flips[0] + 1]) if flips.size else None
        info["sign_at_short_lag"] = float(diff[0])
        for p, tag in ((paths[0], "low"), (paths[-1], "high")):
            tr = tracer_table(p, 20 if not self.quick else 5, count=5, every=1)
            big = [k[3:] for k in tr if k.startswith("vx_") and int(k[3:]) >= _n_small(p)]
            i = big[0]
            speed = np.hypot(tr[f"vx_{i}"], tr[f"vy_{i}"])
            tables[f"velocity_{tag}_F0"] = {"t": tr["t"][::5], f"vx_{i}": tr[f"vx_{i}"][::5],
                                            f"vy_{i}": tr[f"vy_{i}"][::5]}
            scale = float(np.max(speed)) if speed.size else float("nan")
            # intermittency: how often the undriven disk is (nearly) at rest between kicks, and the flatness
            # <v^4>/<v^2>^2 of its speed (bursts separated by quiet spells make it large)
            info[f"undriven_tracer_{tag}_F0"] = {
                "id": int(i), "max_speed": scale, "rms_speed": float(np.sqrt(np.mean(speed**2))),
                "fraction_below_1pct_of_max": float(np.mean(speed < 0.01 * scale)),
                "fraction_below_10pct_of_max": float(np.mean(speed < 0.1 * scale)),
                "flatness": float(np.mean(speed**4) / np.mean(speed**2) ** 2)}
        return tables, info

    def draw(self, t, fig):
        _, ax = fig
        for k in sorted((k for k in t if k.startswith("msd_F0_")), key=lambda s: float(s.split("_")[-1])):
            m = t[k]
            ax[0, 0].loglog(m["m"], m["msd"], label=f"F0 = {k.split('_')[-1]}")
        ax[0, 0].set(xlabel="lag m [cycles]", ylabel="Δ_s²(m)  [d²]", title="(a) stationary MSD")
        ax[0, 0].legend(fontsize=7)
        for j, tag in ((1, "low"), (2, "high")):
            v = t[f"velocity_{tag}_F0"]
            kx = [k for k in v if k.startswith("vx_")][0]
            ax[0, j].plot(v["t"] - v["t"][0], v[kx], lw=0.6, label="v_x")
            ax[0, j].plot(v["t"] - v["t"][0], v["vy_" + kx[3:]], lw=0.6, label="v_y")
            ax[0, j].set(xlabel="t / T", ylabel="v  [d/T]", title=f"({'b' if j == 1 else 'c'}) undriven particle "
                                                                  f"{kx[3:]}, {tag} F0")
            ax[0, j].legend(fontsize=7)


def _n_small(path: Path) -> int:
    from ..analysis import read_run

    r = read_run(path, load_frames=False)
    return int(np.sum(np.asarray(r.driven)[r.species] == 1))


class Fig5(Figure):
    name, title = "fig5", "Fig. 5: viscous, mu = 1: activity A(n) for a phi series"
    panels = (1, 2)

    def collect(self):
        series = self.runs["fig5"] + self.runs["fig6"]
        series = sorted(series, key=lambda p: scene_of(p)["system"]["phi"])
        tables, info = {}, {"series": {}, "scan": {}}
        for p in series:
            phi = scene_of(p)["system"]["phi"]
            act, a_info = activity_table(p)
            tables[f"activity_phi_{phi:g}"] = act
            info["series"][f"phi={phi:g}"] = a_info
        scan = {"F0": [], "phi": [], "A_100": [], "A_last50": [], "delta2_0": []}
        for p in self.runs["scan"]:
            d = scene_of(p)
            _, a_info = activity_table(p)
            scan["F0"].append(d["drive"]["F0"])
            scan["phi"].append(d["system"]["phi"])
            scan["A_100"].append(a_info["A_at"].get(100, float("nan")))
            scan["A_last50"].append(a_info["A_late_mean"])
            scan["delta2_0"].append(a_info["delta2_0"])
        tables["scan"] = scan
        info["scan"] = {f"F0={f:g},phi={ph:g}": a for f, ph, a in zip(scan["F0"], scan["phi"], scan["A_last50"])}
        return tables, info

    def draw(self, t, fig):
        _, ax = fig
        for k in sorted((k for k in t if k.startswith("activity_phi_")), key=lambda s: float(s.split("_")[-1])):
            a = t[k]
            ax[0, 0].loglog(a["n"][1:], a["A"][1:], label=f"φ = {k.split('_')[-1]}")
        ax[0, 0].set(xlabel="cycle n", ylabel="A(n)", title="(a) activity")
        ax[0, 0].legend(fontsize=7)
        s = t["scan"]
        for phi in np.unique(s["phi"]):
            sel = s["phi"] == phi
            ax[0, 1].semilogy(s["F0"][sel], np.maximum(s["A_last50"][sel], 1e-8), "o-", label=f"φ = {phi:g}")
        ax[0, 1].set(xlabel="F0", ylabel="A, late-time mean", title="(b) F0 scan (Δt = 0.004, 500 cycles)")
        ax[0, 1].legend(fontsize=7)


def _snapshot_frames(path: Path, quick: bool) -> list[int]:
    from ..analysis import read_run

    nf = read_run(path, load_frames=False).frames_shape[0]
    if quick:
        return [0, nf // 2, nf - 1]
    return sorted({min(100, nf - 1), min(1000, nf - 1), nf - 1})


class Fig6(Figure):
    name, title = "fig6", "Fig. 6: viscous, mu = 1, phi = 0.775: stripe order (snapshots in snapshots/)"
    panels = (1, 1)
    folder = "fig6"

    def collect(self):
        from ..render import render_run

        path = self.runs[self.folder][0]
        frames = _snapshot_frames(path, self.quick)
        self.images = render_run(path, frames=",".join(map(str, frames)), out_dir=self.out_dir / "snapshots",
                                 size=240 if self.quick else 900)
        order, o_info = stripe_series(path)
        tables = {"stripe_order": order}
        info = {"run": path.name, "snapshots": [Path(i).name for i in self.images], "stripe_order": o_info}
        for p in self.runs.get("stripe_scan", []):  # larger drives (Fig. 6 only)
            f0 = scene_of(p)["drive"]["F0"]
            tables[f"stripe_order_F0_{f0:g}"], info[f"stripe_scan_F0={f0:g}"] = stripe_series(p)
            nf = _snapshot_frames(p, self.quick)[-1]
            render_run(p, frames=str(nf), out_dir=self.out_dir / f"snapshots_F0_{f0:g}", size=240 if self.quick else 900)
        return tables, info

    def draw(self, t, fig):
        _, ax = fig
        o = t["stripe_order"]
        f0 = f", F0 = {o['F0'][0]:g}"
        ax[0, 0].semilogx(o["cycle"][1:], o["ratio"][1:], "ko-", label=f"Ψ{f0}")
        ax[0, 0].semilogx(o["cycle"][1:], 1 + o["anisotropy"][1:], "s--", color="tab:blue",
                          label=f"1 + a{f0}")
        for k in sorted(k for k in t if k.startswith("stripe_order_F0_")):
            ax[0, 0].semilogx(t[k]["cycle"][1:], t[k]["ratio"][1:], "o-", ms=3,
                              label=f"Ψ, F0 = {k.split('_')[-1]} (Δt = 0.004)")
        ax[0, 0].axhline(1, color="gray", lw=0.8)
        ax[0, 0].axhline(10, color="gray", lw=0.8, ls=":")
        ax[0, 0].set(xlabel="cycle n", ylabel="Ψ = max S(0,q_y) / max S(q_x,0);  1 + a",
                     title="stripe order of the driven species (stripes: Ψ > 10)")
        ax[0, 0].legend(fontsize=7)


class Fig7(Figure):
    name, title = "fig7", "Fig. 7: S(q_x = 0, q_y) and 2D S(q) of the driven species (phi = 0.775)"

    def collect(self):
        path = self.runs["fig6"][0]
        frames = _snapshot_frames(path, self.quick)
        line, maps = structure_factor_tables(path, frames)
        order, o_info = stripe_series(path)
        tables = {"structure_factor": line, "stripe_order": order}
        tables.update(maps)
        return tables, {"run": path.name, "stripe_order": o_info}

    panels = (1, 4)

    def draw(self, t, fig):
        _, ax = fig
        sf = t["structure_factor"]
        cols = [k for k in sf if k.startswith("S_cycle_")]
        for k in cols:
            ax[0, 0].plot(sf["q_y"], sf[k], "o-", ms=3, label=f"cycle {k.split('_')[-1]}")
        ax[0, 0].set(xlabel="q_y", ylabel="S(0, q_y)", title="(a) driven species")
        ax[0, 0].legend(fontsize=7)
        maps = sorted((k for k in t if k.startswith("S2d_cycle_")), key=lambda s: int(s.split("_")[-1]))
        for j, k in enumerate(maps[-3:]):
            m = t[k]
            K = int(m["k_x"].max())
            img = m["S"].reshape(2 * K + 1, 2 * K + 1)
            im = ax[0, 1 + j].imshow(np.log10(np.maximum(img, 1e-3)), origin="lower", extent=(-K - .5, K + .5,
                                                                                              -K - .5, K + .5),
                                     cmap="magma")
            ax[0, 1 + j].set(xlabel="k_x", ylabel="k_y", title=f"log10 S(q), cycle {k.split('_')[-1]}")
            fig[0].colorbar(im, ax=ax[0, 1 + j], shrink=0.8)


class Fig8(Fig6):
    name, title = "fig8", "Fig. 8: surface system, phi = 0.795: stripe order (snapshots in snapshots/)"
    folder = "fig9"

    def collect(self):
        self.runs = {"fig9": [p for p in self.runs["fig9"] if abs(scene_of(p)["system"]["phi"] - 0.795) < 1e-9]}
        return super().collect()


class Fig9(Figure):
    name, title = "fig9", "Fig. 9: surface system: activity A(n) for a phi series"
    panels = (1, 1)

    def collect(self):
        tables, info = {}, {}
        for p in sorted(self._series(), key=lambda p: (scene_of(p)["system"]["phi"],
                                                                                 scene_of(p)["system"]["seed"])):
            d = scene_of(p)
            act, a_info = activity_table(p)
            key = f"activity_phi_{d['system']['phi']:g}_seed_{d['system']['seed']}"
            tables[key] = act
            info[key] = a_info
        return tables, info

    def draw(self, t, fig):
        from matplotlib import colormaps

        _, ax = fig
        phis = sorted({float(k.split("_")[2]) for k in t})
        cmap = colormaps["viridis"]
        for k in sorted(t, key=lambda k: (float(k.split("_")[2]), k.split("_")[4])):
            a = t[k]
            _, _, phi, _, seed = k.split("_")
            colour = cmap(phis.index(float(phi)) / max(len(phis) - 1, 1))
            ax[0, 0].loglog(a["n"][1:], a["A"][1:], ls="-" if seed == "1" else "--", color=colour,
                            label=f"φ = {phi}, seed {seed}")
        ax[0, 0].set(xlabel="cycle n", ylabel="A(n)", title="surface system")
        ax[0, 0].legend(fontsize=6, ncol=2)


class Fig10(Figure):
    name, title = "fig10", "Fig. 10: surface system: OP = Δ_s²(1) and τ against phi"
    panels = (1, 1)

    def collect(self):
        cols = {"phi": [], "seed": [], "op": [], "tau": [], "tau_crossed": [], "tau_A": [], "tau_A_reached": [],
                "A_final": []}
        for p in self._series():
            d = scene_of(p)
            _, m_info = msd_table(p, transient=None)
            act, a_info = activity_table(p)
            cols["phi"].append(d["system"]["phi"])
            cols["seed"].append(d["system"]["seed"])
            cols["op"].append(m_info["op"])
            cols["tau"].append(m_info["tau"])
            cols["tau_crossed"].append(int(m_info["tau_status"] == "crossed"))
            # the paper's Δ²(τ, 1) = 10⁻¹ read as A(τ) = 0.1 (Δ² itself is ~10⁻³ d² here): the first cycle at
            # which the activity falls to a tenth, or the run's length as a lower bound
            below = np.nonzero(act["A"][1:] <= 0.1)[0]
            cols["tau_A"].append(float(act["n"][1 + below[0]]) if below.size else float(a_info["cycles"]))
            cols["tau_A_reached"].append(int(below.size > 0))
            cols["A_final"].append(a_info["A_late_mean"])
        order = np.lexsort((cols["seed"], cols["phi"]))
        cols = {k: np.asarray(v)[order] for k, v in cols.items()}
        info = {f"phi={ph:g},seed={s}": {"op": float(o), "tau": float(tau), "tau_crossed": bool(c), "tau_A": float(ta),
                                         "tau_A_reached": bool(r), "A_late_mean": float(af)}
                for ph, s, o, tau, c, ta, r, af in zip(cols["phi"], cols["seed"], cols["op"], cols["tau"],
                                                      cols["tau_crossed"], cols["tau_A"], cols["tau_A_reached"],
                                                      cols["A_final"])}
        return {"order_parameter": cols}, info

    def draw(self, t, fig):
        _, ax = fig
        c = t["order_parameter"]
        ax2 = ax[0, 0].twinx()
        ok = c["tau_A_reached"] > 0
        ax[0, 0].semilogy(c["phi"][ok], c["tau_A"][ok], "bs", label="τ: A(τ) = 0.1")
        ax[0, 0].semilogy(c["phi"][~ok], c["tau_A"][~ok], "b^", mfc="none", label="τ > run length")
        ax2.semilogy(c["phi"], np.maximum(c["op"], 1e-12), "ro", label="OP = Δ_s²(1)")
        # separate ranges on the two axes, so τ's markers and OP's do not sit on top of each other
        ax[0, 0].set(xlabel="φ", ylabel="τ [cycles]", title="surface system (both seeds)",
                     ylim=(0.5 * max(np.nanmin(c["tau_A"]), 1), 3 * np.nanmax(c["tau_A"])))
        ax2.set_ylim(1e-3 * max(np.nanmin(c["op"]), 1e-12), 10 * np.nanmax(c["op"]))
        ax2.set_ylabel("OP  [d²]")
        ax[0, 0].legend(loc="upper left", fontsize=7)
        ax2.legend(loc="upper right", fontsize=7)


class Claim7(Figure):
    name, title = "claim7", "Claim 7: stripes with Gaussian radii; surface system at lower omega"
    panels = (1, 2)

    def collect(self):
        from ..render import render_run

        tables, info = {}, {}
        for p in self.runs["claim7"]:
            frames = _snapshot_frames(p, self.quick)
            render_run(p, frames=",".join(map(str, frames)), out_dir=self.out_dir / p.stem,
                       size=240 if self.quick else 900)
            order, o_info = stripe_series(p)
            tables[f"stripe_order_{p.stem}"] = order
            info[p.stem] = o_info
        return tables, info

    def draw(self, t, fig):
        _, ax = fig
        for k, o in t.items():
            ax[0, 0].semilogx(o["cycle"][1:], o["ratio"][1:], "o-", label=k[len("stripe_order_"):])
        ax[0, 0].axhline(1, color="gray", lw=0.8)
        ax[0, 0].set(xlabel="cycle n", ylabel="Ψ = max S(0,q_y) / max S(q_x,0)", title="stripe order")
        ax[0, 0].legend(fontsize=7)
        for j, (k, o) in enumerate(t.items()):
            if "comp_Q2" in o:
                ax[0, 1].semilogx(o["cycle"][1:], o["comp_Q2"][1:], "o-", color=f"C{j}", label=f"Q2, {k[13:]}")
                ax[0, 1].semilogx(o["cycle"][1:], o["comp_a1"][1:], "s--", color=f"C{j}", mfc="none", label="a1")
        ax[0, 1].axhline(0, color="gray", lw=0.8)
        ax[0, 1].set(xlabel="cycle n", ylabel="composition anisotropy", ylim=(-1.05, 1.05),
                     title="S_cc anisotropy (+1 bands ⊥ drive, −1 lanes ∥ drive)")
        ax[0, 1].legend(fontsize=6)


FIGURE_CLASSES: dict[str, type[Figure]] = {c.name: c for c in (Fig2, Fig3, Fig4, Fig5, Fig6, Fig7, Fig8, Fig9,
                                                                Fig10, Claim7)}
