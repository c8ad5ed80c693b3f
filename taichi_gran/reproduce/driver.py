"""Making the figures: :func:`make_figure` writes one figure's CSVs, summary and PNG, :func:`reproduce` runs
(or continues, or skips) what the requested figures need and makes them."""
from __future__ import annotations

import json
import logging
import os
from pathlib import Path
from typing import Callable

from ..scene import SceneError
from ..sweep import _jsonable as jsonable  # NaN/inf -> null, numpy -> Python: the sweep's summaries do the same
from ..sweep import close_client, local_client
from .figures import FIGURE_CLASSES as PAPER_FIGURES, Figure, _axes
from .fig4_long import Fig4Long
from .phi_star import PhiStar
from .runs import CAMPAIGNS, FIG_RUNS, FIGURES, ensure_runs, existing_runs
from .stripe_map import StripeMap
from .tables import read_table, write_table

#: Every target: the paper's figures and the searches.
FIGURE_CLASSES: dict[str, type[Figure]] = {**PAPER_FIGURES, PhiStar.name: PhiStar, Fig4Long.name: Fig4Long,
                                               StripeMap.name: StripeMap}

log = logging.getLogger(__name__)


def make_figure(name: str, runs: dict[str, list[Path]], figures_dir: Path, quick: bool = False,
                replot: bool = False) -> Path:
    """Analyse ``runs`` into ``figures_dir/name/*.csv`` + ``summary.json`` and draw ``name.png`` from the CSVs."""
    cls = FIGURE_CLASSES[name]
    fig = cls(runs, quick)
    fig.out_dir = figures_dir / name
    fig.out_dir.mkdir(parents=True, exist_ok=True)
    if not replot:
        tables, summary = fig.collect()
        for stale in fig.out_dir.glob("*.csv"):
            stale.unlink()
        for tname, cols in tables.items():
            write_table(fig.out_dir / f"{tname}.csv", cols)
        summary = dict(summary, figure=name, quick=bool(quick))
        (fig.out_dir / "summary.json").write_text(json.dumps(jsonable(summary), indent=1) + "\n")
    tables = {p.stem: read_table(p) for p in sorted(fig.out_dir.glob("*.csv"))}
    if not tables:
        raise SceneError(f"{fig.out_dir}: no CSV tables to plot (run without --replot first)")
    nrows, ncols = fig.panels
    mfig = _axes(nrows, ncols)
    fig.draw(tables, mfig)
    mfig[0].suptitle(cls.title + ("  [--quick: N = 80, 12 cycles]" if quick else ""), fontsize=9)
    out = fig.out_dir / f"{name}.png"
    mfig[0].savefig(out, dpi=110)
    return out


def reproduce(figs: list[str], out: str | os.PathLike = "runs/reproduce", figures: str | os.PathLike = "renders",
              quick: bool = False, workers: int = 2, replot: bool = False, run: bool = True,
              report: Callable[[str], None] | None = None) -> list[Path]:
    """Run (or continue, or skip) what ``figs`` need, then write their CSVs, summaries and PNGs.

    Args:
        figs: figure names (``FIGURES``, ``CAMPAIGNS``) or ``["all"]`` (the figures, not the campaigns).
        out: folder of the run files (per figure sub-folders).
        figures: folder of the figure outputs (``<figures>/<fig>/``).
        quick: small systems and few cycles (``QUICK_N``, ``QUICK_CYCLES``).
        workers: Dask local-cluster workers for the series.
        replot: only redraw the PNGs from the CSVs already written.
        run: False: analyse the run files that exist now (unfinished ones at the cycles reached), run nothing.

    Returns:
        the PNG files written.
    """
    names = list(FIGURES) if figs == ["all"] or "all" in figs else list(dict.fromkeys(figs))
    bad = [f for f in names if f not in FIGURE_CLASSES]
    if bad:
        raise SceneError(f"figure {bad[0]!r}: unknown; allowed are {', '.join(FIGURES + CAMPAIGNS)} or all")
    if not isinstance(workers, int) or workers < 1:
        raise SceneError(f"--workers = {workers!r}: must be an integer >= 1")
    out, figures = Path(out), Path(figures)
    report = report or (lambda msg: log.info(msg))
    pngs = []
    client = None
    try:
        for name in names:
            if replot:
                runs = {}
            elif not run:
                runs = existing_runs(FIG_RUNS[name], out, quick)
            else:
                specs = FIG_RUNS[name]
                if client is None and any(s.settings for s in specs):
                    # one cluster for every series of this invocation (workers keep their compiled kernels)
                    client = local_client(workers)
                report(f"{name}: runs in {out}")
                runs = ensure_runs(specs, out, quick, workers, client, strict=name not in CAMPAIGNS)
            png = make_figure(name, runs, figures, quick=quick, replot=replot)
            report(f"{name}: wrote {png}")
            pngs.append(png)
    finally:
        if client is not None:
            close_client(client)
    return pngs
