"""One home for each concept (issue 19, item 15): no second name of a module, one resolver of the
shipped scenes, one log-spaced frame picker, one local Dask cluster, no import circle."""
import importlib.machinery

import taichi_gran


def test_the_storage_alias_of_runfile_is_gone():
    # (looked up in the package itself: an editable install of another checkout could still supply it)
    assert importlib.machinery.PathFinder.find_spec("taichi_gran.storage", taichi_gran.__path__) is None


def test_one_resolver_of_shipped_scenes(tmp_path, monkeypatch):
    from taichi_gran import shipped_scenes
    from taichi_gran.reproduce import runs

    monkeypatch.chdir(tmp_path)
    (tmp_path / "quickstart.yaml").write_text("name: not_the_shipped_one\n")
    shipped = shipped_scenes.shipped_scene_path("quickstart")
    assert shipped != tmp_path / "quickstart.yaml" and runs.shipped_scene("quickstart")["name"] == "quickstart"
    assert shipped_scenes.resolve_scene_path("quickstart").resolve() == tmp_path / "quickstart.yaml"  # (the copy)
    calls = []
    monkeypatch.setattr(shipped_scenes, "shipped_scene_path", lambda name: calls.append(name) or shipped)
    runs.shipped_scene("anything")
    shipped_scenes.resolve_scene_path("anything_else")
    assert calls == ["anything", "anything_else"]  # both go through the one function


def test_one_log_spaced_picker_with_the_old_values():
    import math

    import numpy as np

    from taichi_gran import log_spacing
    from taichi_gran.analysis import pipeline
    from taichi_gran.reproduce import tables

    for n in (1, 2, 5, 11, 12, 100, 1001, 123457):
        old_table = (np.arange(n) if n <= 11 else np.unique(np.concatenate([
            np.arange(11), np.round(np.logspace(1, math.log10(n - 1), int(20 * math.log10(n - 1)))).astype(int),
            [n - 1]])))
        np.testing.assert_array_equal(tables.log_indices(n), old_table)
        for count in (1, 8, 40):
            old = np.unique(np.round(np.geomspace(1, n, num=min(count, n))).astype(int) - 1)
            assert pipeline._log_frames(n, count) == old.tolist()
    assert tables.log_indices is log_spacing.log_indices
    assert pipeline.log_spaced is log_spacing.log_spaced


def test_reproduce_uses_the_sweeps_local_cluster(monkeypatch, tmp_path):
    """reproduce's series run on the sweep's local cluster (its workers note signals, as a sweep's do)."""
    from taichi_gran.reproduce import driver

    made = []

    class Stop(Exception):
        pass

    def fake_local_client(n):
        made.append(n)
        raise Stop

    monkeypatch.setattr(driver, "local_client", fake_local_client)
    import pytest

    with pytest.raises(Stop):
        driver.reproduce(["fig4"], out=tmp_path / "runs", figures=tmp_path / "figs", quick=True, workers=2)
    assert made == [2]


def test_order_does_not_import_the_pipeline():
    """analysis.order is a building block of analysis.pipeline, never the other way round (the scan over
    runs, which needs the pipeline, is analysis.scan)."""
    import ast
    from pathlib import Path

    import taichi_gran.analysis.order as order

    tree = ast.parse(Path(order.__file__).read_text())
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert "pipeline" not in imported and not any("pipeline" in (m or "") for m in imported)
    from taichi_gran.analysis import OrderParameterScan
    from taichi_gran.analysis.scan import OrderParameterScan as direct

    assert OrderParameterScan is direct
