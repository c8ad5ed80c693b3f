"""The ``taichi-gran reproduce FIG`` subcommand (registered by :mod:`taichi_gran.cli`)."""
from __future__ import annotations

from .driver import reproduce
from .runs import CAMPAIGNS, FIGURES, QUICK_CYCLES, QUICK_N


def add_parser(sub) -> None:
    """The ``reproduce`` subcommand."""
    p = sub.add_parser("reproduce", help="run, analyse and plot one of the paper's figures (or all)")
    p.add_argument("figs", nargs="+", metavar="FIG", help=f"{', '.join(FIGURES)}, all (these figures), or a search: "
                                                        f"{', '.join(CAMPAIGNS)} (days of runs; not part of all)")
    p.add_argument("--out", default=None, help="folder of the run files (default runs/reproduce, "
                                               "runs/reproduce-quick with --quick)")
    p.add_argument("--figures", default=None, help="folder of the PNG/CSV outputs (default renders/, "
                                                   "renders/quick with --quick)")
    p.add_argument("--quick", action="store_true", help=f"N = {QUICK_N}, {QUICK_CYCLES} cycles: the same pipeline "
                                                         "in minutes")
    p.add_argument("--workers", type=int, default=2, help="local Dask workers for the series (default 2)")
    p.add_argument("--replot", action="store_true", help="redraw the PNGs from the CSVs only (no runs)")
    p.add_argument("--no-run", action="store_true", help="analyse the run files that exist now (unfinished ones "
                                                          "at the cycles they reached; a campaign at a glance), "
                                                          "run nothing")
    p.set_defaults(func=_cli)


def _cli(args) -> int:
    import sys

    out = args.out or ("runs/reproduce-quick" if args.quick else "runs/reproduce")
    figures = args.figures or ("renders/quick" if args.quick else "renders")
    reproduce(args.figs, out=out, figures=figures, quick=args.quick, workers=args.workers, replot=args.replot,
              run=not args.no_run,
              report=lambda msg: print(f"taichi-gran: {msg}", file=sys.stderr))
    return 0
