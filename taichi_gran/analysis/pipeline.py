"""The whole-file analysis: every quantity of one run (:func:`compute_analysis`), stored in and read
back from the file's ``/analysis`` group (:func:`write_analysis`, :func:`load_analysis`), both in one
call (:func:`analyze_file`, what ``taichi-gran analyze`` runs)."""
from __future__ import annotations

import datetime as _dt
import os
import warnings
from typing import Sequence

import h5py
import numpy as np

from .. import __version__
from ..errors import AnalysisError, RunFileError, RunWriteError
from ..log_spacing import log_spaced
from ..packing import packing_fraction
from ..runfile import RunFile, decoded, free_bytes, open_run
from ..runfile.writer import LIMIT_MARGIN, file_size_limit
from ._frames import DEFAULT_CHUNK_BYTES, DEFAULT_LOAD_BYTES, Frames, component_axes
from .activity import Activity
from .msd import StroboscopicMSD, resolve_window
from .order import OrderParameter
from .rundata import check_analysable
from .structure import StructureFactor

#: Version of the layout of the ``/analysis`` group written by :func:`write_analysis`.
ANALYSIS_FORMAT = 1


# --------------------------------------------------------------------------------------------
# computing
# --------------------------------------------------------------------------------------------


def _stroboscopic_index(run: RunFile) -> tuple[np.ndarray, np.ndarray, int]:
    """Frames at integer cycles: (frame indices, cycle numbers, cycles per frame)."""
    sp = run.period / run.dt
    if sp >= 1 and abs(sp - round(sp)) <= 1e-6 * sp:
        # the scene guarantees an integer number of steps per period: use the integer steps
        spp = int(round(sp))
        step = run.step
        idx = np.nonzero(step % spp == 0)[0]
        c = (step // spp).astype(float)
    else:
        c = run.time / run.period
        near = np.abs(c - np.round(c)) < 1e-6 * np.maximum(1.0, np.abs(c))
        idx = np.nonzero(near)[0]
    if idx.size < 2:
        raise AnalysisError(
            f"{run.path}: fewer than 2 frames at integer driving cycles t = nT "
            f"(T = {run.period}); the stroboscopic analysis needs frames every k periods"
        )
    cyc = np.round(c[idx]).astype(np.int64)
    dc = np.diff(cyc)
    if np.any(dc <= 0) or np.any(dc != dc[0]):
        raise AnalysisError(f"{run.path}: integer-cycle frames are not evenly spaced (cycle steps {np.unique(dc)})")
    return idx, cyc, int(dc[0])


def _log_frames(n: int, count: int) -> list[int]:
    """``count`` frame indices log-spaced over 0..n−1 (fewer where they coincide)."""
    if n <= 0 or count <= 0:
        return []
    return [int(i) - 1 for i in log_spaced(1, n, min(count, n))]


def _structure_factors(run: RunFile, idx: np.ndarray, cyc: np.ndarray, sq_idx: list, k_max: int,
                       present: list) -> tuple[dict, tuple[float, float]]:
    """S(0, q_y) of all particles and of each species present, at the stroboscopic frames ``sq_idx``
    (``idx``: their frame indices in the file, ``cyc``: their cycles): the ``structure_factor`` group,
    and (q, S) of the peak of the last frame's S of all particles (NaN without frames)."""
    names = run.species_names
    sf_all, sf = StructureFactor(k_max), StructureFactor(k_max)  # all particles, one species
    sq_all, sq_sp = [], {names[s]: [] for s in present}
    for i in sq_idx:
        p = np.asarray(run.positions[int(idx[i])], dtype=float)
        sq_all.append(sf_all.compute(p, run.box).S)
        for s in present:
            sq_sp[names[s]].append(sf.compute(p, run.box, run.species == s).S)
    k = sf_all.k
    if sq_idx:
        q, peak = sf_all.q, (float(sf_all.peak_q), float(sf_all.peak_S))
    else:  # nothing computed: q = 2πk/L_y as StructureFactor has it
        q, peak = 2.0 * np.pi * k / float(run.box[1]), (float("nan"), float("nan"))
    empty = np.zeros((0, k.size))
    return {
        "k": k,
        "q": q,
        "frame": np.asarray(sq_idx, dtype=np.int64),
        "cycle": (cyc[sq_idx] - cyc[0]).astype(np.int64) if sq_idx else np.zeros(0, np.int64),
        "step": run.step[idx[sq_idx]] if sq_idx else np.zeros(0, np.int64),
        "all": np.asarray(sq_all) if sq_all else empty,
        "species": {nm: (np.asarray(v) if v else empty) for nm, v in sq_sp.items()},
    }, peak


def compute_analysis(
    path: str | os.PathLike,
    transient: int | None = None,
    window: int | None = None,
    k_max: int = 20,
    threshold: float = 0.1,
    component: str = "x",
    sq_frames: Sequence[int] | None = None,
    n_sq_frames: int = 6,
    chunk_bytes: int = DEFAULT_CHUNK_BYTES,
    load_bytes: int = DEFAULT_LOAD_BYTES,
) -> dict:
    """Compute the full analysis of one run without writing anything.

    Args:
        path: The run file.
        transient: Frames skipped before the stationary window (default: half the run).
        window: Window length in frames (default: to the end).
        k_max: Largest k of S(0, q_y = 2πk/L_y).
        threshold: Δ² value defining τ.
        component: MSD coordinate, 'x' (default), 'y' or 'xy'.
        sq_frames: Indices (into the stroboscopic frames) where S is computed; default
            ``n_sq_frames`` frames log-spaced from the first to the last.
        n_sq_frames: See ``sq_frames``.
        chunk_bytes: Working-memory bound of the chunked MSD computation.
        load_bytes: Frames (selected coordinates) up to this size are read into memory in
            one pass; larger runs are read in particle slabs (one pass over the file each).

    Returns:
        Nested dict with the layout of the ``/analysis`` group: ``attrs`` (scalars), ``msd``,
        ``activity``, ``structure_factor`` (arrays; per-species arrays under ``species``).

    Raises:
        RunFileError: the file cannot be read (missing, not a run, damaged, no frames).
        AnalysisError: the frames do not allow the analysis asked for (window, sq_frames).
    """
    with RunFile(path) as run:
        check_analysable(run)
        idx, cyc, cpf = _stroboscopic_index(run)
        dset = run.positions
        all_frames = idx.size == dset.shape[0] and np.array_equal(idx, np.arange(idx.size))
        fr = Frames(dset, component_axes(component), None if all_frames else idx, load_bytes=load_bytes)
        names = run.species_names
        present = [int(s) for s in np.unique(run.species)]
        for s in present:
            if s >= len(names):
                raise RunFileError(f"{run.path}: species index {s} has no entry in species_names {names}")
        nf = fr.shape[0]
        n_min, n_max = resolve_window(nf, transient, window)

        msd = StroboscopicMSD(component, chunk_bytes=chunk_bytes, load_bytes=load_bytes).compute(
            fr, species=run.species, n_min=n_min, n_max=n_max)
        act = Activity(component).compute(msd)
        origins = cyc[: act.delta2.size] - cyc[0]  # the cycle of each Δ²(n, 1)
        order = OrderParameter(threshold=threshold, component=component).compute(act, cycles=origins,
                                                                                 window=(n_min, n_max))
        # OP = Δ_s²(1 cycle): only frames one cycle apart have it
        op, op_sem = (order.op, order.op_sem) if cpf == 1 else (float("nan"), float("nan"))

        sq_idx = _log_frames(nf, n_sq_frames) if sq_frames is None else [int(i) for i in sq_frames]
        for i in sq_idx:
            if not 0 <= i < nf:
                raise AnalysisError(f"sq_frames index {i} outside 0..{nf - 1}")
        sq, (sq_peak_q, sq_peak_S) = _structure_factors(run, idx, cyc, sq_idx, k_max, present)

        a_all = np.asarray(act.activity)
        attrs = {
            "format_version": ANALYSIS_FORMAT,
            "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "package_version": str(__version__),
            "run_status": run.status,
            "component": component,
            "threshold": float(threshold),
            "k_max": int(k_max),
            "n_frames_used": int(nf),
            "first_step": int(run.step[idx[0]]),
            "last_step": int(run.step[idx[-1]]),
            "cycles_per_frame": int(cpf),
            "n_min": int(n_min),
            "n_max": int(n_max),
            "transient_cycles": int((cyc[n_min] - cyc[0])),
            "window_cycles": int(cyc[n_max] - cyc[n_min]),
            "n_particles": int(run.species.size),
            "phi": packing_fraction(run.radius, run.box),
            "op": op,
            "op_sem": op_sem,
            "tau": order.tau,
            "tau_status": order.tau_status,
            "tau_lower_bound": order.tau_lower_bound,
            "activity_defined": bool(act.defined),
            "final_activity": float(a_all[-1]) if a_all.size else float("nan"),
            "sq_peak_q": sq_peak_q,
            "sq_peak_S": sq_peak_S,
            "species_names": list(names),
        }
        if cpf != 1:
            attrs["note"] = (f"frames are {cpf} cycles apart: lags and Δ²(n, 1) are per {cpf} cycles; "
                             "OP = Δ_s²(1 cycle) is not available (NaN)")
        return {
            "attrs": attrs,
            "msd": {
                "lag": msd.lags * cpf,
                "n_origins": np.asarray(msd.n_origins),
                "all": np.asarray(msd.msd),
                "species": {names[g]: np.asarray(v) for g, v in msd.species_msd.items()},
            },
            "activity": {
                "n": origins.astype(np.int64),
                "delta2": np.asarray(act.delta2),
                "A": a_all,
                "species": {names[g]: np.asarray(msd.aging(1, g)) for g in msd.counts},
            },
            "structure_factor": sq,
        }


# --------------------------------------------------------------------------------------------
# the /analysis group
# --------------------------------------------------------------------------------------------


def _write_group(g: h5py.Group, d: dict) -> None:
    """Write a nested results mapping: ``attrs`` as attributes, mappings as groups, the rest as datasets."""
    for key, val in d.items():
        if key == "attrs":
            for ak, av in val.items():
                if isinstance(av, (list, tuple)):
                    g.attrs[ak] = [str(x) for x in av]
                else:
                    g.attrs[ak] = av
        elif isinstance(val, dict):
            _write_group(g.create_group(key), val)
        else:
            g.create_dataset(key, data=np.asarray(val))


def _results_bytes(results: dict) -> int:
    """Bytes of the arrays in a nested results mapping (what :func:`write_analysis` stores)."""
    total = 0
    for key, val in results.items():
        if isinstance(val, dict):
            total += _results_bytes(val)
        elif key != "attrs":
            total += int(np.asarray(val).nbytes)
    return total


def write_analysis(path: str | os.PathLike, results: dict) -> None:
    """Store ``results`` (from :func:`compute_analysis`) as the file's ``/analysis`` group.

    An existing ``/analysis`` group is replaced; nothing else in the file is touched. The
    file is opened in append mode only for this write.

    Raises:
        RunWriteError: not enough free space (the file is left as it was), or the write failed.
    """
    path = os.fspath(path)
    need = 2 * _results_bytes(results) + 65536  # raw data plus HDF5 bookkeeping, with room to spare
    free = free_bytes(os.path.dirname(os.path.abspath(path)))
    if free < need:  # a write that fails half-way could damage the run file's metadata
        raise RunWriteError(f"{path}: not enough free space to store the /analysis group (it needs about "
                            f"{need / 2**20:.3g} MiB, {free / 2**20:.3g} MiB free); the file was not changed")
    limit = file_size_limit(os.path.dirname(os.path.abspath(path)))
    if limit is not None and os.path.getsize(path) + need + LIMIT_MARGIN > limit[0]:
        raise RunWriteError(f"{path}: cannot store the /analysis group: the file would grow past {limit[1]}, "
                            f"{limit[0] / 2**20:.3g} MiB; the file was not changed")
    try:
        # no raw-data chunk cache: a failed write fails here, not later in a destructor
        f = h5py.File(path, "a", rdcc_nbytes=0)
    except OSError as exc:
        raise RunWriteError(
            f"{path}: cannot open for writing the /analysis group ({exc}); is the run still being "
            "written, or the file open elsewhere?"
        ) from exc
    with f:
        if "analysis" in f:
            del f["analysis"]
        try:
            _write_group(f.create_group("analysis"), results)
            f.flush()
        except OSError as exc:
            if "analysis" in f:  # no half-written analysis: the frames stay as they were
                del f["analysis"]
            raise RunWriteError(f"{path}: cannot write the /analysis group: {exc}") from None


def _read_group(g: h5py.Group) -> dict:
    """A group as the nested mapping :func:`_write_group` takes."""
    out: dict = {"attrs": {k: decoded(v) for k, v in g.attrs.items()}}
    for key, item in g.items():
        out[key] = _read_group(item) if isinstance(item, h5py.Group) else np.asarray(item[()])
    return out


def load_analysis(path: str | os.PathLike) -> dict:
    """Read the ``/analysis`` group written by :func:`analyze_file` (same layout as
    :func:`compute_analysis` returns).

    Raises:
        RunFileError: Not a readable run file, or no ``/analysis`` group.
    """
    path = os.fspath(path)
    with open_run(path) as f:
        if "analysis" not in f:
            raise RunFileError(f"{path}: no /analysis group (run `taichi-gran analyze` first)")
        return _read_group(f["analysis"])


# --------------------------------------------------------------------------------------------
# both
# --------------------------------------------------------------------------------------------


def _summary(path: str, res: dict) -> dict:
    """The scalars of a result that :func:`analyze_file` returns."""
    a = res["attrs"]
    keys = ("phi", "op", "op_sem", "tau", "tau_status", "final_activity", "activity_defined",
            "sq_peak_q", "sq_peak_S", "n_frames_used", "n_min", "n_max", "run_status")
    out = {"path": path}
    out.update({k: a[k] for k in keys})
    return out


def analyze_file(path: str | os.PathLike, *, write: bool = True, **options) -> dict:
    """Analyse one run file and store the results in its ``/analysis`` group.

    Computes Δ_s²(m) (all particles and per species) over the stationary window, Δ²(n, 1)
    and A(n), OP = Δ_s²(1), τ (Δ²(τ, 1) = threshold) and S(0, q_y) at a few frames. The frames
    are read with the file open read-only; the file is opened for appending only to replace
    ``/analysis``.

    Args:
        path: The run file.
        write: Store the results (False: only return the summary).
        **options: The options of :func:`compute_analysis` (``transient``, ``window``, ``k_max``,
            ``threshold``, ``component``, ``sq_frames``, ``n_sq_frames``, ``chunk_bytes``,
            ``load_bytes``), passed on as they are.

    Returns:
        Summary dict: path, phi, op, op_sem, tau, tau_status, final_activity,
        activity_defined, sq_peak_q, sq_peak_S (last S frame, all particles), n_frames_used,
        n_min, n_max, run_status.
    """
    path = os.fspath(path)
    res = compute_analysis(path, **options)
    if res["attrs"]["run_status"] == "running":
        warnings.warn(f"{path}: run is still 'running'; analysing the frames written so far", stacklevel=2)
    if write:
        write_analysis(path, res)
    return _summary(path, res)
