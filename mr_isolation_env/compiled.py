"""Helpers for the numba-compiled kernels (serial and parallel builds of one source)."""

from __future__ import annotations

import types
from collections.abc import Callable

#: lanes from which the parallel builds are used
PARALLEL_MIN_LANES = 8


def renamed(f: Callable, name: str) -> Callable:
    """A copy of ``f`` under another name, so numba caches its two builds separately."""
    g = types.FunctionType(f.__code__, f.__globals__, name, f.__defaults__, f.__closure__)
    g.__qualname__ = name
    g.__doc__ = f.__doc__
    return g

#: LLVM fast-math flags of the output kernels' dot products: reassociation and FMA
#: contraction let them vectorise (results change at the rounding level only). No
#: 'nnan'/'ninf': the kernels test for non-finite values. Only for functions that call
#: no other compiled function: numba would compile the callees with these flags too.
FASTMATH = {"reassoc", "contract"}
