"""Figures of Möbius & Heussinger from run files (matplotlib, Agg canvas, PNG out).

Each function takes run-file paths and an output path, reads the runs through
:func:`taichi_gran.analysis.read_run` and the ``/analysis`` group (computed on the fly,
without writing, when a file has none) and writes one PNG. Figures are drawn on an Agg
canvas directly (no pyplot, no display, the global backend is left alone).

Kinds (for :func:`plot`): ``fig2`` x(t) of a few tracers and their x–y loops; ``fig3`` one
tracer's x–y trajectory over many cycles; ``fig4a`` Δ_s²(m) vs m for several runs (F0);
``fig4bc`` velocity of an undriven tracer vs t; ``fig5``/``fig9`` activity A(n) vs n for
several φ; ``fig7`` S(0, q_y) at several times; ``fig10`` OP and τ vs φ.

Legends of several runs name the figure's own parameter (F0 or φ) and, after it, every
scene parameter that differs between the runs plotted (:func:`run_labels`), so two runs at
the same φ that differ in F0 read "φ = 0.775, F0 = 200" and "φ = 0.775, F0 = 50".
"""
from __future__ import annotations

import os
import warnings
from typing import Any, Callable, Sequence, Union

import numpy as np
from numpy.typing import ArrayLike
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

from . import analysis as _an
from .scene import NOT_THE_RUN
from .analysis import AnalysisError

__all__ = [
    "KINDS",
    "plot",
    "fig2_tracer_loops",
    "fig3_trajectory",
    "fig4a_msd",
    "fig4bc_velocity",
    "fig5_activity",
    "fig9_activity",
    "fig7_structure_factor",
    "fig10_order_parameter",
    "differing_parameters",
    "run_labels",
]

#: One run file or several, as the figure functions take them.
RunPaths = Union[str, os.PathLike, Sequence[Union[str, os.PathLike]]]

_TRACER_HINT = "run the scene with output.tracers set (a list of particle ids) to record tracer data"


# ------------------------------------------------------------------------------------------
# helpers
# ------------------------------------------------------------------------------------------


def _paths(paths: RunPaths) -> list[str]:
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    paths = [os.fspath(p) for p in paths]
    if not paths:
        raise ValueError("no run files given")
    return paths


def _figure(nrows: int = 1, ncols: int = 1, size: tuple[float, float] = (5.0, 3.8)) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=(size[0] * ncols, size[1] * nrows), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes


def _save(fig: Figure, out: str | os.PathLike, dpi: int = 120) -> str:
    """Write the PNG through a temporary file renamed over ``out``: never half a figure."""
    from .outputs import atomic_output

    out = os.fspath(out)
    with atomic_output(out) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    return out


def _analysis(path: str, **kw: Any) -> dict:
    """The stored /analysis results of a run, or a fresh computation (not written)."""
    try:
        return _an.load_analysis(path)
    except AnalysisError as exc:
        if "no /analysis group" not in str(exc):
            raise
    return _an.compute_analysis(path, **kw)


def _scene_value(run: _an.RunData, section: str, key: str) -> Any:
    if not run.scene_yaml:
        return None
    try:
        import yaml

        data = yaml.safe_load(run.scene_yaml)
        return data[section][key]
    except Exception:
        return None


def _label_phi(run: _an.RunData) -> str:
    return rf"$\phi = {run.phi:.3f}$"


def _label_f0(run: _an.RunData) -> str:
    f0 = _scene_value(run, "drive", "F0")
    if f0 is None:
        return os.path.splitext(os.path.basename(run.path))[0]
    return rf"$F_0 = {float(f0):g}$"


# Scene keys that say how a run was computed or written, not what it simulates: never in a legend.
_NOT_PHYSICS_SECTIONS = ("output", "engine")
_NOT_PHYSICS_KEYS = ("name", "initial.path", "initial.frame") + tuple(f"integration.{k}" for k in NOT_THE_RUN)
# Mathtext symbols of the scene keys that have one in the paper.
_SYMBOLS = {
    "system.phi": r"\phi", "system.n": "N", "drive.F0": "F_0", "drive.omega": r"\omega", "drive.Fc": "F_c",
    "contact.mu": r"\mu", "contact.kn": "k_n", "contact.kt": "k_t", "contact.gamma_n": r"\gamma_n",
    "contact.gamma_t": r"\gamma_t", "integration.dt": r"\Delta t",
}
# Plain-text names of other keys that read better short.
_NAMES = {"system.seed": "seed", "integration.integrator": "integrator", "integration.precision": "precision",
          "initial.source": "initial state"}


