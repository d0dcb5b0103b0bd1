"""Fewer garbage collections while a compiler stage runs: ``@fewer_collections``.

A stage of a large model builds hundreds of thousands of small objects (parse trees, IR records,
sympy expressions) that stay alive until the stage ends, and almost none of them is cyclic
garbage.  With CPython's default threshold (a young-generation collection every 700
allocations) the collector then spends as long re-scanning those survivors as the stage spends
on its work: parsing the 10000-cell chain of the benchmarks took twice as long with it.  Like
mypy, bgc raises the threshold of the young generation while a stage runs and restores the
previous thresholds afterwards; the collector stays enabled, so cyclic garbage is still freed.
"""

from __future__ import annotations

import functools
import gc
from collections.abc import Callable
from typing import TypeVar

__all__ = ["fewer_collections", "YOUNG_THRESHOLD"]

#: allocations between young-generation collections while a stage runs (CPython's default: 700)
YOUNG_THRESHOLD = 100_000

F = TypeVar("F", bound=Callable)


def fewer_collections(function: F) -> F:
    """Run ``function`` with the young-generation threshold raised to ``YOUNG_THRESHOLD``."""

    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        previous = gc.get_threshold()
        if previous[0] >= YOUNG_THRESHOLD or previous[0] == 0:  # already raised (nested stage) or collector off
            return function(*args, **kwargs)
        gc.set_threshold(YOUNG_THRESHOLD, *previous[1:])
        try:
            return function(*args, **kwargs)
        finally:
            gc.set_threshold(*previous)

    return wrapper  # type: ignore[return-value]
