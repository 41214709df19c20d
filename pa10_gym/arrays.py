"""One helper for the plain-data classes of this package: map a function over their array fields."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import TypeVar

import numpy as np

__all__ = ["map_arrays"]

T = TypeVar("T")


def map_arrays(fn: Callable[..., np.ndarray], first: T, *others: T) -> T:
    """``fn`` applied field by field to dataclasses of arrays (nested dataclasses and dicts included).

    ``map_arrays(f, a, b)`` is ``type(a)(x=f(a.x, b.x), y=f(a.y, b.y), ...)`` over the fields
    that the constructor takes (``init=True``); fields that are dataclasses or dicts are mapped
    recursively, so a whole :class:`~pa10_gym.simulation.Transition` can be indexed, stacked or merged
    in one call.

    Args:
        fn: function of one array per object, returning the new array.
        first: a dataclass instance (or a dict of arrays, or an array).
        *others: more objects of the same structure as ``first``.

    Returns:
        An object of ``first``'s type with the mapped fields.
    """
    if dataclasses.is_dataclass(first) and not isinstance(first, type):
        values = {
            f.name: map_arrays(fn, getattr(first, f.name), *(getattr(o, f.name) for o in others))
            for f in dataclasses.fields(first)
            if f.init
        }
        return type(first)(**values)
    if isinstance(first, dict):
        return {key: map_arrays(fn, value, *(o[key] for o in others)) for key, value in first.items()}  # type: ignore[return-value]
    return fn(first, *others)
