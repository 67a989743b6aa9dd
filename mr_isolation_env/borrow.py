"""Borrowed arrays: views without reference counting inside compiled code.

Every view numba makes of an array (a slice, a row, a reshape) increments and later
decrements the parent's reference count with atomic instructions. In the single env's
fused step (:mod:`.sim.single_lane`) the arena unpacking and the kernels' row views came to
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


@intrinsic
def borrowed_shaped(typingctx, arr, shape):
    """A 1-D C-contiguous ``arr`` seen as a C-contiguous array of ``shape`` (a tuple of
    ints whose product is ``arr.size``, not checked), borrowed like :func:`borrowed`.

    What ``borrowed(arr).reshape(shape)`` gives, without numba's reshape helper (a C call
    per reshape, ~25 per single-env step). The caller guarantees the size: the arenas'
    offsets are built from these shapes (``tests/test_arena.py`` checks them against
    ``reshape``)."""
    if not (isinstance(arr, types.Array) and arr.ndim == 1 and arr.layout == "C"
            and isinstance(shape, types.BaseTuple) and len(shape) > 0
            and all(isinstance(t, types.Integer) for t in shape)):
        return None
    ndim = len(shape)
    outty = types.Array(arr.dtype, ndim, "C", readonly=not arr.mutable)

    def codegen(context, builder, sig, args):
        src = make_array(sig.args[0])(context, builder, value=args[0])
        out = make_array(outty)(context, builder)
        intp = context.get_value_type(types.intp)
        dims = [context.cast(builder, builder.extract_value(args[1], i), shape[i], types.intp)
                for i in range(ndim)]
        strides = [None] * ndim
        step = src.itemsize
        for i in reversed(range(ndim)):
            strides[i] = step
            step = builder.mul(step, dims[i])
        out.meminfo = cgutils.get_null_value(out.meminfo.type)
        out.parent = cgutils.get_null_value(out.parent.type)
        out.nitems = src.nitems
        out.itemsize = src.itemsize
        out.data = src.data
        out.shape = cgutils.pack_array(builder, dims, ty=intp)
        out.strides = cgutils.pack_array(builder, strides, ty=intp)
        return out._getvalue()

    return outty(arr, shape), codegen
