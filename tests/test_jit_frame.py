"""solver/jit_frame.py: bundles handed to a compiled loop by address (docs/model.md §11).

The oracle is numba's own unboxing: a kernel reads a bundle through the frame exactly as it reads the
bundle passed by value, for every kind of field a bundle holds (arrays of each layout, dtype and
dimension, numbers, booleans, nested bundles, tuples of arrays), and writes through it into the
caller's arrays.
"""

import pickle
from typing import NamedTuple

import numpy as np
import pytest

from solver.jit import compiled, kernel
from solver.jit_frame import Frame, FrameRef, Frames, bundle_refs, layout


class Inner(NamedTuple):
    m: np.ndarray  #: 2-D, Fortran order
    k: int


class Outer(NamedTuple):
    a: np.ndarray  #: 1-D float, C order
    s: np.ndarray  #: 1-D, a strided view (layout "A")
    n: int
    x: float
    flag: bool
    c: np.int32
    q: np.ndarray  #: 3-D int32
    inner: Inner
    pair: tuple  #: two arrays (a tuple, not a named tuple)
    empty: np.ndarray  #: no elements


def make(seed: int = 0) -> Outer:
    rng = np.random.default_rng(seed)
    base = rng.normal(size=11)
    return Outer(rng.normal(size=5), base[1::3], 7 + seed, 0.25 + seed, True, np.int32(-3),
                 rng.integers(-9, 9, size=(2, 3, 4)).astype(np.int32),
                 Inner(np.asfortranarray(rng.normal(size=(3, 4))), 11), (rng.normal(size=2), rng.normal(size=3)),
                 np.zeros(0))


@kernel
def _digest(b):
    """Every field, shape and stride of a bundle, in one number."""
    d = 0.0
    for i in range(b.a.size):
        d += (i + 1) * b.a[i]
    for i in range(b.s.size):
        d += 10.0 * (i + 1) * b.s[i]
    d += 100.0 * b.n + 1000.0 * b.x + (5000.0 if b.flag else 0.0) + 3.0 * b.c
    for i in range(b.q.shape[0]):
        for j in range(b.q.shape[1]):
            for k in range(b.q.shape[2]):
                d += 0.5 * (i + 2 * j + 3 * k + 1) * b.q[i, j, k]
    for i in range(b.inner.m.shape[0]):
        for j in range(b.inner.m.shape[1]):
            d += 0.1 * (i + 1) * (j + 2) * b.inner.m[i, j]
    d += b.inner.k * 7.0 + b.inner.m.strides[1] + 3.0 * b.s.strides[0] + b.empty.size
    d += b.pair[0][1] * 13.0 + b.pair[1][2] * 17.0 + b.pair[1].size
    return d


@compiled
def _digest_value(b):
    return _digest(b)


@compiled
def _digest_at(addresses, frame):
    (b,) = bundle_refs(addresses, frame)
    return _digest(b)


@compiled
def _two_at(addresses, frame):
    x, y = bundle_refs(addresses, frame)
    return _digest(x) - _digest(y)


@compiled
def _write_at(addresses, frame, v):
    (b,) = bundle_refs(addresses, frame)
    b.a[2] = v
    b.s[1] = v
    b.inner.m[2, 1] = v
    b.q[1, 2, 3] = np.int32(v)


def test_a_kernel_reads_a_bundle_by_address_as_by_value():
    b = make()
    f = Frame(b)
    assert _digest_at(f.addresses, f) == _digest_value(b) == pytest.approx(_digest.py_func(b), rel=1e-12)


def test_writes_through_the_frame_land_in_the_callers_arrays():
    b = make(1)
    f = Frame(b)
    _write_at(f.addresses, f, 42.0)
    assert b.a[2] == b.s[1] == b.inner.m[2, 1] == 42.0 and b.q[1, 2, 3] == 42


def test_frames_write_a_bundle_once_and_see_a_new_one():
    frames = Frames()
    b, c = make(2), make(3)
    f1 = frames(b, c)
    assert _two_at(f1.addresses, f1) == pytest.approx(_digest_value(b) - _digest_value(c), rel=1e-12)
    f2 = frames(b, c)
    assert list(f2.addresses) == list(f1.addresses)  # the same objects: their buffers again
    c2 = c._replace(a=c.a * 2.0, inner=c.inner._replace(k=5))  # a new bundle, most arrays shared
    f3 = frames(b, c2)
    assert f3.addresses[0] == f1.addresses[0] and f3.addresses[1] != f1.addresses[1]
    assert _two_at(f3.addresses, f3) == pytest.approx(_digest_value(b) - _digest_value(c2), rel=1e-12)


def test_a_new_layout_is_a_new_type():
    b = make(4)
    f = Frame(b)
    g = Frame(b._replace(a=np.asfortranarray(np.ones((2, 2)))[0, :]))  # C-contiguous no more: layout "A"
    assert f.type != g.type
    assert _digest_at(g.addresses, g) == pytest.approx(_digest_value(g._packed[0].bundle), rel=1e-12)
    h = Frame(b._replace(s=np.ascontiguousarray(b.s)))
    assert _digest_at(h.addresses, h) == pytest.approx(_digest_value(h._packed[0].bundle), rel=1e-12)


def test_the_layout_is_numbas_size_and_the_frame_type_pickles():
    from numba import typeof
    from numba.core.registry import cpu_target

    t = typeof(make())
    ctx = cpu_target.target_context
    assert layout(t).size == ctx.get_abi_sizeof(ctx.data_model_manager[t].get_data_type())
    ref = Frame(make()).type
    assert isinstance(ref, FrameRef)
    back = pickle.loads(pickle.dumps(ref))  # (numba's on-disk cache keys the loops on it)
    assert back == ref and hash(back) == hash(ref)


class Wordy(NamedTuple):
    a: np.ndarray
    label: str


def test_what_cannot_be_handed_by_address_is_refused_by_name():
    with pytest.raises(TypeError, match="named tuple, not ndarray"):
        Frame(np.zeros(3))
    with pytest.raises(TypeError, match="unicode_type"):
        Frame(Wordy(np.zeros(2), "rail"))
