"""The banded kernels of the step (substitution, product) against dense and sparse solves (independent oracles)."""

import numpy as np
import pytest
from scipy.linalg import cholesky_banded

from solver.step.linalg import BandFactor, band_factor, band_solve, band_solve_many


def spd_band(n: int, b: int, seed: int) -> np.ndarray:
    """A random symmetric positive definite matrix of half-bandwidth b (diagonally dominant)."""
    rng = np.random.default_rng(seed)
    a = np.zeros((n, n))
    for k in range(1, b + 1):
        d = rng.uniform(-1.0, 1.0, n - k)
        a += np.diag(d, k) + np.diag(d, -k)
    return a + np.diag(2.0 * b + 1.0 + rng.uniform(0.0, 1.0, n))


def factor_rows(a: np.ndarray, b: int) -> BandFactor:
    n = a.shape[0]
    ab = np.zeros((b + 1, n))
    for k in range(b + 1):  # LAPACK upper band storage: ab[b - k, j] = a[j - k, j]
        ab[b - k, k:] = np.diag(a, k)
    return band_factor(cholesky_banded(ab, lower=False))


@pytest.mark.parametrize("b", [0, 1, 2, 3, 8])
@pytest.mark.parametrize("n", [1, 2, 3, 9, 10, 17, 60])
def test_band_solve_equals_dense_solve(n: int, b: int) -> None:
    b = min(b, n - 1)
    a = spd_band(n, b, seed=10 * n + b)
    f = factor_rows(a, b)
    rng = np.random.default_rng(n)
    r = rng.standard_normal(n)
    x = np.empty(n)
    band_solve(f, r, x)
    exact = np.linalg.solve(a, r)
    assert np.max(np.abs(x - exact)) <= 1e-13 * np.max(np.abs(exact))
    rhs = rng.standard_normal((n, 6))  # four columns at a time, then two
    exact = np.linalg.solve(a, rhs)
    band_solve_many(f, rhs)
    assert np.max(np.abs(rhs - exact)) <= 1e-13 * np.max(np.abs(exact))


def test_band_solve_in_place_and_flushes_tiny_values() -> None:
    """The substitution may overwrite its right-hand side, and values below TINY come out as 0."""
    n, b = 40, 4
    a = spd_band(n, b, seed=1)
    f = factor_rows(a, b)
    r = np.zeros(n)
    r[0] = 1.0
    exact = np.linalg.solve(a, r)
    band_solve(f, r, r)
    big = np.abs(exact) >= 1e-200
    assert np.allclose(r[big], exact[big], rtol=1e-12, atol=0.0)
    r = np.full(n, 1e-300)
    band_solve(f, r, r)
    assert np.all(r == 0.0)


@pytest.mark.parametrize("h", [0, 1, 8])
@pytest.mark.parametrize("n", [1, 5, 16, 17, 40])
def test_band_product_equals_sparse_product(n: int, h: int) -> None:
    """-K v from band rows (band_rows, band_product) against scipy's sparse product."""
    import scipy.sparse as sp

    from solver.step.linalg import band_product
    from solver.step.track_arrays import band_rows

    h = min(h, n - 1)
    a = sp.csr_matrix(spd_band(n, h, seed=n + h))
    v = np.random.default_rng(h).standard_normal(n)
    out = np.empty(n)
    rows, r, c, val = band_rows(a, 0.5)
    band_product(rows, v, out)
    np.subtract.at(out, r, val * v[c])  # the entries outside the rows (none on a long full band)
    assert n < 17 or r.size == 0
    exact = -0.5 * (a @ v)
    assert np.max(np.abs(out - exact)) <= 1e-14 * np.max(np.abs(exact))


def test_band_rows_keep_long_couplings_apart() -> None:
    """A few long couplings go to the COO list; band rows plus the list give the sparse product."""
    import scipy.sparse as sp

    from solver.step.linalg import band_product
    from solver.step.track_arrays import band_rows

    n = 60
    a = spd_band(n, 4, seed=5)
    a[10, 30] = a[30, 10] = 0.7
    rows, r, c, val = band_rows(sp.csr_matrix(a), 2.0)
    assert rows.shape == (n, 9) and sorted(zip(r.tolist(), c.tolist(), strict=True)) == [(10, 30), (30, 10)]
    v = np.random.default_rng(0).standard_normal(n)
    out = np.empty(n)
    band_product(rows, v, out)
    np.subtract.at(out, r, val * v[c])
    exact = -2.0 * (a @ v)
    assert np.max(np.abs(out - exact)) <= 1e-14 * np.max(np.abs(exact))


