"""Several arrays carved out of one contiguous float64 buffer.

A compiled call costs about 55 ns per array argument; passing one buffer and its offsets
instead of a dozen arrays is what makes the single env's fused step
(:mod:`.single_lane`) cheap to call. The Python side keeps ordinary NumPy views.
"""

from __future__ import annotations

from math import prod

import numpy as np


class Arena:
    """Named arrays (float64 or complex128) as views of one float64 ``buffer``.

    ``specs``: (name, shape, dtype) in order; ``offsets[i]:offsets[i+1]`` is the i-th
    array's slice of ``buffer`` (a complex array takes two floats per entry).
    """

    def __init__(self, specs: list[tuple[str, tuple[int, ...], type]]) -> None:
        sizes = []
        for name, shape, dtype in specs:
            if np.dtype(dtype) not in (np.dtype(np.float64), np.dtype(np.complex128)):
                raise TypeError(f"arena array {name!r}: dtype must be float64 or complex128")
            sizes.append(prod(shape) * np.dtype(dtype).itemsize // 8)
        self.specs = [(name, tuple(shape), np.dtype(dtype)) for name, shape, dtype in specs]
        self.offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self.buffer = np.zeros(int(self.offsets[-1]))
        self._make_views()

    def _make_views(self) -> None:
        self.views: dict[str, np.ndarray] = {}
        for i, (name, shape, dtype) in enumerate(self.specs):
            a, b = self.offsets[i], self.offsets[i + 1]
            self.views[name] = self.buffer[a:b].view(dtype).reshape(shape)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.views[name]

    # copies and pickles keep the views on the (copied) buffer: hold views only via the arena
    def __getstate__(self) -> dict:
        return {"specs": self.specs, "offsets": self.offsets, "buffer": self.buffer}

    def __setstate__(self, state: dict) -> None:
        self.specs, self.offsets, self.buffer = state["specs"], state["offsets"], state["buffer"]
        self._make_views()
