"""benchmarks/profile_step.py: the loop finder that attributes perf samples to the compiled kernel's loops."""
import importlib.util
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("profile_step", ROOT / "benchmarks" / "profile_step.py")
P = importlib.util.module_from_spec(spec)
spec.loader.exec_module(P)


def test_loops_and_their_shares_on_a_synthetic_disassembly():
    """An inner loop (3 instructions, 60 of 100 samples) inside an outer one (6 instructions, 90): each is
    found with its share, its square root and its one store to memory; the stack store is counted apart."""
    dis = [(0x10, "mov    %rax,%rbx"), (0x14, "vsqrtsd %xmm0,%xmm0,%xmm1"), (0x18, "vmovsd %xmm1,0x8(%rcx,%rsi,8)"),
           (0x1c, "jne    0x14"), (0x20, "vmovsd %xmm2,0x10(%rsp)"), (0x24, "jle    0x10"), (0x28, "ret")]
    samples = Counter({0x14: 40, 0x18: 20, 0x10: 20, 0x20: 10, 0x28: 10})
    found = P.loops(dis, samples, 100)
    assert [(d["instructions"], d["share"], d["sqrt"], d["stores"], d["stack"]) for d in found] == \
        [(3, 0.6, 1, 1, 0), (6, 0.9, 1, 1, 1)]


def test_a_loop_below_one_percent_is_left_out():
    dis = [(0x10, "add    $0x1,%rdx"), (0x14, "jne    0x10"), (0x18, "ret")]
    assert P.loops(dis, Counter({0x18: 1000, 0x10: 5}), 1005) == []
