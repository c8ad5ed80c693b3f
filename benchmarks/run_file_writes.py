"""Frame-write cost and bytes per cycle of run files at the paper's N = 2500, with and without compression.

Usage: python benchmarks/run_file_writes.py [FRAMES] (default 30); the table in docs/file-layout.md.

1. Runs scenes/viscous_phi082_mu1.yaml (N = 2500, 5 tracers) for WARM + F cycles, keeping each frame's
   positions, velocities, spins and each interval's tracer samples (real data: compression depends on it).
2. Replays those F frames into fresh RunWriters -- compressed (the default) and uncompressed
   (storage.COMPRESSED swapped for the checksum alone) and lzf -- alternating the order frame by frame, and
   times RunWriter.append_frame and append_tracers. Medians, as the machine is shared.
3. Bytes per cycle = growth of the file per frame (after the first), for all fields / positions only,
   with / without tracers.
"""
import os, sys, time, statistics, types
import numpy as np
from taichi_gran import Scene, Simulation
from taichi_gran.runfile import writer as storage  # (the module whose COMPRESSED the writer reads)
from taichi_gran.shipped_scenes import resolve_scene_path

F = int(sys.argv[1]) if len(sys.argv) > 1 else 30
WARM = 5
out_dir = os.environ.get("BENCH_OUT", "/tmp/taichi_gran_run_file_writes")
os.makedirs(out_dir, exist_ok=True)
scene = Scene.from_yaml(resolve_scene_path("viscous_phi082_mu1"))
sim = Simulation(scene)
spf = scene.steps_per_cycle
k = len(scene["output"]["tracers"])
t0 = time.perf_counter()
sim.advance(WARM * spf)
step_times, frames, tracer_bufs = [], [], []
for f in range(F):
    buf = np.zeros((spf, k, 4), sim.state.dtype)
    t = time.perf_counter()
    sim.advance(spf, buf)
    step_times.append(time.perf_counter() - t)
    st = sim.state
    frames.append(types.SimpleNamespace(step=st.step, unwrapped_positions=st.unwrapped_positions().copy(),
                                        velocities=st.velocities().copy(), angular_velocities=st.angular_velocities().copy(),
                                        n=st.n, box=st.box, species_by_id=st.species_by_id, radii=st.radii))
    tracer_bufs.append(buf.copy())
print(f"N = {sim.state.n}, {k} tracers, steps/cycle {spf}; simulated {WARM + F} cycles in {time.perf_counter() - t0:.1f} s; "
      f"median step time per cycle {1e6 * statistics.median(step_times):,.0f} us")

def state_of(fr):  # what RunWriter.append_frame reads from a state
    return types.SimpleNamespace(step=fr.step, n=fr.n, box=fr.box, unwrapped_positions=lambda: fr.unwrapped_positions,
                                 velocities=lambda: fr.velocities, angular_velocities=lambda: fr.angular_velocities,
                                 species_by_id=fr.species_by_id, radii=fr.radii)

compressed_filters = storage.COMPRESSED
FILTERS = {"gzip": storage.COMPRESSED, "none": dict(storage.CHECKSUM),
           "lzf": {"shuffle": True, "compression": "lzf", **storage.CHECKSUM}}
configs = {}
for comp in FILTERS:
    for fields in (("position", "velocity", "angular_velocity"), ("position",)):
        for tracers in (True, False):
            configs[(comp, fields, tracers)] = None

def make_writer(comp, fields, tracers):
    storage.COMPRESSED = FILTERS[comp]
    sc = scene.replace(output={"fields": list(fields), "tracers": list(scene["output"]["tracers"]) if tracers else []})
    name = f"{comp}_{len(fields)}f_{'tr' if tracers else 'notr'}.h5"
    w = storage.RunWriter(os.path.join(out_dir, name), sc, sim.state, spf,
                          sc["output"]["tracers"], overwrite=True)
    w._comp = comp
    storage.COMPRESSED = compressed_filters
    return w

writers = {key: make_writer(*key) for key in configs}
frame_us = {key: [] for key in configs}
tracer_us = {key: [] for key in configs}
sizes = {key: [] for key in configs}
dt = scene["integration"]["dt"]
for f, fr in enumerate(frames):
    order = list(configs)
    if f % 2:
        order.reverse()  # alternate which configuration goes first
    for key in order:
        w = writers[key]
        if key[2]:
            steps = np.arange(fr.step - spf + 1, fr.step + 1)
            t = time.perf_counter()
            w.append_tracers(steps, tracer_bufs[f], dt)
            tracer_us[key].append(1e6 * (time.perf_counter() - t))
        t = time.perf_counter()
        w.append_frame(state_of(fr), dt)
        frame_us[key].append(1e6 * (time.perf_counter() - t))
        w.h5.flush()
        sizes[key].append(os.path.getsize(w._file))
for w in writers.values():
    w.close()

step_us = 1e6 * statistics.median(step_times)
print(f"\n{'compression':12} {'fields':28} {'tracers':8} {'bytes/cycle':>12} {'frame write us':>15} {'tracer write us':>16} {'% of step time':>15}")
for key in configs:
    comp, fields, tracers = key
    growth = np.diff(sizes[key][2:])  # skip the first frames (chunk index set-up)
    bpc = float(np.median(growth))
    mean_bpc = (sizes[key][-1] - sizes[key][2]) / (len(sizes[key]) - 3)
    fu = statistics.median(frame_us[key]); tu = statistics.median(tracer_us[key]) if tracers else 0.0
    print(f"{comp:12} {'+'.join(f[:3] for f in fields):28} {'5' if tracers else '0':8} "
          f"{mean_bpc:12,.0f} {fu:15,.0f} {tu:16,.0f} {100 * (fu + tu) / step_us:14.2f}%")
