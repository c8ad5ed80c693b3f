"""Where the step's time goes: samples of the compiled kernel, attributed to its loops (and threads).

Taichi compiles the step kernel at run time (LLVM JIT), so ``perf`` sees the hot code as bare
addresses. This script runs the step in a child process, samples it with ``perf record -e
cpu-clock`` (a software clock: it works in VMs without hardware counters), reads the hot code
back out of the child with ``gdb`` (``x/Ni``), and reports each hot loop — a backward jump and
the code it encloses — with its share of the samples and what is in it (square roots and
divisions: the pair law; stores; reloads of array addresses from the kernel's argument block,
which the compiled code repeats after every store). With ``--structure split`` each loop's share is
also given per thread, and the loops with a ``lock``-prefixed instruction are the spin barriers'
(``engine/split.py``): their share is the time a thread waited for the other.

    python benchmarks/profile_step.py [--seconds 10] [--json benchmarks/profile_step.json]
    python benchmarks/profile_step.py --structure split

Needs ``perf`` and ``gdb`` on PATH and permission to attach to a child process
(``kernel.perf_event_paranoid`` ≤ 2, ``ptrace_scope`` ≤ 1). Sampling skids: a sample usually
lands a few instructions after the one that stalled, so read shares per loop, not per line.
"""
from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

CHILD = r'''
import sys, time
from taichi_gran import Scene, Simulation
from taichi_gran.shipped_scenes import resolve_scene_path
scene = Scene.from_yaml(resolve_scene_path(sys.argv[1])).replace(
    system={"n": int(sys.argv[2])}, output={"tracers": []},
    engine={"structure": sys.argv[4], "threads": 2 if sys.argv[4] == "split" else None})
sim = Simulation(scene)
sim.advance(2000)
print("ready", flush=True)
t0 = time.time()
while time.time() - t0 < float(sys.argv[3]):
    sim.advance(500)
'''

INSTR = re.compile(r"\s*(?:=>\s*)?(0x[0-9a-f]+)(?: <[^>]*>)?:\s*(.*)")
JUMP = re.compile(r"^j\w+\s+(0x[0-9a-f]+)")
# an instruction whose last operand (AT&T: the destination) is memory, other than a compare
STORE = re.compile(r"^(?!cmp|test|vucomi|vcomi)\S+\s+.*,\s*-?(0x[0-9a-f]+)?\(%r\w+(,%r\w+,\d)?\)$")


def sample(scene: str, n: int, seconds: float, workdir: Path, structure: str = "serial"
           ) -> tuple[Counter, dict[str, Counter], list[tuple[int, str]]]:
    """Samples (address → count) of the child's threads, the same per thread id, and the disassembly of its
    hottest code."""
    child = subprocess.Popen([sys.executable, "-c", CHILD, scene, str(n), str(seconds + 60), structure],
                             stdout=subprocess.PIPE, text=True)
    try:
        if child.stdout.readline().strip() != "ready":
            raise SystemExit("the child run did not start")
        data = workdir / "perf.data"
        subprocess.run(["perf", "record", "-q", "-e", "cpu-clock", "-F", "5000", "-p", str(child.pid), "-o",
                        str(data), "--", "sleep", str(seconds)], check=True, capture_output=True)
        rows = [r.split() for r in subprocess.run(["perf", "script", "-i", str(data), "-F", "tid,ip"], check=True,
                                                  capture_output=True, text=True).stdout.splitlines()]
        per_thread: dict[str, Counter] = {}
        for tid, ip in (r for r in rows if len(r) == 2):
            if int(ip, 16) < 1 << 47:  # user space
                per_thread.setdefault(tid, Counter())[int(ip, 16)] += 1
        user = sum(per_thread.values(), Counter())
        top = max(user, key=user.get)
        # the kernel's code: the sampled user addresses within 64 KiB of the hottest one
        near = [a for a in user if abs(a - top) < 1 << 16 and user[a] > 2]
        lo, hi = min(near), max(near)
        n_instr = (hi - lo) // 2 + 64  # x86 instructions average > 2 bytes
        out = subprocess.run(["gdb", "-p", str(child.pid), "-batch", "-ex", f"x/{n_instr}i {lo:#x}"],
                             capture_output=True, text=True).stdout
        dis = [(int(m.group(1), 16), m.group(2)) for m in map(INSTR.match, out.splitlines()) if m]
        return user, per_thread, [(a, ins) for a, ins in dis if a <= hi + 16]
    finally:
        child.kill()
        child.wait()


