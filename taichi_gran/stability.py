"""Stability limits of the integrator for a scene's parameters (used to refuse unsafe Δt)."""
from __future__ import annotations

import math
import warnings

from .scene import Scene, SceneError, radius_range
from .state import sphere_mass


#: The largest Δt at which the paper's observables were checked against Δt = 0.001 and stayed within 2σ of the
#: seed spread, on the systems of claims 1-6 with Table 1's contacts (k_n = 1000; docs/dt-frontier.md): 0.008.
VALIDATED_DT = 0.008


class DtNotValidated(UserWarning):
    """A stable Δt above the largest one validated on the paper's observables."""


def stability_limits(scene: Scene) -> dict[str, float]:
    """Largest stable Δt of each term, from the scene's parameters (velocity-Verlet).

    * contact (undamped spring, normal or tangential mode): Δt < 2/ω₀, ω₀² = k_n/m_eff,
      tangential ω² = k_t/((2/7) m_eff) for spheres with I = 0.4 m R²;
    * Stokes drag with the half-step velocity: Δt γ_v/m < 2;
    * contact with its damping and the drag together (both use the half-step velocity):
      Δt² ω₀² + 2Δt (γ_v/m + γ_n) < 4 — for the paper's system 0.0158, half the contact limit alone,
      and measured 0.0161 on N = 200 (``benchmarks/stability.py``; dense packings with several
      contacts per disk reach ~10 % lower);
    * plate: tangential spring ω² = k_t/m, damping Δt γ_t < 2.

    Returns:
        dict: term name → limit.
    """
    sp = scene["species"]
    masses = [sphere_mass(radius_range(s)[0], s["density"]) for s in sp]  # the lightest disk of each species
    c = scene["contact"]
    meff = min(a * b / (a + b) for a in masses for b in masses)
    lim = {"contact normal": 2.0 / math.sqrt(c["kn"] / meff)}
    if c["mu"] > 0 and c["kt"] > 0:
        lim["contact tangential"] = 2.0 / math.sqrt(c["kt"] / (2.0 / 7.0 * meff))
    for s, m in zip(sp, masses):
        if s["drag"] > 0:
            lim[f"drag on {s['name']}"] = 2.0 * m / s["drag"]
    for sa, ma in zip(sp, masses):
        for sb, mb in zip(sp, masses):
            w2 = c["kn"] * (ma + mb) / (ma * mb)
            b = max(sa["drag"] / ma, sb["drag"] / mb) + c["gamma_n"]
            if b > 0:  # damping (contact γ_n and drag) with the half-step velocity lowers 2/ω₀
                lim[f"contact + damping ({sa['name']}-{sb['name']})"] = (-b + math.sqrt(b * b + 4.0 * w2)) / w2
    pl = scene["plate"]
    if pl is not None:
        for s, m in zip(sp, masses):
            if s["plate"]:
                if pl["kt"] > 0:
                    lim[f"plate spring on {s['name']}"] = 2.0 / math.sqrt(pl["kt"] / m)
                if pl["gamma_t"] > 0:
                    lim["plate damping"] = 2.0 / pl["gamma_t"]
    return lim


def plate_rests(scene: Scene) -> list[str]:
    """Problems with the plate's normal contact: it must be overdamped, γ_n ≥ 2√(k_n/m) (the wall law
    damps with m γ_n v_n), so that a particle rests on the plate under the load m g."""
    pl = scene["plate"]
    out = []
    if pl is None:
        return out
    for sp in scene["species"]:
        crit = 2.0 * math.sqrt(pl["kn"] / sphere_mass(radius_range(sp)[0], sp["density"]))
        if sp["plate"] and pl["gamma_n"] < crit:
            out.append(f"plate.gamma_n = {pl['gamma_n']:g}: the plate's normal contact must be overdamped for "
                       f"species {sp['name']} (gamma_n >= 2 sqrt(kn/m) = {crit:.4g}) so that it rests under m g")
    return out


def checked_dt_limit(scene: Scene) -> float:
    """float: the stability limit of Δt for ``scene``, after checking that its Δt respects it.

    Raises:
        SceneError: a plate that cannot hold its particles at rest, a limit that is not a usable
            number, or Δt above ``dt_safety`` × the limit (unless ``integration.allow_unstable_dt``).

    Warns:
        DtNotValidated: a stable Δt above :data:`VALIDATED_DT`.
    """
    integ = scene["integration"]
    lim = stability_limits(scene)
    problems = plate_rests(scene)
    if problems:
        raise SceneError(problems[0])
    broken = [k for k, v in lim.items() if not (math.isfinite(v) and v > 0)]
    if broken:  # an overflow in the limit must not read as "any dt is stable"
        raise SceneError(f"the stability limit of {broken[0]} is {lim[broken[0]]!r}, not a usable number: "
                         f"contact.kn, contact.gamma_n, the species' drag, radius and density are too far "
                         f"apart in size")
    term, limit = min(lim.items(), key=lambda kv: kv[1])
    if integ["dt"] > integ["dt_safety"] * limit and not integ["allow_unstable_dt"]:
        raise SceneError(
            f"integration.dt = {integ['dt']:g}: unstable or too close to the stability limit {limit:.4g} set by "
            f"{term} (refused above dt_safety = {integ['dt_safety']:g} x the limit; measured limits lie at "
            f"0.89-1.02 x it, benchmarks/stability.csv); lower dt, or set integration.allow_unstable_dt: true")
    if VALIDATED_DT * (1 + 1e-9) < integ["dt"] <= integ["dt_safety"] * limit:
        warnings.warn(f"integration.dt = {integ['dt']:g} is stable (limit {limit:.4g}) but above {VALIDATED_DT:g}, "
                      f"the largest dt whose results on the paper's observables were checked against dt = 0.001 "
                      f"(docs/dt-frontier.md has the table per observable)", DtNotValidated, stacklevel=3)
    return limit
