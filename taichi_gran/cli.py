"""Command line: ``taichi-gran run | resume | info | analyze | plot | render | sweep | scenes | export``.

Every user error (bad scene, missing file, bad option value) ends with one clear message
on stderr and exit status 2, never a traceback; a numerical blow-up exits with status 3
after the file has been closed with every frame written before it; a failed write of the run
file (disk full, quota, I/O error) exits with status 4; SIGINT, SIGTERM and SIGHUP stop a run
with a checkpoint and exit with 128 + the signal number (130, 143, 129).
"""
from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

log = logging.getLogger("taichi_gran")


def version_text() -> str:
    """str: package, Python and Taichi versions and the Taichi backend (versions from the installed
    metadata: no Taichi runtime is started)."""
    import platform
    from importlib import metadata

    from . import __version__

    try:
        taichi = metadata.version("taichi")
    except metadata.PackageNotFoundError:
        taichi = "not installed"
    return (f"taichi-gran {__version__} (Python {platform.python_version()}, Taichi {taichi}; backend: "
            f"Taichi's CPU backend (LLVM, {platform.machine()}) unless a scene sets engine.arch: gpu "
            "(CUDA, Vulkan or Metal, whichever Taichi finds when it starts))")


class _VersionAction(argparse.Action):
    """``--version``: print :func:`version_text` (computed only when asked) and exit."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(version_text())
        parser.exit()


def _engine_overrides(args) -> dict:
    """engine.structure / engine.threads from the command line (they change round-off only)."""
    return {k: v for k, v in (("structure", args.structure), ("threads", args.threads)) if v is not None}


def _run(args) -> int:
    from .scene import Scene
    from .shipped_scenes import resolve_scene_path
    from .simulation import Simulation
    from .outputs import check_output
    from .runfile import run_file_path

    scene = Scene.from_yaml(resolve_scene_path(args.scene))
    engine = _engine_overrides(args)
    if engine:
        scene = scene.replace(engine=engine)
    if args.cycles is not None and args.cycles < 0:
        raise ValueError(f"--cycles = {args.cycles}: must be >= 0")
    out = run_file_path(scene, args.out)  # refuses an output.file outside --out
    inputs = [scene.source] if scene.source else []
    if scene["initial"]["source"] in ("hdf5", "lammps") and scene["initial"]["path"]:
        inputs.append(scene["initial"]["path"])
    check_output(out, [p for p in inputs if Path(p).exists()], overwrite=True)  # never an input, even so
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
    """Continue from the checkpoint up to the run's own target (the ``--cycles`` it was started
    with, stored in the file; the scene's ``output.cycles`` for files written before), or
    ``--cycles N`` more cycles after its last recorded frame (the new target), so that a batch
    script can always say ``resume || run``."""
    from .simulation import Simulation

    if args.cycles is not None and args.cycles < 0:
        raise ValueError(f"--cycles = {args.cycles}: must be >= 0")
    sim = Simulation.from_checkpoint(args.run, engine=_engine_overrides(args))
    spc = sim.scene.steps_per_cycle
    step = sim.state.step
    if args.cycles is not None:
        steps = sim.steps_for_more(args.cycles)
        if (sim.last_frame_step or 0) > step:  # a fall-back to an older checkpoint, or killed after it
            print(f"taichi-gran: {args.run}: resuming from the checkpoint at cycle {step / spc:g}; the file's "
                  f"frames go to cycle {sim.last_frame_step / spc:g}, and --cycles {args.cycles} counts from "
                  f"there: to cycle {(step + steps) / spc:g}", file=sys.stderr)
    else:
        steps = sim.steps_left()
        target = sim.target_step()
        where = "its target" if sim.stored_target_step is not None else "the scene's output.cycles"
        if steps == 0:
            print(f"taichi-gran: {args.run}: at {where} already (cycle {step / spc:g} of {target / spc:g}); "
                  f"nothing to run (resume --cycles N adds N more)", file=sys.stderr)
    sim.run(steps=steps, out=args.run, append=True, progress=not args.quiet)
    print(f"taichi-gran: resumed {args.run} to step {sim.state.step} (cycle {sim.state.step / spc:g})",
          file=sys.stderr)
    return 0


def _writable_run(path: str, what: str) -> None:
    """Refuse, before any work, a run file that ``what`` cannot write: another process writes it
    (our lock), or it is read-only (permissions, a read-only file system)."""
    import os

    from .runfile import RunFileError, holder

    writer = holder(path)
    if writer is not None:
        raise RunFileError(f"{path}: being written by {writer}; {what} when that run has finished")
    if os.path.exists(path) and not os.access(path, os.W_OK):
        raise RunFileError(f"{path}: read-only (no write permission, or a read-only file system): {what}; make "
                           f"it writable, or work on a copy")


def _analyze(args) -> int:
    from .analysis import analyze_file

    from .runfile import holder

    # a run being written is analysed as far as its recorded frames go, but not stored into: its
    # writer owns the file (the results are printed only)
    live = {path: holder(path) for path in args.runs}
    for path in args.runs:  # all of them first: a refusal comes before any long computation
        if live[path] is None:
            _writable_run(path, "analyze stores its results in the file's /analysis group")
    opts = {}
    if args.transient is not None:
        opts["transient"] = args.transient
    if args.k_max is not None:
        opts["k_max"] = args.k_max
    for path in args.runs:
        summary = analyze_file(path, write=live[path] is None, **opts)
        if live[path] is not None:
            log.info("%s: being written by %s: analysed its recorded frames; the results are not stored in "
                     "it (analyze it again when the run has finished)", path, live[path])
        print(f"{path}:")
        for k, v in summary.items():
            print(f"  {k}: {v}")
    return 0


def _plot(args) -> int:
    from .outputs import check_output
    from .plots import plot

    check_output(args.out, args.runs, overwrite=args.overwrite)  # never a run file, nor a file by surprise
    plot(args.kind, args.runs, args.out)
    print(f"taichi-gran: wrote {args.out}", file=sys.stderr)
    return 0


def _render(args) -> int:
    from .render import render_run

    files = render_run(args.run, frames=args.frames, out_dir=args.out, size=args.size, color=args.color,
                       video=args.video, overwrite=args.overwrite)
    print(f"taichi-gran: wrote {len(files)} files to {args.out}", file=sys.stderr)
    return 0


def _sweep(args) -> int:
    from .shipped_scenes import resolve_scene_path
    from .sweep import sweep_from_cli

    args.scene = str(resolve_scene_path(args.scene))
    return sweep_from_cli(args, emit=lambda line: print(line, flush=True))


def _scenes(args) -> int:
    from .shipped_scenes import copy_scene, describe, shipped_scenes

    if args.action == "copy":
        if args.name is None:
            raise ValueError("scenes copy: give the NAME of a shipped scene (taichi-gran scenes lists them)")
        out = copy_scene(args.name, args.dir, overwrite=args.overwrite)
        log.info("wrote %s", out)
        return 0
    if args.name is not None:
        raise ValueError(f"scenes {args.name}: unexpected argument; use 'taichi-gran scenes' to list, "
                         "'taichi-gran scenes copy NAME [DIR]' to copy one")
    scenes = shipped_scenes()
    width = max((len(name) for name in scenes), default=0)
    for name, resource in scenes.items():
        print(f"{name:<{width}}  {describe(resource)}")
    return 0


def _info(args) -> int:
    """One line per run file (or ``--json``): status and writer, cycles done / target, speed, time
    left, checkpoint, size, scene; exit 2 if a file cannot be read (the others are still shown)."""
    import json

    from .runfile.info import info_line, run_info

    infos = [run_info(path) for path in args.runs]
    if args.json:
        print(json.dumps(infos, indent=1))
    else:
        for info in infos:
            print(info_line(info))
    return 2 if any(info["error"] is not None for info in infos) else 0


def _export(args) -> int:
    from .export import export_run

    out, count = export_run(args.run, args.format, args.out, frames=args.frames, overwrite=args.overwrite)
    log.info("wrote %d frame%s of %s to %s (%s)", count, "" if count == 1 else "s", args.run, out, args.format)
    return 0


class _HelpWithDefaults(argparse.ArgumentDefaultsHelpFormatter):
    """``--help`` shows each option's default, except where there is none to show (None, a flag's
    False) or the help text says it already."""

    def _get_help_string(self, action):
        text = action.help or ""
        if action.default in (None, False, argparse.SUPPRESS) or "default" in text:
            return text
        return super()._get_help_string(action)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="taichi-gran", description=__doc__.splitlines()[0],
                                formatter_class=_HelpWithDefaults)
    p.add_argument("--version", action=_VersionAction, help="show the package, Taichi and backend versions and exit")
    p.add_argument("--debug", action="store_true", help="show the Python traceback of an unexpected error")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="run a scene file and write one HDF5 run file")
    r.add_argument("scene", help="scene YAML file, or the name of a shipped scene (taichi-gran scenes lists them); "
                                 "a file of that name wins")
    r.add_argument("--out", help="output folder (default: runs/); the file is <scene name>.h5, or the scene's "
                                  "output.file")
    r.add_argument("--cycles", type=int, help="driving periods to run (default: the scene's output.cycles)")
    r.add_argument("--overwrite", action="store_true", help="replace an existing run file")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=_run)

    rs = sub.add_parser("resume", help="continue a run file from its checkpoint (bit-identical)")
    rs.add_argument("run", help="run file (.h5) with a checkpoint; frames are appended to it")
    rs.add_argument("--cycles", type=int, help="driving periods to add (default: up to the scene's output.cycles "
                                               "in all; nothing to do if the run has them)")
    rs.add_argument("--quiet", action="store_true")
    rs.set_defaults(func=_resume)
    for q in (r, rs):
        q.add_argument("--structure", help="override engine.structure: serial (one core), split (one system on "
                                           "all cores of an otherwise idle machine) or parallel")
        q.add_argument("--threads", type=int, help="override engine.threads")

    inf = sub.add_parser("info", help="status, cycles done / target, speed, time left, checkpoint, size and scene "
                                      "of run files (read-only; also while they are being written)")
    inf.add_argument("runs", nargs="+", help="run files (.h5); one line each")
    inf.add_argument("--json", action="store_true", help="a JSON list, one object per file, for scripts")
    inf.set_defaults(func=_info)

    a = sub.add_parser("analyze", help="MSD, activity, S(q), OP and tau of run files (stored in /analysis)")
    a.add_argument("runs", nargs="+", help="run files (.h5); the results go into each file's /analysis group")
    a.add_argument("--transient", type=int,
                   help="frames skipped before the stationary window (= cycles for stroboscopic runs)")
    a.add_argument("--k-max", type=int, help="largest k of q_y = 2 pi k / L_y")
    a.set_defaults(func=_analyze)

    pl = sub.add_parser("plot", help="the paper's figure types as PNG")
    pl.add_argument("kind", help="fig2, fig3, fig4a, fig4bc, fig5, fig7, fig9 or fig10")
    pl.add_argument("runs", nargs="+", help="run files (.h5) to draw (one for fig2, fig3, fig7; several for the rest)")
    pl.add_argument("--out", required=True, help="PNG file (never one of the run files)")
    pl.add_argument("--overwrite", action="store_true", help="replace an existing PNG file")
    pl.set_defaults(func=_plot)

    rd = sub.add_parser("render", help="render frames of a run file to a PNG sequence (offscreen)")
    rd.add_argument("run", help="run file (.h5)")
    rd.add_argument("--frames", default="all", help="'all', '-1', '0,10,20' or 'start:stop:step'")
    rd.add_argument("--out", default="renders/frames", help="output folder")
    rd.add_argument("--size", type=int, default=1000, help="pixels of the longer box side")
    rd.add_argument("--color", default="species", help="species, displacement or speed")
    rd.add_argument("--video", choices=["mp4", "gif"], help="also write a video of the sequence")
    rd.add_argument("--overwrite", action="store_true", help="replace images or a video of the same names in --out")
    rd.set_defaults(func=_render)

    sw = sub.add_parser("sweep", help="run a parameter sweep of a scene on a Dask cluster (local by default)")
    sw.add_argument("scene", help="base scene YAML file, or the name of a shipped scene")
    sw.add_argument("--set", action="append", default=[], metavar="KEY=V1,V2,...",
                    help="scene key and values, e.g. system.phi=0.78,0.80 (repeatable: Cartesian product)")
    sw.add_argument("--seeds", type=int, default=1, help="seeds per parameter point")
    sw.add_argument("--out", default="runs/sweep")
    sw.add_argument("--cycles", type=int)
    sw.add_argument("--scheduler", help="address of a dask.distributed scheduler (default: a local cluster)")
    sw.add_argument("--workers", type=int, default=2, help="local cluster workers (one process each)")
    sw.add_argument("--overwrite", action="store_true", help="rerun points whose run file is already complete")
    sw.set_defaults(func=_sweep)

    sc = sub.add_parser("scenes", help="list the shipped scenes, or copy one out for editing")
    sc.add_argument("action", nargs="?", choices=["list", "copy"], default="list",
                    help="list (the default): one line per shipped scene; copy: write scene NAME into DIR")
    sc.add_argument("name", nargs="?", help="the shipped scene to copy (its name as listed, .yaml optional)")
    sc.add_argument("dir", nargs="?", default=".", help="folder to copy it into (default: the current one)")
    sc.add_argument("--overwrite", action="store_true", help="replace an existing file in DIR")
    sc.set_defaults(func=_scenes)

    ex = sub.add_parser("export", help="write frames of a run file as GSD, LAMMPS data, LAMMPS dump or XYZ")
    ex.add_argument("run", help="run file (.h5)")
    from .export import FORMATS

    ex.add_argument("--format", required=True, choices=FORMATS,
                    help="gsd (HOOMD schema, 2D: OVITO, freud, MDAnalysis), lammps-data (one frame, atom_style "
                         "sphere: LAMMPS read_data, OVITO), lammps-dump (OVITO, VMD) or xyz (extended XYZ)")
    ex.add_argument("--frames", help="'all', '-1', '0,10,20' or 'start:stop:step' "
                                     "(default: all; the last frame for lammps-data)")
    ex.add_argument("--out", required=True, help="output file (never the run file)")
    ex.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    ex.set_defaults(func=_export)

    from .reproduce import add_parser as add_reproduce_parser

    add_reproduce_parser(sub)
    for command in sub.choices.values():
        command.formatter_class = _HelpWithDefaults
    return p


def _log_to_stderr() -> logging.Handler:
    """Show the library's log records (``logging.getLogger("taichi_gran")``, INFO and up) on stderr."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("taichi-gran: %(message)s"))
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    return handler


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    handler = _log_to_stderr()
    try:
        return _dispatch(args)
    finally:
        log.removeHandler(handler)