def loops(dis: list[tuple[int, str]], samples: Counter, total: int, threads: dict[str, Counter] | None = None
          ) -> list[dict]:
    """Every loop (backward jump) of the code with ≥ 1 % of the samples, innermost first: stores to memory other
    than the stack, and stack accesses (spills and reloads) counted apart; ``threads`` (thread id → samples):
    each one's share too. A loop with several back edges is listed once per edge."""
    found = []
    for end, ins in dis:
        m = JUMP.match(ins)
        if not m or int(m.group(1), 16) >= end:
            continue
        start = int(m.group(1), 16)
        body = [(a, i) for a, i in dis if start <= a <= end]
        share = sum(samples.get(a, 0) for a, _ in body) / total
        if share < 0.01:
            continue
        text = [i for _, i in body]
        found.append(dict(start=hex(start), end=hex(end), instructions=len(body), share=round(share, 4),
                          sqrt=sum("sqrt" in i for i in text), div=sum("div" in i for i in text),
                          stores=sum(bool(STORE.search(i)) and "(%rsp)" not in i for i in text),
                          stack=sum("(%rsp)" in i for i in text), lock=sum(i.startswith("lock") for i in text)))
        if threads:
            found[-1]["per_thread"] = [round(sum(c.get(a, 0) for a, _ in body) / sum(c.values()), 4)
                                       for c in threads.values()]
    found.sort(key=lambda d: d["instructions"])
    return found


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="viscous_phi082_mu1")
    ap.add_argument("--n", type=int, default=2500)
    ap.add_argument("--structure", default="serial", choices=("serial", "split"),
                    help="split: 2 threads, each loop's share per thread")
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    missing = [t for t in ("perf", "gdb") if shutil.which(t) is None]
    if missing:
        print(f"profile_step: needs {' and '.join(missing)} on PATH", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        samples, per_thread, dis = sample(args.scene, args.n, args.seconds, Path(tmp), args.structure)
    total = sum(samples.values())
    decoded = sum(samples.get(a, 0) for a, _ in dis) / total
    # the step's threads (the Python thread that launches and waits has a few per cent of the samples)
    workers = {t: c for t, c in per_thread.items() if sum(c.values()) > 0.05 * total} \
        if args.structure == "split" else None
    result = dict(scene=args.scene, n=args.n, structure=args.structure, samples=total,
                  share_on_decoded_code=round(decoded, 4), loops=loops(dis, samples, total, workers),
                  date=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()))
    print(f"{total} samples, {decoded:.1%} on the decoded kernel code")
    print(f"{'loop':>31} {'instr':>6} {'share':>7} {'sqrt':>4} {'div':>4} {'stores':>6} {'stack':>5} {'lock':>4}"
          + ("  per thread" if workers else ""))
    for lp in result["loops"]:
        print(f"{lp['start']}-{lp['end'][-5:]:>5} {lp['instructions']:>6} {lp['share']:>7.1%} {lp['sqrt']:>4} "
              f"{lp['div']:>4} {lp['stores']:>6} {lp['stack']:>5} {lp['lock']:>4}"
              + ("  " + " ".join(f"{x:.1%}" for x in lp["per_thread"]) if workers else ""))
    if workers:
        # a spin barrier: a short loop with an atomic (lock-prefixed) read of the counter
        spin = [lp for lp in result["loops"] if lp["lock"] and lp["instructions"] < 40]
        result["barrier_spin_per_thread"] = [round(sum(lp["per_thread"][k] for lp in spin), 4)
                                             for k in range(len(workers))]
        print("waiting at the barriers, per thread:", " ".join(f"{x:.1%}" for x in result["barrier_spin_per_thread"]))
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
