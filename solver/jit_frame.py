"""Bundles handed to a compiled loop by address (docs/model.md §11): :class:`Frame` and :func:`bundle_refs`.

numba's CPython wrapper unboxes every array of a function's arguments one by one, in code written out
for each: the step loop takes some 220 arrays in its bundles, and its wrapper was some 7 700 LLVM
instructions, a third of the loop's machine code, built, parsed and compiled at every cold compile
for code that runs once per call of many steps (issue 30). Here Python writes each bundle (a named
tuple of arrays, numbers and bundles) once into a buffer laid out as numba's own data of it, the
form a kernel reads through a reference (``jit.by_ref``). The loop takes the buffers' addresses
(one array) and their types (one type argument, no code to unbox); :func:`bundle_refs` turns them
into the references.

The buffer holds the arrays' data pointers, shapes and strides, not their reference counts (the
loops count none: they are compiled with ``nrt=False``): a :class:`Frame` keeps the bundles, and so
the arrays, alive, and the caller keeps the frame for the call. A caller's :class:`Frames` writes a
bundle again only when it is a new object (a bundle's arrays are written in place, never replaced or
reshaped: a named tuple's fields cannot be reassigned).
"""

from __future__ import annotations

from typing import Any, ClassVar, NamedTuple

import numpy as np
from llvmlite import ir
from numba import typeof
from numba._dispatcher import compute_fingerprint
from numba.core import cgutils, types
from numba.extending import intrinsic, models, register_model, typeof_impl

from .jit import BundleRef

__all__ = ["Frame", "Frames", "bundle_refs"]


class _Leaf(NamedTuple):
    path: tuple[int, ...]  #: the indices from the bundle to the value
    kind: str  #: "array", or the numpy type character of a number ("q", "d", "?", ...)
    offset: int  #: [bytes] in the buffer
    ndim: int  #: an array's dimensions (0 for a number)


#: numba's in-memory representation of a number: (numpy type, size = alignment [bytes])
_NUMBERS = {types.int64: "q", types.float64: "d", types.int32: "i", types.float32: "f", types.boolean: "?",
            types.uint64: "Q"}
#: an array's members before its shape and strides: meminfo, parent, nitems, itemsize, data
_ARRAY_HEAD = 5
_WORD = 8


class _Layout(NamedTuple):
    leaves: tuple[_Leaf, ...]
    size: int  #: [bytes]


