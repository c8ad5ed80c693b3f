"""`taichi-gran reproduce`: the whole pipeline for every figure on small systems, and its helpers."""
import json
import os

import numpy as np
import pytest

from taichi_gran import reproduce as R


def test_fit_slope_and_local_slope_recover_a_power_law():
    m = np.arange(1, 500, dtype=float)
    y = 3e-4 * m**1.3
    assert R.fit_slope(m, y, 10, 300) == pytest.approx(1.3, rel=1e-12)
    assert np.nanmax(np.abs(R.local_slope(m, y)[1:-1] - 1.3)) < 1e-10
    assert np.isnan(R.fit_slope(m, y, 600, 900))  # no points in range


def test_log_indices_cover_the_ends_without_repeats():
    idx = R.log_indices(10001)
    assert idx[0] == 0 and idx[-1] == 10000 and np.all(np.diff(idx) > 0)
    assert set(range(11)) <= set(idx.tolist())
    assert len(idx) < 120


def test_table_round_trip(tmp_path):
    cols = {"n": np.arange(4), "A": [1.0, 0.5, np.nan, 1e-9]}
    back = R.read_table(R.write_table(tmp_path / "t.csv", cols))
    np.testing.assert_array_equal(back["n"], [0, 1, 2, 3])
    np.testing.assert_allclose(back["A"], [1.0, 0.5, np.nan, 1e-9], rtol=1e-9)


def test_unknown_figure_is_refused(tmp_path):
    from taichi_gran.scene import SceneError

    with pytest.raises(SceneError, match="figure 'fig11'.*allowed are fig2"):
        R.reproduce(["fig11"], out=tmp_path, figures=tmp_path)


def test_stripe_map_carries_the_rows_of_runs_not_here(tmp_path):
    """The committed stripe_map.csv outlives the run files: a row is carried when its run is in the run table and
    was not read now, takes missing coordinates from that run's scene, and is dropped (with the reason) when the
    table no longer has its run; a --quick table is never carried."""
    from taichi_gran.reproduce.stripe_map import carried_rows, point_key

    runs = {spec.folder: R.run_paths(spec, tmp_path, False)[1] for spec in R.FIG_RUNS["stripe-map"]}
    mu03 = runs["stripe_map/best_mu03"][0][2]
    base = runs["stripe_map/omega_16pi"][-1][2]  # omega = 16 pi, F0 = 250, phi = 0.80, seed 1
    table = {"series": ["best_mu03", "omega_16pi", "omega_16pi"], "file": [mu03.name, base.name, "gone.h5"],
             "Q2": [0.1, 0.2, 0.3], "N": [2500] * 3, "Lx": [60.3] * 3, "Ly": [60.3] * 3}
    R.write_table(tmp_path / "stripe_map.csv", table)
    (tmp_path / "summary.json").write_text(json.dumps({"quick": False}))
    rows, dropped = carried_rows(tmp_path / "stripe_map.csv", {("omega_16pi", base.name)}, quick=False)
    assert [r["file"] for r in rows] == [mu03.name] and rows[0]["source"] == "earlier table"
    assert rows[0]["mu"] == 0.3 and rows[0]["F0"] == 250 and rows[0]["Q2"] == pytest.approx(0.1)
    assert dropped == ["omega_16pi/gone.h5: not in the run table"]
    # the carried point differs from the mu = 1 point only by mu
    rows1, _ = carried_rows(tmp_path / "stripe_map.csv", set(), quick=False)
    k03, k1 = point_key(rows1[0]), point_key(rows1[1])
    assert [a == b for a, b in zip(k03, k1)].count(False) == 1
    assert carried_rows(tmp_path / "stripe_map.csv", set(), quick=True) == ([], [])
    (tmp_path / "summary.json").write_text(json.dumps({"quick": True}))
    assert carried_rows(tmp_path / "stripe_map.csv", set(), quick=False) == ([], [])


@pytest.fixture(scope="module")
def quick_all(tmp_path_factory):
    base = tmp_path_factory.mktemp("reproduce")
    runs, figs = base / "runs", base / "figs"
    pngs = R.reproduce(["all"], out=runs, figures=figs, quick=True, workers=2)
    return runs, figs, pngs


