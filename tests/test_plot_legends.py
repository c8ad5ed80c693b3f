"""Plot legends name the scene parameters that differ between the runs plotted."""
import pytest

from taichi_gran import Scene, Simulation
from taichi_gran import analysis as an
from taichi_gran import plots

BASE = {"system": {"n": 60, "phi": 0.80, "seed": 1}, "output": {"cycles": 3}}


def make_run(path, **sections):
    data = {"name": path.stem, **{k: dict(v) for k, v in BASE.items()}}
    for section, values in sections.items():
        data.setdefault(section, {}).update(values)
    return Simulation(Scene.from_dict(data)).run(out=path)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("legends")
    return {"F200": make_run(d / "F200.h5", drive={"F0": 200.0}),
            "F50": make_run(d / "F50.h5", drive={"F0": 50.0}),
            "F50_mu": make_run(d / "F50_mu.h5", drive={"F0": 50.0}, contact={"mu": 0.5},
                               output={"cycles": 3, "checkpoint": False})}


def legend_texts(monkeypatch, draw):
    """Draw a figure and return its legend entries (the PNG is not written)."""
    seen = {}
    monkeypatch.setattr(plots, "_save", lambda fig, out, dpi=120: seen.setdefault("fig", fig) and str(out))
    draw()
    return [t.get_text() for t in seen["fig"].axes[0].get_legend().get_texts()]


def test_differing_parameters_compare_resolved_scenes(runs):
    read = {k: an.read_run(p, load_frames=False) for k, p in runs.items()}
    assert plots.differing_parameters([read["F200"], read["F50"]]) == ["drive.F0"]
    # output.* (here checkpoint) and the run name never count
    assert plots.differing_parameters([read["F50"], read["F50_mu"]]) == ["contact.mu"]
    assert plots.differing_parameters([read["F200"], read["F50_mu"]]) == ["contact.mu", "drive.F0"]
    assert plots.differing_parameters([read["F50"]]) == []


def test_activity_legend_names_f0_when_only_f0_differs(runs, monkeypatch):
    texts = legend_texts(monkeypatch, lambda: plots.fig5_activity([runs["F200"], runs["F50"]], "unused.png"))
    phi = an.read_run(runs["F200"], load_frames=False).phi
    assert texts == [rf"$\phi = {phi:.3f}$, $F_0 = 200$", rf"$\phi = {phi:.3f}$, $F_0 = 50$"]


def test_msd_legend_adds_the_other_differing_keys(runs, monkeypatch):
    texts = legend_texts(monkeypatch, lambda: plots.fig4a_msd([runs["F200"], runs["F50_mu"]], "unused.png"))
    assert texts == [r"$F_0 = 200$, $\mu = 0$", r"$F_0 = 50$, $\mu = 0.5$"]
    texts = legend_texts(monkeypatch, lambda: plots.fig4a_msd([runs["F200"], runs["F50"]], "unused.png"))
    assert texts == [r"$F_0 = 200$", r"$F_0 = 50$"]


def test_explicit_labels_win(runs, monkeypatch):
    texts = legend_texts(monkeypatch, lambda: plots.fig5_activity([runs["F200"], runs["F50"]], "unused.png",
                                                                  labels=["a", "b"]))
    assert texts == ["a", "b"]


def test_parameter_formatting():
    assert plots._format_parameter("system.seed", 3) == "seed = 3"
    assert plots._format_parameter("species.small.drag", 50.0) == "small drag = 50"
    assert plots._format_parameter("system.box", [10.0, 12.5]) == "system.box = (10, 12.5)"
    assert plots._format_parameter("contact.mu", 0.25) == r"$\mu = 0.25$"
