"""Gate of every engine change meant to keep results: the state's bits after a fixed run.

``tests/data/engine_fingerprints.json`` holds SHA-256 fingerprints of the complete state (each
dynamic array, the step, the tracer samples and the rebuild count, so a failure names what
changed, and all of them together) after setup and 2,000 steps
at N = 200 from the shipped scenes, one per step structure and force-term combination, made by
``benchmarks/engine_fingerprint.py`` with the engine before the typed-view redesign (x86-64,
Taichi 1.7.4 / LLVM 15: another CPU or compiler may round differently). A change
that alters one bit of one trajectory fails here; a deliberate change of the numerics must say
so and store new values (``python benchmarks/engine_fingerprint.py --write``).
"""
import importlib.util
import json
from pathlib import Path

import pytest

from taichi_gran._taichi import available_cpus

ROOT = Path(__file__).resolve().parents[1]
STORED = json.loads((ROOT / "tests" / "data" / "engine_fingerprints.json").read_text())["cases"]


def _script():
    spec = importlib.util.spec_from_file_location("engine_fingerprint", ROOT / "benchmarks" / "engine_fingerprint.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# the suite runs these (each structure once, and the plate); the script covers all 15 (μ = 0, the Euler
# integrators and the surface system on every structure), which compiles 11 more kernel variants
CASES = ["viscous_mu1/serial", "viscous_mu1/split", "viscous_mu1/parallel", "surface/serial"]


@pytest.mark.only_on(arch="cpu", fp="float64", reason="the fingerprints are of cpu/float64 runs")
@pytest.mark.parametrize("case", CASES)
def test_engine_reproduces_the_stored_fingerprint(case):
    name, structure = case.split("/")
    if structure == "split" and available_cpus() < 2:
        pytest.skip("the split structure needs 2 CPU threads")
    got, want = _script().fingerprint(name, structure), STORED[case]
    changed = [k for k in want if got[k] != want[k]]
    assert not changed, f"{case}: changed bits in {changed}"


def test_every_stored_case_is_one_the_script_makes():
    script = _script()
    assert set(STORED) == {f"{c}/{s}" for c in script.CASES for s in script.STRUCTURES}