def test_band_solve_with_a_ragged_envelope() -> None:
    """A few long couplings (like a joint bar's) widen only their rows' envelopes; the solve stays exact,
    and the factor stores far fewer entries than its full band would."""
    n, b, far = 80, 3, 17
    a = spd_band(n, b, seed=3)
    for i, j in [(20, 20 + far), (41, 41 + 9), (60, 60 + far)]:
        a[i, j] = a[j, i] = 0.5
        a[i, i] += 1.0
        a[j, j] += 1.0
    f = factor_rows(a, far)
    assert f.lo_val.size < 0.5 * n * far
    rng = np.random.default_rng(7)
    r = rng.standard_normal(n)
    x = np.empty(n)
    band_solve(f, r, x)
    exact = np.linalg.solve(a, r)
    assert np.max(np.abs(x - exact)) <= 1e-13 * np.max(np.abs(exact))
    rhs = rng.standard_normal((n, 4))
    exact = np.linalg.solve(a, rhs)
    band_solve_many(f, rhs)
    assert np.max(np.abs(rhs - exact)) <= 1e-13 * np.max(np.abs(exact))


def test_the_loops_callees_compile_without_reference_counting() -> None:
    """The step loops are compiled with ``_nrt=False`` and numba compiles a callee met first from
    them in the same mode: a callee that allocated would fail to compile, depending on which loop
    ran first. Each non-inlined callee must compile and run that way."""
    from numba import njit

    from solver.step.linalg import band_product, small_solve
    from solver.step.track_arrays import band_rows
    from solver.step.woodbury import window_update

    n, b = 30, 3
    a = spd_band(n, b, seed=2)
    f = factor_rows(a, b)
    r = np.random.default_rng(1).standard_normal((n, 5))
    exact = np.linalg.solve(a, r)
    njit(_nrt=False, error_model="numpy")(band_solve_many.py_func)(f, r)
    assert np.allclose(r, exact, rtol=0, atol=1e-13 * np.abs(exact).max())
    x = np.empty(n)
    njit(_nrt=False, error_model="numpy")(band_solve.py_func)(f, r[:, 0].copy(), x)
    out = np.empty(n)
    njit(_nrt=False, error_model="numpy")(band_product.py_func)(band_rows(a, 1.0)[0], x, out)
    m = np.array([[4.0, 1.0], [1.0, 3.0]])
    rhs = np.array([[1.0], [2.0]])
    assert njit(_nrt=False, error_model="numpy")(small_solve.py_func)(m.copy(), rhs, 2, 1)
    assert np.allclose(rhs[:, 0], np.linalg.solve(m, [1.0, 2.0]))
    cols = np.random.default_rng(3).standard_normal((6, 4))  # a segment's columns, by rows
    coef, dy = np.array([1.0, -2.0, 0.5, 3.0]), np.zeros(9)
    njit(_nrt=False, error_model="numpy")(window_update.py_func)(cols, coef, 3, 2, 5, dy)
    expect = np.zeros(9)
    expect[2:7] = cols[:5, :3] @ coef[:3]
    assert np.allclose(dy, expect, rtol=0, atol=1e-14)


