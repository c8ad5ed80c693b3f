"""The shipped scene files, installed as the package data of ``taichi_gran.scenes``.

This folder is the one copy of the scenes: ``pyproject.toml`` maps it to the package
``taichi_gran.scenes``, and :mod:`taichi_gran.shipped_scenes` lists and reads every
``*.yaml`` file here with :mod:`importlib.resources`.
"""
