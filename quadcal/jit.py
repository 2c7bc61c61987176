"""Compiled kernels: numba's `njit` with the project's settings.

The 1 kHz loop's arithmetic on 3- to 30-element arrays costs far more in numpy's per-call overhead than in
flops; a kernel compiled once does a stage's whole arithmetic in one call. Settings: cached on disk next to the
source (the first run on a checkout compiles, later runs load), no fastmath (IEEE results, NaN propagates),
the GIL held (a kernel takes microseconds; releasing it would hand the recorder thread a slice of the tick).
Kernels take and fill float64/bool/intp arrays only; callers keep objects and validation in Python.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar, cast

from numba import njit as _numba_njit

F = TypeVar("F", bound=Callable)


def njit(fn: F) -> F:
    """Compile `fn` in nopython mode, cached on disk."""
    return cast(F, _numba_njit(cache=True)(fn))  # the Dispatcher is called with fn's arguments, returns its result
