"""GPU check: same results as the CPU engine, and how fast (run on a machine with a GPU).

    python benchmarks/gpu_check.py            # prints agreement and a small timing table

1. The N = 200 LAMMPS reference (tests/data/lammps, μ = 0.5, γ_t = 2) run on `arch: gpu` (parallel
   structure, float64) for 1000 steps: max |Δx| against LAMMPS and against the CPU serial engine.
2. Steps/s of the paper's viscous μ = 1 system on the GPU for N = 2500 and 40,000 (float64 and float32).

Each arch needs its own Taichi initialisation, so every part runs in a subprocess. Not part of the
tests: CI has no GPU.
"""
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

AGREEMENT = r"""
import json, sys, numpy as np
sys.path.insert(0, "{root}/tests")
from test_dynamics import lammps_scene
from taichi_gran import Simulation
_, scene = lammps_scene("mu1_gt")
sim = Simulation(scene.replace(engine={{"arch": "{arch}", "structure": "{structure}"}}))
sim.advance(1000)
print(json.dumps(sim.state.unwrapped_positions().tolist()))
"""

TIMING = r"""
import json, time
from taichi_gran import Scene, Simulation
scene = Scene.from_dict({{"system": {{"n": {n}, "phi": 0.82, "seed": 1}}, "contact": {{"mu": 1.0}},
                         "integration": {{"precision": "{precision}"}}, "engine": {{"arch": "gpu"}}}})
sim = Simulation(scene)
sim.advance(500)
t = time.perf_counter(); sim.advance({steps}); dt = time.perf_counter() - t
print(json.dumps({{"steps_per_s": {steps} / dt, "rebuilds": sim.rebuilds}}))
"""


def run(code: str) -> str:
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=600)
    if p.returncode:
        raise SystemExit(p.stderr)
    return p.stdout.strip().splitlines()[-1]


def main() -> None:
    import numpy as np

    ref = np.load(ROOT / "tests/data/lammps/ref_mu1_gt.npz")
    k = list(ref["step"]).index(1000)
    gpu = np.array(json.loads(run(AGREEMENT.format(root=ROOT, arch="gpu", structure="parallel"))))
    cpu = np.array(json.loads(run(AGREEMENT.format(root=ROOT, arch="cpu", structure="serial"))))
    print(f"N=200, 1000 steps: max|x_gpu - x_lammps| = {np.abs(gpu - ref['x_unwrapped'][k]).max():.3e}, "
          f"max|x_gpu - x_cpu| = {np.abs(gpu - cpu).max():.3e}")
    print("| N | precision | steps/s | M atom-steps/s |")
    print("|---|---|---|---|")
    for n, steps in ((2500, 5000), (40000, 2000)):
        for precision in ("float64", "float32"):
            r = json.loads(run(TIMING.format(n=n, precision=precision, steps=steps)))
            print(f"| {n} | {precision} | {r['steps_per_s']:,.0f} | {r['steps_per_s'] * n / 1e6:.1f} |")


if __name__ == "__main__":
    main()
