"""Read and write LAMMPS data files for 2D ``atom_style sphere`` systems.

Only the subset that LAMMPS ``write_data`` produces for a 2D granular disk system is
supported: an orthogonal periodic box, an ``Atoms # sphere`` section and an optional
``Velocities`` section. Everything else is refused with a :class:`LammpsDataError`
that names the file, the line and what was expected.

LAMMPS conventions kept here:

* The Atoms columns are ``id type diameter density x y z [ix iy iz]``; the radius is
  ``diameter / 2`` and LAMMPS gives each atom the *sphere* mass ``4/3 pi R^3 rho``,
  also in 2D (see :attr:`LammpsData.mass`).
* The Velocities columns are ``id vx vy vz wx wy wz``; in 2D only ``vx, vy, wz``
  may be non-zero.
* The unwrapped position is ``x + image * L``.

Floats are written with ``repr`` (shortest round-trip form), so
``read_data(write_data(...))`` gives back exactly the same numbers.

This module is NumPy (its packing fraction is :func:`taichi_gran.packing.packing_fraction`) and
does not import Taichi.
"""
from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike

from .packing import packing_fraction

__all__ = ["LammpsData", "LammpsDataError", "read_data", "write_data"]

# Sections that write_data may add and that carry nothing we need.
_SKIPPED_SECTIONS = ("Pair Coeffs", "PairIJ Coeffs", "Atom Type Labels")
_KNOWN_SECTIONS = ("Atoms", "Velocities", "Masses") + _SKIPPED_SECTIONS + (
    "Bonds", "Angles", "Dihedrals", "Impropers", "Ellipsoids", "Lines", "Triangles",
    "Bodies", "Bond Coeffs", "Angle Coeffs", "Dihedral Coeffs", "Improper Coeffs",
)
#: a LAMMPS type label: no leading digit, no whitespace, '#' or '*' (read_data, labelmap)
_TYPE_LABEL = re.compile(r"[^\s#*0-9][^\s#*]*")


def is_type_label(name: str) -> bool:
    """Whether LAMMPS takes ``name`` as an atom type label."""
    return bool(_TYPE_LABEL.fullmatch(name))

_HEADER_COUNT_KEYWORDS = ("atoms", "atom types")
_HEADER_ZERO_OK = ("bonds", "angles", "dihedrals", "impropers", "bond types", "angle types",
                   "dihedral types", "improper types", "ellipsoids", "lines", "triangles",
                   "bodies", "extra bond per atom", "extra angle per atom",
                   "extra dihedral per atom", "extra improper per atom",
                   "extra special per atom")


class LammpsDataError(ValueError):
    """A LAMMPS data file is malformed or outside the supported 2D sphere subset.

    Attributes:
        path: the file.
        lineno: 1-based line number of the offending line (None if not line-specific).
    """

    def __init__(self, path: str | os.PathLike, lineno: int | None, message: str) -> None:
        self.path = str(path)
        self.lineno = lineno
        where = f"{self.path}, line {lineno}" if lineno is not None else self.path
        super().__init__(f"{where}: {message}")