def _flat_scene(run: _an.RunData) -> dict | None:
    """The run's resolved scene as ``{"section.key": value}`` (species as ``species.<name>.<key>``),
    without the keys that do not change the physics; None if the file stores no scene."""
    if not run.scene_yaml:
        return None
    import yaml

    data = yaml.safe_load(run.scene_yaml)
    if not isinstance(data, dict):
        return None
    flat: dict = {}

    def walk(prefix: str, value: Any) -> None:
        if isinstance(value, dict):
            for k, v in value.items():
                walk(f"{prefix}.{k}" if prefix else str(k), v)
        else:
            flat[prefix] = value

    for section, value in data.items():
        if section in _NOT_PHYSICS_SECTIONS:
            continue
        if section == "species" and isinstance(value, list):
            for k, sp in enumerate(value):
                name = sp.get("name", k) if isinstance(sp, dict) else k
                walk(f"species.{name}", {key: v for key, v in sp.items() if key != "name"}
                     if isinstance(sp, dict) else sp)
        else:
            walk(str(section), value)
    return {k: v for k, v in flat.items() if k not in _NOT_PHYSICS_KEYS}


def differing_parameters(runs: Sequence[_an.RunData]) -> list[str]:
    """Scene keys (``section.key``) whose resolved values differ between ``runs``, in scene order.

    A key that some runs lack counts as differing. Runs without a stored scene, or a single run,
    give no keys. Keys of ``output`` and ``engine`` and the run name are never compared.
    """
    scenes = [_flat_scene(r) for r in runs]
    if len(scenes) < 2 or any(sc is None for sc in scenes):
        return []
    keys = list(dict.fromkeys(k for sc in scenes for k in sc))
    missing = object()
    return [k for k in keys if len({repr(sc.get(k, missing)) for sc in scenes}) > 1]


def _format_value(value: Any) -> str:
    if isinstance(value, bool) or value is None:
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (list, tuple)):
        return "(" + ", ".join(_format_value(v) for v in value) + ")"
    return str(value)


def _format_parameter(key: str, value: Any) -> str:
    symbol = _SYMBOLS.get(key)
    if symbol is not None:
        return rf"${symbol} = {_format_value(value)}$"
    if key in _NAMES:
        return f"{_NAMES[key]} = {_format_value(value)}"
    if key.startswith("species."):
        _, name, rest = key.split(".", 2)
        return f"{name} {rest} = {_format_value(value)}"
    return f"{key} = {_format_value(value)}"


def run_labels(runs: Sequence[_an.RunData], default: Callable[[_an.RunData], str] | None = None,
               default_key: str | None = None) -> list[str]:
    """Legend entries for several runs: the figure's own label, then the parameters that differ.

    Args:
        runs: The runs plotted, in legend order.
        default: The figure's label of one run (e.g. φ); None for none.
        default_key: The scene key ``default`` shows (e.g. ``system.phi``), left out of the
            differing parameters so it is not named twice.

    Returns:
        One label per run, e.g. ``"$\\phi = 0.775$, $F_0 = 200$"``; the file name where a run has
        neither a default label nor differing parameters.
    """
    keys = [k for k in differing_parameters(runs) if k != default_key]
    labels = []
    for run in runs:
        scene = _flat_scene(run) or {}
        parts = [default(run)] if default is not None else []
        parts += [_format_parameter(k, scene[k]) for k in keys if k in scene]
        labels.append(", ".join(parts) if parts else os.path.splitext(os.path.basename(run.path))[0])
    return labels


def _tracers(run: _an.RunData) -> dict:
    tr = run.tracers
    if tr is None or tr["position"].shape[0] == 0 or tr["id"].size == 0:
        raise AnalysisError(f"{run.path}: no tracer data (/particles/tracers, or /observables/tracers in older "
                            f"files, is missing or empty); {_TRACER_HINT}")
    return tr


