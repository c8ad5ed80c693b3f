"""The complete dynamic state of one system, in one place.

Everything the step kernels read or write lives here as NumPy arrays (handed to Taichi
as ndarrays without copies on the CPU): positions wrapped into the box with image counts,
velocities, ω_z, forces and torques of the last step, the neighbour list with its
contact history, the list's reference positions, the plate histories and the step
counter. :meth:`State.snapshot` / :meth:`State.restore` and the checkpoint group of a run
file hold exactly these arrays, so a resumed run continues bit for bit.

Particles are kept in a spatially sorted internal order (better cache use, see
``docs/taichi-cpu-notes.md``); ``tag[k]`` is the id (index in the initial state)
of internal particle k, and every output is written in id order.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np
from numpy.typing import ArrayLike, DTypeLike


if TYPE_CHECKING:
    import h5py

#: LAMMPS ``fix nve/sphere`` moment of inertia factor: I = 0.4 m R² (``INERTIA``).
INERTIA = 0.4

DYNAMIC = ("x", "image", "v", "w", "f", "tq", "x_ref", "nb_count", "nb_j", "nb_hist", "plate_hist")
STATIC = ("tag", "species", "radius", "mass")


def capacity_bound(radii, skin):
    """int: the initial capacity K of the per-particle list (the table grows if it is exceeded).

    A particle of radius R sees partners (radius ≥ R_min) with centres within
    R + R' + skin. Disks that barely overlap fill that annulus at most at the hexagonal
    density, so the full list cannot exceed the annulus area over the area per smallest
    disk at φ = 0.9069. The half list (partners j > i, particles spatially sorted) holds
    about half of them: K = half that bound plus a margin of 2 (10 for the paper's disks
    and skin 0.3, where the largest half list seen was 6). A smaller table is denser in
    memory: K = 10 instead of the full bound 18 measured +4 % at N = 2,500 and +11 % at
    N = 40,000. The full list of the parallel structure grows to its size at the first build.
    """
    rmin, rmax = float(np.min(radii)), float(np.max(radii))
    outer = rmax + rmax + skin + rmin  # farthest partner edge from the centre
    area = math.pi * (outer ** 2 - rmax ** 2)
    per_disk = math.pi * rmin ** 2 / 0.9069
    return int(math.ceil(math.ceil(area / per_disk) / 2)) + 2


def spatial_order(x: ArrayLike, box: Sequence[float], cutoff: float) -> np.ndarray:
    """np.ndarray: particle order along the cell grid (cells of side ≥ ``cutoff``, serpentine rows).

    Consecutive particles are then spatial neighbours, so a particle's partners sit close
    in memory (``docs/taichi-cpu-notes.md``: unsorted was 1.5× slower from N = 10,000).
    """
    x = np.asarray(x, dtype=np.float64)
    lx, ly = box
    ncx, ncy = max(1, int(lx // cutoff)), max(1, int(ly // cutoff))
    cx = np.clip((x[:, 0] / lx * ncx).astype(np.int64), 0, ncx - 1)
    cy = np.clip((x[:, 1] / ly * ncy).astype(np.int64), 0, ncy - 1)
    cx = np.where(cy % 2 == 1, ncx - 1 - cx, cx)  # serpentine: no jump at row ends
    return np.argsort(cy * ncx + cx, kind="stable")


def sphere_mass(radius: np.ndarray, density: np.ndarray) -> np.ndarray:
    """m = ρ (4π/3) R³, in the operation order of LAMMPS ``atom_vec_sphere`` (also in 2D)."""
    return density * (4.0 * math.pi / 3.0 * radius * radius * radius)


class State:
    """Arrays of one system (internal, spatially sorted order; see module docstring).

    Attributes:
        box (tuple[float, float]): L_x, L_y; the box is [0, L_x) × [0, L_y).
        step (int): time steps done since the start of the run's time axis.
        forces_valid (bool): f and τ hold the forces of the current state (after a step
            or a restore); otherwise the next run starts with a setup force evaluation.
    """

    def __init__(self, box: Sequence[float], x: ArrayLike, image: ArrayLike, v: ArrayLike, w: ArrayLike,
                 radius: ArrayLike, mass: ArrayLike, species: ArrayLike, tag: ArrayLike,
                 dtype: DTypeLike = np.float64, capacity: int | None = None, skin: float = 0.3) -> None:
        n = len(radius)
        self.dtype = np.dtype(dtype)
        # the box in the state's precision: kernels and unwrapped output must use the same L
        self.box = tuple(float(self.dtype.type(b)) for b in box)
        fl = self.dtype
        self.x = np.ascontiguousarray(x, dtype=fl).reshape(n, 2)
        self.image = np.ascontiguousarray(image, dtype=np.int32).reshape(n, 2)
        self.v = np.ascontiguousarray(v, dtype=fl).reshape(n, 2)
        self.w = np.ascontiguousarray(w, dtype=fl).reshape(n)
        self.radius = np.ascontiguousarray(radius, dtype=fl)
        self.mass = np.ascontiguousarray(mass, dtype=fl)
        self.species = np.ascontiguousarray(species, dtype=np.int32)
        self.tag = np.ascontiguousarray(tag, dtype=np.int64)
        self.f = np.zeros((n, 2), fl)
        self.tq = np.zeros(n, fl)
        self.x_ref = self.x.copy()
        self.plate_hist = np.zeros((n, 2), fl)
        cap = int(capacity) if capacity else capacity_bound(self.radius, skin)
        self.nb_count = np.zeros(n, np.int32)
        self.nb_j = np.zeros((n, cap), np.int32)
        self.nb_hist = np.zeros((n, cap, 2), fl)
        self.step = 0
        self.forces_valid = False

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_id_order(cls, box: Sequence[float], x_wrapped: ArrayLike, image: ArrayLike, v: ArrayLike,
                      w: ArrayLike, radius: ArrayLike, density: ArrayLike, species: ArrayLike, cutoff: float,
                      dtype: DTypeLike = np.float64, capacity: int | None = None, skin: float = 0.3) -> State:
        """Build a state from arrays in id order, sorting particles by grid cell.

        Args:
            box: (L_x, L_y).
            x_wrapped: (N, 2) positions inside the box; ``image`` (N, 2) their image counts.
            v, w: (N, 2) velocities and (N,) ω_z.
            radius, density, species: per particle.
            cutoff: the cell side used for the spatial sort (the largest pair cutoff).
        """
        x_wrapped = np.asarray(x_wrapped, dtype=np.float64)
        order = spatial_order(x_wrapped, box, cutoff)
        mass = sphere_mass(np.asarray(radius, np.float64), np.asarray(density, np.float64))
        return cls(box, x_wrapped[order], np.asarray(image)[order], np.asarray(v)[order], np.asarray(w)[order],
                   np.asarray(radius)[order], mass[order], np.asarray(species)[order], order, dtype=dtype,
                   capacity=capacity, skin=skin)

    @property
    def n(self) -> int:
        """int: number of particles."""
        return len(self.radius)

    @property
    def capacity(self) -> int:
        """int: entries per particle of the neighbour/contact-history table."""
        return self.nb_j.shape[1]

    def grow_capacity(self, needed: int) -> None:
        """Enlarge the contact-history table to hold ``needed`` entries (+25 %), keeping its content."""
        cap = max(needed + 2, int(math.ceil(1.25 * needed)))
        nb_j = np.zeros((self.n, cap), np.int32)
        nb_hist = np.zeros((self.n, cap, 2), self.dtype)
        k = self.capacity
        nb_j[:, :k] = self.nb_j
        nb_hist[:, :k] = self.nb_hist
        self.nb_j, self.nb_hist = nb_j, nb_hist

    def _entries(self) -> tuple[np.ndarray, np.ndarray]:
        """(owner, slot): index pairs of every used neighbour-list entry, in list order."""
        owner = np.repeat(np.arange(self.n), self.nb_count)
        slot = np.arange(len(owner)) - np.repeat(np.cumsum(self.nb_count) - self.nb_count, self.nb_count)
        return owner, slot

    def permute(self, order: np.ndarray, full_list: bool = False) -> None:
        """Renumber the particles: new internal index k holds old particle ``order[k]``.

        The neighbour list keeps every pair and its history. In the half list (serial structure) a
        pair whose owner (the lower index) changes moves to the new owner's entries with ξ negated
        (ξ is antisymmetric); the full list (``full_list``, parallel structure) keeps both copies
        and only renames them. Entries are ordered by partner. The list stays valid (same pairs,
        same reference positions), so no rebuild is needed; only the order of the force sums
        changes, i.e. results change at round-off.
        """
        order = np.asarray(order, dtype=np.int64)
        n = self.n
        new_index = np.empty(n, np.int64)
        new_index[order] = np.arange(n)
        owner_old, slot_old = self._entries()
        a = new_index[owner_old]
        b = new_index[self.nb_j[owner_old, slot_old]]
        xi = self.nb_hist[owner_old, slot_old].copy()
        swap = (a > b) & (not full_list)
        xi[swap] = -xi[swap]
        owner, partner = np.where(swap, b, a), np.where(swap, a, b)
        by_owner = np.lexsort((partner, owner))  # deterministic, partners in increasing order
        owner, partner, xi = owner[by_owner], partner[by_owner], xi[by_owner]
        count = np.bincount(owner, minlength=n).astype(np.int32)
        for k in DYNAMIC + STATIC:
            a = getattr(self, k)
            if k not in ("nb_count", "nb_j", "nb_hist") and len(a) == n:  # (plate_hist may be empty)
                setattr(self, k, np.ascontiguousarray(a[order]))
        if count.max(initial=0) > self.capacity:
            self.grow_capacity(int(count.max()))
        slot = np.arange(len(owner)) - np.repeat(np.cumsum(count) - count, count)
        self.nb_j[...] = 0
        self.nb_hist[...] = 0
        self.nb_j[owner, slot] = partner
        self.nb_hist[owner, slot] = xi
        self.nb_count = count

    # ------------------------------------------------------------------ views in id order
    def _by_id(self, a: np.ndarray) -> np.ndarray:
        out = np.empty_like(a)
        out[self.tag] = a
        return out

    def unwrapped_positions(self) -> np.ndarray:
        """np.ndarray: (N, 2) float64 unwrapped positions x + image·L, in id order."""
        x = self.x.astype(np.float64) + self.image * np.array(self.box)
        return self._by_id(x)

    def velocities(self) -> np.ndarray:
        """np.ndarray: (N, 2) velocities in id order."""
        return self._by_id(self.v.astype(np.float64))

    def angular_velocities(self) -> np.ndarray:
        """np.ndarray: (N,) ω_z in id order."""
        return self._by_id(self.w.astype(np.float64))

    def radii(self) -> np.ndarray:
        """np.ndarray: (N,) radii in id order."""
        return self._by_id(self.radius.astype(np.float64))

    def species_by_id(self) -> np.ndarray:
        """np.ndarray: (N,) species index in id order."""
        return self._by_id(self.species)

    def contact_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """Touching pairs and their history, in ids (a diagnostic; plain NumPy).

        Returns:
            (ids (M, 2), xi (M, 2)): each touching pair once (lower internal index first; the
            parallel structure's full list holds both directions, the j < i copy is skipped) and
            its ξ in that owner's sign convention (del = x_owner − x_partner).
        """
        owner, slot = self._entries()
        partner = self.nb_j[owner, slot]
        box = np.array(self.box)
        d = self.x[owner].astype(np.float64) - self.x[partner]
        d -= box * np.round(d / box)
        touching = (partner > owner) & (np.sum(d * d, axis=1) < (self.radius[owner] + self.radius[partner]) ** 2)
        ids = np.stack([self.tag[owner[touching]], self.tag[partner[touching]]], axis=1)
        return ids.astype(np.int64), self.nb_hist[owner[touching], slot[touching]].astype(np.float64)

    # ------------------------------------------------------------------ snapshot / restore
    def snapshot(self) -> dict[str, Any]:
        """dict: copies of every dynamic array plus the step counter (exact, for restore)."""
        snap = {k: getattr(self, k).copy() for k in DYNAMIC}
        snap["step"] = self.step
        snap["forces_valid"] = self.forces_valid
        return snap

    def restore(self, snap: dict[str, Any]) -> None:
        """Return to a :meth:`snapshot` (taken with the current table capacity)."""
        for k in DYNAMIC:
            getattr(self, k)[...] = snap[k]
        self.step = int(snap["step"])
        self.forces_valid = bool(snap["forces_valid"])

    def to_group(self, g: h5py.Group) -> None:
        """Write the complete state (internal order) into an h5py group.

        Datasets of unchanged shape and type are overwritten in place, so rewriting a checkpoint
        does not grow the file (HDF5 does not reuse the space of deleted datasets). Every dataset
        carries a Fletcher-32 checksum, so a damaged checkpoint is detected when it is read (one
        written by an older version without checksums is replaced once by one with them).
        """
        for k in DYNAMIC + STATIC:
            a = getattr(self, k)
            if k in g and g[k].shape == a.shape and g[k].dtype == a.dtype and g[k].fletcher32:
                g[k][...] = a
                continue
            if k in g:
                del g[k]
            g.create_dataset(k, data=a, fletcher32=True)
        g.attrs["step"] = self.step
        g.attrs["forces_valid"] = int(self.forces_valid)
        g.attrs["box"] = np.array(self.box)
        g.attrs["dtype"] = self.dtype.name

    @classmethod
    def from_group(cls, g: h5py.Group) -> State:
        """Read a state written by :meth:`to_group`, bit for bit.

        Raises:
            ValueError: the group lacks a dataset or attribute (an incomplete checkpoint).
        """
        missing = [k for k in DYNAMIC + STATIC if k not in g] + [a for a in ("box", "dtype", "step", "forces_valid")
                                                                 if a not in g.attrs]
        if missing or not g.attrs.get("complete", 0):
            what = ", ".join(missing) or "complete flag"
            raise ValueError(f"{g.file.filename}: checkpoint incomplete (missing {what})")
        st = cls.__new__(cls)
        st.box = tuple(float(b) for b in g.attrs["box"])
        st.dtype = np.dtype(str(g.attrs["dtype"]))
        for k in DYNAMIC + STATIC:
            try:
                setattr(st, k, np.ascontiguousarray(g[k][...]))
            except OSError as e:  # a failed Fletcher-32 checksum, or an unreadable chunk
                why = "checksum mismatch (the data are damaged)" if "filter" in str(e) else str(e).splitlines()[0]
                raise ValueError(f"{g.file.filename}: checkpoint {g.name}/{k}: {why}") from None
        st.step = int(g.attrs["step"])
        st.forces_valid = bool(g.attrs["forces_valid"])
        return st
