"""Initial configurations: overlap-free random disk packings in a periodic box.

Pure numpy + scipy (no Taichi). :func:`make_packing` relaxes random positions
with FIRE at phi = 0.70, compresses them to the target by soft-disk MD at a small
fixed temperature while the radii grow (a soft Lubachevsky-Stillinger protocol:
it jams at phi ~ 0.845 for N = 2500, later than a plain quench at ~ 0.840), and
removes the remaining overlaps with FIRE. Random packings of the paper's
bidisperse 50/50 mixture (R_s = 0.5, R_l = 0.7) jam at phi_J ~ 0.843, so targets
near or above that raise :class:`PackingError` instead of hanging.

Overlap criterion used everywhere in this module: for every pair (minimum image)
``delta_ij = R_i + R_j - r_ij <= overlap_tol * min(R_i, R_j)``.
"""
from __future__ import annotations

import math
import time
from typing import Sequence

import numpy as np
import scipy.sparse as sps
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

__all__ = [
    "PackingError",
    "bidisperse_radii",
    "box_for_phi",
    "packing_fraction",
    "max_overlap",
    "make_packing",
    "remembered_packing",
    "PHI_JAMMING",
    "wrap_positions",
    "pairs_within",
]

#: Jamming packing fraction of random 2D bidisperse (1:1.4, 50/50) disk packings.
PHI_JAMMING = 0.843

# Internal units: mean radius 1, unit masses, unit spring constant (E = delta^2 / 2).
# FIRE parameters (Bitzek et al. 2006; FIRE 2.0 integrator of Guenole et al. 2020).
_DT0 = 0.1
_DT_MAX = 0.5
_N_MIN = 5
_F_INC = 1.1
_F_DEC = 0.5
_ALPHA0 = 0.1
_F_ALPHA = 0.99

_JAM_RATIO = 1e-4  # jammed when |net force| < ratio * |contact forces| (rms)
_SKIN = 1.0  # Verlet skin, in units of the smallest radius
_BRUTE_FORCE_N = 64  # up to this many disks use the full pair list (no tree)
# Thermal compression (soft-disk MD at fixed kinetic energy while the radii grow).
_PHI_START = 0.70  # random positions are relaxed here, then compressed
_DT_MD = 0.2
_T_MD = 1e-3  # kT in units of k <R>^2: thermal overlaps ~ 3 % of <R>
_RELAX_TOL = 0.05  # relaxation of the random start before the MD compression
_MAX_FIRE_STEPS = 200_000
_MAX_ATTEMPTS = 16
_RETRY_DPHI = 0.005  # retry while the estimated excess over jamming is < this + 0.25/sqrt(N)
_MD_STEPS_PER_PHI = 30_000  # MD steps per unit of phi (0.70 -> 0.84: 4200 steps)


class PackingError(ValueError):
    """Bad packing input, or a packing that cannot be made overlap-free."""


