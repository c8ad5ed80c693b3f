"""Command-line conventions: --version, python -m taichi_gran, help on every positional argument,
progress as a bar only on a terminal (log lines otherwise), logging instead of prints."""
import argparse
import io
import logging
import subprocess
import sys

import pytest
import yaml

from taichi_gran.cli import build_parser, main
from taichi_gran.progress import LOG_EVERY, Progress

SMALL = {"name": "cli_small", "system": {"n": 60, "phi": 0.80, "seed": 2}, "output": {"cycles": 2}}


def test_version_names_package_taichi_and_backend_without_initialising_taichi(monkeypatch, capsys):
    import taichi

    from taichi_gran import __version__

    def refuse(*a, **k):
        raise AssertionError("--version must not initialise Taichi")

    monkeypatch.setattr(taichi, "init", refuse)
    monkeypatch.setattr("taichi_gran._taichi.ensure_init", refuse)
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"taichi-gran {__version__} ")
    assert f"Taichi {'.'.join(str(v) for v in taichi.__version__)}" in out and "backend: " in out


def test_python_m_taichi_gran():
    res = subprocess.run([sys.executable, "-m", "taichi_gran", "--help"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith("usage: taichi-gran")
    for command in ("run", "resume", "analyze", "plot", "render", "sweep", "scenes", "export"):
        assert command in res.stdout


def test_every_positional_argument_has_help():
    parser = build_parser()
    subparsers = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    missing = [f"{name} {action.dest}" for name, sub in subparsers.choices.items() for action in sub._actions
               if not action.option_strings and not action.help]
    assert missing == []


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_logs_every_five_percent_when_not_a_terminal(caplog):
    caplog.set_level(logging.INFO, logger="taichi_gran.progress")
    bar = Progress(200, stream=io.StringIO(), label="run.h5")
    assert not bar.uses_bar
    for _ in range(200):
        bar.update(1)
    bar.close()
    lines = [r.getMessage() for r in caplog.records if r.name == "taichi_gran.progress"]
    assert len(lines) == round(1 / LOG_EVERY)
    assert lines[0].startswith("run.h5:   5%, 10/200 cycles") and lines[-1].startswith("run.h5: 100%, 200/200 cycles")
    assert all("\r" not in line for line in lines)


def test_progress_coarse_updates_log_once_per_update(caplog):
    caplog.set_level(logging.INFO, logger="taichi_gran.progress")
    bar = Progress(3, stream=io.StringIO())
    for _ in range(3):
        bar.update(1)
    assert [r.getMessage().split(",")[0] for r in caplog.records] == ["run:  33%", "run:  67%", "run: 100%"]


def test_progress_is_a_bar_on_a_terminal(caplog):
    caplog.set_level(logging.INFO, logger="taichi_gran.progress")
    term = _Terminal()
    bar = Progress(10, stream=term)
    assert bar.uses_bar
    for _ in range(10):
        bar.update(1)
    bar.close()
    assert "10/10 cycles" in term.getvalue() and "\r" in term.getvalue()
    assert not caplog.records


def test_run_without_a_terminal_writes_log_lines_not_a_bar(tmp_path, capsys):
    scene = tmp_path / "cli_small.yaml"
    scene.write_text(yaml.safe_dump(SMALL))
    assert main(["run", str(scene), "--out", str(tmp_path)]) == 0
    err = capsys.readouterr().err
    assert "\r" not in err
    assert "taichi-gran: " + str(tmp_path / "cli_small.h5") + ":  50%, 1/2 cycles" in err
    assert "100%, 2/2 cycles" in err


def test_render_logs_instead_of_printing(tmp_path, capsys, caplog):
    from taichi_gran import Scene, Simulation
    from taichi_gran.render import render_run

    run = Simulation(Scene.from_dict(dict(SMALL, output={"cycles": 1}))).run(out=tmp_path / "r.h5")
    caplog.set_level(logging.INFO, logger="taichi_gran.render")
    files = render_run(run, frames="-1", out_dir=tmp_path / "frames", size=64, progress=True)
    assert capsys.readouterr().out == ""
    assert [r.getMessage() for r in caplog.records if r.name == "taichi_gran.render"] == [f"wrote {files[0]}"]


def test_the_scene_key_reference_is_the_schema():
    """docs/scene-keys.md is generated from the schema (python -m taichi_gran.scene --markdown):
    every key of every section is in it with its default, and the committed file is up to date."""
    from pathlib import Path

    from taichi_gran.scene import SECTIONS, scene_keys_markdown

    text = scene_keys_markdown()
    committed = (Path(__file__).parents[1] / "docs" / "scene-keys.md").read_text()
    assert committed == text, "docs/scene-keys.md is stale: python -m taichi_gran.scene --markdown > docs/scene-keys.md"
    for sec, schema in SECTIONS.items():
        assert f"## `{sec}`" in text
        for name in schema:
            assert f"| `{name}` |" in text, (sec, name)
    assert "| `dt` | a number | `0.001` | T | > 0 |" in text


def test_help_shows_the_defaults(capsys):
    import pytest as _pytest

    from taichi_gran.cli import main as _main

    with _pytest.raises(SystemExit):
        _main(["render", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "pixels of the longer box side (default: 1000)" in out and "(default: species)" in out
    assert "(default: None)" not in out and "(default: False)" not in out


def test_progress_is_shown_in_a_script_without_logging_configured():
    """Simulation.run(progress=True) in a plain script (or Jupyter, where stderr is no terminal)
    shows its progress lines although nobody configured logging."""
    import subprocess
    import sys

    code = ("from taichi_gran import Scene, Simulation\n"
            "Simulation(Scene.from_dict({'name': 'p', 'system': {'n': 60, 'phi': 0.8, 'seed': 5},"
            " 'drive': {'omega': 62.83185307179586}})).run(cycles=4, progress=True)\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert "p: 100%, 4/4 cycles" in p.stderr, p.stderr
