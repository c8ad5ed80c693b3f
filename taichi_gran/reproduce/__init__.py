"""``taichi-gran reproduce FIG``: every figure of Möbius & Heussinger as one command.

For each figure this package knows which shipped scenes to run (one run, or a series through
the Dask sweep of :mod:`taichi_gran.sweep`), runs what is missing, continues what is
unfinished from its checkpoint, skips what is complete, then analyses the runs and writes

* ``<figures>/<fig>/<table>.csv``: the figure's data (per-cycle or log-spaced values, small
  enough to commit), from which the PNG is drawn;
* ``<figures>/<fig>/<fig>.png``: the figure (drawn from the CSV files only, so
  ``--replot`` redraws it without the runs);
* ``<figures>/<fig>/summary.json``: the numbers that decide the claim's verdict
  (REPRODUCTION.md quotes them).

``--quick`` is the same pipeline on small systems (N = 80, 12 cycles) in its own folders,
for tests and a first look; the verdicts need the full runs.

The package, by concept:

* :mod:`.runs`: what each figure runs (:data:`FIG_RUNS`) and making those runs complete;
* :mod:`.tables`: the CSV tables, log-spaced indices, log-log slopes;
* :mod:`.collectors`: the tables measured from the run files (activity, MSD, stripes, loops, tracers);
* :mod:`.figures`: one class per figure (collect its tables, draw its PNG from them);
* :mod:`.driver`: :func:`make_figure` and :func:`reproduce`;
* :mod:`.cli`: the ``reproduce`` subcommand.
"""
from __future__ import annotations

from .cli import add_parser
from .collectors import (CYCLE_FRAMES, activity_table, loop_summary, msd_table, stripe_series,
                         structure_factor_tables, tracer_table)
from .driver import FIGURE_CLASSES, make_figure, reproduce
from .figures import Figure
from .runs import (CAMPAIGNS, FIG_RUNS, FIGURES, QUICK_CYCLES, QUICK_N, Runs, ensure_runs, ensure_single, quick_scene,
                   run_paths, shipped_scene)
from .tables import fit_slope, local_slope, log_indices, read_table, write_table

__all__ = ["FIGURES", "CAMPAIGNS", "FIG_RUNS", "FIGURE_CLASSES", "reproduce", "make_figure", "shipped_scene", "quick_scene", "write_table",
           "read_table", "log_indices", "local_slope", "fit_slope"]
