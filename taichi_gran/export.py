"""Export run-file frames to the formats other tools read: GSD, LAMMPS data and dump, XYZ.

OVITO, freud and MDAnalysis read 2D GSD files, OVITO and VMD read LAMMPS dumps, and LAMMPS
itself (and OVITO) reads LAMMPS data files; none of them reads our HDF5 run files.
:func:`export_run` converts the chosen frames of a run file into one of:

* ``gsd`` — HOOMD-schema GSD, one GSD frame per run frame: ``configuration.dimensions = 2``,
  box ``[L_x, L_y, 0, 0, 0, 0]`` (L_z = 0 marks a 2D box for HOOMD and freud), positions
  wrapped into the box centred on the origin ([-L/2, L/2), GSD's convention) with z = 0,
  image flags (unwrapped = position + image · L), types = species names, ``typeid`` =
  species index, diameters 2R, masses, moments of inertia (0, 0, I) and velocities (v_x, v_y,
  0). ω_z goes to the per-particle log quantity ``particles/taichi_gran/angular_velocity``
  and the time to ``taichi_gran/time``. MDAnalysis (2.11) reads the types, masses, radii,
  box and wrapped positions of these files, not the velocities or image flags, and takes
  the frame index as the time.
* ``lammps-data`` — one frame as a 2D ``atom_style sphere`` data file written by
  :func:`taichi_gran.lammps_io.write_data` (LAMMPS ``read_data`` accepts it, with
  ``dimension 2``): species → types 1..S, named in an ``Atom Type Labels`` section, diameters
  and densities (LAMMPS's per-atom masses; no ``Masses`` section, which LAMMPS refuses for
  atom_style sphere), wrapped positions in [0, L) with image flags, and a Velocities section
  (v, ω_z) when the run stores both.
* ``lammps-dump`` — a LAMMPS text dump (``dump custom`` layout), one block per frame:
  ``ITEM: TIMESTEP``, ``ITEM: NUMBER OF ATOMS``, ``ITEM: BOX BOUNDS pp pp pp`` (the box
  [0, L_x) × [0, L_y), z in [-0.5, 0.5)), then ``ITEM: ATOMS id type x y z [vx vy vz]
  radius ix iy iz mass [omegaz]`` with wrapped positions (MDAnalysis takes the per-disk masses
  from the ``mass`` column). What MDAnalysis reads of each format, and the 2D box: ``docs/other-tools.md``.
* ``xyz`` — extended XYZ, one block per frame: the count, a comment line with
  ``Lattice=`` (the box), ``Properties=species:S:1:pos:R:3:radius:R:1``, ``pbc="T T F"``,
  ``Time=`` and ``Step=``; species names and wrapped positions in [0, L), z = 0.

A run with ``output.fields`` short of all three stores no velocities (or spins) in its frames:
every format then leaves out what the run did not store (GSD without ``particles/velocity`` or
the ω_z log quantity, the dump without those columns, the data file without its Velocities
section, which needs both), and :func:`export_run` logs a warning naming what is left out.

Positions in a run file are unwrapped (``docs/file-layout.md``); the exports wrap them with
image = floor(x / L), so unwrapped = wrapped + image · L up to round-off. Particle ids
are the run file's (id order); LAMMPS ids are id + 1. Masses follow the engine's (LAMMPS's)
convention m = (4π/3) ρ R³, I = 0.4 m R².

This module does not initialise Taichi.
"""
from __future__ import annotations

import logging
import math
import os
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np

from .errors import ExportError, RenderError, RunFileError
from .lammps_io import format_float as _fmt
from .lammps_io import is_type_label, write_data
from .runfile import FRAME_FIELDS, Frame, RunFile

__all__ = ["FORMATS", "ExportError", "Frame", "RunFrames", "wrap", "export_run"]

