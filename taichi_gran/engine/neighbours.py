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

import taichi as ti

from .views import present

vec2 = ti.math.vec2


def grid_shape(box, cutoff):
    """(n_x, n_y): cells per side, each at least the largest pair cutoff wide."""
    return max(1, int(box[0] // cutoff)), max(1, int(box[1] // cutoff))


@ti.func
def image_shift(d: vec2, lx, ly) -> vec2:
    """L·round(d/L) per axis: the periodic image that :func:`min_image` removes from d (multiplies by
    1/L: no division per pair)."""
    return vec2(lx * ti.round(d[0] * (1.0 / lx)), ly * ti.round(d[1] * (1.0 / ly)))


@ti.func
def min_image(d: vec2, lx, ly) -> vec2:
    """Minimum-image displacement in the periodic box."""
    return d - image_shift(d, lx, ly)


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
def wrap_into_box(p: ti.template(), lx, ly):
    """Wrap every particle into the box."""
    for i in range(p.radius.shape[0]):
        wrap_particle(i, p.x, p.image, lx, ly)


@ti.func
def bin_particle(i, p: ti.template(), grid: ti.template(), lx, ly, atomic: ti.template()):
    """Put particle i into its cell (``grid.cell_of``) and count it in ``grid.start[cell + 1]``.

    Clamped: a particle that blew past the box (the step's velocity check stops the run) must not
    index outside the grid. ``atomic`` (static): count with an atomic add (parallel loops).
    """
    cx = ti.max(0, ti.min(ti.cast(p.x[2 * i] / lx * grid.ncx, ti.i32), grid.ncx - 1))
    cy = ti.max(0, ti.min(ti.cast(p.x[2 * i + 1] / ly * grid.ncy, ti.i32), grid.ncy - 1))
    c = cy * grid.ncx + cx
    grid.cell_of[i] = c
    if ti.static(atomic):
        ti.atomic_add(grid.start[c + 1], 1)
    else:
        grid.start[c + 1] = grid.start[c + 1] + 1


@ti.func
def _consider(i, j, xi: vec2, ri, skin, cnt, p: ti.template(), nl: ti.template(), lx, ly,
              full: ti.template()) -> ti.i32:
    """Partner j of owner i if |x_i − x_j| ≤ R_i + R_j + skin (and, in a half list, j > i); returns
    the new count of i's new list.

    Half list: branch-free — j is always written at the next free slot, and the count advances only
    if it belongs. Once the list is full, j goes to the spare slot at the end of ``new_partner``
    instead: a list exactly as long as the table must keep its last entry (a longer one is an
    overflow, and the build is discarded).
    Full list (``full``, the parallel structure): every j ≠ i, inserted sorted by partner, because
    the atomic binning leaves the order within a cell arbitrary and the sums must not depend on it.
    """
    cap = nl.capacity
    d = min_image(xi - vec2(p.x[2 * j], p.x[2 * j + 1]), lx, ly)
    cut = ri + p.radius[j] + skin  # LAMMPS's order of the sum (the same list at the cutoff)
    new_cnt = cnt
    if ti.static(full):
        if j != i and d.dot(d) <= cut * cut:
            if cnt < cap:
                _insert_sorted(i, j, cnt, nl)
            new_cnt = cnt + 1
    else:
        nl.new_partner[ti.select(cnt < cap, i * cap + cnt, nl.new_partner.shape[0] - 1)] = j
        new_cnt = cnt + (ti.cast(j > i, ti.i32) & ti.cast(d.dot(d) <= cut * cut, ti.i32))
    return new_cnt


@ti.func
def _insert_sorted(i, j, cnt, nl: ti.template()):
    """Insert partner j into owner i's new list of ``cnt`` entries, keeping it sorted by partner."""
    cap = nl.capacity
    q = cnt
    while q > 0 and nl.new_partner[i * cap + q - 1] > j:
        nl.new_partner[i * cap + q] = nl.new_partner[i * cap + q - 1]
        q -= 1
    nl.new_partner[i * cap + q] = j


@ti.func
def find_partners(i, p: ti.template(), nl: ti.template(), grid: ti.template(), lx, ly, skin,
                  full: ti.template()) -> ti.i32:
    """Owner i's new list from the 3×3 block of cells around it (fewer when a side has < 3 cells);
    returns its length (which may exceed the capacity: the build then reports an overflow).

    Away from the x edges the three cells of a row are consecutive in the sorted items: one range,
    not three. ``full``: a full list (:func:`_consider`).
    """
    ncx, ncy = grid.ncx, grid.ncy
    ci = grid.cell_of[i]
    cx = ci % ncx
    cy = ci // ncx
    cnt = 0
    xi = vec2(p.x[2 * i], p.x[2 * i + 1])
    ri = p.radius[i]
    for oy in range(ti.min(3, ncy)):
        ny = oy if ncy < 3 else (cy + oy - 1 + ncy) % ncy
        if ncx >= 3 and cx >= 1 and cx <= ncx - 2:
            row = ny * ncx + cx - 1
            for q in range(grid.start[row], grid.start[row + 3]):
                cnt = _consider(i, grid.items[q], xi, ri, skin, cnt, p, nl, lx, ly, full)
        else:
            for ox in range(ti.min(3, ncx)):
                nx = ox if ncx < 3 else (cx + ox - 1 + ncx) % ncx
                c = ny * ncx + nx
                for q in range(grid.start[c], grid.start[c + 1]):
                    cnt = _consider(i, grid.items[q], xi, ri, skin, cnt, p, nl, lx, ly, full)
    return cnt


@ti.func
def carry_history(i, nl: ti.template()):
    """Carry owner i's pair histories over from the old list to the new one (new pairs keep 0)."""
    cap = nl.capacity
    for k in range(nl.new_count[i]):
        e = i * cap + k
        j = nl.new_partner[e]
        for q in range(nl.count[i]):
            if nl.partner[i * cap + q] == j:
                nl.new_hist[2 * e] = nl.hist[2 * (i * cap + q)]
                nl.new_hist[2 * e + 1] = nl.hist[2 * (i * cap + q) + 1]


@ti.func
def commit_list(i, p: ti.template(), nl: ti.template()):
    """Make owner i's new list the list (caching m_eff per entry in a half list) and x_ref = x."""
    cap = nl.capacity
    nl.count[i] = nl.new_count[i]
    for k in range(nl.new_count[i]):
        e = i * cap + k
        nl.partner[e] = nl.new_partner[e]
        if ti.static(present(nl.meff)):
            j = nl.new_partner[e]
            nl.meff[e] = p.mass[i] * p.mass[j] / (p.mass[i] + p.mass[j])
        nl.hist[2 * e] = nl.new_hist[2 * e]
        nl.hist[2 * e + 1] = nl.new_hist[2 * e + 1]
    p.x_ref[2 * i] = p.x[2 * i]
    p.x_ref[2 * i + 1] = p.x[2 * i + 1]


@ti.func
def sort_into_cells(p: ti.template(), grid: ti.template(), lx, ly):
    """Counting sort of the (wrapped) particles into the cells: ``grid.items`` cell by cell, each cell's in
    index order, ``grid.start`` its prefix sum (size ncx·ncy + 1). Serial, so the order is deterministic."""
    n = p.radius.shape[0]
    ncell = grid.ncx * grid.ncy
    for c in range(ncell + 1):
        grid.start[c] = 0
    for i in range(n):
        bin_particle(i, p, grid, lx, ly, False)
    for c in range(ncell):
        grid.start[c + 1] = grid.start[c + 1] + grid.start[c]
    for c in range(ncell):
        grid.cursor[c] = grid.start[c]
    for i in range(n):
        c = grid.cell_of[i]
        grid.items[grid.cursor[c]] = i
        grid.cursor[c] = grid.cursor[c] + 1


@ti.func
def new_list_of(i, p: ti.template(), nl: ti.template(), grid: ti.template(), lx, ly, skin) -> ti.i32:
    """Owner i's new half list (partners, zeroed histories, ``nl.new_count[i]``) in the scratch arrays;
    returns its length, which exceeds the capacity on an overflow. Reads only the sorted cells and the
    positions, writes only owner i's entries (and the spare slot past the table's end, which nothing reads):
    owners can be done in any order, or on several threads."""
    cap = nl.capacity
    cnt = find_partners(i, p, nl, grid, lx, ly, skin, False)
    for k in range(ti.min(cnt, cap)):
        nl.new_hist[2 * (i * cap + k)] = 0.0
        nl.new_hist[2 * (i * cap + k) + 1] = 0.0
    nl.new_count[i] = cnt
    return cnt


@ti.func
def build_half_list(p: ti.template(), nl: ti.template(), grid: ti.template(), lx, ly, skin) -> ti.i32:
    """Rebuild the half list (serial). Returns 0, or the capacity needed if the table was too small.

    Arrays are flat (particle i's entries at i·capacity .. i·capacity + count). On overflow nothing
    of the old list is changed (the new list is built in scratch arrays and only copied back on
    success), so the caller can grow the table and retry.
    """
    n = p.radius.shape[0]
    cap = nl.capacity
    wrap_into_box(p, lx, ly)
    sort_into_cells(p, grid, lx, ly)
    needed = 0
    for i in range(n):
        needed = ti.max(needed, new_list_of(i, p, nl, grid, lx, ly, skin))
    overflow = 0
    if needed > cap:
        overflow = needed
    else:
        # Carry each pair's history over from the old list (owner is always the lower index).
        for i in range(n):
            carry_history(i, nl)
        for i in range(n):
            commit_list(i, p, nl)
    return overflow


@ti.func
def gather_candidates(p: ti.template(), nl: ti.template(), pairs: ti.template(), lo: ti.i32, hi: ti.i32, lx, ly,
                      cskin) -> ti.i32:
    """The list entries of owners lo..hi−1 that can touch soon: r < R_i + R_j + ``cskin``.

    A second, inner skin (``cskin`` < skin) inside the Verlet list: an entry left out is more
    than cskin apart, and cannot touch before some particle has moved more than cskin/2,
    when the candidates are gathered again (``pairs.x_at_gather`` keeps the positions of this
    gather). Pairs that do not touch keep a zero history, so leaving them out changes nothing.
    Writes (owner i, entry e, partner j) at ``pairs.candidates[3·lo·capacity ...]`` in entry order,
    branch-free, and with each its image shift L·round(del/L) and (R_i + R_j)² in
    ``pairs.cand_geom``; returns the end.

    The shift stays the pair's minimum image until the next gather: positions are wrapped only
    at a rebuild (which gathers again), and until then del changes by less than cskin, while
    |del − shift| < 2 R_max + 2 cskin < L/2 (the box is refused below 2 (2 R_max + skin),
    ``initial.py``). So the pair loop subtracts it instead of rounding every step: the same bits.
    """
    cap = nl.capacity
    end = lo * cap
    for i in range(lo, hi):
        xi = vec2(p.x[2 * i], p.x[2 * i + 1])
        ri = p.radius[i]
        for k in range(nl.count[i]):
            e = i * cap + k
            j = nl.partner[e]
            raw = xi - vec2(p.x[2 * j], p.x[2 * j + 1])
            shift = image_shift(raw, lx, ly)
            d = raw - shift  # min_image(raw)
            rj = p.radius[j]
            radsum = ri + rj
            reach = radsum + cskin
            pairs.candidates[3 * end] = i
            pairs.candidates[3 * end + 1] = e
            pairs.candidates[3 * end + 2] = j
            pairs.cand_geom[3 * end] = shift[0]
            pairs.cand_geom[3 * end + 1] = shift[1]
            pairs.cand_geom[3 * end + 2] = radsum * radsum
            end += ti.cast(d.dot(d) < reach * reach, ti.i32)
        pairs.x_at_gather[2 * i] = p.x[2 * i]
        pairs.x_at_gather[2 * i + 1] = p.x[2 * i + 1]
    return end