# ----------------------------------------------------------------------------- helpers
def _check_radius(radius: ArrayLike) -> np.ndarray:
    try:
        r = np.asarray(radius, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise PackingError(f"radius must be a 1-D array of numbers, got {radius!r}") from exc
    if r.ndim != 1 or r.size == 0:
        raise PackingError(f"radius must be a non-empty 1-D array, got shape {r.shape}")
    if not np.all(np.isfinite(r)):
        raise PackingError("radius contains non-finite values; all radii must be finite and > 0")
    if np.any(r <= 0.0):
        i = int(np.argmin(r))
        raise PackingError(f"radius[{i}] = {float(r[i])!r}; all radii must be > 0")
    return r


def _check_box(box: ArrayLike) -> np.ndarray:
    try:
        b = np.asarray(box, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise PackingError(f"box must be (Lx, Ly), got {box!r}") from exc
    if b.shape != (2,) or not np.all(np.isfinite(b)) or np.any(b <= 0.0):
        raise PackingError(f"box must be two finite side lengths > 0, (Lx, Ly); got {box!r}")
    return b


def bidisperse_radii(n: int, radii: Sequence[float] = (0.5, 0.7),
                     fractions: Sequence[float] = (0.5, 0.5)) -> tuple[np.ndarray, np.ndarray]:
    """Radii and species of a polydisperse mixture, listed species by species.

    Species ``k`` gets ``round(fractions[k] * n)`` disks (largest remainder, ties to
    the lower species, so the counts sum to ``n``); the result lists first all disks
    of species 0, then species 1, and so on.

    Args:
        n: number of disks (>= 1).
        radii: radius of each species (> 0); default the paper's (0.5, 0.7).
        fractions: number fraction of each species (>= 0, summing to 1).

    Returns:
        ``(radius, species)``: float64 array (n,) and int32 array (n,).

    Raises:
        PackingError: on bad ``n``, radii or fractions.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise PackingError(f"n = {n!r}; n must be an integer >= 1")
    rad = np.asarray(radii, dtype=np.float64).ravel()
    frac = np.asarray(fractions, dtype=np.float64).ravel()
    if rad.size == 0 or rad.size != frac.size:
        raise PackingError(
            f"radii {tuple(radii)} and fractions {tuple(fractions)} must be non-empty and of equal length"
        )
    if not np.all(np.isfinite(rad)) or np.any(rad <= 0):
        raise PackingError(f"radii = {tuple(radii)}; every radius must be finite and > 0")
    if not np.all(np.isfinite(frac)) or np.any(frac < 0) or abs(frac.sum() - 1.0) > 1e-9:
        raise PackingError(f"fractions = {tuple(fractions)}; they must be >= 0 and sum to 1")
    exact = frac * n
    counts = np.floor(exact).astype(np.int64)
    short = n - int(counts.sum())
    if short > 0:
        order = np.argsort(-(exact - counts), kind="stable")  # ties: lower species first
        counts[order[:short]] += 1
    species = np.repeat(np.arange(rad.size, dtype=np.int32), counts)
    return rad[species].copy(), species


def gaussian_radii(n: int, mean: float, sd: float, cut: float, rng: np.random.Generator) -> np.ndarray:
    """``n`` radii from a Gaussian N(mean, sd²) cut at mean ± cut·sd (a polydisperse species).

    Values outside the cut are drawn again (rejection), so the result follows the truncated
    Gaussian exactly; ``sd = 0`` gives ``n`` copies of ``mean``. Deterministic for a given ``rng``.

    Raises:
        PackingError: if the cut reaches radius 0 (mean − cut·sd ≤ 0).
    """
    if sd == 0:
        return np.full(n, float(mean))
    if not (sd > 0 and cut > 0 and mean - cut * sd > 0):
        raise PackingError(f"radius {mean} +- {cut} x {sd}: the cut Gaussian must stay at radii > 0")
    r = rng.normal(mean, sd, n)
    bad = np.abs(r - mean) > cut * sd
    while np.any(bad):  # P(reject) <= 32 % (cut >= 1), so a handful of passes
        r[bad] = rng.normal(mean, sd, int(bad.sum()))
        bad = np.abs(r - mean) > cut * sd
    return r


def box_for_phi(radius: ArrayLike, phi: float, aspect: float = 1.0) -> tuple[float, float]:
    """Box side lengths giving packing fraction ``phi = sum(pi R^2) / (Lx Ly)``.

    Args:
        radius: disk radii (N,), > 0.
        phi: target packing fraction, 0 < phi < 1.
        aspect: ``Ly / Lx`` (> 0); 1 gives the square box ``L = sqrt(sum(pi R^2) / phi)``.

    Returns:
        ``(Lx, Ly)`` as floats.

    Raises:
        PackingError: on bad radii, phi or aspect.
    """
    r = _check_radius(radius)
    if not (isinstance(phi, (int, float, np.floating, np.integer)) and 0.0 < phi < 1.0):
        raise PackingError(f"phi = {phi!r}; the packing fraction must satisfy 0 < phi < 1")
    try:
        ok = math.isfinite(float(aspect)) and float(aspect) > 0
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise PackingError(f"aspect = {aspect!r}; the aspect ratio Ly/Lx must be finite and > 0")
    area = math.pi * float(np.sum(r * r))
    lx = math.sqrt(area / (float(phi) * float(aspect)))
    return lx, float(aspect) * lx


def packing_fraction(radius: ArrayLike, box: ArrayLike) -> float:
    """Packing fraction ``sum(pi R^2) / (Lx Ly)`` of disks ``radius`` in ``box``."""
    r = _check_radius(radius)
    b = _check_box(box)
    return math.pi * float(np.sum(r * r)) / float(b[0] * b[1])


def wrap_positions(x: np.ndarray, box: np.ndarray) -> np.ndarray:
    """Wrap positions into [0, L) (np.mod can round up to exactly L)."""
    x = np.mod(x, box)
    return np.where(x >= box, x - box, x)


def pairs_within(xw: np.ndarray, r: np.ndarray, box: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (i < j) whose minimum-image distance is < R_i + R_j + reach.

    ``xw``: positions already wrapped into [0, L) (see :func:`wrap_positions`).
    """
    n = r.size
    if n <= _BRUTE_FORCE_N:
        i, j = np.triu_indices(n, k=1)
    else:
        tree = cKDTree(xw, boxsize=box, balanced_tree=False, compact_nodes=False)
        p = tree.query_pairs(r=2.0 * float(r.max()) + reach, output_type="ndarray")
        if p.size == 0:
            return np.empty(0, np.intp), np.empty(0, np.intp)
        i, j = p[:, 0].astype(np.intp), p[:, 1].astype(np.intp)
    d = xw[j] - xw[i]
    d -= box * np.rint(d / box)
    keep = np.einsum("ij,ij->i", d, d) < (r[i] + r[j] + reach) ** 2
    return i[keep], j[keep]


_wrap, _pairs = wrap_positions, pairs_within  # the names used inside this module


def max_overlap(positions: ArrayLike, radius: ArrayLike, box: ArrayLike, relative: bool = True) -> float:
    """Largest pair overlap ``delta_ij = R_i + R_j - r_ij`` (minimum image), or 0.

    Args:
        positions: (N, 2) positions (any image).
        radius: (N,) radii.
        box: (Lx, Ly) periodic box.
        relative: divide each overlap by ``min(R_i, R_j)`` (the criterion of
            :func:`make_packing`); otherwise return the absolute overlap.

    Returns:
        The maximum over overlapping pairs, 0.0 if no pair overlaps.
    """
    r = _check_radius(radius)
    b = _check_box(box)
    x = np.asarray(positions, dtype=np.float64)
    if x.shape != (r.size, 2):
        raise PackingError(f"positions must have shape ({r.size}, 2), got {x.shape}")
    xw = _wrap(x, b)
    i, j = _pairs(xw, r, b, 0.0)
    if i.size == 0:
        return 0.0
    d = xw[j] - xw[i]
    d -= b * np.rint(d / b)
    delta = r[i] + r[j] - np.sqrt(np.einsum("ij,ij->i", d, d))
    if relative:
        delta = delta / np.minimum(r[i], r[j])
    return max(0.0, float(delta.max()))


# ----------------------------------------------------------------------------- core
class _Soft:
    """Harmonic soft disks (unit mass, unit stiffness) with a Verlet pair list.

    Works in units of the mean radius. Radii are ``scale * r`` with ``r`` the
    target radii, so compression only changes ``scale``. The pair list holds pairs
    closer than ``R_i + R_j + skin`` (the incidence matrix ``B``: ``d = B^T x`` are
    the pair vectors, ``F = B f`` the net forces); between rebuilds either a fixed
    periodic image per pair (large boxes) or the minimum image (``rint``) is used.
    """

    def __init__(self, x, r, box, scale, deadline):
        self.n = r.size
        self.r = r
        self.box = box
        self.scale = scale
        self.deadline = deadline
        rmax, rmin = float(r.max()), float(r.min())
        self.brute = self.n <= _BRUTE_FORCE_N
        self.skin = 0.0 if self.brute else _SKIN * rmin
        # A fixed image per pair is exact while 2 * R_max + 2 * skin <= L / 2.
        self.fixed_image = not self.brute and float(box.min()) >= 4.0 * rmax + 4.0 * self.skin
        self.x = x
        self.rebuilds = 0
        self.build()

    def build(self):
        self.x = _wrap(self.x, self.box)
        self.x_ref = self.x.copy()
        self.scale_ref = self.scale
        if self.brute:  # all pairs, kept for good (minimum image every step)
            i, j = np.triu_indices(self.n, k=1)
        else:
            i, j = _pairs(self.x, self.scale * self.r, self.box, self.skin)
        p = i.size
        self.sij = self.r[i] + self.r[j]
        self.inv_rmin = 1.0 / np.minimum(self.r[i], self.r[j])
        # B^T (pairs x disks): row p is +1 at j, -1 at i, so (B^T x)_p = x_j - x_i.
        self.BT = sps.csr_matrix(
            (np.tile([1.0, -1.0], p), np.column_stack((j, i)).ravel(), np.arange(0, 2 * p + 1, 2)),
            shape=(p, self.n),
        )
        self.B = self.BT.T.tocsr()
        if self.fixed_image:
            d = self.BT @ self.x
            self.shift = -self.box * np.rint(d / self.box)
        self.rebuilds += 1

    def maybe_rebuild(self):
        """Rebuild once motion plus growth may have used up the skin."""
        if self.brute:
            return
        grow = (self.scale - self.scale_ref) * 2.0 * float(self.r.max())
        d = self.x - self.x_ref
        m = float(np.max(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]))
        if 2.0 * math.sqrt(m) + max(grow, 0.0) > self.skin:
            self.build()

    def forces(self):
        """Net forces (N, 2) and the max overlap relative to the smaller radius."""
        d = self.BT @ self.x
        if self.fixed_image:
            d += self.shift
        else:
            d -= self.box * np.rint(d / self.box)
        dist = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
        np.maximum(dist, 1e-12, out=dist)  # coincident centres: no NaN, no force
        delta = self.scale * self.sij - dist
        np.maximum(delta, 0.0, out=delta)
        maxrel = float((delta * self.inv_rmin).max(initial=0.0)) / self.scale
        d *= (delta / dist)[:, None]
        self.delta = delta
        return self.B @ d, maxrel

    # -- FIRE -----------------------------------------------------------------
    def fire(self, target, max_steps):
        """FIRE (Bitzek et al. 2006, FIRE 2.0 integrator) until max overlap <= target.

        Returns:
            ``(status, maxrel)``: 'ok', 'jammed' (net forces negligible against the
            remaining contact forces), 'time' (deadline) or 'steps'.
        """
        v = np.zeros_like(self.x)
        dt, alpha, npos = _DT0, _ALPHA0, 0
        maxrel = math.inf
        for step in range(max_steps):
            if step % 256 == 0 and time.perf_counter() > self.deadline:
                return "time", maxrel
            self.maybe_rebuild()
            F, maxrel = self.forces()
            if maxrel <= target:
                return "ok", maxrel
            f2 = float(np.einsum("ij,ij->", F, F))
            if step % 16 == 0:
                # Jammed: mechanical equilibrium with overlaps left, i.e. the net
                # forces are tiny compared with the contact forces (rms, per disk).
                fc2 = float(self.delta @ self.delta)
                if f2 < _JAM_RATIO**2 * fc2:
                    return "jammed", maxrel
            power = float(np.einsum("ij,ij->", F, v))
            if power > 0.0:
                npos += 1
                if npos > _N_MIN:
                    dt = min(dt * _F_INC, _DT_MAX)
                    alpha *= _F_ALPHA
            else:
                npos = 0
                dt *= _F_DEC
                alpha = _ALPHA0
                self.x -= 0.5 * dt * v
                v[:] = 0.0
            v += dt * F
            if power > 0.0 and f2 > 0.0:
                vnorm = math.sqrt(float(np.einsum("ij,ij->", v, v)))
                v *= 1.0 - alpha
                v += (alpha * vnorm / math.sqrt(f2)) * F
            self.x += dt * v
        return "steps", maxrel

    # -- thermal compression --------------------------------------------------
    def compress(self, scale_end, steps, temperature, rng):
        """Isokinetic MD (velocity Verlet) while the radii grow linearly in phi."""
        n = self.n
        v = rng.standard_normal((n, 2))
        v -= v.mean(axis=0)
        ekin = math.sqrt(temperature * 2.0 * n)  # sqrt(sum v^2) at kT = temperature
        v *= ekin / math.sqrt(float(np.einsum("ij,ij->", v, v)))
        phi0, phi1 = self.scale**2, scale_end**2
        dt = _DT_MD
        F, _ = self.forces()
        for k in range(steps):
            if k % 256 == 0 and time.perf_counter() > self.deadline:
                return "time"
            self.scale = math.sqrt(phi0 + (phi1 - phi0) * (k + 1) / steps)
            v += 0.5 * dt * F
            self.x += dt * v
            self.maybe_rebuild()
            F, _ = self.forces()
            v += 0.5 * dt * F
            v *= ekin / math.sqrt(float(np.einsum("ij,ij->", v, v)))
        self.scale = scale_end
        return "ok"


# ----------------------------------------------------------------------------- main
def make_packing(
    radius: ArrayLike,
    box: Sequence[float],
    seed: int,
    overlap_tol: float = 1e-3,
    max_seconds: float | None = None,
) -> np.ndarray:
    """Random overlap-free disk packing in a periodic box.

    Algorithm (harmonic soft disks, ``E = sum_{delta>0} delta^2 / 2``, pairs from a
    periodic ``cKDTree`` Verlet list): uniform random positions from
    ``numpy.random.default_rng(seed)`` with the radii shrunk to phi = 0.70, FIRE
    minimisation (Bitzek et al. 2006), then compression to the requested radii by
    constant-temperature MD while the radii grow (a soft Lubachevsky-Stillinger
    protocol, which jams later than a plain quench), then FIRE until the largest
    overlap is <= overlap_tol / 2. An attempt that jams close to its jamming point
    is retried from new random positions with slower compression (at most 16,
    within max_seconds). Deterministic: the same inputs give the same bits on the
    same machine (time only decides whether it gives up).

    Tolerance: on return every pair (minimum image) satisfies
    ``R_i + R_j - r_ij <= overlap_tol * min(R_i, R_j)`` (checked afresh before
    returning).

    Args:
        radius: (N,) disk radii, > 0 (the returned positions follow this order).
        box: (Lx, Ly) periodic box; each side must be >= 4 * max(radius).
        seed: seed of the random initial positions.
        overlap_tol: allowed overlap relative to the smaller radius, 0 < tol < 1.
        max_seconds: wall-clock limit; default ``10 + N / 125`` s.

    Returns:
        (N, 2) float64 positions wrapped into [0, Lx) x [0, Ly).

    Raises:
        PackingError: on bad input (phi >= 1, radii <= 0, box too small, ...), or
            if the packing jams (phi near or above phi_J ~ 0.843 for the paper's
            mixture) or the time limit is reached with overlaps left.
    """
    r = _check_radius(radius)
    b = _check_box(box)
    n = r.size
    rmax = float(r.max())
    if float(b.min()) < 4.0 * rmax:
        raise PackingError(
            f"box {tuple(float(v) for v in b)} is too small: each side must be >= 4 * max(radius)"
            f" = {4.0 * rmax:g} (twice the largest contact distance 2 * R_max)"
        )
    phi = packing_fraction(r, b)
    if phi >= 1.0:
        raise PackingError(f"radii and box give phi = {phi:.6g}; the packing fraction must be < 1")
    try:
        tol = float(overlap_tol)
    except (TypeError, ValueError) as exc:
        raise PackingError(f"overlap_tol = {overlap_tol!r}; it must be a number in (0, 1)") from exc
    if not (0.0 < tol < 1.0):
        raise PackingError(f"overlap_tol = {overlap_tol!r}; it must satisfy 0 < overlap_tol < 1")
    if max_seconds is None:
        max_seconds = 10.0 + n / 125.0
    try:
        max_seconds = float(max_seconds)
    except (TypeError, ValueError):
        max_seconds = math.nan
    if not max_seconds > 0:
        raise PackingError(f"max_seconds = {max_seconds!r}; it must be a number > 0 (or None)")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise PackingError(f"seed = {seed!r}; it must be a non-negative integer")
    rng = np.random.default_rng(int(seed))

    deadline = time.perf_counter() + max_seconds
    unit = float(np.mean(r))  # internal length unit: the mean radius
    rs, bs = r / unit, b / unit
    if n == 1:
        return _wrap(rng.random((1, 2)) * b, b)

    best = ("time", math.inf)  # (status, max overlap) of the best failed attempt
    for attempt in range(_MAX_ATTEMPTS):
        slow = min(attempt + 1, 4)  # retries compress more slowly (they jam later)
        status, maxrel, x = _attempt(rs, bs, phi, 0.5 * tol, rng, slow, deadline)
        if status == "ok":
            out = _wrap(x * unit, b)
            final = max_overlap(out, r, b)
            if final <= tol:
                return out
            status, maxrel = "steps", final  # pragma: no cover - 0.5 * tol margin
        if maxrel < best[1]:
            best = (status, maxrel)
        if status == "time":
            break
        # Retry (new random start, slower compression) only close to the jamming
        # point of this attempt, which scatters ~ 1/sqrt(N); far above it is futile.
        # Its excess over jamming is estimated as phi * 4 <delta / (R_i + R_j)>.
        excess = 4.0 * phi * _mean_contact_overlap(x, rs, bs)
        if excess > _RETRY_DPHI + 0.25 / math.sqrt(n):
            break
    raise _failure(best, status == "time", attempt + 1, phi, tol, max_seconds)


#: How many packings :func:`remembered_packing` keeps per process (one N = 10⁴ packing is 160 kB).
REMEMBERED_PACKINGS = 8
_remembered: dict[tuple, np.ndarray] = {}


def remembered_packing(radius: ArrayLike, box: Sequence[float], seed: int, overlap_tol: float = 1e-3) -> np.ndarray:
    """:func:`make_packing`, made once per process for each of the :data:`REMEMBERED_PACKINGS` inputs used last.

    A sweep over Δt, F0 or ω at one φ and seed starts every run from the same packing; a Dask worker that runs
    several of its points compresses it once (seconds at N = 2500, ~0.5 s at the tests' N = 80). ``make_packing``
    is deterministic, so a remembered packing has the same bits as a new one. Returns a copy.
    """
    r = np.ascontiguousarray(radius, dtype=np.float64)
    key = (r.tobytes(), tuple(float(v) for v in box), int(seed), float(overlap_tol))
    x = _remembered.pop(key, None)  # re-inserted below: the dict's order is the order of last use
    if x is None:
        x = make_packing(r, box, seed=seed, overlap_tol=overlap_tol)
        if len(_remembered) >= REMEMBERED_PACKINGS:
            _remembered.pop(next(iter(_remembered)))  # the least recently used
    _remembered[key] = x
    return x.copy()


def _attempt(rs, bs, phi, target, rng, slow, deadline):
    """One try from fresh random positions; returns ``(status, maxrel, x)``."""
    n = rs.size
    phi0 = min(phi, _PHI_START)
    soft = _Soft(rng.random((n, 2)) * bs, rs, bs, math.sqrt(phi0 / phi), deadline)
    if phi > phi0:
        status, maxrel = soft.fire(_RELAX_TOL, _MAX_FIRE_STEPS)
        if status == "time":
            return status, maxrel, soft.x
        steps = int(math.ceil(slow * _MD_STEPS_PER_PHI * (phi - phi0)))
        if soft.compress(1.0, steps, _T_MD, rng) == "time":
            return "time", math.inf, soft.x
    status, maxrel = soft.fire(target, _MAX_FIRE_STEPS)
    return status, maxrel, soft.x


def _mean_contact_overlap(x, rs, bs) -> float:
    """Mean of delta_ij / (R_i + R_j) over overlapping pairs (0 if none)."""
    i, j = _pairs(_wrap(x, bs), rs, bs, 0.0)
    if i.size == 0:
        return 0.0
    d = x[j] - x[i]
    d -= bs * np.rint(d / bs)
    sig = rs[i] + rs[j]
    rel = 1.0 - np.sqrt(np.einsum("ij,ij->i", d, d)) / sig
    rel = rel[rel > 0]
    return float(rel.mean()) if rel.size else 0.0


def _failure(best, timed_out, attempts, phi, tol, max_seconds) -> PackingError:
    status, maxrel = best
    tries = f"{attempts} attempt{'s' if attempts > 1 else ''}"
    if timed_out:
        why = f"max_seconds = {max_seconds:g} s ran out after {tries}"
    elif status == "jammed":
        why = f"the disks jammed ({tries})"
    else:
        why = f"FIRE did not converge ({tries})"
    kept = (
        f"the best attempt kept a max overlap of {maxrel:.3g} R_small > {tol:g} R_small"
        if math.isfinite(maxrel)
        else "no attempt got to the final relaxation"
    )
    return PackingError(
        f"cannot pack phi = {phi:.4f} with overlap_tol = {tol:g}: {why}; {kept}. Random"
        f" packings of the paper's bidisperse disks jam at phi_J ~ {PHI_JAMMING} (lower and"
        f" scattered for small N); use a lower phi{' or a larger max_seconds' if timed_out else ''}."
    )