@dataclass
class LammpsData:
    """A 2D ``atom_style sphere`` state, arrays sorted by atom id.

    Attributes:
        ids: (N,) int64 LAMMPS atom ids (ascending).
        types: (N,) int64 atom types (1-based, as in LAMMPS).
        radius: (N,) float64 radii (diameter / 2).
        density: (N,) float64 densities.
        x: (N, 2) float64 wrapped positions, inside [box_lo, box_hi).
        image: (N, 2) int64 image flags; unwrapped position = x + image * L.
        v: (N, 2) float64 velocities (zero if the file has no Velocities section).
        omega: (N,) float64 angular velocities about z.
        box_lo: (2,) float64 lower box corner.
        box_hi: (2,) float64 upper box corner.
        n_types: number of atom types declared in the header.
        z_bounds: (zlo, zhi) of the (ignored) z extent.
        title: the first line of the file.
        has_velocities: whether the file had a Velocities section.
    """

    ids: np.ndarray
    types: np.ndarray
    radius: np.ndarray
    density: np.ndarray
    x: np.ndarray
    image: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    box_lo: np.ndarray
    box_hi: np.ndarray
    n_types: int = 0
    z_bounds: tuple[float, float] = (-0.5, 0.5)
    title: str = ""
    has_velocities: bool = field(default=False)

    @property
    def n(self) -> int:
        """Number of atoms."""
        return int(self.ids.shape[0])

    @property
    def box_length(self) -> np.ndarray:
        """(2,) box side lengths ``box_hi - box_lo``."""
        return self.box_hi - self.box_lo

    @property
    def x_unwrapped(self) -> np.ndarray:
        """(N, 2) unwrapped positions ``x + image * L``."""
        return self.x + self.image * self.box_length

    @property
    def mass(self) -> np.ndarray:
        """(N,) masses as LAMMPS assigns them: ``4/3 pi R^3 rho`` (same operation order)."""
        r = self.radius
        return 4.0 * math.pi / 3.0 * r * r * r * self.density

    @property
    def packing_fraction(self) -> float:
        """2D area fraction ``sum(pi R^2) / (Lx Ly)`` (:func:`taichi_gran.packing.packing_fraction`)."""
        return packing_fraction(self.radius, self.box_length)


# ----------------------------------------------------------------------------- reading

def _strip(line: str) -> str:
    i = line.find("#")
    return (line if i < 0 else line[:i]).strip()


def _int(tok, path, lineno, what):
    if re.fullmatch(r"[+-]?\d+", tok) is None:
        raise LammpsDataError(path, lineno, f"expected an integer for {what}, got {tok!r}")
    return int(tok)


def _float(tok, path, lineno, what):
    try:
        val = float(tok)
    except ValueError:
        raise LammpsDataError(path, lineno, f"expected a number for {what}, got {tok!r}") from None
    if not math.isfinite(val):
        raise LammpsDataError(path, lineno, f"expected a finite number for {what}, got {tok!r}")
    return val


def _is_header_line(toks) -> bool:
    keyword = " ".join(toks[1:])
    return (keyword in _HEADER_COUNT_KEYWORDS or keyword in _HEADER_ZERO_OK
            or " ".join(toks[-2:]) in ("xlo xhi", "ylo yhi", "zlo zhi")
            or toks[-3:] == ["xy", "xz", "yz"])


def _section_name(text: str):
    """Return the section keyword if ``text`` (comment stripped) starts a section."""
    text = " ".join(text.split())
    return text if text in _KNOWN_SECTIONS else None


def _remap(x, lo, hi, image):
    """Wrap one coordinate into [lo, hi) the way LAMMPS ``Domain::remap`` does."""
    prd = hi - lo
    while x < lo:
        x += prd
        image -= 1
    while x >= hi:
        x -= prd
        image += 1
    return max(x, lo), image


