"""One home for each concept (issue 19, item 15): no second name of a module, one resolver of the
shipped scenes, one log-spaced frame picker, one local Dask cluster, no import circle."""
import importlib.machinery

import taichi_gran


def test_the_storage_alias_of_runfile_is_gone():
    # (looked up in the package itself: an editable install of another checkout could still supply it)
    assert importlib.machinery.PathFinder.find_spec("taichi_gran.storage", taichi_gran.__path__) is None
