"""The scene files that ship with the package, found by name.

The repository's top-level ``scenes/`` folder is installed as the package
``taichi_gran.scenes`` (``pyproject.toml``), and every ``*.yaml`` file in it is a shipped
scene named by its file stem (``quickstart`` for ``quickstart.yaml``). They are read with
:mod:`importlib.resources`, so they work the same from a checkout, an editable install and
a wheel installed anywhere.

A scene argument on the command line is a path first: :func:`resolve_scene_path` returns an
existing file as it is (``NAME.yaml`` for a bare ``NAME``: the copy ``scenes copy`` made), and
only otherwise looks for a shipped scene of that name.
"""
from __future__ import annotations

import atexit
import contextlib
import logging
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

from .scene import SceneError

if TYPE_CHECKING:  # importlib.resources.abc from Python 3.11 on, importlib.abc before
    from importlib.resources.abc import Traversable

__all__ = ["PACKAGE", "shipped_scenes", "describe", "resolve_scene_path", "shipped_scene_path", "copy_scene"]

#: The package whose data files are the shipped scenes.
PACKAGE = "taichi_gran.scenes"
_SUFFIX = ".yaml"
log = logging.getLogger(__name__)
# Keeps resources that had to be extracted to a temporary file (zip installs) until exit.
_extracted = contextlib.ExitStack()
atexit.register(_extracted.close)


def shipped_scenes() -> dict[str, Traversable]:
    """dict[str, Traversable]: every shipped scene, name (file stem) -> resource, sorted by name."""
    found = {r.name[: -len(_SUFFIX)]: r for r in resources.files(PACKAGE).iterdir()
             if r.is_file() and r.name.endswith(_SUFFIX)}
    return dict(sorted(found.items()))


def describe(resource: Traversable) -> str:
    """str: a scene's one-line description, its first comment line (without the ``#``); '' if none."""
    for line in resource.read_text(encoding="utf-8").splitlines():
        text = line.strip()
        if text.startswith("#"):
            return text.lstrip("#").strip()
        if text:
            return ""
    return ""


def _stem(name: str) -> str:
    return name[: -len(_SUFFIX)] if name.endswith(_SUFFIX) else name


def _lookup(name: str) -> Traversable:
    """The shipped scene ``name`` (``.yaml`` optional), or a SceneError listing the shipped names."""
    scenes = shipped_scenes()
    stem = _stem(name)
    if stem in scenes:
        return scenes[stem]
    raise SceneError(f"scene {name!r}: no such file, and no shipped scene of that name; shipped scenes: "
                     f"{', '.join(scenes) or '(none)'} ('taichi-gran scenes' describes them)")


def resolve_scene_path(arg: str | Path) -> Path:
    """The scene file a command-line argument names.

    Args:
        arg: a path to a scene file, or the name of a shipped scene (``quickstart`` or
            ``quickstart.yaml``). A file that exists wins over a shipped scene of the same name,
            and so does ``NAME.yaml`` for a bare ``NAME`` (the file ``taichi-gran scenes copy NAME``
            wrote; a log line says it is used).

    Returns:
        Path: the file to read (a shipped scene's installed file; extracted to a temporary
        file that lives until the process exits if the package is not on a file system).

    Raises:
        SceneError: ``arg`` is neither an existing file nor a shipped scene's name.
    """
    path = Path(arg)
    if path.is_file():
        return path
    local = path.with_name(path.name + _SUFFIX)
    if not path.suffix and local.is_file():
        # `scenes copy quickstart` then `run quickstart`: the copy, edited or not, is what is meant
        if path.name in shipped_scenes():
            log.info("%s: using the file %s here, not the shipped scene of that name", arg, local)
        return local
    if path.exists() and _stem(str(arg)) not in shipped_scenes():
        return path  # a folder, say: reading it gives the error that names it
    return shipped_scene_path(str(arg))


def shipped_scene_path(name: str) -> Path:
    """The installed file of the shipped scene ``name`` (``.yaml`` optional), never a file of that name
    in the working folder (what ``reproduce`` runs; :func:`resolve_scene_path` for a command line).

    Returns:
        Path: the file (extracted to a temporary file that lives until the process exits if the
        package is not on a file system).

    Raises:
        SceneError: no shipped scene of that name (the message lists them).
    """
    resource = _lookup(name)
    if isinstance(resource, Path):
        return resource
    return _extracted.enter_context(resources.as_file(resource))


def copy_scene(name: str, directory: str | Path = ".", overwrite: bool = False) -> Path:
    """Write the shipped scene ``name`` into ``directory`` for editing.

    Args:
        name: a shipped scene's name (``.yaml`` optional).
        directory: destination folder (created if missing).
        overwrite: replace an existing file of the same name.

    Returns:
        Path: the written file, ``directory/<name>.yaml``.

    Raises:
        SceneError: no shipped scene of that name.
        FileExistsError: the file exists and ``overwrite`` is False.
    """
    resource = _lookup(name)
    out = Path(directory) / resource.name
    if out.exists() and not overwrite:
        raise FileExistsError(f"{out}: exists already; pass --overwrite to replace it")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(resource.read_text(encoding="utf-8"), encoding="utf-8")
    return out