def wheels_stepped(spacing: float, n_wheels: int, n_sleepers: int = 21):
    """The Table 2 track (``n_sleepers``) with ``n_wheels`` wheels ``spacing`` apart, after 40 steps:
    (model, stepper, active channels, A0, and their load vectors T and hat couplings q as (n, m))."""
    import dataclasses

    from solver import koro_table2
    from solver.model.track_model import TrackModel
    from solver.run.stepper import Stepper

    base = koro_table2()
    track = dataclasses.replace(base.track, n_sleepers=n_sleepers)
    x0 = track.sleeper_positions[min(5, n_sleepers // 4)] + 0.1
    wheels = dataclasses.replace(base.wheels, positions=tuple(x0 + spacing * i for i in range(n_wheels)))
    sc = base.replace(track=track, wheels=wheels,
                      run=dataclasses.replace(base.run, duration=100 * base.discretisation.dt, end_position=None))
    model = TrackModel(sc)
    s = Stepper(model)
    s.advance(40)
    ch, tr = s.ch, s.track
    act = np.nonzero(ch.active)[0].astype(np.int64)
    assert act.size == n_wheels
    dt = model.dt
    a0 = (model.mass + (dt * dt / 4) * model.stiffness + (dt / 2) * model.damping).tocsc()
    t_full, q_full = np.zeros((model.n_dof, act.size)), np.zeros((model.n_dof, act.size))
    for k, c in enumerate(act):
        d = tr.seg_size[ch.seg[c]]
        t_full[tr.seg_dofs[ch.seg[c], :d], k] = ch.t_local[c, :d]
        q_full[tr.seg_dofs[ch.seg[c], :d], k] = ch.q_local[c, :d]
    return model, s, act, a0, t_full, q_full


def observed(model: object, s: object, act: np.ndarray) -> np.ndarray:
    """The active channels' observation vectors O (``Channels.t_obs``) as columns on the model's DOFs."""
    ch, tr = s.ch, s.track
    o_full = np.zeros((model.n_dof, act.size))
    for k, c in enumerate(act):
        d = tr.seg_size[ch.seg[c]]
        o_full[tr.seg_dofs[ch.seg[c], :d], k] = ch.t_obs[c, :d]
    return o_full


def test_gram_from_the_cached_columns_equals_a_direct_solve() -> None:
    """``gram`` (compiled with its own fastmath flags, and again without reference counting as the
    loops call it) gives Oᵀ A0⁻¹ T, Tᵀ A0⁻¹ q, Oᵀ A0⁻¹ q and qᵀ A0⁻¹ q of four wheels (O the observation
    vectors, T the loads) from the cached windows of A0⁻¹ E_s. The oracle is a direct sparse solve with
    A0 = M + Δt²/4 K + Δt/2 C of the model."""
    import scipy.sparse.linalg as spla
    from numba import njit

    from solver.step.woodbury import gram

    model, s, act, a0, t_full, q_full = wheels_stepped(0.9, 4)
    o_full = observed(model, s, act)
    ch, tr = s.ch, s.track
    m, nc = act.size, ch.active.size
    z_t, z_q = spla.spsolve(a0, t_full), spla.spsolve(a0, q_full)
    for f in (gram, njit(_nrt=False, error_model="numpy", fastmath={"contract", "reassoc", "nsz"})(gram.py_func)):
        tt, tq, qq, oq = (np.zeros((nc, nc)) for _ in range(4))
        f(tr, ch, act, m, s.cache, tt, tq, qq, oq)
        for got, want in ((tt, o_full.T @ z_t), (tq, t_full.T @ z_q), (oq, o_full.T @ z_q), (qq, q_full.T @ z_q)):
            np.testing.assert_allclose(got[:m, :m], want, rtol=0, atol=1e-12 * np.abs(want).max())


@pytest.mark.parametrize("where", ["middle", "start", "end"])
def test_local_solve_equals_dense_solve_where_it_is_not_negligible(where: str) -> None:
    """``band_solve_local`` for a load on a few rows of a long matrix (the other rows of its
    right-hand side garbage, as scratch): the rows it returns equal a
    dense solve to round-off, every row it leaves out is below WINDOW_TOL of the peak, and it covers
    far fewer rows than the matrix has. Two long couplings (a joint bar's) sit beyond each end of the
    load, where the response has almost decayed: the sweeps must not stop before the rows they reach."""
    from numba import njit

    from solver.step.linalg import band_solve_local
    from solver.step.woodbury import WINDOW_TOL

    n, b, far = 1200, 2, 150
    a = spd_band(n, b, seed=11) + 40.0 * np.eye(n)  # decays to WINDOW_TOL within about 15 rows
    first, last = {"middle": (420, 470), "start": (2, 30), "end": (n - 40, n - 3)}[where]
    for i, j in [(first - 6 - far, first - 6), (last + 6, last + 6 + far)]:
        if 0 <= i and j < n:
            a[i, j] = a[j, i] = 0.9
            a[i, i] += 1.0
            a[j, j] += 1.0
    f = factor_rows(a, far)
    rng = np.random.default_rng(4)
    load = np.zeros(n)
    load[first : last + 1] = rng.standard_normal(last + 1 - first)
    exact = np.linalg.solve(a, load)
    peak = np.abs(exact).max()
    no_nrt = njit(_nrt=False, error_model="numpy", fastmath={"contract"})(band_solve_local.py_func)
    for solve in (band_solve_local, no_nrt):
        r = np.where(load != 0.0, load, np.nan)  # the rows outside the load are scratch
        out = np.full(n, np.nan)
        lo, hi = solve(f, r, out, first, last, WINDOW_TOL)
        assert lo <= first and hi > last
        assert np.max(np.abs(out[lo:hi] - exact[lo:hi])) <= 1e-13 * peak
        outside = np.concatenate([exact[:lo], exact[hi:]])
        assert outside.size == 0 or np.abs(outside).max() <= 4 * WINDOW_TOL * peak
        if where == "middle":  # the couplings' far rows are inside; the track's ends are not
            assert lo <= first - 6 - far and hi > last + 6 + far and hi - lo < n // 2


def test_local_solve_near_the_last_row_ignores_what_out_held() -> None:
    """A load near the end of the matrix, at every alignment of its sweep's blocks (LOCAL_BLOCK rows)
    with the last rows: where the forward sweep would stop at row n - 2 or n - 1 (the response has
    decayed), the backward sweep starts from rows n - 2 and n - 1, so they must be solved, not left as
    whatever ``out`` held (the step's scratch: another case's or step's values). Found as a wrong
    6-element-per-span batch (tests/test_study.py): ``out`` huge here, so a row not solved shows."""
    from solver.step.linalg import LOCAL_BLOCK, band_solve_local
    from solver.step.woodbury import WINDOW_TOL

    n, b = 300, 2
    a = spd_band(n, b, seed=12) + 40.0 * np.eye(n)  # decays to WINDOW_TOL within about 15 rows
    f = factor_rows(a, b)
    for first in range(n - 4 * LOCAL_BLOCK, n - 2):
        last = min(first + 2, n - 1)
        load = np.zeros(n)
        load[first : last + 1] = 1.0
        exact = np.linalg.solve(a, load)
        r = np.where(load != 0.0, load, np.nan)
        out = np.full(n, 1e30)  # (not NaN: ``flush`` would make a NaN row 0)
        lo, hi = band_solve_local(f, r, out, first, last, WINDOW_TOL)
        peak = np.abs(exact).max()
        assert np.max(np.abs(out[lo:hi] - exact[lo:hi])) <= 1e-13 * peak, f"first={first}"
        assert np.abs(exact[:lo]).max(initial=0.0) <= 4 * WINDOW_TOL * peak


def test_woodbury_gives_the_band_of_s_and_the_hat_terms_of_a_direct_solve() -> None:
    """``woodbury`` and ``woodbury_terms`` for 12 wheels 1.2 m apart: S = Tᵀ A_M⁻¹ T within the band
    it returns, Tᵀ A_M⁻¹ A0 z, and the hats' terms β = Cap⁻¹ qᵀ (z + Δt²/2 A0⁻¹ T P̄), against a
    direct sparse solve with the step matrix A_M = A0 - Σ_h Δt²/4 C_h q_h q_hᵀ; beyond the band,
    the exact S is below WINDOW_TOL √(S_aa S_bb), and the band is narrower than the wheels."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    from solver.step.kernel import make_scratch
    from solver.step.woodbury import WINDOW_TOL, gram, woodbury, woodbury_terms

    model, s, act, a0, t_full, q_full = wheels_stepped(1.2, 12, n_sleepers=41)
    ch, tr = s.ch, s.track
    m, nc, n, dt = act.size, ch.active.size, model.n_dof, model.dt
    sc = make_scratch(tr, n, nc, tr.seg_dofs.shape[1])
    sc.act[:m] = act
    tt, tq, qq, tz, ty, work = sc.tt, sc.tq, sc.qq, sc.tz, sc.ty, sc.work
    for a in (tt, tq, qq):
        a.fill(0.0)
    bw = gram(tr, ch, act, m, s.cache, tt, tq, qq, sc.oq)
    rng = np.random.default_rng(5)
    z = rng.standard_normal(n)
    tz[:] = tt
    o_full = observed(model, s, act)
    ty[:] = np.concatenate([o_full.T @ z, np.zeros(nc - m)])
    nh, ps = woodbury(tr, ch, sc, m, z, bw)
    assert nh == m and ps < m - 1

    kappa = 0.25 * dt * dt * ch.compliance[act]
    a_m = (a0 - sp.csc_matrix(q_full) @ sp.diags(kappa) @ sp.csc_matrix(q_full).T).tocsc()
    s_exact = o_full.T @ spla.spsolve(a_m, t_full)
    near = np.abs(np.subtract.outer(np.arange(m), np.arange(m))) <= ps
    np.testing.assert_allclose(tz[:m, :m][near], s_exact[near], rtol=0, atol=1e-12 * np.abs(s_exact).max())
    d = np.sqrt(np.outer(np.diag(s_exact), np.diag(s_exact)))
    assert np.all(np.abs(s_exact[~near]) <= 4 * WINDOW_TOL * d[~near])
    ty_exact = o_full.T @ spla.spsolve(a_m, a0 @ z)
    np.testing.assert_allclose(ty[:m], ty_exact, rtol=0, atol=1e-12 * np.abs(ty_exact).max())

    pbar = sc.pbar
    pbar[:] = np.concatenate([rng.uniform(5e4, 9e4, m), np.zeros(nc - m)])
    woodbury_terms(tr, ch, sc, m, nh, bw)
    z_t, z_q = spla.spsolve(a0, t_full), spla.spsolve(a0, q_full)
    cap = np.diag(1.0 / kappa) - q_full.T @ z_q
    beta = np.linalg.solve(cap, q_full.T @ (z + 0.5 * dt * dt * z_t @ pbar[:m]))
    np.testing.assert_allclose(work.beta[:m], beta, rtol=0, atol=1e-12 * np.abs(beta).max())