def _pick_tracers(tr: dict, ids: int | Sequence[int] | None, count: int) -> list[int]:
    """Column indices into the tracer arrays for the requested particle ids (or the first few)."""
    all_ids = [int(i) for i in tr["id"]]
    if ids is None:
        return list(range(min(count, len(all_ids))))
    if isinstance(ids, (int, np.integer)):
        ids = [ids]
    cols = []
    for i in ids:
        if int(i) not in all_ids:
            raise AnalysisError(f"particle {i} is not a recorded tracer (tracers: {all_ids})")
        cols.append(all_ids.index(int(i)))
    return cols


def _tracer_time(run: _an.RunData, tr: dict) -> np.ndarray:
    if "time" in tr:
        return np.asarray(tr["time"], dtype=float) / run.period
    return np.asarray(tr["step"], dtype=float) * run.dt / run.period


def _last_cycles(t: np.ndarray, cycles: float | None) -> np.ndarray:
    """Boolean selection of the samples in the last ``cycles`` driving cycles (None: all)."""
    if cycles is None or t.size == 0:
        return np.ones(t.size, dtype=bool)
    return t >= t[-1] - float(cycles)


def _positive(y: ArrayLike) -> np.ndarray:
    y = np.asarray(y, dtype=float).copy()
    y[~(y > 0)] = np.nan
    return y


# ------------------------------------------------------------------------------------------
# figures
# ------------------------------------------------------------------------------------------


def fig2_tracer_loops(paths: RunPaths, out: str | os.PathLike, tracers: int | Sequence[int] | None = None,
                      n_tracers: int = 3, cycles: float | None = 3) -> str:
    """Fig. 2: (a) x(t) of a few tracers, (b) their loops x(t) vs y(t).

    Args:
        paths: One run file (the first of a list is used).
        out: PNG path.
        tracers: Particle ids to show (default the first ``n_tracers`` recorded).
        n_tracers: See ``tracers``.
        cycles: Show the last this many driving cycles (None: the whole record).
    """
    run = _an.read_run(_paths(paths)[0], load_frames=False)
    tr = _tracers(run)
    cols = _pick_tracers(tr, tracers, n_tracers)
    t = _tracer_time(run, tr)
    sel = _last_cycles(t, cycles)
    fig, ax = _figure(1, 2)
    for c in cols:
        x = tr["position"][sel, c, 0]
        y = tr["position"][sel, c, 1]
        lab = f"particle {int(tr['id'][c])}"
        ax[0, 0].plot(t[sel], x - x[0], lw=1.0, label=lab)
        ax[0, 1].plot(x - x[0], y - y[0], lw=1.0, label=lab)
    ax[0, 0].set_xlabel(r"$t / T$")
    ax[0, 0].set_ylabel(r"$x(t) - x(t_0)$  [$d$]")
    ax[0, 0].set_title("(a)", loc="left")
    ax[0, 1].set_xlabel(r"$x(t) - x(t_0)$  [$d$]")
    ax[0, 1].set_ylabel(r"$y(t) - y(t_0)$  [$d$]")
    ax[0, 1].set_title("(b)", loc="left")
    ax[0, 0].legend(fontsize="small")
    fig.suptitle(_label_phi(run))
    return _save(fig, out)


def fig3_trajectory(paths: RunPaths, out: str | os.PathLike, tracer: int | None = None,
                    cycles: float | None = None) -> str:
    """Fig. 3: one tracer's x–y trajectory over many cycles, coloured by t/T.

    Args:
        paths: One run file (the first of a list is used).
        out: PNG path.
        tracer: Particle id (default the first recorded tracer).
        cycles: Show the last this many cycles (None: the whole record).
    """
    run = _an.read_run(_paths(paths)[0], load_frames=False)
    tr = _tracers(run)
    c = _pick_tracers(tr, None if tracer is None else [tracer], 1)[0]
    t = _tracer_time(run, tr)
    sel = _last_cycles(t, cycles)
    x, y, t = tr["position"][sel, c, 0], tr["position"][sel, c, 1], t[sel]
    fig, ax = _figure(1, 1, size=(5.2, 4.6))
    a = ax[0, 0]
    pts = np.column_stack([x, y]).reshape(-1, 1, 2)
    segs = np.concatenate([pts[:-1], pts[1:]], axis=1) if len(pts) > 1 else np.zeros((0, 2, 2))
    lc = LineCollection(segs, cmap="viridis", linewidths=0.8)
    lc.set_array(t[:-1] if t.size > 1 else t)
    a.add_collection(lc)
    a.autoscale()
    a.set_aspect("equal", adjustable="datalim")
    fig.colorbar(lc, ax=a, label=r"$t / T$")
    a.set_xlabel(r"$x$  [$d$]")
    a.set_ylabel(r"$y$  [$d$]")
    a.set_title(f"particle {int(tr['id'][c])}, {_label_phi(run)}")
    return _save(fig, out)


