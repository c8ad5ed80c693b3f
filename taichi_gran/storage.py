"""The former name of :mod:`taichi_gran.runfile` (run files: writer, reader), kept for existing imports.

New code imports from :mod:`taichi_gran.runfile`. To replace a function the writer calls (a test's
``free_bytes``), patch it in :mod:`taichi_gran.runfile.writer`: the names here are the same objects
under a second name, not the module the writer looks them up in.
"""
from .runfile import *  # noqa: F401,F403
from .runfile import __all__  # noqa: F401