#: Export formats, as ``--format`` takes them.
FORMATS: tuple[str, ...] = ("gsd", "lammps-data", "lammps-dump", "xyz")
#: Formats that hold one frame only.
SINGLE_FRAME_FORMATS: tuple[str, ...] = ("lammps-data",)
#: z extent of the 2D box in LAMMPS files (as taichi_gran.lammps_io writes it).
LAMMPS_Z_BOUNDS = (-0.5, 0.5)
#: the per-frame fields each format can carry besides the positions
FORMAT_FIELDS = {"gsd": ("velocity", "angular_velocity"), "lammps-data": ("velocity", "angular_velocity"),
                 "lammps-dump": ("velocity", "angular_velocity"), "xyz": ()}

log = logging.getLogger(__name__)


def wrap(unwrapped: np.ndarray, box: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Wrap unwrapped positions into the box [0, L_x) × [0, L_y).

    Args:
        unwrapped: (N, 2) positions.
        box: (L_x, L_y).

    Returns:
        (wrapped, image): (N, 2) float positions in [0, L) and (N, 2) int64 image flags with
        ``unwrapped ≈ wrapped + image * L``.
    """
    lengths = np.asarray(box, dtype=np.float64)
    image = np.floor(unwrapped / lengths).astype(np.int64)
    wrapped = unwrapped - image * lengths
    # round-off can put a coordinate just below 0 or on L: move it into [0, L)
    high = wrapped >= lengths
    image[high] += 1
    wrapped[high] -= np.broadcast_to(lengths, wrapped.shape)[high]
    low = wrapped < 0.0
    image[low] -= 1
    wrapped[low] += np.broadcast_to(lengths, wrapped.shape)[low]
    return np.clip(wrapped, 0.0, np.nextafter(lengths, 0.0)), image


class RunFrames(RunFile):
    """A run file opened for export: a :class:`~taichi_gran.runfile.RunFile` (``n``, ``n_frames``,
    ``box``, ``species``, ``species_names``, ``radius``, ``dt``, ``fields``, :meth:`frame`, ...) with
    the masses the formats carry (read-only).

    Attributes:
        density: (N,) densities (from the run's resolved scene).
        mass: (N,) masses (4π/3) ρ R³.

    Raises:
        RunFileError: not a run file (see RunFile), or its stored scene does not name every species.
    """

    def __init__(self, path: str | os.PathLike):
        super().__init__(path)
        try:
            self._read_masses()
        except BaseException:
            self.close()
            raise

    def _read_masses(self) -> None:
        density_of = np.array([float(sp.get("density", 1.0)) for sp in self.scene_data()["species"]])
        if density_of.size < len(self.species_names):
            raise RunFileError(f"{self.path}: the stored scene names {density_of.size} species, "
                               f"the particles {len(self.species_names)}")
        self.density = density_of[self.species]
        self.mass = 4.0 * math.pi / 3.0 * self.radius ** 3 * self.density

    def frames(self, indices: Sequence[int]) -> Iterator[Frame]:
        """The frames ``indices``, in that order, one at a time."""
        for i in indices:
            yield self.frame(int(i))


# ------------------------------------------------------------------------------ writers

def _write_gsd(run: RunFrames, frames: Sequence[int], out: Path) -> None:
    try:
        import gsd.hoomd
    except ImportError:
        raise ExportError("--format gsd needs the 'gsd' package, a dependency of taichi_gran: pip install gsd "
                          "(or reinstall taichi_gran: pip install -e .)") from None
    lx, ly = run.box
    half = np.array([lx / 2, ly / 2])
    inertia = np.zeros((run.n, 3), dtype=np.float32)
    inertia[:, 2] = 0.4 * run.mass * run.radius ** 2
    with gsd.hoomd.open(name=os.fspath(out), mode="w") as traj:
        for fr in run.frames(frames):
            wrapped, image = wrap(fr.position, run.box)
            snap = gsd.hoomd.Frame()
            snap.configuration.step = fr.step
            snap.configuration.dimensions = 2
            snap.configuration.box = [lx, ly, 0.0, 0.0, 0.0, 0.0]
            p = snap.particles
            p.N = run.n
            p.types = list(run.species_names)
            p.typeid = run.species.astype(np.uint32)
            position = np.zeros((run.n, 3), dtype=np.float32)
            position[:, :2] = wrapped - half
            p.position = position
            p.image = np.column_stack([image, np.zeros(run.n, np.int64)]).astype(np.int32)
            p.diameter = (2.0 * run.radius).astype(np.float32)
            p.mass = run.mass.astype(np.float32)
            p.moment_inertia = inertia
            if fr.velocity is not None:
                velocity = np.zeros((run.n, 3), dtype=np.float32)
                velocity[:, :2] = fr.velocity
                p.velocity = velocity
            snap.log["taichi_gran/time"] = np.array([fr.time], dtype=np.float64)
            if fr.angular_velocity is not None:
                snap.log["particles/taichi_gran/angular_velocity"] = fr.angular_velocity
            traj.append(snap)


def _write_lammps_data(run: RunFrames, frames: Sequence[int], out: Path) -> None:
    (fr,) = run.frames(frames)
    wrapped, image = wrap(fr.position, run.box)
    # a Velocities line holds v and ω together: without either one, leave the section out
    has_velocity = fr.velocity is not None and fr.angular_velocity is not None
    types_text = ", ".join(f"{k + 1} = {name}" for k, name in enumerate(run.species_names))
    labels = list(run.species_names)
    if not all(map(is_type_label, labels)):  # LAMMPS would refuse them: numbers only
        log.warning("%s: species names %s are not LAMMPS type labels (a word, no leading digit): the data "
                    "file has no Atom Type Labels section", run.path, labels)
        labels = None
    write_data(out, wrapped, run.radius, (0.0, 0.0), run.box, types=run.species + 1, density=run.density,
               image=image, v=fr.velocity if has_velocity else None,
               omega=fr.angular_velocity if has_velocity else None, n_types=len(run.species_names),
               z_bounds=LAMMPS_Z_BOUNDS, type_labels=labels,
               title=f"{run.name} frame {fr.index}, step {fr.step}, time {fr.time!r} "
                     f"(taichi_gran export; types {types_text})")


def _texts(values: np.ndarray, what: str) -> list[str]:
    """The text of each value, as :func:`_fmt` writes one (``repr``), all at once; NaN and ±inf refused."""
    values = np.asarray(values, dtype=np.float64)
    if not np.isfinite(values).all():
        raise ExportError(f"cannot write non-finite {what} (first {values[~np.isfinite(values)][0]!r})")
    return list(map(repr, values.tolist()))


def _ints(values: np.ndarray) -> list[str]:
    return list(map(str, np.asarray(values, dtype=np.int64).tolist()))


def _rows(columns: Sequence[Sequence[str]]) -> str:
    """One line per particle, its columns joined by spaces."""
    return "".join(" ".join(row) + "\n" for row in zip(*columns))


def _write_lammps_dump(run: RunFrames, frames: Sequence[int], out: Path) -> None:
    lx, ly = run.box
    zlo, zhi = LAMMPS_Z_BOUNDS
    # the columns no frame changes, built once
    ids, types = _ints(np.arange(1, run.n + 1)), _ints(run.species + 1)
    radius, mass = _texts(run.radius, "radii"), _texts(run.mass, "masses")
    zeros_f, zeros_i = ["0.0"] * run.n, ["0"] * run.n
    with open(out, "w", encoding="utf-8") as fh:
        for fr in run.frames(frames):
            wrapped, image = wrap(fr.position, run.box)
            columns = ["id", "type", "x", "y", "z"]
            if fr.velocity is not None:
                columns += ["vx", "vy", "vz"]
            columns += ["radius", "ix", "iy", "iz", "mass"]
            if fr.angular_velocity is not None:
                columns += ["omegaz"]
            fh.write(f"ITEM: TIMESTEP\n{fr.step}\nITEM: NUMBER OF ATOMS\n{run.n}\n"
                     f"ITEM: BOX BOUNDS pp pp pp\n0.0 {_fmt(lx)}\n0.0 {_fmt(ly)}\n{zlo!r} {zhi!r}\n"
                     f"ITEM: ATOMS {' '.join(columns)}\n")
            cols = [ids, types, _texts(wrapped[:, 0], "positions"), _texts(wrapped[:, 1], "positions"), zeros_f]
            if fr.velocity is not None:
                cols += [_texts(fr.velocity[:, 0], "velocities"), _texts(fr.velocity[:, 1], "velocities"), zeros_f]
            cols += [radius, _ints(image[:, 0]), _ints(image[:, 1]), zeros_i, mass]
            if fr.angular_velocity is not None:
                cols.append(_texts(fr.angular_velocity, "angular velocities"))
            fh.write(_rows(cols))


def _write_xyz(run: RunFrames, frames: Sequence[int], out: Path) -> None:
    lx, ly = run.box
    # extended XYZ wants a 3D lattice: a unit z vector, not periodic
    lattice = f"{_fmt(lx)} 0.0 0.0 0.0 {_fmt(ly)} 0.0 0.0 0.0 1.0"
    # the columns no frame changes, built once
    names = [run.species_names[s] for s in run.species.tolist()]
    radius, zeros = _texts(run.radius, "radii"), ["0.0"] * run.n
    with open(out, "w", encoding="utf-8") as fh:
        for fr in run.frames(frames):
            wrapped, _ = wrap(fr.position, run.box)
            fh.write(f"{run.n}\nLattice=\"{lattice}\" Properties=species:S:1:pos:R:3:radius:R:1 "
                     f"pbc=\"T T F\" Time={_fmt(fr.time)} Step={fr.step}\n")
            fh.write(_rows([names, _texts(wrapped[:, 0], "positions"), _texts(wrapped[:, 1], "positions"), zeros,
                            radius]))


_WRITERS = {"gsd": _write_gsd, "lammps-data": _write_lammps_data, "lammps-dump": _write_lammps_dump,
            "xyz": _write_xyz}


def export_run(path: str | os.PathLike, fmt: str, out: str | os.PathLike, frames: str | int | Sequence[int] | None = None,
               overwrite: bool = False) -> tuple[Path, int]:
    """Write frames of a run file in another format.

    Args:
        path: the run file.
        fmt: one of :data:`FORMATS`.
        out: output file (its folder is created); written to a temporary file beside it and
            renamed when complete; never the run file itself.
        frames: a frame selection as :func:`taichi_gran.render.parse_frames` takes it ('all',
            '-1', '0,10,20', 'start:stop:step'); default 'all', and '-1' (the last frame) for
            ``lammps-data``, which holds one frame.
        overwrite: replace an existing ``out`` (False, the default: refuse).

    Returns:
        (out, number of frames written).

    Raises:
        ExportError: unknown format, not a run file, a bad frame selection, several frames for a
            one-frame format, ``out`` is the run file, or ``out`` exists and ``overwrite`` is False.
    """
    from .outputs import atomic_output, check_output
    from .render import parse_frames

    if fmt not in _WRITERS:
        raise ExportError(f"--format {fmt!r}: unknown format; allowed: {', '.join(FORMATS)}")
    out = check_output(out, [path], overwrite, error=ExportError)
    if frames is None:
        frames = "-1" if fmt in SINGLE_FRAME_FORMATS else "all"
    with RunFrames(path) as run:
        try:
            indices = parse_frames(frames, run.n_frames, run.name)
        except RenderError as e:
            raise ExportError(f"--frames {frames!r}: {e}") from None
        if fmt in SINGLE_FRAME_FORMATS and len(indices) != 1:
            raise ExportError(f"--frames {frames!r} selects {len(indices)} frames, but {fmt} holds one; "
                              "choose one frame, e.g. --frames -1 (the last)")
        missing = [f for f in FORMAT_FIELDS[fmt] if f not in run.fields]
        if missing:  # the export leaves them out (a data file's Velocities section needs both)
            left_out = list(FORMAT_FIELDS[fmt]) if fmt == "lammps-data" else missing
            log.warning("%s stores no %s frames (output.fields = [%s]): the %s export has no %s", run.path,
                        " or ".join(missing), ", ".join(f for f in FRAME_FIELDS if f in run.fields), fmt,
                        " or ".join(left_out))
        with atomic_output(out) as tmp:
            _WRITERS[fmt](run, indices, tmp)
    return out, len(indices)