def read_data(path: str | os.PathLike) -> LammpsData:
    """Read a 2D ``atom_style sphere`` LAMMPS data file.

    Args:
        path: file name.

    Returns:
        A :class:`LammpsData` with all arrays sorted by atom id. Atoms outside the box
        are wrapped in (image flags adjusted), as LAMMPS ``read_data`` does.

    Raises:
        LammpsDataError: on any malformed or unsupported content (the message names the
            file, the line and what was expected).
        OSError: if the file cannot be read.
    """
    path = os.fspath(path)
    with open(path, "r", encoding="utf-8", errors="strict") as fh:
        try:
            lines = fh.read().splitlines()
        except UnicodeDecodeError as exc:
            raise LammpsDataError(path, None, f"not a text file ({exc})") from None
    if not lines:
        raise LammpsDataError(path, None, "empty file (expected a title line and a header)")

    # ---- header: everything after the title line up to the first section keyword
    header = {}
    bounds = {}
    i = 1
    while i < len(lines):
        text = _strip(lines[i])
        lineno = i + 1
        if not text:
            i += 1
            continue
        toks = text.split()
        if _section_name(text) or (toks[0][0].isalpha() and not _is_header_line(toks)):
            break
        if toks[-3:] == ["xy", "xz", "yz"]:
            raise LammpsDataError(path, lineno, "triclinic box (xy xz yz tilt factors) is not "
                                  "supported; expected an orthogonal box")
        key2 = " ".join(toks[-2:])
        if key2 in ("xlo xhi", "ylo yhi", "zlo zhi") and len(toks) == 4:
            lo = _float(toks[0], path, lineno, key2.split()[0])
            hi = _float(toks[1], path, lineno, key2.split()[1])
            if not hi > lo:
                raise LammpsDataError(path, lineno, f"expected {key2.split()[0]} < "
                                      f"{key2.split()[1]}, got {lo!r} {hi!r}")
            if key2 in bounds:
                raise LammpsDataError(path, lineno, f"duplicate '{key2}' header line")
            bounds[key2] = (lo, hi, lineno)
            i += 1
            continue
        keyword = " ".join(toks[1:])
        if keyword in _HEADER_COUNT_KEYWORDS or keyword in _HEADER_ZERO_OK:
            if len(toks) < 2:
                raise LammpsDataError(path, lineno, f"expected '<count> {keyword}'")
            count = _int(toks[0], path, lineno, f"'{keyword}'")
            if count < 0:
                raise LammpsDataError(path, lineno, f"expected a count >= 0 for '{keyword}'")
            if keyword in _HEADER_ZERO_OK and count != 0:
                raise LammpsDataError(path, lineno, f"'{keyword}' must be 0 for atom_style "
                                      f"sphere, got {count}")
            if keyword in header:
                raise LammpsDataError(path, lineno, f"duplicate '{keyword}' header line")
            header[keyword] = (count, lineno)
            i += 1
            continue
        raise LammpsDataError(path, lineno, "unrecognised header line; expected '<N> atoms', "
                              "'<N> atom types', '<lo> <hi> xlo xhi', '<lo> <hi> ylo yhi' or "
                              f"'<lo> <hi> zlo zhi', got {lines[i].strip()!r}")
    header_end = i + 1

    if "atoms" not in header:
        raise LammpsDataError(path, header_end, "header has no '<N> atoms' line")
    natoms = header["atoms"][0]
    ntypes = header.get("atom types", (None, None))[0]
    if ntypes is None:
        raise LammpsDataError(path, header_end, "header has no '<N> atom types' line")
    for key in ("xlo xhi", "ylo yhi"):
        if key not in bounds:
            raise LammpsDataError(path, header_end, f"header has no '<lo> <hi> {key}' line")
    zlo, zhi, zline = bounds.get("zlo zhi", (-0.5, 0.5, None))
    if not (zlo <= 0.0 < zhi):
        raise LammpsDataError(path, zline, f"2D box must contain z = 0, got zlo zhi = {zlo!r} {zhi!r}")
    box_lo = np.array([bounds["xlo xhi"][0], bounds["ylo yhi"][0]], dtype=np.float64)
    box_hi = np.array([bounds["xlo xhi"][1], bounds["ylo yhi"][1]], dtype=np.float64)

    # ---- body: sections
    sections = {}
    while i < len(lines):
        text = _strip(lines[i])
        lineno = i + 1
        if not text:
            i += 1
            continue
        name = _section_name(text)
        if name is None:
            raise LammpsDataError(path, lineno, "expected a section keyword ('Atoms # sphere' or "
                                  f"'Velocities'), got {lines[i].strip()!r}")
        if name in sections:
            raise LammpsDataError(path, lineno, f"duplicate '{name}' section")
        if name not in ("Atoms", "Velocities") and name not in _SKIPPED_SECTIONS:
            raise LammpsDataError(path, lineno, f"section '{name}' is not supported for 2D "
                                  "atom_style sphere")
        if name == "Atoms":
            raw = lines[i]
            hint = raw[raw.find("#") + 1:].strip() if "#" in raw else ""
            if hint and hint != "sphere":
                raise LammpsDataError(path, lineno, f"expected 'Atoms # sphere', got atom style "
                                      f"hint {hint!r}")
        body = []
        i += 1
        while i < len(lines):
            t = _strip(lines[i])
            if t and (_section_name(t) or t[0].isalpha()):
                break   # data lines start with an atom id; a word starts the next section
            if t:
                body.append((i + 1, t))
            i += 1
        sections[name] = (lineno, body)

    if "Atoms" not in sections:
        raise LammpsDataError(path, len(lines), "missing 'Atoms # sphere' section")

    # ---- Atoms
    a_line, body = sections["Atoms"]
    if len(body) != natoms:
        raise LammpsDataError(path, a_line, f"'Atoms' section has {len(body)} lines, header "
                              f"declares {natoms} atoms")
    ids = np.empty(natoms, np.int64)
    types = np.empty(natoms, np.int64)
    diam = np.empty(natoms, np.float64)
    dens = np.empty(natoms, np.float64)
    x = np.empty((natoms, 2), np.float64)
    image = np.zeros((natoms, 2), np.int64)
    seen = {}
    for k, (ln, t) in enumerate(body):
        toks = t.split()
        if len(toks) not in (7, 10):
            raise LammpsDataError(path, ln, "expected 7 or 10 columns 'id type diameter density "
                                  f"x y z [ix iy iz]' in 'Atoms # sphere', got {len(toks)}")
        aid = _int(toks[0], path, ln, "atom id")
        if aid < 1:
            raise LammpsDataError(path, ln, f"expected an atom id >= 1, got {aid}")
        if aid in seen:
            raise LammpsDataError(path, ln, f"duplicate atom id {aid} (first on line {seen[aid]})")
        seen[aid] = ln
        typ = _int(toks[1], path, ln, "atom type")
        if not 1 <= typ <= ntypes:
            raise LammpsDataError(path, ln, f"expected an atom type in 1..{ntypes}, got {typ}")
        d = _float(toks[2], path, ln, "diameter")
        rho = _float(toks[3], path, ln, "density")
        if d <= 0.0:
            raise LammpsDataError(path, ln, f"expected a diameter > 0 (finite-size disk), got {toks[2]!r}")
        if rho <= 0.0:
            raise LammpsDataError(path, ln, f"expected a density > 0, got {toks[3]!r}")
        px = _float(toks[4], path, ln, "x")
        py = _float(toks[5], path, ln, "y")
        pz = _float(toks[6], path, ln, "z")
        if pz != 0.0:
            raise LammpsDataError(path, ln, f"expected z = 0 in a 2D system, got {toks[6]!r}")
        ix = iy = 0
        if len(toks) == 10:
            ix = _int(toks[7], path, ln, "image flag ix")
            iy = _int(toks[8], path, ln, "image flag iy")
            iz = _int(toks[9], path, ln, "image flag iz")
            if iz != 0:
                raise LammpsDataError(path, ln, f"expected iz = 0 in a 2D system, got {iz}")
        px, ix = _remap(px, box_lo[0], box_hi[0], ix)
        py, iy = _remap(py, box_lo[1], box_hi[1], iy)
        ids[k], types[k], diam[k], dens[k] = aid, typ, d, rho
        x[k] = (px, py)
        image[k] = (ix, iy)

    # ---- Velocities
    v = np.zeros((natoms, 2), np.float64)
    omega = np.zeros(natoms, np.float64)
    has_vel = "Velocities" in sections
    if has_vel:
        v_line, body = sections["Velocities"]
        if len(body) != natoms:
            raise LammpsDataError(path, v_line, f"'Velocities' section has {len(body)} lines, "
                                  f"header declares {natoms} atoms")
        row_of = {int(a): k for k, a in enumerate(ids)}
        vseen = {}
        for ln, t in body:
            toks = t.split()
            if len(toks) != 7:
                raise LammpsDataError(path, ln, "expected 7 columns 'id vx vy vz wx wy wz' in "
                                      f"'Velocities' (atom_style sphere), got {len(toks)}")
            aid = _int(toks[0], path, ln, "atom id")
            if aid not in row_of:
                raise LammpsDataError(path, ln, f"atom id {aid} in 'Velocities' is not in 'Atoms'")
            if aid in vseen:
                raise LammpsDataError(path, ln, f"duplicate atom id {aid} in 'Velocities' "
                                      f"(first on line {vseen[aid]})")
            vseen[aid] = ln
            vals = [_float(tok, path, ln, what) for tok, what in
                    zip(toks[1:], ("vx", "vy", "vz", "wx", "wy", "wz"))]
            for val, tok, what in zip((vals[2], vals[3], vals[4]), (toks[3], toks[4], toks[5]),
                                      ("vz", "wx", "wy")):
                if val != 0.0:
                    raise LammpsDataError(path, ln, f"expected {what} = 0 in a 2D system, got {tok!r}")
            k = row_of[aid]
            v[k] = (vals[0], vals[1])
            omega[k] = vals[5]

    order = np.argsort(ids, kind="stable")
    return LammpsData(
        ids=ids[order], types=types[order], radius=0.5 * diam[order], density=dens[order],
        x=x[order], image=image[order], v=v[order], omega=omega[order],
        box_lo=box_lo, box_hi=box_hi, n_types=int(ntypes), z_bounds=(zlo, zhi),
        title=lines[0].strip(), has_velocities=has_vel,
    )