def _lay_out(t: types.Type, path: tuple[int, ...], offset: int, leaves: list[_Leaf]) -> tuple[int, int]:
    """Append the leaves of a value of numba type ``t`` at ``offset`` (aligned by the caller); returns its
    (size, alignment), by the rules of an LLVM structure (each member at a multiple of its alignment, the
    whole a multiple of the largest)."""
    if isinstance(t, types.Array):
        leaves.append(_Leaf(path, "array", offset, t.ndim))
        return (_ARRAY_HEAD + 2 * t.ndim) * _WORD, _WORD
    if isinstance(t, types.BaseTuple):
        at, align = 0, 1
        for i, m in enumerate(t.types):
            a = _alignment(m)
            at = -(-at // a) * a
            size, _ = _lay_out(m, (*path, i), offset + at, leaves)
            at += size
            align = max(align, a)
        return -(-at // align) * align, align
    if t in _NUMBERS:
        size = np.dtype(_NUMBERS[t]).itemsize
        leaves.append(_Leaf(path, _NUMBERS[t], offset, 0))
        return size, size
    raise TypeError(f"jit_frame: a bundle's field of type {t} cannot be handed by address "
                    "(arrays, int64/int32/uint64, float64/float32, bool and tuples of them can)")


def _alignment(t: types.Type) -> int:
    """[bytes] of a value of numba type ``t`` in a structure: an array's 8, a number's size, a tuple's largest."""
    if isinstance(t, types.BaseTuple):
        return max((_alignment(m) for m in t.types), default=1)
    return np.dtype(_NUMBERS[t]).itemsize if t in _NUMBERS else _WORD


_LAYOUTS: dict[types.Type, _Layout] = {}


def layout(t: types.Type) -> _Layout:
    """The leaves and size of numba's data of a bundle of type ``t``, checked against numba's own size."""
    got = _LAYOUTS.get(t)
    if got is None:
        leaves: list[_Leaf] = []
        size, _ = _lay_out(t, (), 0, leaves)
        from numba.core.registry import cpu_target

        ctx = cpu_target.target_context
        expect = ctx.get_abi_sizeof(ctx.data_model_manager[t].get_data_type())
        if size != expect:  # pragma: no cover - a numba whose data model differs: refuse rather than misread
            raise TypeError(f"jit_frame: {t} is {expect} bytes in numba, {size} by this layout")
        got = _LAYOUTS[t] = _Layout(tuple(leaves), size)
    return got


def leaf_values(bundle: Any, lay: _Layout) -> list[Any]:
    """The values of ``bundle`` at the leaves of its layout, in order."""
    out = []
    for leaf in lay.leaves:
        v = bundle
        for i in leaf.path:
            v = v[i]
        out.append(v)
    return out


def pack(values: list[Any], lay: _Layout) -> np.ndarray:
    """A bundle's leaf ``values`` written as numba's data of it: a buffer of 8-byte words."""
    buf = np.zeros(-(-lay.size // _WORD), dtype=np.int64)
    raw = buf.view(np.uint8)
    for leaf, v in zip(lay.leaves, values, strict=True):
        if leaf.kind == "array":
            w, nd = leaf.offset // _WORD, leaf.ndim
            buf[w + 2 : w + _ARRAY_HEAD + 2 * nd] = (v.size, v.itemsize, v.__array_interface__["data"][0],
                                                     *v.shape, *v.strides)
        else:
            number = np.array([v], dtype=leaf.kind).view(np.uint8)
            raw[leaf.offset : leaf.offset + number.size] = number
    return buf


_TYPES: dict[tuple[type, bytes], tuple[types.Type, _Layout]] = {}


def bundle_type(bundle: Any) -> tuple[types.Type, _Layout]:
    """numba's type of ``bundle`` (``numba.typeof``) and its layout, remembered by the bundle's class and
    numba's fingerprint of it (the arrays' dtype, dimensions, layout and flags, the fields' names and
    kinds), as numba's dispatcher types its arguments: neither typing every array again (some 7 µs each)
    nor hashing the type (numba hashes a type's whole tree of types every time)."""
    if not (isinstance(bundle, tuple) and hasattr(bundle, "_fields")):
        raise TypeError(f"jit_frame: a bundle is a named tuple, not {type(bundle).__name__}")
    try:
        key = (type(bundle), compute_fingerprint(bundle))
    except (TypeError, ValueError, NotImplementedError):  # a value numba cannot fingerprint: typed each time
        t = typeof(bundle)
        return t, layout(t)
    got = _TYPES.get(key)
    if got is None:
        t = typeof(bundle)
        got = _TYPES[key] = (t, layout(t))
    return got


class _Packed(NamedTuple):
    bundle: Any  #: (kept with the buffer: the arrays it points to stay alive)
    type: types.Type
    buffer: np.ndarray


def _packed(bundle: Any) -> _Packed:
    t, lay = bundle_type(bundle)
    return _Packed(bundle, t, pack(leaf_values(bundle, lay), lay))


class FrameRef(types.TypeRef):
    """The numba type of a :class:`Frame` argument: a type argument, its bundles' types (nothing unboxed),
    whose hash is computed once. numba's dispatcher puts the type of every argument in a set at every
    call, and numba hashes a type by its whole tree of types, some 90 µs for a stepper's bundles."""

    _hashes: ClassVar[dict[int, tuple[FrameRef, int]]] = {}  #: (kept: an id is theirs)

    def __hash__(self) -> int:
        got = FrameRef._hashes.get(id(self))
        if got is None:
            got = FrameRef._hashes[id(self)] = (self, hash(self.key))
        return got[1]


register_model(FrameRef)(models.OpaqueModel)


class Frame:
    """Bundles (named tuples) for a compiled loop: ``addresses`` (an int64 array, one per bundle) and the
    frame itself, typed as the numba tuple of their types (``type``, a type argument); both are read by
    :func:`bundle_refs`: ``loop(frame.addresses, frame)``. The frame keeps its bundles (and so their
    arrays) alive; the caller keeps the frame for the call."""

    #: the frames' types by their bundles' types (kept: an id is theirs)
    _frame_types: ClassVar[dict[tuple[int, ...], tuple[tuple[types.Type, ...], FrameRef]]] = {}

    def __init__(self, *bundles: Any, last: Frame | None = None) -> None:
        """``last``: a frame of the same caller, whose bundles at the same positions (the same objects) are
        not written again."""
        before = last._packed if last is not None and len(last._packed) == len(bundles) else [None] * len(bundles)
        self._packed = [p if p is not None and p.bundle is b else _packed(b)
                        for b, p in zip(bundles, before, strict=True)]
        self.addresses = np.array([p.buffer.ctypes.data for p in self._packed], dtype=np.int64)
        kinds = tuple(p.type for p in self._packed)
        key = tuple(map(id, kinds))
        got = self._frame_types.get(key)
        if got is None:
            got = self._frame_types[key] = (kinds, FrameRef(types.Tuple(kinds)))
        self.type = got[1]

    @property
    def bundles(self) -> tuple[Any, ...]:
        return tuple(p.bundle for p in self._packed)


class Frames:
    """The frames of one caller's calls (a stepper's): each made with the last (``Frame(last=...)``), so
    that the bundles it passes call after call are written once. It keeps the last frame's bundles (its
    caller's own, held as long as the caller)."""

    def __init__(self) -> None:
        self._last: Frame | None = None

    def __call__(self, *bundles: Any) -> Frame:
        self._last = Frame(*bundles, last=self._last)
        return self._last


@typeof_impl.register(Frame)
def _typeof_frame(frame: Frame, c: Any) -> FrameRef:
    """A frame passed to a compiled function is its bundles' types (a type argument, nothing unboxed), typed
    once per frame type (numba types a type argument by interning a new reference to it, hashing the
    whole tree of the bundles' types at every call)."""
    return frame.type


@intrinsic
def bundle_refs(typingctx: Any, addresses: types.Type, frame: types.Type) -> Any:
    """In compiled code, the references (``jit.by_ref``) to the bundles of a :class:`Frame` (``addresses``,
    ``frame``: the arguments ``frame.addresses, frame``), a tuple of them."""
    if not (isinstance(addresses, types.Array) and addresses.dtype == types.int64 and isinstance(frame, types.TypeRef)
            and isinstance(frame.instance_type, types.BaseTuple)):
        return None
    kinds = frame.instance_type.types
    sig = types.Tuple(tuple(BundleRef(t) for t in kinds))(addresses, frame)

    def codegen(context: Any, builder: Any, signature: Any, args: tuple) -> Any:
        arr = cgutils.create_struct_proxy(signature.args[0])(context, builder, value=args[0])
        refs = []
        for i, t in enumerate(kinds):
            at = builder.load(builder.gep(arr.data, [ir.Constant(ir.IntType(64), i)], inbounds=True))
            data = context.data_model_manager[t].get_data_type()
            slot = cgutils.alloca_once(builder, data)  # the loop's own copy: LLVM then knows no store of
            builder.store(builder.load(builder.inttoptr(at, data.as_pointer())), slot)  # the loop's changes it
            refs.append(slot)
        return context.make_tuple(builder, signature.return_type, refs)

    return sig, codegen
