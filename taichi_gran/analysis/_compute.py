"""The pattern every analysis class follows, as freud's: parameters go to the constructor,
``compute(...)`` fills the results and returns ``self``, results are read-only properties.

A result read before ``compute()`` raises one clear :class:`~taichi_gran.errors.AnalysisError`
(``"<Class>: call compute() first"``): :func:`computed_property` says so once, for every class.
"""
from __future__ import annotations

import functools
from typing import Any, Callable

import numpy as np

from ..errors import AnalysisError


class Compute:
    """Base of the analysis classes: :func:`computed_property` results need a ``compute()`` first.

    A subclass's ``compute`` is wrapped (``__init_subclass__``, as freud's ``_Compute`` marks its
    computes) so that the results count as computed once it returns; a compute that raises leaves
    the results of an earlier one readable.
    """

    _called_compute = False

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        compute = cls.__dict__.get("compute")
        if compute is not None:
            @functools.wraps(compute)
            def marked(self, *args, **kw):
                result = compute(self, *args, **kw)
                self._called_compute = True
                return result

            cls.compute = marked


def computed_property(getter: Callable[[Any], Any]) -> property:
    """A read-only property of a :class:`Compute` result; before ``compute()`` it raises AnalysisError."""

    @functools.wraps(getter)
    def get(self):
        if not self._called_compute:
            raise AnalysisError(f"{type(self).__name__}: call compute() first")
        return getter(self)

    return property(get)


def read_only(a: Any) -> np.ndarray:
    """``a`` as an array that cannot be written (results are views the caller must not change)."""
    a = np.asarray(a)
    a.flags.writeable = False
    return a
