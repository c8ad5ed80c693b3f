"""One ``ti.init`` per process, on demand (never at import).

Taichi kernels compile per process at first use, so the package initialises Taichi
lazily from the first ``Simulation`` (or renderer) and then keeps that configuration.
A later request for a different arch or precision resets Taichi (all fields and
compiled kernels are dropped), which only scripts that mix settings pay for.
"""
from __future__ import annotations

import contextlib
import functools
import io
import math
import os
import subprocess
import sys
from pathlib import Path

import taichi as ti

_current: tuple | None = None
_generation = 0  # ti.init calls so far: fields made before the last one are gone


def generation() -> int:
    """int: how many times this process has initialised Taichi (a field outlives only its own)."""
    return _generation


def ensure_init(arch: str = "cpu", precision: str = "float64", threads: int | None = None,
                probe: bool = True) -> None:
    """Initialise Taichi once for ``arch`` ('cpu' or 'gpu') and ``precision``.

    Args:
        arch: 'cpu' (default) or 'gpu' (CUDA/Vulkan/Metal, whichever Taichi finds).
        precision: 'float64' or 'float32'; sets Taichi's default float type.
        threads: CPU thread-pool size (None: Taichi's default).
        probe: for 'gpu', check first in a subprocess that a GPU backend works (:func:`gpu_backend`).

    Raises:
        RuntimeError: 'gpu' without a working GPU backend (instead of a silent CPU run or a crash).
    """
    global _current, _generation
    key = (arch, precision, threads)
    if _current == key:
        return
    if arch == "gpu" and probe:
        backend, why = gpu_backend(precision)
        if backend is None:
            raise RuntimeError(f"engine.arch = 'gpu': {why}; run on engine.arch: cpu")
    if _current is not None:
        ti.reset()
    ti.set_logging_level(ti.WARN)
    kwargs = dict(
        arch=ti.cpu if arch == "cpu" else ti.gpu,
        default_fp=ti.f64 if precision == "float64" else ti.f32,
        default_ip=ti.i32,
        log_level=ti.WARN,
        offline_cache=True,
        random_seed=0,
        # IEEE semantics: LAMMPS's operation order is kept (no FMA/reassociation) and NaN tests work
        fast_math=False,
    )
    if arch == "cpu":
        # a ti.Vector stays an LLVM vector: the pair law runs on four pairs per AVX instruction
        # (engine/contacts.py: pair_law in lanes; 1.34 x on one core, the same bits)
        kwargs["real_matrix_scalarize"] = False
    if threads is not None and arch == "cpu":
        kwargs["cpu_max_num_threads"] = int(threads)
    with contextlib.redirect_stdout(io.StringIO()):  # Taichi prints "Starting on arch=..." to stdout
        ti.init(**kwargs)
    _current = key
    _generation += 1


_GPU_PROBE = """
import sys
import taichi as ti
from taichi_gran._taichi import ensure_init
ensure_init("gpu", sys.argv[1], probe=False)
print("arch=" + ti.lang.impl.current_cfg().arch.name)
"""


@functools.cache
def gpu_backend(precision: str = "float64") -> tuple[str | None, str]:
    """(the GPU backend Taichi finds for ``arch=gpu``, e.g. 'cuda', or None; why not), once per process.

    Probed in a subprocess: where no GPU backend works, Taichi either falls back to the CPU
    silently or, on machines without a display, crashes in its OpenGL probe (a segmentation
    fault), which must not take the caller's process with it.
    """
    try:
        p = subprocess.run([sys.executable, "-c", _GPU_PROBE, precision], capture_output=True, text=True,
                           timeout=300)
    except subprocess.TimeoutExpired:
        return None, "Taichi's GPU probe did not finish in 300 s"
    arch = next((ln[5:] for ln in p.stdout.splitlines() if ln.startswith("arch=")), None)
    if p.returncode != 0 or arch is None:
        how = f"signal {-p.returncode}" if p.returncode < 0 else f"exit status {p.returncode}"
        return None, f"Taichi's GPU probe crashed ({how})"
    if arch in ("x64", "arm64", "cpu"):
        return None, f"Taichi found no GPU backend (arch=gpu fell back to {arch})"
    return arch, ""


def available_cpus() -> int:
    """int: the CPUs this process may run on: its affinity mask, capped by a cgroup CPU quota
    (containers often report the host's CPU count to ``os.cpu_count``)."""
    try:
        n = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        n = os.cpu_count() or 1
    try:
        quota, period = Path("/sys/fs/cgroup/cpu.max").read_text().split()[:2]
        if quota != "max":
            n = min(n, max(1, math.ceil(int(quota) / int(period))))
    except (OSError, ValueError):
        pass
    return max(1, n)


def current() -> tuple | None:
    """tuple | None: the (arch, precision, threads) Taichi was initialised with."""
    return _current
