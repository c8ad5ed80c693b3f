"""The Δt frontier's rules (benchmarks/dt_frontier.py) on synthetic seeds with known answers."""
import importlib.util
import math
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("dt_frontier", ROOT / "benchmarks" / "dt_frontier.py")
F = importlib.util.module_from_spec(spec)
spec.loader.exec_module(F)
NAN = float("nan")


def seeds(a_late, tau, op):
    """One observables dict per seed: A late, τ (A = 0.01) and one ordinary observable."""
    return [{F.A_LATE: a, "τ (A = 0.01)": t, "OP": o, "_seed": k + 1, "_cycles_per_s": 1.0}
            for k, (a, t, o) in enumerate(zip(a_late, tau, op))]


def test_tau_is_compared_only_where_the_reference_falls_and_a_seed_that_never_falls_ends_the_frontier():
    absorbing = {0.001: seeds([0.005] * 3, [40, 38, 44], [1.0, 1.1, 0.9]),
                 0.002: seeds([0.005] * 3, [40, 38, 44], [1.0, 1.1, 0.9]),  # unchanged: 0 σ
                 0.004: seeds([0.005] * 3, [39, NAN, 41], [1.0, 1.1, 0.9])}  # one seed still active
    active = {0.001: seeds([0.02] * 3, [150, NAN, 300], [1.0, 1.1, 0.9]),  # A dips below 0.01 by chance
              0.002: seeds([0.02] * 3, [NAN, 120, NAN], [1.0, 1.1, 0.9])}
    report = F.compare({"absorbing": absorbing, "active": active})
    front = F.frontiers(report)
    assert front["absorbing"]["τ (A = 0.01)"] == 0.002 and front["absorbing"]["OP"] == 0.004
    assert "τ (A = 0.01)" not in front["active"]
    e = next(e for e in report if e["system"] == "absorbing" and e["dt"] == 0.004 and e["observable"] == "τ (A = 0.01)")
    assert e["not_reached"] == 1 and e["mean"] == 40.0


def test_an_integer_tau_without_spread_is_0_sigma_when_equal_and_past_the_frontier_when_not():
    groups = {"s": {0.001: seeds([0.0] * 3, [3, 3, 3], [1, 2, 3]), 0.002: seeds([0.0] * 3, [3, 3, 3], [1, 2, 3]),
                    0.004: seeds([0.0] * 3, [4, 4, 4], [1, 2, 3])}}
    report = F.compare(groups, failed={("s", 0.004): 1})
    tau = {e["dt"]: e for e in report if e["observable"] == "τ (A = 0.01)"}
    assert tau[0.002]["change_in_sd"] == 0.0 and math.isinf(tau[0.004]["change_in_sd"])
    # a Δt at which a seed stopped is past the frontier whatever the others give (OP is unchanged there)
    assert F.frontiers(report)["s"] == {"τ (A = 0.01)": 0.002, "OP": 0.002, F.A_LATE: 0.002}
