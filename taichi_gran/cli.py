"""Command line: ``taichi-gran run | resume | analyze | plot | render | sweep``.

Every user error (bad scene, missing file, bad option value) ends with one clear message
on stderr and exit status 2, never a traceback; a numerical blow-up exits with status 3
after the file has been closed with every frame written before it.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _engine_overrides(args) -> dict:
    """engine.structure / engine.threads from the command line (they change round-off only)."""
    return {k: v for k, v in (("structure", args.structure), ("threads", args.threads)) if v is not None}


def _run(args) -> int:
    from .scene import Scene
    from .simulation import Simulation

    scene = Scene.from_yaml(args.scene)
    engine = _engine_overrides(args)
    if engine:
        scene = scene.replace(engine=engine)
    if args.cycles is not None and args.cycles < 0:
        raise ValueError(f"--cycles = {args.cycles}: must be >= 0")
    name = scene["output"]["file"] or f"{scene['name']}.h5"
    out = Path(args.out) / name if args.out else Path(name if Path(name).is_absolute() else Path("runs") / name)
    sim = Simulation(scene)
    cycles = scene["output"]["cycles"] if args.cycles is None else args.cycles
    print(f"taichi-gran: {scene['name']}: N = {sim.state.n}, box {sim.state.box[0]:.4g} x {sim.state.box[1]:.4g}, "
          f"{cycles} cycles of {scene.steps_per_cycle} steps -> {out}", file=sys.stderr)
    sim.run(cycles=cycles, out=out, overwrite=args.overwrite, progress=not args.quiet)
    steps = cycles * scene.steps_per_cycle
    rate = steps / sim.wall_time if sim.wall_time > 0 else float("nan")
    print(f"taichi-gran: done: {steps} steps, {rate:,.0f} steps/s in the step kernel, "
          f"{sim.rebuilds} neighbour rebuilds; wrote {out}", file=sys.stderr)
    return 0


def _resume(args) -> int:
    from .simulation import Simulation

    if args.cycles < 0:
        raise ValueError(f"--cycles = {args.cycles}: must be >= 0")
    sim = Simulation.from_checkpoint(args.run, engine=_engine_overrides(args))
    sim.run(cycles=args.cycles, out=args.run, append=True, progress=not args.quiet)
    print(f"taichi-gran: resumed {args.run} to step {sim.state.step}", file=sys.stderr)
    return 0


def _analyze(args) -> int:
    from .analysis import analyze_file

    opts = {}
    if args.transient is not None:
        opts["transient"] = args.transient
    if args.k_max is not None:
        opts["k_max"] = args.k_max
    for path in args.runs:
        summary = analyze_file(path, **opts)
        print(f"{path}:")
        for k, v in summary.items():
            print(f"  {k}: {v}")
    return 0


def _plot(args) -> int:
    from .plots import plot

    plot(args.kind, args.runs, args.out)
    print(f"taichi-gran: wrote {args.out}", file=sys.stderr)
    return 0


def _render(args) -> int:
    from .render import render_run

    files = render_run(args.run, frames=args.frames, out_dir=args.out, size=args.size, color=args.color,
                       video=args.video)
    print(f"taichi-gran: wrote {len(files)} files to {args.out}", file=sys.stderr)
    return 0


def _sweep(args) -> int:
    from .sweep import sweep_from_cli

    return sweep_from_cli(args)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="taichi-gran", description=__doc__.splitlines()[0])
    p.add_argument("--debug", action="store_true", help="show the Python traceback of an unexpected error")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="run a scene file and write one HDF5 run file")
    r.add_argument("scene", help="scene YAML file")
    r.add_argument("--out", help="output folder (default: runs/); the file is <scene name>.h5")
    r.add_argument("--cycles", type=int, help="driving periods to run (default: the scene's output.cycles)")
    r.add_argument("--overwrite", action="store_true", help="replace an existing run file")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=_run)

    rs = sub.add_parser("resume", help="continue a run file from its checkpoint (bit-identical)")
    rs.add_argument("run")
    rs.add_argument("--cycles", type=int, required=True)
    rs.add_argument("--quiet", action="store_true")
    rs.set_defaults(func=_resume)
    for q in (r, rs):
        q.add_argument("--structure", help="override engine.structure: serial (one core), split (one system on "
                                           "all cores of an otherwise idle machine) or parallel")
        q.add_argument("--threads", type=int, help="override engine.threads")

    a = sub.add_parser("analyze", help="MSD, activity, S(q), OP and tau of run files (stored in /analysis)")
    a.add_argument("runs", nargs="+")
    a.add_argument("--transient", type=int,
                   help="frames skipped before the stationary window (= cycles for stroboscopic runs)")
    a.add_argument("--k-max", type=int, help="largest k of q_y = 2 pi k / L_y")
    a.set_defaults(func=_analyze)

    pl = sub.add_parser("plot", help="the paper's figure types as PNG")
    pl.add_argument("kind", help="fig2, fig3, fig4a, fig4bc, fig5, fig7, fig9 or fig10")
    pl.add_argument("runs", nargs="+")
    pl.add_argument("--out", required=True, help="PNG file")
    pl.set_defaults(func=_plot)

    rd = sub.add_parser("render", help="render frames of a run file to a PNG sequence (offscreen)")
    rd.add_argument("run")
    rd.add_argument("--frames", default="all", help="'all', '-1', '0,10,20' or 'start:stop:step'")
    rd.add_argument("--out", default="renders/frames", help="output folder")
    rd.add_argument("--size", type=int, default=1000, help="pixels of the longer box side")
    rd.add_argument("--color", default="species", help="species, displacement or speed")
    rd.add_argument("--video", choices=["mp4", "gif"], help="also write a video of the sequence")
    rd.set_defaults(func=_render)

    sw = sub.add_parser("sweep", help="run a parameter sweep of a scene on a Dask cluster (local by default)")
    sw.add_argument("scene")
    sw.add_argument("--set", action="append", default=[], metavar="KEY=V1,V2,...",
                    help="scene key and values, e.g. system.phi=0.78,0.80 (repeatable: Cartesian product)")
    sw.add_argument("--seeds", type=int, default=1, help="seeds per parameter point")
    sw.add_argument("--out", default="runs/sweep")
    sw.add_argument("--cycles", type=int)
    sw.add_argument("--scheduler", help="address of a dask.distributed scheduler (default: a local cluster)")
    sw.add_argument("--workers", type=int, default=2, help="local cluster workers (one process each)")
    sw.add_argument("--overwrite", action="store_true", help="rerun points whose run file is already complete")
    sw.set_defaults(func=_sweep)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        from .scene import SceneError
        from .simulation import SimulationError
    except (ImportError, KeyboardInterrupt) as e:
        print(f"taichi-gran: cannot start: {type(e).__name__}: {e}", file=sys.stderr)
        return 1

    try:
        return args.func(args)
    except SimulationError as e:
        print(f"taichi-gran: error: {e}", file=sys.stderr)
        return 3
    except (SceneError, ValueError, OSError) as e:
        print(f"taichi-gran: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        note = "; the run file says status 'failed: KeyboardInterrupt'" if args.command in ("run", "resume") else ""
        print(f"taichi-gran: interrupted{note}", file=sys.stderr)
        return 130
    except Exception as e:  # a bug or an unforeseen input: one line, the traceback only on request
        if args.debug:
            raise
        print(f"taichi-gran: unexpected error: {type(e).__name__}: {e} (rerun with --debug for the traceback)",
              file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