# ----------------------------------------------------------------------------- writing

def _fmt(val) -> str:
    val = float(val)
    if not math.isfinite(val):
        raise ValueError(f"cannot write non-finite value {val!r} to a LAMMPS data file")
    return repr(val)


#: the text of one float in the files taichi_gran writes: ``repr(float(val))`` (reads back
#: bit-identical); refuses NaN and ±inf (ValueError). Shared with :mod:`taichi_gran.export`.
format_float = _fmt


def write_data(path: str | os.PathLike, x: ArrayLike | LammpsData, radius: ArrayLike | None = None,
               box_lo: ArrayLike | None = None, box_hi: ArrayLike | None = None, *,
               types: ArrayLike | None = None, density: ArrayLike = 1.0, image: ArrayLike | None = None,
               v: ArrayLike | None = None, omega: ArrayLike | None = None, ids: ArrayLike | None = None,
               n_types: int | None = None, z_bounds: Sequence[float] = (-0.5, 0.5),
               title: str | None = None, type_labels: Sequence[str] | None = None) -> None:
    """Write a 2D ``atom_style sphere`` LAMMPS data file (readable by LAMMPS ``read_data``).

    Either pass a :class:`LammpsData` as ``x`` (all other arguments are then taken from
    it), or arrays. Positions outside the box are wrapped in and their image flags
    adjusted; positions inside are written unchanged, so a round trip is exact.

    Args:
        path: output file name.
        x: (N, 2) positions (wrapped or unwrapped), or a :class:`LammpsData`.
        radius: (N,) radii or a scalar; the file stores diameters ``2 R``.
        box_lo: (2,) lower box corner.
        box_hi: (2,) upper box corner.
        types: (N,) 1-based atom types (default all 1).
        density: (N,) or scalar density (LAMMPS mass = 4/3 pi R^3 rho).
        image: (N, 2) integer image flags (default 0).
        v: (N, 2) velocities; if both ``v`` and ``omega`` are None no Velocities section
            is written.
        omega: (N,) angular velocities about z.
        ids: (N,) atom ids (default 1..N).
        n_types: number of atom types for the header (default max(types)).
        z_bounds: (zlo, zhi) of the z extent; must contain 0.
        title: first line of the file (default: the LammpsData's title, or a generic one).
        type_labels: a name for each type 1..n_types, written as the ``Atom Type Labels`` section
            (LAMMPS >= 2022 reads it as its labelmap); each a word not starting with a digit.

    No ``Masses`` section: atom_style sphere has per-atom masses, from the diameter and density
    columns, and LAMMPS refuses per-type masses for it ("Cannot set per-type atom mass").
    """
    if isinstance(x, LammpsData):
        d = x
        x, radius, box_lo, box_hi = d.x, d.radius, d.box_lo, d.box_hi
        types, density, image, ids = d.types, d.density, d.image, d.ids
        v, omega = (d.v, d.omega) if d.has_velocities else (None, None)
        n_types, z_bounds = d.n_types or None, d.z_bounds
        title = d.title if title is None else title
    if title is None:
        title = "LAMMPS data file (2D atom_style sphere) written by taichi_gran.lammps_io"
    if radius is None or box_lo is None or box_hi is None:
        raise ValueError("write_data needs radius, box_lo and box_hi (or a LammpsData)")
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 2:
        raise ValueError(f"x must have shape (N, 2), got {x.shape}")
    n = x.shape[0]

    def per_atom(a, dtype, shape, default):
        try:
            return np.broadcast_to(np.asarray(default if a is None else a, dtype=dtype), shape)
        except ValueError:
            raise ValueError(f"expected an array broadcastable to {shape}, got shape "
                             f"{np.shape(a)}") from None

    radius = per_atom(radius, np.float64, (n,), None)
    density = per_atom(density, np.float64, (n,), None)
    types = per_atom(types, np.int64, (n,), 1)
    image = per_atom(image, np.int64, (n, 2), 0)
    ids = per_atom(ids, np.int64, (n,), None) if ids is not None else np.arange(1, n + 1)
    box_lo = np.asarray(box_lo, dtype=np.float64).reshape(2)
    box_hi = np.asarray(box_hi, dtype=np.float64).reshape(2)
    if np.any(box_hi <= box_lo):
        raise ValueError(f"box_hi must exceed box_lo, got {box_lo} {box_hi}")
    if np.any(radius <= 0) or np.any(density <= 0):
        raise ValueError("radius and density must be > 0")
    if np.any(types < 1):
        raise ValueError("types must be >= 1 (LAMMPS types are 1-based)")
    if len(np.unique(ids)) != n or np.any(ids < 1):
        raise ValueError("ids must be unique and >= 1")
    n_types = int(types.max()) if n_types is None else int(n_types)
    if n and types.max() > n_types:
        raise ValueError(f"types go up to {types.max()} but n_types = {n_types}")
    zlo, zhi = (float(z) for z in z_bounds)
    if not zlo <= 0.0 < zhi:
        raise ValueError(f"z_bounds must contain 0, got {z_bounds}")
    labels = [] if type_labels is None else [str(t) for t in type_labels]
    if labels and (len(labels) != n_types or len(set(labels)) != n_types
                   or not all(map(is_type_label, labels))):
        raise ValueError(f"type_labels = {labels}: need {n_types} different words, none starting with a digit "
                         f"or holding '#', '*' or spaces (LAMMPS type labels)")
    write_vel = v is not None or omega is not None
    v = per_atom(v, np.float64, (n, 2), 0.0)
    omega = per_atom(omega, np.float64, (n,), 0.0)

    out = [title.replace("\n", " "), "", f"{n} atoms", f"{n_types} atom types", "",
           f"{_fmt(box_lo[0])} {_fmt(box_hi[0])} xlo xhi",
           f"{_fmt(box_lo[1])} {_fmt(box_hi[1])} ylo yhi",
           f"{_fmt(zlo)} {_fmt(zhi)} zlo zhi", ""]
    if labels:  # (before any section that could use them, as LAMMPS wants)
        out += ["Atom Type Labels", ""] + [f"{k} {t}" for k, t in enumerate(labels, 1)] + [""]
    out += ["Atoms # sphere", ""]
    for k in range(n):
        px, ix = _remap(float(x[k, 0]), box_lo[0], box_hi[0], int(image[k, 0]))
        py, iy = _remap(float(x[k, 1]), box_lo[1], box_hi[1], int(image[k, 1]))
        out.append(f"{ids[k]} {types[k]} {_fmt(2.0 * radius[k])} {_fmt(density[k])} "
                   f"{_fmt(px)} {_fmt(py)} 0 {ix} {iy} 0")
    if write_vel:
        out += ["", "Velocities", ""]
        for k in range(n):
            out.append(f"{ids[k]} {_fmt(v[k, 0])} {_fmt(v[k, 1])} 0 0 0 {_fmt(omega[k])}")
    with open(os.fspath(path), "w", encoding="utf-8") as fh:
        fh.write("\n".join(out) + "\n")
