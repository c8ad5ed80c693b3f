"""Shipped scenes: package data read with importlib.resources, listed, copied, run by name,
also from a non-editable install in a fresh virtual environment."""
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import h5py
import pytest

from taichi_gran.cli import main
from taichi_gran.scene import Scene, SceneError
from taichi_gran.shipped_scenes import copy_scene, describe, resolve_scene_path, shipped_scenes

REPO = Path(__file__).resolve().parents[1]
SCENES = REPO / "scenes"


def test_every_yaml_in_scenes_is_shipped():
    assert list(shipped_scenes()) == sorted(p.stem for p in SCENES.glob("*.yaml"))
    assert "quickstart" in shipped_scenes()


def test_scenes_lists_one_line_each_from_the_first_comment(capsys):
    assert main(["scenes"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(list(SCENES.glob("*.yaml")))
    quick = next(line for line in lines if line.startswith("quickstart "))
    first = (SCENES / "quickstart.yaml").read_text().splitlines()[0]
    assert quick.split(None, 1)[1] == first.lstrip("# ").strip()
    assert describe(shipped_scenes()["quickstart"]) == first.lstrip("# ").strip()


def test_resolve_name_and_a_path_that_exists_wins(tmp_path, monkeypatch):
    assert resolve_scene_path("quickstart").read_text() == (SCENES / "quickstart.yaml").read_text()
    assert resolve_scene_path("quickstart.yaml") == resolve_scene_path("quickstart")
    monkeypatch.chdir(tmp_path)
    Path("quickstart.yaml").mkdir()  # a folder of that name is not a scene file
    assert resolve_scene_path("quickstart.yaml") == resolve_scene_path("quickstart") != Path("quickstart.yaml")
    Path("quickstart").write_text("name: mine\n")
    assert resolve_scene_path("quickstart") == Path("quickstart")
    Path("mine").mkdir()
    with pytest.raises(SceneError, match="mine: cannot read scene file"):
        Scene.from_yaml(resolve_scene_path("mine"))
    with pytest.raises(SceneError, match="no shipped scene of that name; shipped scenes: .*quickstart"):
        resolve_scene_path("no_such_scene")


def test_scenes_copy(tmp_path, capsys):
    assert main(["scenes", "copy", "quickstart", str(tmp_path / "mine")]) == 0
    out = tmp_path / "mine" / "quickstart.yaml"
    assert out.read_bytes() == (SCENES / "quickstart.yaml").read_bytes()
    assert f"wrote {out}" in capsys.readouterr().err
    assert main(["scenes", "copy", "quickstart", str(tmp_path / "mine")]) == 2
    assert "exists already; pass --overwrite" in capsys.readouterr().err
    assert main(["scenes", "copy", "quickstart", str(tmp_path / "mine"), "--overwrite"]) == 0
    assert main(["scenes", "copy", "nope"]) == 2
    assert "scene 'nope': no such file, and no shipped scene" in capsys.readouterr().err
    assert main(["scenes", "copy"]) == 2
    assert "give the NAME" in capsys.readouterr().err
    assert copy_scene("quickstart.yaml", tmp_path, overwrite=True) == tmp_path / "quickstart.yaml"


def test_run_a_shipped_scene_by_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["run", "quickstart", "--cycles", "0", "--out", "out", "--quiet"]) == 0
    with h5py.File(tmp_path / "out" / "quickstart.h5") as h:
        assert h.attrs["status"] == "complete"
        assert h["particles/all/position/value"].shape == (1, 400, 2)


def _can_build_wheels_offline() -> bool:
    try:
        import setuptools
    except ImportError:
        return False
    try:
        import wheel  # noqa: F401  (setuptools < 70.1 needs it for bdist_wheel)
        return True
    except ImportError:
        major, minor = (int(v) for v in setuptools.__version__.split(".")[:2])
        return (major, minor) >= (70, 1)


@pytest.mark.slow
@pytest.mark.skipif(not _can_build_wheels_offline(), reason="needs setuptools >= 70.1 or the wheel package "
                                                             "(the test extra installs it) to build offline")
def test_non_editable_install_runs_a_shipped_scene_elsewhere(tmp_path):
    """Build a wheel (offline, no build isolation), install it with --no-deps into a fresh venv
    that sees this environment's dependencies, and run a shipped scene by name from another folder."""
    src = tmp_path / "src"
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for name in ("taichi_gran", "scenes"):
        shutil.copytree(REPO / name, src / name, ignore=ignore)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / name, src / name)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "PIP_REQUIRE_VIRTUALENV")}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"

    def check(cmd, **kw):
        res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300, **kw)
        assert res.returncode == 0, f"{cmd}\n{res.stdout}\n{res.stderr}"
        return res

    check([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index",
           "-w", str(tmp_path / "dist"), str(src)], cwd=tmp_path)
    (whl,) = (tmp_path / "dist").glob("taichi_gran-*.whl")
    names = zipfile.ZipFile(whl).namelist()
    assert {f"taichi_gran/scenes/{p.name}" for p in SCENES.glob("*.yaml")} <= set(names)
    assert "taichi_gran/py.typed" in names

    venv = tmp_path / "venv"
    check([sys.executable, "-m", "venv", "--without-pip", str(venv)])
    py = venv / "bin" / "python"
    site = Path(check([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"]).stdout.strip())
    # the dependencies (and pip) from this environment, after the new venv's own site-packages;
    # a path line in a .pth file does not run that folder's .pth files (this checkout's editable hook)
    (site / "deps_from_test_env.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    check([str(py), "-m", "pip", "install", "--no-deps", "--no-index", str(whl)])

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    where = check([str(py), "-c", "import taichi_gran.scenes as s; print(s.__file__)"], cwd=elsewhere).stdout
    assert Path(where.strip()).is_relative_to(venv)
    listing = check([str(venv / "bin" / "taichi-gran"), "scenes"], cwd=elsewhere).stdout
    assert listing.startswith("quickstart ") or "\nquickstart " in listing
    check([str(venv / "bin" / "taichi-gran"), "run", "quickstart", "--cycles", "1", "--out", "out", "--quiet"],
          cwd=elsewhere)
    with h5py.File(elsewhere / "out" / "quickstart.h5") as h:
        assert h.attrs["status"] == "complete"
        assert list(h["particles/all/position/step"][...]) == [0, 1000]
    version = check([str(py), "-m", "taichi_gran", "--version"], cwd=elsewhere).stdout
    assert version.startswith("taichi-gran ") and "Taichi 1." in version
