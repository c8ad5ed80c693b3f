"""Neighbour structure: a cell grid and a half Verlet list that carries the contact history.

Each particle i owns the pairs (i, j) with j > i (by internal index) whose distance is at
most R_i + R_j + skin (LAMMPS's granular "size" list). The list entry holds the partner j
and that pair's tangential history ξ, so the per-particle list *is* the fixed-capacity
contact-history table: capacity K entries per particle. The list is rebuilt, inside the
step kernel, only when some particle has moved more than skin/2 since the last build
(LAMMPS ``neigh_modify every 1 delay 0 check yes``); then positions are wrapped into the
box (image counts updated), particles are binned into cells of side ≥ the largest cutoff,
the new list is built and each pair's history is carried over from the old list.

If a particle would need more than K entries, the build stops and reports the capacity it
needs; the simulation then restores the state and reruns with a larger table (nothing is
silently dropped).
"""

import math

import numpy as np
import taichi as ti

vec2 = ti.math.vec2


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


def grid_shape(box, cutoff):
    """(n_x, n_y): cells per side, each at least the largest pair cutoff wide."""
    return max(1, int(box[0] // cutoff)), max(1, int(box[1] // cutoff))


@ti.func
def min_image(d: vec2, lx, ly) -> vec2:
    """Minimum-image displacement in the periodic box (multiplies by 1/L: no division per pair)."""
    return vec2(d[0] - lx * ti.round(d[0] * (1.0 / lx)), d[1] - ly * ti.round(d[1] * (1.0 / ly)))


@ti.func
def wrap_particle(i, x: ti.template(), image: ti.template(), lx, ly):
    """Wrap particle i into [0, L) and count its images (LAMMPS ``domain->pbc``, rebuild steps only)."""
    for a in ti.static(range(2)):
        side = lx if a == 0 else ly
        if x[2 * i + a] < 0.0:
            x[2 * i + a] = x[2 * i + a] + side
            image[2 * i + a] = image[2 * i + a] - 1
        if x[2 * i + a] >= side:  # also x in (−ulp, 0), which the line above rounds onto L
            x[2 * i + a] = x[2 * i + a] - side
            image[2 * i + a] = image[2 * i + a] + 1


@ti.func
def wrap_into_box(x: ti.template(), image: ti.template(), n: ti.i32, lx, ly):
    """Wrap every particle into the box."""
    for i in range(n):
        wrap_particle(i, x, image, lx, ly)


@ti.func
def _consider(i, j, xi: vec2, ri, skin, cnt, x: ti.template(), radius: ti.template(), new_j: ti.template(), cap,
              lx, ly) -> ti.i32:
    """Append partner j to owner i's new list if j > i and |x_i − x_j| ≤ R_i + R_j + skin; returns
    the new count. Branch-free: j is always written at the next free slot (the last one once the
    list is full: an overflowing build is discarded), and the count advances only if it belongs."""
    d = min_image(xi - vec2(x[2 * j], x[2 * j + 1]), lx, ly)
    cut = ri + radius[j] + skin  # LAMMPS's order of the sum (the same list at the cutoff)
    new_j[i * cap + ti.min(cnt, cap - 1)] = j
    return cnt + (ti.cast(j > i, ti.i32) & ti.cast(d.dot(d) <= cut * cut, ti.i32))


@ti.func
def build_half_list(x: ti.template(), image: ti.template(), x_ref: ti.template(), radius: ti.template(),
                    mass: ti.template(), nb_count: ti.template(), nb_j: ti.template(), nb_hist: ti.template(),
                    nb_meff: ti.template(),
                    new_count: ti.template(), new_j: ti.template(), new_hist: ti.template(),
                    cell_start: ti.template(), cell_cursor: ti.template(), cell_items: ti.template(),
                    cell_of: ti.template(), n: ti.i32, cap: ti.i32, lx, ly, skin, ncx: ti.i32,
                    ncy: ti.i32) -> ti.i32:
    """Rebuild the half list (serial). Returns 0, or the capacity needed if ``cap`` was too small.

    Arrays are flat (particle i's entries at i*cap .. i*cap + count). On overflow nothing of
    the old list is changed (the new list is built in scratch arrays and only copied back on
    success), so the caller can grow the table and retry.
    """
    wrap_into_box(x, image, n, lx, ly)
    # Counting sort of particles into cells (cell_start is a prefix sum of size ncx*ncy+1).
    ncell = ncx * ncy
    for c in range(ncell + 1):
        cell_start[c] = 0
    for i in range(n):
        # clamped: a particle that blew past the box (the step's velocity check stops the run) must
        # not index outside the grid
        cx = ti.max(0, ti.min(ti.cast(x[2 * i] / lx * ncx, ti.i32), ncx - 1))
        cy = ti.max(0, ti.min(ti.cast(x[2 * i + 1] / ly * ncy, ti.i32), ncy - 1))
        c = cy * ncx + cx
        cell_of[i] = c
        cell_start[c + 1] = cell_start[c + 1] + 1
    for c in range(ncell):
        cell_start[c + 1] = cell_start[c + 1] + cell_start[c]
    for c in range(ncell):
        cell_cursor[c] = cell_start[c]
    for i in range(n):
        c = cell_of[i]
        cell_items[cell_cursor[c]] = i
        cell_cursor[c] = cell_cursor[c] + 1
    # Neighbour search over the 3×3 block of cells (fewer when a side has < 3 cells). Away from
    # the x edges the three cells of a row are consecutive in the sorted items: one range, not three.
    needed = 0
    spanx = ti.min(3, ncx)
    spany = ti.min(3, ncy)
    for i in range(n):
        ci = cell_of[i]
        cx = ci % ncx
        cy = ci // ncx
        cnt = 0
        xi = vec2(x[2 * i], x[2 * i + 1])
        ri = radius[i]
        for oy in range(spany):
            ny = oy if ncy < 3 else (cy + oy - 1 + ncy) % ncy
            if ncx >= 3 and cx >= 1 and cx <= ncx - 2:
                row = ny * ncx + cx - 1
                for p in range(cell_start[row], cell_start[row + 3]):
                    cnt = _consider(i, cell_items[p], xi, ri, skin, cnt, x, radius, new_j, cap, lx, ly)
            else:
                for ox in range(spanx):
                    nx = ox if ncx < 3 else (cx + ox - 1 + ncx) % ncx
                    c = ny * ncx + nx
                    for p in range(cell_start[c], cell_start[c + 1]):
                        cnt = _consider(i, cell_items[p], xi, ri, skin, cnt, x, radius, new_j, cap, lx, ly)
        for k in range(ti.min(cnt, cap)):
            new_hist[2 * (i * cap + k)] = 0.0
            new_hist[2 * (i * cap + k) + 1] = 0.0
        new_count[i] = cnt
        needed = ti.max(needed, cnt)
    overflow = 0
    if needed > cap:
        overflow = needed
    else:
        # Carry each pair's history over from the old list (owner is always the lower index).
        for i in range(n):
            for k in range(new_count[i]):
                e = i * cap + k
                j = new_j[e]
                for q in range(nb_count[i]):
                    if nb_j[i * cap + q] == j:
                        new_hist[2 * e] = nb_hist[2 * (i * cap + q)]
                        new_hist[2 * e + 1] = nb_hist[2 * (i * cap + q) + 1]
        for i in range(n):
            nb_count[i] = new_count[i]
            for k in range(new_count[i]):
                e = i * cap + k
                nb_j[e] = new_j[e]
                nb_meff[e] = mass[i] * mass[new_j[e]] / (mass[i] + mass[new_j[e]])  # m_eff cached per entry
                nb_hist[2 * e] = new_hist[2 * e]
                nb_hist[2 * e + 1] = new_hist[2 * e + 1]
            x_ref[2 * i] = x[2 * i]
            x_ref[2 * i + 1] = x[2 * i + 1]
    return overflow


@ti.func
def gather_candidates(x: ti.template(), radius: ti.template(), nb_count: ti.template(), nb_j: ti.template(),
                      cand: ti.template(), x_cand: ti.template(), lo: ti.i32, hi: ti.i32, cap: ti.i32, lx, ly,
                      cskin) -> ti.i32:
    """The list entries of owners lo..hi−1 that can touch soon: r < R_i + R_j + ``cskin``.

    A second, inner skin (``cskin`` < skin) inside the Verlet list: an entry left out is more
    than cskin apart, and cannot touch before some particle has moved more than cskin/2,
    when the candidates are gathered again (``x_cand`` keeps the positions of this gather).
    Pairs that do not touch keep a zero history, so leaving them out changes nothing. Writes
    (owner i, entry e) at ``cand[2·lo·cap ...]`` in entry order, branch-free; returns the end.
    """
    end = lo * cap
    for i in range(lo, hi):
        xi = vec2(x[2 * i], x[2 * i + 1])
        ri = radius[i]
        for k in range(nb_count[i]):
            e = i * cap + k
            j = nb_j[e]
            d = min_image(xi - vec2(x[2 * j], x[2 * j + 1]), lx, ly)
            reach = ri + radius[j] + cskin
            cand[2 * end] = i
            cand[2 * end + 1] = e
            end += ti.cast(d.dot(d) < reach * reach, ti.i32)
        x_cand[2 * i] = x[2 * i]
        x_cand[2 * i + 1] = x[2 * i + 1]
    return end
