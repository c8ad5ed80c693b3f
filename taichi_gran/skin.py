"""The Verlet skin chosen for a run when the scene leaves ``integration.skin`` null.

The list is rebuilt when some disk has moved more than skin/2 since the last build. In these
oscillation-driven systems the disks' motion within a cycle is dominated by the drive's excursion,
so the number of rebuilds per cycle is set by the skin and the excursion, not by Δt: a disk travelling X each
half-cycle triggers a rebuild every s/2 of travel, ⌊2X/s⌋ − 1 to ⌊2X/s⌋ times per half-cycle
(``tests/test_skin.py``), ≈ 4 X / s per cycle — also what the dense system does (measured at φ = 0.775, μ = 1,
γ_v = 50: 8.9 a cycle at F0 = 100, s = 0.3, 4X/s = 8.5; ``docs/dt-frontier.md``) — with X the peak-to-peak
free excursion of a driven disk,

    X = 2 F0 / (ω √(γ_v² + m² ω²))     (γ_v = 0: the free mass, 2 F0/(m ω²)).

The cost of a cycle is then (T/Δt) × c_pair(s) + (4X/s) × c_build: the pair loop grows slowly with s
(it visits only the entries inside the inner skin s/6), the rebuild share falls as 1/s. Minimising
a(1 + βs) per step + b·4XΔt/(sT) gives s* ∝ √(X Δt / T); the constant (18) is fitted to the measured
optimum (s ≈ 0.9 at F0 = 100, Δt = 0.004), and s is kept in [0.3, 1.2] d: 0.3 is the old fixed
skin (an undriven or barely driven system rebuilds rarely anyway) and 1.2 keeps the list short
enough for the neighbour-capacity bound and small boxes.

The choice is a pure function of the scene, so a resumed run chooses the same skin and reruns stay
bit-identical; a scene's own ``integration.skin`` always wins.
"""
from __future__ import annotations

import math

SKIN_MIN, SKIN_MAX = 0.3, 1.2  # d
SKIN_CONSTANT = 18.0  # fitted: s* = 0.9 d at X = 0.64 d, Δt = 0.004, T = 1


def drive_excursion(scene: dict) -> float:
    """X: the largest peak-to-peak free excursion 2 F0/(ω √(γ_v² + m²ω²)) of a driven species (0 undriven)."""
    drive = scene["drive"]
    w, f0 = drive["omega"], drive["F0"]
    out = 0.0
    for sp in scene["species"]:
        if sp["driven"] and f0 > 0:
            m = 4.0 / 3.0 * math.pi * sp["density"] * sp["radius"] ** 3
            out = max(out, 2.0 * f0 / (w * math.hypot(sp["drag"], m * w)))
    return out


def chosen_skin(scene: dict) -> float:
    """The skin s = clip(18 √(X Δt/T), 0.3, 1.2) for a resolved scene mapping (module docstring)."""
    dt, period = scene["integration"]["dt"], 2.0 * math.pi / scene["drive"]["omega"]
    s = SKIN_CONSTANT * math.sqrt(drive_excursion(scene) * dt / period)
    return float(round(min(SKIN_MAX, max(SKIN_MIN, s)), 3))
