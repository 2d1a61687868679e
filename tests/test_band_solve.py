"""The banded kernels of the step (substitution, product) against dense and sparse solves (independent oracles)."""

import numpy as np
import pytest
from scipy.linalg import cholesky_banded

from solver.step_algebra import band_factor_rows, band_solve, band_solve_many


def spd_band(n: int, b: int, seed: int) -> np.ndarray:
    """A random symmetric positive definite matrix of half-bandwidth b (diagonally dominant)."""
    rng = np.random.default_rng(seed)
    a = np.zeros((n, n))
    for k in range(1, b + 1):
        d = rng.uniform(-1.0, 1.0, n - k)
        a += np.diag(d, k) + np.diag(d, -k)
    return a + np.diag(2.0 * b + 1.0 + rng.uniform(0.0, 1.0, n))


def factor_rows(a: np.ndarray, b: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = a.shape[0]
    ab = np.zeros((b + 1, n))
    for k in range(b + 1):  # LAPACK upper band storage: ab[b - k, j] = a[j - k, j]
        ab[b - k, k:] = np.diag(a, k)
    return band_factor_rows(cholesky_banded(ab, lower=False))


@pytest.mark.parametrize("b", [0, 1, 2, 3, 8])
@pytest.mark.parametrize("n", [1, 2, 3, 9, 10, 17, 60])
def test_band_solve_equals_dense_solve(n: int, b: int) -> None:
    b = min(b, n - 1)
    a = spd_band(n, b, seed=10 * n + b)
    lo, up, dinv = factor_rows(a, b)
    rng = np.random.default_rng(n)
    r = rng.standard_normal(n)
    x = np.empty(n)
    band_solve(lo, up, dinv, r, x)
    exact = np.linalg.solve(a, r)
    assert np.max(np.abs(x - exact)) <= 1e-13 * np.max(np.abs(exact))
    rhs = rng.standard_normal((n, 3))
    exact = np.linalg.solve(a, rhs)
    band_solve_many(lo, up, dinv, rhs)
    assert np.max(np.abs(rhs - exact)) <= 1e-13 * np.max(np.abs(exact))


def test_band_solve_in_place_and_flushes_tiny_values() -> None:
    """The substitution may overwrite its right-hand side, and values below TINY come out as 0."""
    n, b = 40, 4
    a = spd_band(n, b, seed=1)
    lo, up, dinv = factor_rows(a, b)
    r = np.zeros(n)
    r[0] = 1.0
    exact = np.linalg.solve(a, r)
    band_solve(lo, up, dinv, r, r)
    big = np.abs(exact) >= 1e-200
    assert np.allclose(r[big], exact[big], rtol=1e-12, atol=0.0)
    r = np.full(n, 1e-300)
    band_solve(lo, up, dinv, r, r)
    assert np.all(r == 0.0)


@pytest.mark.parametrize("h", [0, 1, 8])
@pytest.mark.parametrize("n", [1, 5, 16, 17, 40])
def test_band_product_equals_sparse_product(n: int, h: int) -> None:
    """-K v from band rows (band_rows, band_product) against scipy's sparse product."""
    import scipy.sparse as sp

    from solver.step_algebra import band_product
    from solver.stepper import band_rows

    h = min(h, n - 1)
    a = sp.csr_matrix(spd_band(n, h, seed=n + h))
    v = np.random.default_rng(h).standard_normal(n)
    out = np.empty(n)
    band_product(band_rows(a, 0.5), v, out)
    exact = -0.5 * (a @ v)
    assert np.max(np.abs(out - exact)) <= 1e-14 * np.max(np.abs(exact))