@pytest.mark.slow  # (with the next: the quick_all fixture runs every quick figure, ~45 s)
def test_quick_pipeline_writes_every_figure(quick_all):
    runs, figs, pngs = quick_all
    assert [p.parent.name for p in pngs] == list(R.FIGURES)
    for p in pngs:
        assert p.stat().st_size > 10_000  # a real plot, not an empty canvas
        summary = json.loads((p.parent / "summary.json").read_text())
        assert summary["figure"] == p.parent.name and summary["quick"] is True
        assert list(p.parent.glob("*.csv"))
    # the Fig. 10 table has one row per run of the phi series, both seeds
    op = R.read_table(figs / "fig10" / "order_parameter.csv")
    assert len(op["phi"]) == 3 + 5 + 3 + 3 and set(op["seed"]) == {1.0, 2.0}
    # the Fig. 2 activity starts at A(0) = 1 by definition
    act = R.read_table(figs / "fig2" / "activity.csv")
    assert act["A"][0] == pytest.approx(1.0)
    assert (figs / "fig6" / "snapshots").is_dir() and list((figs / "fig6" / "snapshots").glob("frame_*.png"))


@pytest.mark.slow
def test_rerun_skips_finished_runs_and_replot_needs_no_runs(quick_all):
    runs, figs, _ = quick_all
    files = sorted(runs.rglob("*.h5"))
    before = {p: os.stat(p).st_mtime_ns for p in files}
    R.reproduce(["fig3", "fig9"], out=runs, figures=figs, quick=True, workers=1)
    assert {p: os.stat(p).st_mtime_ns for p in files} == before
    png = figs / "fig5" / "fig5.png"
    png.unlink()
    R.reproduce(["fig5"], out=runs / "nothing-here", figures=figs, quick=True, replot=True)
    assert png.exists()


@pytest.fixture(scope="module")
def quick_searches(tmp_path_factory):
    """The three searches on N = 80 disks for 12 cycles (the same run tables, sweeps and figures)."""
    base = tmp_path_factory.mktemp("searches")
    runs, figs = base / "runs", base / "figs"
    pngs = R.reproduce(list(R.CAMPAIGNS), out=runs, figures=figs, quick=True, workers=2)
    return runs, figs, pngs


@pytest.mark.slow  # (the fixture runs ~150 tiny runs, ~1 min)
def test_searches_classify_every_run_and_apply_their_own_rules(quick_searches):
    from taichi_gran.analysis.demixing import CLASSES
    from taichi_gran.reproduce.phi_star import ACTIVE_A, PLATEAU_SLOPE
    from taichi_gran.reproduce.stripe_map import FAILED, OVERLAP_LIMIT

    runs, figs, pngs = quick_searches
    assert sorted(p.parent.name for p in pngs) == sorted(R.CAMPAIGNS)
    # stripe map: a row per run that ran, a class each; every state point of the table once
    rows = R.read_table(figs / "stripe-map" / "stripe_map.csv")
    points = R.read_table(figs / "stripe-map" / "points.csv")
    n_runs = sum(len(R.run_paths(spec, runs, True)[1]) for spec in R.FIG_RUNS["stripe-map"])
    summary = json.loads((figs / "stripe-map" / "summary.json").read_text())
    assert len(rows["class"]) + len(summary["not_readable_now"]) == n_runs
    assert set(rows["class"]) <= set(CLASSES) | {OVERLAP_LIMIT, FAILED}
    stopped = rows["class"] == OVERLAP_LIMIT
    assert all("too soft" in st for st in rows["status"][stopped])
    # one point per scene of the run table up to its seed (counted from the scenes, not from the CSV's columns)
    scenes = {json.dumps({**sc.data, "name": None, "system": {**sc["system"], "seed": None},
                          "output": {**sc["output"], "file": None}}, sort_keys=True)
              for spec in R.FIG_RUNS["stripe-map"] for _, sc, _ in R.run_paths(spec, runs, True)[1]}
    assert len(points["class"]) == len(scenes)
    # phi*: one row per run, and the active flag is the documented rule applied to the row's own numbers
    scan = R.read_table(figs / "phi-star" / "scan.csv")
    n_phi = sum(len(R.run_paths(spec, runs, True)[1]) for spec in R.FIG_RUNS["phi-star"])
    assert len(scan["phi"]) == n_phi
    rule = (scan["A_late"] >= ACTIVE_A) & (scan["A_slope_last_decade"] > PLATEAU_SLOPE)
    np.testing.assert_array_equal(scan["active"].astype(bool), rule)
    # fig4-long: the rests of the passive tracers for every (F0, drag) of the table
    rest = json.loads((figs / "fig4-long" / "summary.json").read_text())["rest"]
    assert len(rest) == 2 * 3 and all(0 <= v["below_1pct"] <= v["below_10pct"] <= 1 for v in rest.values())
