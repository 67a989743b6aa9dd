"""The one-buffer array arena behind the fused single-env step."""

import numpy as np
import pytest

from mr_isolation_env.sim.arena import Arena


def test_views_share_one_buffer_in_order():
    ar = Arena([("a", (2, 3), np.float64), ("q", (4,), np.complex128), ("b", (5,), np.float64)])
    assert ar.offsets.tolist() == [0, 6, 14, 19]
    ar["a"][1, 2] = 7.0
    ar["q"][3] = 1.0 - 2.0j
    ar["b"][:] = 3.0
    assert ar.buffer[5] == 7.0
    assert ar.buffer[12:14].tolist() == [1.0, -2.0]
    assert np.all(ar.buffer[14:] == 3.0)


def test_rejects_other_dtypes():
    with pytest.raises(TypeError, match="'i'"):
        Arena([("i", (3,), np.int64)])