def fig4a_msd(paths: RunPaths, out: str | os.PathLike, labels: Sequence[str] | None = None, species: str | None = None,
              **analysis_opts: Any) -> str:
    """Fig. 4a: stationary MSD Δ_s²(m) vs lag m (log–log) for several runs (e.g. several F0).

    Args:
        paths: Run files.
        out: PNG path.
        labels: Legend entries (default F0 from the scene and the parameters that differ
            between the runs, else the file name).
        species: Species name (default all particles).
        **analysis_opts: Passed to :func:`taichi_gran.analysis.compute_analysis` for runs
            without an ``/analysis`` group.
    """
    paths = _paths(paths)
    runs = [_an.read_run(p, load_frames=False) for p in paths]
    auto = run_labels(runs, _label_f0, "drive.F0")
    fig, ax = _figure()
    a = ax[0, 0]
    for i, (p, run) in enumerate(zip(paths, runs)):
        res = _analysis(p, **analysis_opts)["msd"]
        if species is None:
            y = res["all"]
        elif species in res.get("species", {}):
            y = res["species"][species]
        else:
            raise AnalysisError(f"{p}: no species {species!r} in the analysis (have {sorted(res.get('species', {}))})")
        m = np.asarray(res["lag"])
        keep = m > 0
        lab = labels[i] if labels is not None else auto[i]
        a.loglog(m[keep], _positive(np.asarray(y)[keep]), lw=1.2, label=lab)
    a.set_xlabel(r"lag $m$  [cycles]")
    a.set_ylabel(r"$\Delta_s^2(m)$  [$d^2$]")
    a.set_title("(a)" + ("" if species is None else f"  {species}"), loc="left")
    a.legend(fontsize="small")
    return _save(fig, out)


def fig4bc_velocity(paths: RunPaths, out: str | os.PathLike, component: str = "abs", tracer: int | None = None,
                    cycles: float | None = 20,
                    labels: Sequence[str] | None = None) -> str:
    """Figs. 4b,c: velocity of a typical undriven (passive) tracer vs t, one panel per run.

    Args:
        paths: Run files, e.g. small F0 (b) and large F0 (c).
        out: PNG path.
        component: 'abs' (|v|) or 'x' (v_x).
        tracer: Particle id (default the first recorded tracer of an undriven species).
        cycles: Show the last this many cycles (None: all).
        labels: Panel titles (default F0 from the scene and the parameters that differ).
    """
    if component not in ("abs", "x"):
        raise ValueError(f"component must be 'abs' or 'x', got {component!r}")
    paths = _paths(paths)
    runs = [_an.read_run(p, load_frames=False) for p in paths]
    auto = run_labels(runs, _label_f0, "drive.F0")
    fig, ax = _figure(len(paths), 1, size=(6.0, 2.6))
    for i, (p, run) in enumerate(zip(paths, runs)):
        tr = _tracers(run)
        if "velocity" not in tr:
            raise AnalysisError(f"{p}: tracer data has no velocities; {_TRACER_HINT}")
        if tracer is None:
            driven = np.asarray(run.driven)
            sp = run.species[np.asarray(tr["id"], dtype=np.int64)]
            passive = [j for j, s in enumerate(sp) if s < driven.size and not driven[s]]
            if passive:
                c = passive[0]
            else:
                warnings.warn(f"{p}: no undriven tracer recorded; showing tracer {int(tr['id'][0])}", stacklevel=2)
                c = 0
        else:
            c = _pick_tracers(tr, [tracer], 1)[0]
        t = _tracer_time(run, tr)
        sel = _last_cycles(t, cycles)
        v = tr["velocity"][sel, c, :]
        y = np.hypot(v[:, 0], v[:, 1]) if component == "abs" else v[:, 0]
        a = ax[i, 0]
        a.plot(t[sel], y, lw=0.8)
        a.set_ylabel(r"$|\vec v|$" if component == "abs" else r"$v_x$")
        panel = "(" + chr(ord("b") + i) + ")" if i < 25 else ""
        title = labels[i] if labels is not None else auto[i]
        a.set_title(f"{panel}  {title}, particle {int(tr['id'][c])}", loc="left")
    ax[-1, 0].set_xlabel(r"$t / T$")
    return _save(fig, out)


