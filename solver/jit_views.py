"""The loops' one-case views (docs/model.md §11): :func:`column` and :func:`flat`, made in place in compiled code.

The loops' step functions take (n, B) arrays, B cases side by side; the one-case loop hands them its
vectors as (n, 1) arrays and takes the columns back as vectors. numba's ``reshape`` would do it with a
call of its C function and of a compiled check of the new shape (compiled once per caller's flags) at
each site; here the view's shape and strides are built in place. In Python both are numpy's
``reshape``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from numba.core import cgutils, types
from numba.core.imputils import impl_ret_borrowed, lower_builtin
from numba.extending import type_callable
from numba.np.arrayobj import populate_array

__all__ = ["column", "flat"]


def column(v: Any) -> Any:
    """``v`` (1-D, C order) as an (n, 1) array, a view: the one case of the loops' (n, B) arguments. In compiled
    code the view itself, made in place: numba's ``reshape`` calls a C function (and a compiled check of
    the new shape) at each of the loop's sites."""
    return v.reshape((v.size, 1))


def flat(a: Any) -> Any:
    """``a`` (C order) as a 1-D view of its ``a.size`` items (an (n, 1) array as its vector); compiled, as
    :func:`column`."""
    return a.reshape(a.size)


def _c_array(t: types.Type, ndim: int | None) -> bool:
    return isinstance(t, types.Array) and t.layout == "C" and (ndim is None or t.ndim == ndim)


@type_callable(column)
def _type_column(context: Any) -> Callable:
    def typer(v: types.Type) -> types.Type | None:
        return v.copy(ndim=2) if _c_array(v, 1) else None

    return typer


@type_callable(flat)
def _type_flat(context: Any) -> Callable:
    def typer(a: types.Type) -> types.Type | None:
        return a.copy(ndim=1) if _c_array(a, None) else None

    return typer


def _view(context: Any, builder: Any, sig: Any, arg: Any, shape: list) -> Any:
    """The array of ``sig.return_type`` (C order) over the data of ``arg``, of ``shape``."""
    src = context.make_array(sig.args[0])(context, builder, arg)
    out = context.make_array(sig.return_type)(context, builder)
    strides, step = [], src.itemsize
    for d in reversed(shape):
        strides.insert(0, step)
        step = builder.mul(step, d)
    populate_array(out, data=src.data, shape=cgutils.pack_array(builder, shape),
                   strides=cgutils.pack_array(builder, strides), itemsize=src.itemsize, meminfo=src.meminfo,
                   parent=src.parent)
    return impl_ret_borrowed(context, builder, sig.return_type, out._getvalue())


@lower_builtin(column, types.Array)
def _lower_column(context: Any, builder: Any, sig: Any, args: tuple) -> Any:
    n = builder.extract_value(context.make_array(sig.args[0])(context, builder, args[0]).shape, 0)
    return _view(context, builder, sig, args[0], [n, context.get_constant(types.intp, 1)])


@lower_builtin(flat, types.Array)
def _lower_flat(context: Any, builder: Any, sig: Any, args: tuple) -> Any:
    return _view(context, builder, sig, args[0], [context.make_array(sig.args[0])(context, builder, args[0]).nitems])
