"""Plain-NumPy re-implementation of LAMMPS ``gran/hooke/history`` + ``fix nve/sphere`` in 2D.

This is the independent check of the reference trajectories in this folder (no LAMMPS and
no Taichi needed). It follows docs/force-law.md operation by operation, in
the same floating-point order as ``pair_gran_hooke_history.cpp``, so that it agrees with
LAMMPS to round-off (the remaining differences come from the order in which pair forces
are summed onto an atom).

Algorithm (one ``run`` command of LAMMPS):

* setup: wrap positions, build the pair list, forces at (x0, v0) with *no* history
  increment, then drag ``-gamma_v v0`` and the drive at t = 0;
* each step: ``v += dt/2 f/m; x += dt v; w += dt/2 tau/I``; rebuild the pair list (and
  wrap positions, as LAMMPS does only then) when an atom moved more than skin/2; pair
  forces at (x_{n+1}, v_{n+1/2}, w_{n+1/2}) with history increment; ``f -= gamma_v v``;
  ``f_y += F0 sin(2 pi t_{n+1})`` on the driven type; ``v += dt/2 f/m; w += dt/2 tau/I``.

Pairs are found all-pairs (O(N^2), minimum image) at each rebuild, which is fine for the
N = 200 references. The contact history is a dense (N, N, 2) array for i < j, measured
along ``del = x_i - x_j``.

Usage::

    import numpy_oracle as no
    out = no.run(state, no.Params(mu=1.0, gamma_v=50.0, f0=50.0), steps=1000, every=100)

where ``state`` is anything with the attributes of ``taichi_gran.lammps_io.LammpsData``
(x, image, v, omega, radius, density, types, box_lo, box_hi).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MY_PI = 3.14159265358979323846  # LAMMPS math_const.h


@dataclass
class Params:
    """Parameters of ``pair_style gran/hooke/history kn kt gamma_n gamma_t mu 1`` and the fixes.

    ``kt=None`` means LAMMPS ``NULL`` (kt = kn * 2/7, in LAMMPS' operation order).
    """

    kn: float = 1000.0
    kt: float | None = None
    gamma_n: float = 0.5
    gamma_t: float = 0.0
    mu: float = 1.0
    gamma_v: float = 50.0
    f0: float = 50.0
    dt: float = 0.001
    skin: float = 0.3
    driven_type: int = 1
    inertia: float = 0.4

    @property
    def kt_value(self) -> float:
        return self.kn * 2.0 / 7.0 if self.kt is None else float(self.kt)


def sphere_mass(radius, density):
    """LAMMPS ``atom_style sphere`` mass: density * (4 pi/3 * R * R * R)."""
    return density * (4.0 * MY_PI / 3.0 * radius * radius * radius)


def _wrap(x, image, lo, hi):
    """``Domain::pbc`` (in place)."""
    prd = hi - lo
    for d in range(2):
        low = x[:, d] < lo[d]
        x[low, d] += prd[d]
        image[low, d] -= 1
        high = x[:, d] >= hi[d]
        x[high, d] -= prd[d]
        x[high, d] = np.maximum(x[high, d], lo[d])
        image[high, d] += 1


class Oracle:
    """State and stepping of the reference integrator (see module docstring)."""

    def __init__(self, state, params: Params):
        self.p = params
        self.x = np.array(state.x, dtype=np.float64)
        self.image = np.array(state.image, dtype=np.int64)
        self.v = np.array(state.v, dtype=np.float64)
        self.omega = np.array(state.omega, dtype=np.float64)
        self.radius = np.array(state.radius, dtype=np.float64)
        self.mass = sphere_mass(self.radius, np.asarray(state.density, dtype=np.float64))
        self.driven = np.asarray(state.types) == params.driven_type
        self.lo = np.array(state.box_lo, dtype=np.float64)
        self.hi = np.array(state.box_hi, dtype=np.float64)
        self.prd = self.hi - self.lo
        n = self.x.shape[0]
        self.hist = np.zeros((n, n, 2))
        self.f = np.zeros((n, 2))
        self.tq = np.zeros(n)
        self.step = 0
        self.n_rebuilds = 0
        self.n_contacts = 0   # contact evaluations (touching pairs), summed over steps
        self.n_capped = 0     # of which on the Coulomb cap with a non-zero history
        p = params
        self.dtf = 0.5 * p.dt
        self.dtfrotate = self.dtf / p.inertia
        self.triggersq = 0.25 * p.skin * p.skin

    # -- neighbour list
    def _build(self):
        _wrap(self.x, self.image, self.lo, self.hi)
        self.xhold = self.x.copy()
        n = self.x.shape[0]
        i, j = np.triu_indices(n, 1)
        d = self.x[i] - self.x[j]
        shift = np.round(d / self.prd)             # ghost of j: x_j + shift * L
        d = self.x[i] - (self.x[j] + shift * self.prd)
        rsq = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]
        cut = self.radius[i] + self.radius[j] + self.p.skin
        keep = rsq <= cut * cut
        # history of pairs leaving the list is dropped (they are not touching)
        old = np.zeros((n, n), bool)
        old[i[keep], j[keep]] = True
        self.hist[~old] = 0.0
        self.I, self.J = i[keep], j[keep]
        self.shift = shift[keep] * self.prd
        self.n_rebuilds += 1

    def _maybe_rebuild(self):
        d = self.x - self.xhold
        if np.any(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] > self.triggersq):
            self._build()

    # -- forces
    def _pair(self, update):
        p = self.p
        kn, kt, gamman, gammat, xmu, dt = p.kn, p.kt_value, p.gamma_n, p.gamma_t, p.mu, p.dt
        I, J = self.I, self.J
        x, v, om, R, m = self.x, self.v, self.omega, self.radius, self.mass
        xj = x[J] + self.shift
        delx = x[I, 0] - xj[:, 0]
        dely = x[I, 1] - xj[:, 1]
        rsq = delx * delx + dely * dely
        radsum = R[I] + R[J]
        touch = rsq < radsum * radsum
        # unset non-touching neighbours
        self.hist[I[~touch], J[~touch]] = 0.0
        I, J = I[touch], J[touch]
        delx, dely, rsq, radsum = delx[touch], dely[touch], rsq[touch], radsum[touch]
        radi, radj = R[I], R[J]

        r = np.sqrt(rsq)
        rinv = 1.0 / r
        rsqinv = 1.0 / rsq
        vr1 = v[I, 0] - v[J, 0]
        vr2 = v[I, 1] - v[J, 1]
        vnnr = vr1 * delx + vr2 * dely
        vn1 = delx * vnnr * rsqinv
        vn2 = dely * vnnr * rsqinv
        vt1 = vr1 - vn1
        vt2 = vr2 - vn2
        wr3 = (radi * om[I] + radj * om[J]) * rinv
        mi, mj = m[I], m[J]
        meff = mi * mj / (mi + mj)
        damp = meff * gamman * vnnr * rsqinv
        ccel = kn * (radsum - r) * rinv - damp
        vtr1 = vt1 + dely * wr3          # vt1 - (delz*wr2 - dely*wr3), delz = wr2 = 0
        vtr2 = vt2 - delx * wr3          # vt2 - (delx*wr3 - delz*wr1)

        sh = self.hist[I, J]             # (P, 2) copy
        if update:
            sh[:, 0] += vtr1 * dt
            sh[:, 1] += vtr2 * dt
        shrmag = np.sqrt(sh[:, 0] * sh[:, 0] + sh[:, 1] * sh[:, 1])
        rsht = (sh[:, 0] * delx + sh[:, 1] * dely) * rsqinv
        if update:
            sh[:, 0] -= rsht * delx
            sh[:, 1] -= rsht * dely

        fs1 = -(kt * sh[:, 0] + meff * gammat * vtr1)
        fs2 = -(kt * sh[:, 1] + meff * gammat * vtr2)
        fs = np.sqrt(fs1 * fs1 + fs2 * fs2)
        fn = xmu * np.abs(ccel * r)
        over = fs > fn
        cap = over & (shrmag != 0.0)
        zero = over & (shrmag == 0.0)
        if np.any(cap):
            ratio = fn[cap] / fs[cap]
            g1 = meff[cap] * gammat * vtr1[cap] / kt
            g2 = meff[cap] * gammat * vtr2[cap] / kt
            sh[cap, 0] = ratio * (sh[cap, 0] + g1) - g1
            sh[cap, 1] = ratio * (sh[cap, 1] + g2) - g2
            fs1[cap] *= ratio
            fs2[cap] *= ratio
        fs1[zero] = 0.0
        fs2[zero] = 0.0
        if update:
            self.hist[I, J] = sh
            self.n_contacts += int(I.size)
            self.n_capped += int(np.count_nonzero(cap))

        fx = delx * ccel + fs1
        fy = dely * ccel + fs2
        tor3 = rinv * (delx * fs2 - dely * fs1)
        n = x.shape[0]
        f = np.zeros((n, 2))
        tq = np.zeros(n)
        np.add.at(f[:, 0], I, fx)
        np.add.at(f[:, 1], I, fy)
        np.add.at(f[:, 0], J, -fx)
        np.add.at(f[:, 1], J, -fy)
        np.add.at(tq, I, -(radi * tor3))
        np.add.at(tq, J, -(radj * tor3))
        return f, tq

    def _forces(self, update):
        p = self.p
        f, tq = self._pair(update)
        f -= p.gamma_v * self.v                       # fix viscous
        t = 0.0 + self.step * p.dt                    # thermo keyword 'time'
        f[self.driven, 1] += p.f0 * math.sin(2 * MY_PI * t)   # fix addforce 0 v_f 0
        self.f, self.tq = f, tq

    # -- integration
    def setup(self):
        """LAMMPS ``Verlet::setup``: build the list, forces at (x0, v0), no history increment."""
        self._build()
        self._forces(update=False)

    def advance(self):
        """One velocity-Verlet step of ``fix nve/sphere``."""
        dtfm = (self.dtf / self.mass)[:, None]
        dtirotate = self.dtfrotate / (self.radius * self.radius * self.mass)
        self.v += dtfm * self.f
        self.x += self.p.dt * self.v
        self.omega += dtirotate * self.tq
        self.step += 1
        self._maybe_rebuild()
        self._forces(update=True)
        self.v += dtfm * self.f
        self.omega += dtirotate * self.tq

    def snapshot(self):
        return dict(x_unwrapped=self.x + self.image * self.prd, v=self.v.copy(),
                    omega=self.omega.copy(), f=self.f.copy())


def run(state, params: Params, steps: int, every: int = 100):
    """Run ``steps`` steps from ``state`` and record every ``every`` steps (step 0 included).

    Returns:
        dict with ``step (S,)``, ``x_unwrapped (S,N,2)``, ``v (S,N,2)``, ``omega (S,N)``,
        ``f (S,N,2)`` (total force: pair + drag + drive) and the counters ``n_contacts``,
        ``n_capped`` (contact evaluations on the Coulomb cap) and ``n_rebuilds``.
    """
    o = Oracle(state, params)
    o.setup()
    frames = [o.snapshot()]
    steps_rec = [0]
    for _ in range(steps):
        o.advance()
        if o.step % every == 0:
            frames.append(o.snapshot())
            steps_rec.append(o.step)
    out = {k: np.stack([fr[k] for fr in frames]) for k in frames[0]}
    out["step"] = np.array(steps_rec)
    out.update(n_contacts=o.n_contacts, n_capped=o.n_capped, n_rebuilds=o.n_rebuilds)
    return out