def _activity_figure(paths: RunPaths, out: str | os.PathLike, labels: Sequence[str] | None, tag: str,
                     **analysis_opts: Any) -> str:
    paths = _paths(paths)
    rows = []
    for p in paths:
        run = _an.read_run(p, load_frames=False)
        rows.append((run.phi, p, run))
    auto = run_labels([row[2] for row in rows], _label_phi, "system.phi")
    order = sorted(range(len(rows)), key=lambda i: rows[i][0])
    fig, ax = _figure()
    a = ax[0, 0]
    for i in order:
        phi, p, run = rows[i]
        act = _analysis(p, **analysis_opts)["activity"]
        n, A = np.asarray(act["n"]), np.asarray(act["A"])
        keep = n > 0
        lab = labels[i] if labels is not None else auto[i]
        a.loglog(n[keep], _positive(A[keep]), lw=1.2, label=lab)
    a.set_xlabel(r"$n$  [cycles]")
    a.set_ylabel(r"$A(n) = \Delta^2(n,1)/\Delta^2(0,1)$")
    a.set_title(tag, loc="left")
    a.legend(fontsize="small")
    return _save(fig, out)


def fig5_activity(paths: RunPaths, out: str | os.PathLike, labels: Sequence[str] | None = None,
                  **analysis_opts: Any) -> str:
    """Fig. 5: activity A(n) vs n (log axes) for several φ (viscous system).

    Args:
        paths: Run files (sorted by φ in the legend).
        out: PNG path.
        labels: Legend entries, in the order of ``paths`` (default φ and the parameters that
            differ between the runs).
        **analysis_opts: For runs without ``/analysis``.
    """
    return _activity_figure(paths, out, labels, "Fig. 5", **analysis_opts)


def fig9_activity(paths: RunPaths, out: str | os.PathLike, labels: Sequence[str] | None = None,
                  **analysis_opts: Any) -> str:
    """Fig. 9: activity A(n) vs n (log axes) for several φ (surface system). See :func:`fig5_activity`."""
    return _activity_figure(paths, out, labels, "Fig. 9", **analysis_opts)


def fig7_structure_factor(paths: RunPaths, out: str | os.PathLike, species: str | None = None,
                          frames: Sequence[int] | None = None,
                          k_max: int | None = None) -> str:
    """Fig. 7: S(q_x = 0, q_y) vs q_y at several times.

    Uses the frames stored in ``/analysis`` (``structure_factor``); with ``frames`` or
    ``k_max`` given, or no stored analysis, S is computed from the frames.

    Args:
        paths: One run file (the first of a list is used).
        out: PNG path.
        species: Species name (default: the first driven species, as the segregating
            one; 'all' for all particles).
        frames: Stroboscopic frame indices (cycles) to show.
        k_max: Largest k of q_y = 2πk/L_y.
    """
    p = _paths(paths)[0]
    run = _an.read_run(p, load_frames=False)
    if species is None:
        driven = [run.species_names[s] for s in range(len(run.species_names))
                  if s < len(run.driven) and run.driven[s]]
        species = driven[0] if driven else "all"
    if species != "all":
        run.species_index(species)  # clear error for an unknown name
    sq = None
    if frames is None and k_max is None:
        try:
            sq = _an.load_analysis(p)["structure_factor"]
        except AnalysisError:
            sq = None
    if sq is None or np.asarray(sq["all"]).shape[0] == 0:
        kw = {} if k_max is None else {"k_max": int(k_max)}
        sq = _an.compute_analysis(p, sq_frames=frames, **kw)["structure_factor"]
    if species != "all" and species not in sq.get("species", {}):
        raise AnalysisError(f"{p}: no structure factor of species {species!r} stored "
                            f"(have {sorted(sq.get('species', {}))}); re-run the analysis")
    S = np.asarray(sq["all"]) if species == "all" else np.asarray(sq["species"][species])
    q = np.asarray(sq["q"])
    fig, ax = _figure()
    a = ax[0, 0]
    for j, n in enumerate(np.asarray(sq["cycle"])):
        a.plot(q, S[j], marker="o", ms=3, lw=1.0, label=rf"$n = {int(n)}$")
    a.set_xlabel(r"$q_y$  [$d^{-1}$]")
    a.set_ylabel(r"$S(q_x = 0, q_y)$")
    a.set_title(f"(a)  {species}, {_label_phi(run)}", loc="left")
    a.legend(fontsize="small")
    return _save(fig, out)


