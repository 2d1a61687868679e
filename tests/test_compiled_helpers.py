"""The compiled helpers of the step kernels against numpy.

The reference engine interprets the kernels (``tests/test_fast_path.py``, ``tests/test_joint_fast.py``) but
calls these compiled, as the loop does, so that it does not run their sums element by element in Python:
what they compute is checked here instead, against numpy's expressions of the same sums.
"""

from __future__ import annotations

import numpy as np

from solver.step.linalg import TINY, add_multiple, add_scaled, subtract_coo_product
from solver.step.rows import PROFILE_WIDTH, _profile_rows
from solver.step.trapezoid import _advance_one, add_velocity_step

RNG = np.random.default_rng(7)


def test_add_scaled_adds_a_multiple_of_a_column_held_from_its_base_row() -> None:
    out = RNG.standard_normal(20)
    col = RNG.standard_normal(8)  # rows 5..12 of the column
    expect = out.copy()
    expect[7:11] += 0.37 * col[2:6]
    add_scaled(out, 0.37, col, 7, 11, 5)
    assert np.array_equal(out, expect)
    before = out.copy()
    add_scaled(out, 2.0, col, 9, 9, 5)  # an empty window
    assert np.array_equal(out, before)


def test_add_multiple_in_one_and_two_dimensions_and_in_place() -> None:
    for shape in ((13,), (13, 1), (13, 4)):
        x, w = RNG.standard_normal(shape), RNG.standard_normal(shape)
        out = np.empty(shape)
        add_multiple(x, -1.5, w, out)
        assert np.array_equal(out, x + -1.5 * w)
        z = x.copy()
        add_velocity_step(0.25, w, z) if len(shape) == 2 else add_multiple(z, 0.25, w, z)
        assert np.array_equal(z, x + 0.25 * w)


def test_subtract_coo_product_sums_repeated_entries() -> None:
    n, nb = 9, 3
    row, col = np.array([0, 4, 4, 8]), np.array([3, 1, 1, 0])
    val = RNG.standard_normal(4)
    x, out = RNG.standard_normal((n, nb)), RNG.standard_normal((n, nb))
    dense = np.zeros((n, n))
    np.add.at(dense, (row, col), val)
    expect = out - dense @ x
    subtract_coo_product(row, col, val, x, out)
    assert np.allclose(out, expect, rtol=0, atol=1e-15)


def test_advance_one_updates_the_state_flushes_tiny_values_and_refuses_a_non_finite_one() -> None:
    n, dt = 11, 1e-4
    y, vel, z = RNG.standard_normal(n), RNG.standard_normal(n), RNG.standard_normal(n) * 1e-3
    z[3] = TINY / 4 - y[3]  # y + z below TINY: flushed to zero
    y0, v0 = y.copy(), vel.copy()
    y_prev, live = np.zeros(n), np.ones(1, dtype=np.bool_)
    assert _advance_one(dt, y, vel, y_prev, z, live) == 0
    yn = y0 + z
    yn[3] = 0.0
    assert np.array_equal(y, yn) and np.array_equal(y_prev, y0)
    assert np.allclose(vel, 2.0 * (yn - y0) / dt - v0, rtol=1e-15, atol=0)
    y1, bad = y.copy(), z.copy()
    bad[5] = np.inf
    assert _advance_one(dt, y, vel, y_prev, bad, live) == 1 and not live[0]
    assert np.array_equal(y, y1)  # left as it was


def test_profile_rows_is_the_fixed_width_sparse_product() -> None:
    rows, n = 10, 30
    val = RNG.standard_normal((rows, PROFILE_WIDTH))
    ind = RNG.integers(0, n, (rows, PROFILE_WIDTH))
    y = RNG.standard_normal(n)
    out = np.empty(4)
    _profile_rows(val, ind, 3, y, out)
    expect = (val * y[ind]).sum(axis=1)[3:7]
    assert np.allclose(out, expect, rtol=1e-14, atol=0)
