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


def test_step_index_packs_the_integer_arrays_behind_a_header():
    from mr_isolation_env.sim.single_lane import step_index

    parts = [np.array([0, 3, 9]), np.array([5]), np.arange(4), np.array([], dtype=np.int64)]
    idx = step_index(*parts)
    assert idx.dtype == np.int64
    for i, part in enumerate(parts):  # header entry i .. i + 1 delimits part i
        assert idx[idx[i]:idx[i + 1]].tolist() == part.tolist()
    assert idx[len(parts)] == len(idx)


def test_borrowed_array_is_the_same_array_without_reference_counting():
    """A borrowed argument reads and writes the caller's memory through every kind of view
    (rows, slices, reshapes, dtype views), and the caller's array is intact afterwards."""
    from numba import njit

    from mr_isolation_env.borrow import borrowed

    @njit
    def fill_and_sum(buf, mat):
        b, m = borrowed(buf), borrowed(mat)
        rows = b[2:8].reshape((2, 3))
        for i in range(2):
            r = rows[i]
            for j in range(3):
                r[j] = 10.0 * i + j
        z = b[8:12].view(np.complex128)
        z[1] = 1.0 + 2.0j
        s = 0.0
        for i in range(m.shape[0]):
            row = m[i]
            s += row.sum()
        return s

    buf = np.zeros(12)
    mat = np.arange(12.0).reshape(3, 4)
    assert fill_and_sum(buf, mat) == mat.sum()
    assert buf[2:8].tolist() == [0.0, 1.0, 2.0, 10.0, 11.0, 12.0]
    assert buf[10:12].tolist() == [1.0, 2.0]
    for _ in range(1000):  # counts stay balanced: the arrays survive repeated calls
        fill_and_sum(buf, mat)
    assert mat.sum() == 66.0 and buf.flags.owndata


def test_borrowed_shaped_equals_reshape():
    """``borrowed_shaped`` gives the array ``reshape`` gives (values, shape, strides, the
    same memory), for the ranks and dtype views the fused step uses."""
    from numba import njit

    from mr_isolation_env.borrow import borrowed_shaped

    @njit
    def both(buf, n):
        a = borrowed_shaped(buf[2:14], (2, n))
        b = buf[2:14].reshape((2, n))
        c = borrowed_shaped(buf[0:24], (2, 3, 4))
        d = buf[0:24].reshape((2, 3, 4))
        z = borrowed_shaped(buf[0:12].view(np.complex128), (3, 2))
        a[1, 5] = -1.0  # writes reach the buffer
        return a.copy(), b.copy(), c.copy(), d.copy(), z.copy(), a.strides, b.strides, c.strides, d.strides

    buf = np.arange(24.0)
    a, b, c, d, z, sa, sb, sc, sd = both(buf, 6)
    assert a.shape == b.shape == (2, 6) and sa == sb
    assert c.shape == d.shape == (2, 3, 4) and sc == sd
    assert np.array_equal(a, b) and np.array_equal(c, d)
    assert np.array_equal(z, buf[0:12].view(np.complex128).reshape(3, 2))
    assert buf[13] == -1.0
