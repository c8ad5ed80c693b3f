"""A run file's analysis-relevant content in memory (:class:`RunData`, :func:`read_run`), read
through the one run-file reader (:class:`~taichi_gran.runfile.RunFile`)."""
from __future__ import annotations

import functools
import os
from dataclasses import dataclass

import numpy as np

from ..errors import AnalysisError, RunFileError
from ..packing import packing_fraction
from ..runfile import RunFile, open_run, read_tracers

#: the parameters an analysis of a run file reads (refused if missing, with the name)
ANALYSIS_PARAMETERS = ("dt", "period", "species_names")


@dataclass(frozen=True)
class RunData:
    """The analysis-relevant content of one run file (see ``docs/file-layout.md``).

    Attributes:
        path: The file.
        frames: (F, N, 2) unwrapped positions r_i(t_n), id order (None with ``load_frames=False``).
        frames_shape: (F, N, 2), also without loading the frames.
        step: (F,) integration step of each frame.
        time: (F,) time of each frame (``step * dt``).
        species: (N,) species index of each particle.
        radius: (N,) disk radii R_i.
        box: (2,) box side lengths (L_x, L_y).
        dt: Integration time step Δt.
        period: Driving period T = 2π/ω.
        steps_per_frame: Steps between frames (None if not stored).
        species_names: Name of each species index.
        driven: (S,) 0/1 per species: feels F0 sin(ωt) ŷ.
        tracers: None, or a dict with ``id`` (K,), ``step`` (S,), ``time`` (S,),
            ``position`` (S, K, 2) (unwrapped) and ``velocity`` (S, K, 2) where stored; read
            from the file on first access (a property, not a constructor argument).
        status: The root ``status`` attribute (``running``, ``complete``, ``failed: ...``).
        scene_yaml: The fully resolved scene (YAML text), '' if absent.
    """

    path: str
    frames: np.ndarray | None
    frames_shape: tuple
    step: np.ndarray
    time: np.ndarray
    species: np.ndarray
    radius: np.ndarray
    box: np.ndarray
    dt: float
    period: float
    steps_per_frame: int | None
    species_names: list
    driven: np.ndarray
    status: str
    scene_yaml: str

    @functools.cached_property
    def tracers(self) -> dict | None:
        """The tracer samples (see the class docstring), read from the file on first access.

        Raises:
            RunFileError: the file cannot be read now, or its tracer data are damaged.
        """
        with open_run(self.path) as h:
            return read_tracers(h, self.path)

    @property
    def n_frames(self) -> int:
        """F, the number of frames."""
        return int(self.frames_shape[0])

    @property
    def n_particles(self) -> int:
        """N, the number of particles."""
        return int(self.frames_shape[1])

    @property
    def phi(self) -> float:
        """Packing fraction φ = Σ_i π R_i² / (L_x L_y)."""
        return packing_fraction(self.radius, self.box)

    @property
    def cycles(self) -> np.ndarray:
        """t / T of each frame."""
        return self.time / self.period

    def species_index(self, name: str | int) -> int:
        """Index of a species given by name (or index)."""
        if isinstance(name, (int, np.integer)):
            if not 0 <= int(name) < len(self.species_names):
                raise AnalysisError(f"{self.path}: no species index {name} (have {self.species_names})")
            return int(name)
        if name not in self.species_names:
            raise AnalysisError(f"{self.path}: no species {name!r} (have {self.species_names})")
        return self.species_names.index(name)


def check_analysable(run: RunFile, extra: tuple = ()) -> None:
    """Refuse a run file without frames, or without a parameter the analysis reads.

    Args:
        run: The open run file.
        extra: Parameters required besides ``ANALYSIS_PARAMETERS`` (what the caller also reads).

    Raises:
        RunFileError: the file has no (recorded) frames yet, or lacks one of ``ANALYSIS_PARAMETERS``
            or ``extra``.
    """
    if run.n_frames == 0:
        raise RunFileError(f"{run.path}: has no frames yet (run status {run.status!r})")
    for key in ANALYSIS_PARAMETERS + tuple(extra):
        run.parameter(key)


def read_run(path: str | os.PathLike, load_frames: bool = True) -> RunData:
    """Read a run file written by :class:`taichi_gran.runfile.RunWriter`.

    Args:
        path: The run file.
        load_frames: Load the (F, N, 2) frames into memory (``False``: only their shape).

    Returns:
        A :class:`RunData` of the frames the writer recorded (its tracers are read on first access).

    Raises:
        RunFileError: The file is missing, not HDF5, not a run file (the message names what is
            missing), damaged, or has no frames (an :class:`~taichi_gran.errors.AnalysisError` too).
    """
    with RunFile(path) as run:
        check_analysable(run, ("driven",))
        frames = np.asarray(run.positions[: run.n_frames], dtype=float) if load_frames else None
        return RunData(
            path=run.path,
            frames=frames,
            frames_shape=(run.n_frames, run.n, 2),
            step=run.step,
            time=run.time,
            species=run.species,
            radius=run.radius,
            box=run.box,
            dt=run.dt,
            period=run.period,
            steps_per_frame=run.steps_per_frame,
            species_names=run.species_names,
            driven=run.driven,
            status=run.status,
            scene_yaml=run.scene_yaml,
        )
