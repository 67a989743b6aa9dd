"""Borrowed arrays: views without reference counting inside compiled code.

Every view numba makes of an array (a slice, a row, a reshape) increments and later
decrements the parent's reference count with atomic instructions. In the single env's
fused step (:mod:`.single_lane`) the arena unpacking and the kernels' row views came to
about 100 such pairs per step, ~1.4 µs of a ~10 µs compiled step on the 2-core
development VM (perf: ``NRT_incref``/``NRT_decref`` 12 % of the step after the damper
functions stopped slicing, 30 % before; issue #22).

:func:`borrowed` returns the same array (same data pointer, shape, strides, type) with
no memory-manager record, so it and every view made of it are not counted. It is only
safe for an array that something else keeps alive for as long as the borrowed one is
used: here always an argument of the compiled function, which its caller holds for the
whole call. Never borrow an array created in the same function, and never return a
borrowed array to Python.
"""

from __future__ import annotations

from numba.core import cgutils, types
from numba.extending import intrinsic
from numba.np.arrayobj import make_array


@intrinsic
def borrowed(typingctx, arr):
    """``arr`` without its memory-manager record (see the module docstring); same type."""
    if not isinstance(arr, types.Array):
        return None

    def codegen(context, builder, sig, args):
        aryty = sig.args[0]
        src = make_array(aryty)(context, builder, value=args[0])
        out = make_array(aryty)(context, builder)
        out.meminfo = cgutils.get_null_value(out.meminfo.type)
        out.parent = cgutils.get_null_value(out.parent.type)
        out.nitems = src.nitems
        out.itemsize = src.itemsize
        out.data = src.data
        out.shape = src.shape
        out.strides = src.strides
        return out._getvalue()

    return arr(arr), codegen
