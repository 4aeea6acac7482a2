"""Borrowed views: arrays (alone or inside named tuples) without reference counting.

numba counts references to every array that crosses a function boundary: each array in each
tuple argument costs two atomic operations per call, and the exact driver's phases take
named tuples of some 30 arrays once or more per step -- more than the step itself costs.
A borrowed view is the same array with no owner (a NULL meminfo), for which numba's
reference counting does nothing.  ``run_exact`` borrows its constants and buffers once, for
the duration of the call; the owners (its arguments, and the Flight, StopSystem and Buffers
it builds, kept in use to its end) outlive every view, and no view is returned.
"""

from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


@intrinsic
def borrowed(typingctx, value):
    """``value`` (an array, or a tuple of arrays, scalars and tuples) with every array a view
    that owns nothing."""
    def codegen(context, builder, signature, args):
        return _borrow(context, builder, signature.args[0], args[0])
    return value(value), codegen


def _borrow(context, builder, typ, value):
    if isinstance(typ, types.Array):
        view = context.make_array(typ)(context, builder, value=value)
        view.meminfo = cgutils.get_null_value(view.meminfo.type)
        view.parent = cgutils.get_null_value(view.parent.type)
        return view._getvalue()
    if isinstance(typ, types.BaseTuple):
        for i, member in enumerate(typ):
            item = _borrow(context, builder, member, builder.extract_value(value, i))
            value = builder.insert_value(value, item, i)
    return value