def fig10_order_parameter(paths: RunPaths, out: str | os.PathLike, threshold: float = 0.1,
                          transient: int | None = None,
                          window: int | None = None) -> str:
    """Fig. 10: τ (left axis) and OP = Δ_s²(1) (right axis) vs φ.

    Runs whose Δ²(n, 1) never fell below the threshold are drawn as open triangles at the run
    length (τ exceeds it).

    Args:
        paths: Run files.
        out: PNG path.
        threshold: Δ²(τ, 1) = threshold (paper: 10⁻¹).
        transient: Stationary window start (see :class:`taichi_gran.analysis.OrderParameter`).
        window: Stationary window length.
    """
    scan = _an.OrderParameterScan(transient=transient, window=window, threshold=threshold).compute(_paths(paths))
    fig, ax = _figure()
    a = ax[0, 0]
    a.plot(scan.phi, scan.tau, "o-", color="C0", label=r"$\tau$")
    lb = np.asarray(scan.tau_lower_bound)
    if np.any(np.isfinite(lb)):
        a.plot(scan.phi, lb, "^", mfc="none", color="C0", label=r"$\tau >$ run length")
    a.set_xlabel(r"$\phi$")
    a.set_ylabel(rf"$\tau$: $\Delta^2(\tau, 1) = {threshold:g}$  [cycles]", color="C0")
    b = a.twinx()
    b.plot(scan.phi, scan.op, "s--", color="C3", label=r"OP")
    b.set_ylabel(r"OP $= \Delta_s^2(1)$  [$d^2$]", color="C3")
    h1, l1 = a.get_legend_handles_labels()
    h2, l2 = b.get_legend_handles_labels()
    a.legend(h1 + h2, l1 + l2, fontsize="small", loc="best")
    return _save(fig, out)


# ------------------------------------------------------------------------------------------
# dispatcher
# ------------------------------------------------------------------------------------------

KINDS: dict[str, Callable[..., str]] = {
    "fig2": fig2_tracer_loops,
    "fig3": fig3_trajectory,
    "fig4a": fig4a_msd,
    "fig4bc": fig4bc_velocity,
    "fig5": fig5_activity,
    "fig7": fig7_structure_factor,
    "fig9": fig9_activity,
    "fig10": fig10_order_parameter,
}


def plot(kind: str, paths: RunPaths, out: str | os.PathLike, **opts: Any) -> str:
    """Draw one figure of the paper from run files.

    Args:
        kind: One of ``fig2, fig3, fig4a, fig4bc, fig5, fig7, fig9, fig10``.
        paths: Run file(s).
        out: Output PNG path.
        **opts: Options of the figure function (e.g. ``tracers=[3, 7]`` for fig2).

    Returns:
        The PNG path.

    Raises:
        ValueError: Unknown kind (the message lists the allowed ones); AnalysisError (a
            ValueError) for files without the needed data, e.g. tracers.
    """
    try:
        fn = KINDS[kind]
    except (KeyError, TypeError):
        raise ValueError(f"unknown plot kind {kind!r}; allowed: {', '.join(KINDS)}") from None
    return fn(paths, out, **opts)
