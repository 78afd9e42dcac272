"""Borrowed arrays for the hot calls of the compiled kernels.

numba counts the references of every array a compiled function receives: a call increments and
decrements the count of each array argument, with atomic instructions, unless its reference-count
pruning can prove the pair redundant, which it cannot in a function as large as the env step. On
the env step's calls (some 20 arrays per env per control period) those atomics were 40 % of the
serial kernel's time at 4096 envs (``perf``: ``NRT_incref`` / ``NRT_decref``), and they cost the
compiled closed loop a few hundred ns per control period.

:func:`borrowed` returns the same arrays with no reference count (a null ``meminfo``, as numba's
own parallel loops give their bodies): the counting calls then return at once. It is safe where
the caller holds the originals for as long as the borrowed views live, which is true of a
kernel's arguments for the whole call; a borrowed view must never be returned or stored.
"""

from __future__ import annotations

from typing import Any

from numba.core import cgutils
from numba.core.types import Type
from numba.core.types.containers import BaseTuple
from numba.core.types.npytypes import Array
from numba.extending import intrinsic
from numba.np.arrayobj import make_array

__all__ = ["borrowed"]


def _strip(context: Any, builder: Any, ty: Type, value: Any) -> Any:
    """``value`` of type ``ty`` with every array in it (nested in tuples too) unreferenced."""
    if isinstance(ty, Array):
        src = make_array(ty)(context, builder, value=value)
        out = make_array(ty)(context, builder)
        for name in ("parent", "nitems", "itemsize", "data", "shape", "strides"):
            setattr(out, name, getattr(src, name))
        out.meminfo = cgutils.get_null_value(out.meminfo.type)
        return out._getvalue()
    if isinstance(ty, BaseTuple):
        out = cgutils.get_null_value(context.get_value_type(ty))
        for k, item in enumerate(ty):
            out = builder.insert_value(out, _strip(context, builder, item, builder.extract_value(value, k)), k)
        return out
    context.nrt.incref(builder, ty, value)  # anything else is returned as a new reference
    return value


@intrinsic
def borrowed(typingctx: Any, value: Type) -> Any:
    """``value`` (an array, or a tuple or named tuple holding arrays) without reference counts."""

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        return _strip(context, builder, sig.args[0], args[0])

    return value(value), codegen
