"""Stroboscopic analysis of taichi_gran run files (Möbius & Heussinger, §3).

The paper looks at the particles once per driving period T ("stroboscopic imaging"),
t_n = n T, which masks the intra-cycle loops and keeps only the inter-cycle motion.
Everything here works on such frames, as written by the engine (``docs/file-layout.md``):
unwrapped positions, particles in id order, one frame per period, frame 0 = step 0.

Quantities (x_i is the coordinate of particle i perpendicular to the driving, by default):

* Eq. (1), the aging MSD  Δ²(n, m) = (1/N) Σ_i [x_i(t_n + t_m) − x_i(t_n)]²,
  and the stationary MSD Δ_s²(m), Δ²(n, m) averaged over time origins n in a window
  after a transient (:class:`StroboscopicMSD`);
* Eq. (2), the activity A(n) = Δ²(n, 1) / Δ²(0, 1) (:class:`Activity`);
* the order parameter OP = Δ_s²(1) and the relaxation time τ, Δ²(τ, 1) = 10⁻¹
  (:class:`RelaxationTime`, :class:`OrderParameter`, :class:`OrderParameterScan` for OP(φ), τ(φ));
* the directional structure factor S(q_x = 0, q_y) of Fig. 7 (:class:`StructureFactor`), the 2D map
  and the stripe order Ψ, a of the driven species (:class:`StructureFactor2D`, :class:`StripeOrder`);
* the composition order of the mixture, S_cc(q), a1, Q2, ℓ, slab band/lane parameters and the
  classifier into absorbing / mixed / isotropic domains / bands ⊥ drive / lanes ∥ drive
  (:class:`CompositionStructureFactor`, :class:`DemixingOrder`, :func:`classify`, :func:`classify_seeds`);
* the intra-cycle loops of Figs. 2, 3 (:class:`CycleLoops`, from finely sampled cycles, :func:`sample_cycles`).

The classes follow freud's style: parameters go to the constructor, ``compute(...)`` returns
``self``, results are read-only properties. Why not freud itself (measured against freud 3.4):
its windowed MSD (``freud.msd.MSD``, ``mode="window"``, the FFT form of Δ_s²(m)) converts the
positions to float32 and does not centre them before the S1 − 2 S2 subtraction, so the
cancellation error scales with the positions (up to the box size, tens of d) while the
inter-cycle displacements are a small fraction of d. On x of float64 run frames its Δ_s²(1)
was 16–19 % off on the quickstart run (N = 400, L = 24, 50 cycles) and 5 % (all 31 frames)
to 490 % (the default window, frames 15–30) off on 30 cycles of ``viscous_phi082_mu1``
(N = 2500, L = 60); the median over all lags was 0.4–11 % off. Given centred positions it
agrees to its float32 precision (≤ 3·10⁻⁶; ``tests/test_analysis_freud.py`` checks that
where freud is installed). Its ``mode="direct"`` on ``frames[n:]`` does give the aging Δ²(n, m) (≤ 10⁻⁵).
Its structure factors are isotropic |k| averages (``StaticStructureFactorDebye`` takes 2D
boxes, ``StaticStructureFactorDirect`` refuses them) and its directional
``DiffractionPattern`` takes cubic boxes only, so none gives the directional S(0, q_y) on
the box's reciprocal lattice of Fig. 7. So the few lines needed here (in float64, centred)
are kept instead of the dependency.

:func:`read_run` reads a run file (through :class:`taichi_gran.runfile.RunFile`, so every
problem with the file is a :class:`~taichi_gran.errors.RunFileError`), :func:`analyze_file`
computes everything and stores it in the file's ``/analysis`` group (:func:`load_analysis` reads
it back).

Modules: :mod:`.msd` (Eq. 1), :mod:`.activity` (Eq. 2, τ), :mod:`.order` (OP, Fig. 10), :mod:`.scan` (OP(φ), τ(φ)),
:mod:`.structure` (Fig. 7), :mod:`.stripes` (the 2D S(q) and stripe order), :mod:`.demixing` (composition
order and the stripe classifier), :mod:`.loops` (intra-cycle loops), :mod:`.rundata` (a run in memory), :mod:`.pipeline` (the whole
file and its ``/analysis`` group); :mod:`._compute` is the pattern they share.
"""
from __future__ import annotations

from ..errors import AnalysisError
from ..packing import packing_fraction
from .activity import Activity, RelaxationTime
from .msd import StroboscopicMSD, resolve_window
from .order import OrderParameter
from .pipeline import ANALYSIS_FORMAT, analyze_file, compute_analysis, load_analysis, write_analysis
from .rundata import RunData, read_run
from .scan import OrderParameterScan
from .demixing import CompositionStructureFactor, DemixingOrder, classify, classify_seeds, mixed_peak_threshold
from .loops import CycleLoops, contact_pairs, sample_cycles
from .structure import StructureFactor
from .stripes import StripeOrder, StructureFactor2D

__all__ = [
    "AnalysisError",
    "RunData",
    "read_run",
    "packing_fraction",
    "StroboscopicMSD",
    "Activity",
    "RelaxationTime",
    "OrderParameter",
    "OrderParameterScan",
    "StructureFactor",
    "StructureFactor2D",
    "StripeOrder",
    "CompositionStructureFactor",
    "DemixingOrder",
    "classify",
    "classify_seeds",
    "mixed_peak_threshold",
    "CycleLoops",
    "sample_cycles",
    "contact_pairs",
    "resolve_window",
    "compute_analysis",
    "write_analysis",
    "load_analysis",
    "analyze_file",
]