#: integer options and the range they accept (4096: far above any core or worker count here, and a
#: typo's 10**6 workers or seeds would start that many processes or runs)
BOUNDS = {"threads": (1, 4096), "workers": (1, 4096), "seeds": (1, 4096),
          # an image side beyond 16384 px is gigabytes of memory; S(0, q_y) beyond k = 10**5 is finer than any
          # box here resolves
          "size": (2, 16384), "k_max": (1, 100_000)}


def _check_options(args) -> None:
    """Refuse out-of-range counts and an empty ``--out`` before a command starts (exit 2)."""
    for name, (lo, hi) in BOUNDS.items():
        value = getattr(args, name, None)
        if value is not None and not lo <= value <= hi:
            raise ValueError(f"--{name.replace('_', '-')} = {value}: must be an integer from {lo} to {hi}")
    out = getattr(args, "out", None)
    if out is not None and not str(out).strip():
        raise ValueError(f"--out = {out!r}: give a folder or file name (leave --out out for the default)")


def _dispatch(args) -> int:
    """Run the chosen command; map its errors to one line on stderr and an exit status."""
    try:
        from .scene import SceneError
        from .simulation import RunInterrupted, SimulationError
        from .runfile import RunWriteError
    except (ImportError, KeyboardInterrupt) as e:
        print(f"taichi-gran: cannot start: {type(e).__name__}: {e}", file=sys.stderr)
        return 1

    try:
        _check_options(args)
        return args.func(args)
    except SimulationError as e:
        print(f"taichi-gran: error: {e}", file=sys.stderr)
        return 3
    except RunWriteError as e:  # disk full, quota, I/O error: the file keeps its recorded frames
        print(f"taichi-gran: error: {e}", file=sys.stderr)
        return 4
    except RunInterrupted as e:  # SIGINT/SIGTERM/SIGHUP: checkpoint written, status 'interrupted'
        print(f"taichi-gran: interrupted: {e}", file=sys.stderr)
        return e.exit_code
    except (SceneError, ValueError, OSError) as e:
        print(f"taichi-gran: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        # (a signal inside the run loop is a RunInterrupted, above; this one came before or after it)
        note = "; no checkpoint was written" if args.command in ("run", "resume") else ""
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
