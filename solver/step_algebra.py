"""The algebra of one trapezoidal step (docs/model.md §6, §11), as compiled functions.

One step M solves, in increment form with Δy = y_M - y_M-1,

    A_M Δy = Δt M w_M-1 - Δt²/2 K̃_M y_M-1 + Δt²/2 Σ_c T_c P̄_c,   w_M = 2 Δy/Δt - w_M-1,

with A_M = M + Δt²/4 K̃_M + Δt/2 C and K̃_M the stiffness with the condensed hats of the step's
contact channels. A_M differs from the constant A0 by one rank-one term per hat, so A0 is
factorised once (banded Cholesky) and each step takes

1. :func:`free_increment`: Δy* = A_M⁻¹ (...) for P̄ = 0, up to the hats' Woodbury correction;
2. :func:`gram`: the small matrices Tᵀ A0⁻¹ T, Tᵀ A0⁻¹ q, qᵀ A0⁻¹ q of the channels' load
   vectors T = N - C q and hat couplings q, from the cached columns Z_s = A0⁻¹ E_s of their
   hat segments (``SpanCache``; A0⁻¹ decays fast away from a segment, so a window of rows is kept);
3. :func:`woodbury`: the correction for the hats (A_M = A0 - Σ_h Δt²/4 C_h q_h q_hᵀ), giving the
   increment as an affine function Δy = Δy* + Δt²/2 Z P̄ and S = Tᵀ Z;
4. :func:`solve_compressions`: Newton with backtracking on the channels' compressions δ of
   h(δ) + S P̄(δ; δ_old) = r0 (``contact.step_force``);
5. :func:`apply_increment` and :func:`wheel_recursion`: the rail update and the wheels' exact
   constant-force recursion u_b,M = u_b + Δt v_b + Δt²/2 f/m_b, v_b,M = v_b + Δt f/m_b.

:func:`static_displacement` is the static deflection for the static start (scipy, once).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .contact import step_force
from .hat import series_compliance
from .jit import compiled, kernel

OK = 0
MISS = 1  #: a channel is on a segment without cached columns (info: the segment)
NEWTON_FAIL = 2  #: contact Newton did not converge (info: step, value: residual)
NONFINITE = 3  #: non-finite rail state
SINGULAR = 4  #: singular small matrix (Woodbury capacitance or Newton Jacobian)

NEWTON_MAX_ITER = 60
#: state values below this magnitude are flushed to zero: far from the wheels on a long track the
#: solution decays into subnormal numbers, whose arithmetic is ~100x slower on x86
TINY = 1e-250
#: A0⁻¹ columns are kept on the rows where some entry exceeds this fraction of the column's peak
#: (``SpanCache``), and a local solve (:func:`band_solve_local`) stops where its response does
WINDOW_TOL = 2.0**-60
_EPS = float(np.finfo(np.float64).eps)


class ContactSolveError(RuntimeError):
    """Newton iteration of the contact did not converge."""


class Work(NamedTuple):
    """Scratch arrays of the step algebra, allocated once per kernel call (n_slots channels)."""

    vec: tuple  #: 10 arrays (n_slots,): Newton's tolerances, residuals, trial values, ...
    jac: np.ndarray  #: (n_slots, n_slots) Newton Jacobian
    rhs: np.ndarray  #: (n_slots, 1)
    hats: np.ndarray  #: (n_slots,) int: positions of the channels with a hat
    coef: np.ndarray  #: (width,) one channel's update on its segment's basis
    r0: np.ndarray  #: (n_slots,) right-hand side of the contact equations
    s: np.ndarray  #: (n_slots, n_slots) their compliance matrix S (its band, :func:`woodbury`)
    cnt: np.ndarray  #: (n_slots + 1,) int: the number of hats among the first a channels (``woodbury``), then scratch
    col: np.ndarray  #: (n_slots,) scratch (``band_of``)
    beta: np.ndarray  #: (n_slots,) the hat amplitudes' Woodbury terms, by hat


@kernel(allocates=True)
def make_work(n_slots, width):
    v = (np.empty(n_slots), np.empty(n_slots), np.empty(n_slots), np.empty(n_slots), np.empty(n_slots),
         np.empty(n_slots), np.empty(n_slots), np.empty(n_slots), np.empty(n_slots), np.empty(n_slots))
    return Work(v, np.empty((n_slots, n_slots)), np.empty((n_slots, 1)), np.empty(n_slots, dtype=np.int64),
                np.empty(width), np.empty(n_slots), np.empty((n_slots, n_slots)), np.zeros(n_slots + 1, dtype=np.int64),
                np.empty(n_slots), np.empty(n_slots))


@compiled(inline=True)
def flush(x):
    return x if abs(x) >= TINY else 0.0


# ---------------------------------------------------------------- dense and banded kernels
class BandFactor(NamedTuple):
    """A0's Cholesky factor U (A0 = UᵀU) by rows of its envelope, each row scaled by its pivot
    (:func:`band_factor`, :func:`band_solve`).

    Row j of Uᵀ holds ``lo_val[lo_ptr[j]:lo_ptr[j + 1]]`` = U[f_j:j, j] / U[j, j] for columns
    f_j = j - (lo_ptr[j + 1] - lo_ptr[j]) to j - 1; row i of U holds ``up_val[up_ptr[i]:up_ptr[i + 1]]``
    = U[i, i + 1:l_i + 1] / U[i, i]. The envelope of a Cholesky factor is the matrix's own (no
    entry outside it fills in), so a few long couplings (a joint bar's) widen only their rows,
    not the whole band. Every row holds at least its two nearest columns (padded with zeros).
    """

    lo_ptr: np.ndarray
    lo_val: np.ndarray
    up_ptr: np.ndarray
    up_val: np.ndarray
    dinv: np.ndarray  #: 1 / diag(U)
    reach_lo: np.ndarray  #: min of f_k over k >= j: the first unknown that rows j, j + 1, ... of Uᵀ read
    reach_hi: np.ndarray  #: max of l_k over k <= i: the last unknown that rows i, i - 1, ... of U read


def band_factor(cb: np.ndarray) -> BandFactor:
    """The :class:`BandFactor` of LAPACK's upper band Cholesky factor ``cb`` (dpbtrf, (b + 1, n))."""
    b, n = cb.shape[0] - 1, cb.shape[1]
    dinv = 1.0 / cb[b]
    cols, rows_, vals = [], [], []
    for k in range(1, b + 1):  # U[j - k, j] = cb[b - k, j]
        j = np.arange(k, n)
        v = cb[b - k, k:]
        keep = v != 0.0
        rows_.append(j[keep] - k)
        cols.append(j[keep])
        vals.append(v[keep])
    r = np.concatenate(rows_) if rows_ else np.zeros(0, dtype=np.int64)
    c = np.concatenate(cols) if cols else np.zeros(0, dtype=np.int64)
    v = np.concatenate(vals) if vals else np.zeros(0)
    idx = np.arange(n)
    first = np.full(n, n, dtype=np.int64)  # f_j: the first row of column j with an entry
    np.minimum.at(first, c, r)
    first = np.minimum(first, np.maximum(idx - 2, 0))  # at least the two nearest columns
    last = np.full(n, -1, dtype=np.int64)  # l_i: the last column of row i with an entry
    np.maximum.at(last, r, c)
    last = np.maximum(last, np.minimum(idx + 2, n - 1))
    lo_ptr = np.concatenate([[0], np.cumsum(idx - first)]).astype(np.int64)
    up_ptr = np.concatenate([[0], np.cumsum(last - idx)]).astype(np.int64)
    lo_val, up_val = np.zeros(lo_ptr[-1]), np.zeros(up_ptr[-1])
    lo_val[lo_ptr[c] + r - first[c]] = v * dinv[c]
    up_val[up_ptr[r] + c - r - 1] = v * dinv[r]
    reach_lo = np.minimum.accumulate(first[::-1])[::-1].astype(np.int64)
    reach_hi = np.maximum.accumulate(last).astype(np.int64)
    return BandFactor(lo_ptr, lo_val, up_ptr, up_val, dinv, reach_lo, reach_hi)


@compiled(fastmath={"contract"})
def band_solve(f, r, out):
    """Solve UᵀU x = r with A0's :class:`BandFactor` ``f`` (``out`` may be ``r``).

    Each unknown is its pivot-scaled right-hand side minus one dot product over its row's
    envelope (:func:`forward_rows`, :func:`backward_rows`): about 2.5× faster than LAPACK's
    dpbtrs at bandwidth 8.
    """
    n = r.size
    for j in range(min(2, n)):  # Uᵀ g = r
        _forward_row(f, r, out, j)
    if n > 2:
        forward_rows(f, r, out, 2, n, 0.0)
    for i in range(n - 1, max(n - 3, -1), -1):  # U x = g
        _backward_row(f, out, i)
    if n > 2:
        backward_rows(f, out, n - 2, 0, 0.0)


@compiled(inline=True)
def _forward_row(f, r, out, j):
    """Row j of Uᵀ g = r by a plain loop (the first two rows, whose envelope is shorter)."""
    x = r[j] * f.dinv[j]
    p0 = f.lo_ptr[j]
    base = j - (f.lo_ptr[j + 1] - p0)
    for t in range(j - base):
        x -= f.lo_val[p0 + t] * out[base + t]
    out[j] = flush(x)


@compiled(inline=True)
def _backward_row(f, out, i):
    """Row i of U x = g by a plain loop (the last two rows)."""
    n = out.size
    x = out[i] * f.dinv[i]
    p0 = f.up_ptr[i]
    for t in range(min(f.up_ptr[i + 1] - p0, n - 1 - i)):
        x -= f.up_val[p0 + t] * out[i + 1 + t]
    out[i] = flush(x)


@compiled(fastmath={"contract"})
def forward_rows(f, r, out, j0, j1, thr):
    """Rows j0 <= j < j1 (j0 >= 2) of Uᵀ g = r, with g's earlier rows in ``out``; returns the
    largest |g_j| of these rows and the last row with |g_j| > ``thr`` (j0 - 1 if none). The two
    latest unknowns stay in registers, so the chain is one multiply-add per row, and the indices
    are unsigned (no wraparound test)."""
    u = np.uint64
    lp, lv, dinv = f.lo_ptr, f.lo_val, f.dinv
    p1 = out[j0 - 1]  # the latest two unknowns (unflushed: they differ only below TINY)
    p2 = out[j0 - 2]
    big, seen = 0.0, j0 - 1
    for j in range(j0, j1):
        uj = u(j)
        p0, pe = u(lp[uj]), u(lp[uj + u(1)])
        base = uj - (pe - p0)  # the row's first column
        s = r[uj] * dinv[uj]
        for t in range(pe - p0 - u(2)):
            s -= lv[p0 + t] * out[base + t]
        s -= lv[pe - u(2)] * p2
        x = s - lv[pe - u(1)] * p1
        out[uj] = flush(x)
        p2, p1 = p1, x
        big = max(big, abs(x))
        seen = j if abs(x) > thr else seen
    return big, seen


@compiled(fastmath={"contract"})
def backward_rows(f, out, i1, i0, thr):
    """Rows i1 > i >= i0 (descending; i1 <= n - 2) of U x = g in place, with x's later rows in
    ``out``; returns the largest |x_i| of these rows and the last (lowest) row with |x_i| > ``thr``
    (i1 if none); registers as in :func:`forward_rows`."""
    u = np.uint64
    upp, uv, dinv = f.up_ptr, f.up_val, f.dinv
    p1 = out[i1]
    p2 = out[i1 + 1]
    big, seen = 0.0, i1
    for i in range(i1 - 1, i0 - 1, -1):
        ui = u(i)
        p0, pe = u(upp[ui]), u(upp[ui + u(1)])
        s = out[ui] * dinv[ui]
        for t in range(int(pe - p0) - 1, 1, -1):  # the farthest columns first
            ut = u(t)
            s -= uv[p0 + ut] * out[ui + u(1) + ut]
        s -= uv[p0 + u(1)] * p2
        x = s - uv[p0] * p1
        out[ui] = flush(x)
        p2, p1 = p1, x
        big = max(big, abs(x))
        seen = i if abs(x) > thr else seen
    return big, seen


#: rows per block of :func:`band_solve_local` between its tests for the end of the response
LOCAL_BLOCK = 16


@compiled(fastmath={"contract"})
def band_solve_local(f, r, out, first, last, tol):
    """x = A0⁻¹ r for a load r on rows [first, last], on the rows where x is not negligible.

    Returns (lo, hi): ``out[lo:hi]`` holds x, and every entry outside is below ``tol`` times
    the largest (the criterion of the cached columns' windows, ``WINDOW_TOL``). The other rows
    of ``r`` are scratch: those read are set to zero. g = U⁻ᵀ r vanishes above ``first``; below
    ``last`` it decays, and the forward sweep stops once every row a later row reads
    (``f.reach_lo``) is below ``tol`` times g's peak. The backward sweep starts there and stops
    the same way above ``first`` (``f.reach_hi``). The cost is that of the rows between the loads
    plus twice the decay length, whatever the length of the track.
    """
    n = r.size
    if first < 2 or n < 4 * LOCAL_BLOCK:
        for j in range(first):
            r[j] = 0.0
        for j in range(last + 1, n):
            r[j] = 0.0
        band_solve(f, r, out)
        return 0, n
    for j in range(f.reach_lo[first], first):
        out[j] = 0.0
    big = 0.0
    run = first  # rows run <= k < j are all negligible
    j = first
    while j < n:
        j1 = min(n, j + LOCAL_BLOCK)
        for k in range(max(j, last + 1), j1):
            r[k] = 0.0
        top, seen = forward_rows(f, r, out, j, j1, tol * big)
        big = max(big, top)
        run = max(run, seen + 1)
        j = j1
        # (not once row n - 2 is reached: the backward sweep starts from rows n - 2 and n - 1, which
        # the forward sweep must then have solved, not left as whatever ``out`` held)
        if j > last and j < n - 2 and run <= f.reach_lo[j]:
            break
    hi = j
    if hi >= n - 2:
        for i in range(n - 1, n - 3, -1):
            _backward_row(f, out, i)
        i = n - 2
    else:
        for k in range(hi, f.reach_hi[hi - 1] + 1):
            out[k] = 0.0
        i = hi
    big = 0.0
    run = i - 1  # rows i <= k <= run are all negligible
    while i > 0:
        i0 = max(0, i - LOCAL_BLOCK)
        for k in range(i0, min(i, f.reach_lo[first])):  # g = 0 above the first loaded row
            out[k] = 0.0
        top, seen = backward_rows(f, out, i, i0, tol * big)
        big = max(big, top)
        run = min(run, seen - 1)
        i = i0
        if i <= first and i > 0 and run >= f.reach_hi[i - 1]:
            break
    return i, hi


@compiled(fastmath={"contract"})
def segment_columns(f, basis, tol, r, col, z):
    """z[:, k] = A0⁻¹ e_basis[k], each by :func:`band_solve_local` on the rows where it is not
    negligible (``tol``), for a segment's basis (the cached columns, ``SpanCache``). ``z``: (n, d),
    zero on entry, and left zero outside the returned rows (lo, hi) that some column reaches;
    ``r`` (zero on entry and on return), ``col``: (n,) scratch. A column costs its window, not
    the whole track."""
    n = r.size
    lo, hi = n, 0
    for k in range(basis.size):
        b = basis[k]
        r[b] = 1.0
        a, e = band_solve_local(f, r, col, b, b, tol)
        r[b] = 0.0
        for i in range(a, e):
            z[i, k] = col[i]
        lo, hi = min(lo, a), max(hi, e)
    return lo, hi


@compiled
def small_solve(a, b, m, k, p=-1):
    """Solve a[:m, :m] x = b[:m, :k] in place (Gaussian elimination, partial pivoting). False if singular.

    With ``p >= 0`` the entries more than ``p`` below the diagonal and more than 2p above it are
    taken as zero (a band matrix: with the row exchanges of partial pivoting the upper band
    grows to 2p), and the work is O(m p²) instead of O(m³)."""
    lo = m - 1 if p < 0 else min(p, m - 1)
    up = m - 1 if p < 0 else min(2 * p, m - 1)
    for c in range(m):
        last = min(m, c + lo + 1)
        right = min(m, c + up + 1)
        piv = c
        big = abs(a[c, c])
        for r in range(c + 1, last):
            if abs(a[r, c]) > big:
                big = abs(a[r, c])
                piv = r
        if big == 0.0:
            return False
        if piv != c:
            for q in range(c, right):
                a[c, q], a[piv, q] = a[piv, q], a[c, q]
            for q in range(k):
                b[c, q], b[piv, q] = b[piv, q], b[c, q]
        for r in range(c + 1, last):
            f = a[r, c] / a[c, c]
            if f != 0.0:
                for q in range(c + 1, right):
                    a[r, q] -= f * a[c, q]
                for q in range(k):
                    b[r, q] -= f * b[c, q]
    for c in range(m - 1, -1, -1):
        right = min(m, c + up + 1)
        for q in range(k):
            s = b[c, q]
            for r in range(c + 1, right):
                s -= a[c, r] * b[r, q]
            b[c, q] = s / a[c, c]
    return True


@kernel(inline=True)
def local_dot(track, seg, vec, v):
    """vecᵀ v[basis of segment seg] for a segment-local vector."""
    t = 0.0
    for a in range(track.seg_size[seg]):
        t += vec[a] * v[np.uint64(track.seg_dofs[seg, a])]
    return t


# ---------------------------------------------------------------- the step
@compiled(fastmath={"contract", "reassoc", "nsz"})
def band_product(kb, v, out):
    """out = -K v for K in band rows, ``kb[r, k] = K[r, r - h + k]`` (half-bandwidth h, zeros
    outside K): contiguous rows and no index arrays, and each row's sum vectorised (with
    :func:`gram` and :func:`window_update`, the functions of the step whose summation order is the
    compiler's: each is compiled once, so a single run and a batch sum in the same order)."""
    n, width = kb.shape
    h = (width - 1) // 2
    u = np.uint64
    for r in range(h, n - h):  # the inner rows: all 2h + 1 entries
        ur, base = u(r), u(r - h)
        s = 0.0
        for k in range(width):
            s += kb[ur, u(k)] * v[base + u(k)]
        out[ur] = -s
    for r in range(min(h, n)):  # the first and the last h rows
        _band_row_edge(kb, v, out, r)
    for r in range(max(h, n - h), n):
        _band_row_edge(kb, v, out, r)


@compiled(inline=True)
def _band_row_edge(kb, v, out, r):
    n, width = kb.shape
    h = (width - 1) // 2
    s = 0.0
    for k in range(max(0, h - r), min(width, n + h - r)):
        s += kb[r, k] * v[r - h + k]
    out[r] = -s


@kernel
def free_rhs(track, y, w, rhs, v):
    """rhs = -(Δt²/2 K (y + Δt/2 w) + Δt²/2 C w) for the columns of (n, B) arrays (B cases; ``v``:
    (n, B) scratch). Δt²/2 K is held in band rows (``track.k_band``, :func:`band_product`) and a COO
    list of its few entries outside them."""
    dt = track.dt
    n, nb = y.shape
    kb = track.k_band
    if nb == 1:  # one case: each row's sum in registers
        v1, y1, w1 = v.reshape(n), y.reshape(n), w.reshape(n)
        for r in range(n):
            v1[r] = y1[r] + 0.5 * dt * w1[r]
        band_product(kb, v1, rhs.reshape(n))
    else:  # B cases: each row's sums over the cases at once
        for r in range(n):
            for b in range(nb):
                v[r, b] = y[r, b] + 0.5 * dt * w[r, b]
        h = (kb.shape[1] - 1) // 2
        u = np.uint64
        n4 = nb - nb % 4
        for r in range(n):
            ur = u(r)
            k0, k1 = max(0, h - r), min(kb.shape[1], n + h - r)
            for b0 in range(0, n4, 4):  # four cases at a time, their sums in registers
                ub = u(b0)
                a0 = a1 = a2 = a3 = 0.0
                for k in range(k0, k1):
                    f = kb[ur, u(k)]
                    q = u(r - h + k)
                    a0 -= f * v[q, ub]
                    a1 -= f * v[q, ub + u(1)]
                    a2 -= f * v[q, ub + u(2)]
                    a3 -= f * v[q, ub + u(3)]
                rhs[ur, ub], rhs[ur, ub + u(1)], rhs[ur, ub + u(2)], rhs[ur, ub + u(3)] = a0, a1, a2, a3
            for b in range(n4, nb):
                a0 = 0.0
                for k in range(k0, k1):
                    a0 -= kb[ur, u(k)] * v[u(r - h + k), b]
                rhs[ur, b] = a0
    for p in range(track.k_row.size):  # K's entries outside its band rows
        r, c, kv = np.uint64(track.k_row[p]), np.uint64(track.k_col[p]), track.k_half[p]
        for b in range(nb):
            rhs[r, b] -= kv * v[c, b]
    for p in range(track.c_row.size):
        r, c, cv = np.uint64(track.c_row[p]), np.uint64(track.c_col[p]), track.c_half[p]
        for b in range(nb):
            rhs[r, b] -= cv * w[c, b]


@compiled(fastmath={"contract"})
def band_solve_many(f, rhs):
    """rhs := A0⁻¹ rhs for the columns of an (n, B) array, in place (``f``: the :class:`BandFactor`):
    the B substitutions interleaved row by row, four columns at a time with their sums in registers."""
    n, nb = rhs.shape
    if nb == 1:
        col = rhs.reshape(n)  # (contiguous; rhs[:, 0] would be compiled for any layout)
        band_solve(f, col, col)
        return
    u = np.uint64
    lp, lv, upp, uv, dinv = f.lo_ptr, f.lo_val, f.up_ptr, f.up_val, f.dinv
    n4 = nb - nb % 4
    for j in range(n):  # Uᵀ g = r
        uj = u(j)
        p0, pe = u(lp[uj]), u(lp[uj + u(1)])
        _row_many(lv, p0, pe, uj - (pe - p0), dinv[uj], rhs, uj, n4)
    for i in range(n - 1, -1, -1):  # U x = g
        ui = u(i)
        _row_many(uv, u(upp[ui]), u(upp[ui + u(1)]), ui + u(1), dinv[ui], rhs, ui, n4)


@compiled(inline=True, fastmath={"contract"})
def _row_many(val, p0, pe, base, d, rhs, row, n4):
    """rhs[row, :] = flush(d rhs[row, :] - Σ_t val[p0 + t] rhs[base + t, :]) (:func:`band_solve_many`;
    four columns at a time with their sums in registers, then the last B mod 4)."""
    u = np.uint64
    for b0 in range(0, n4, 4):
        c0, c1, c2, c3 = u(b0), u(b0 + 1), u(b0 + 2), u(b0 + 3)
        a0, a1, a2, a3 = rhs[row, c0] * d, rhs[row, c1] * d, rhs[row, c2] * d, rhs[row, c3] * d
        for t in range(pe - p0):
            g = val[p0 + t]
            i = base + t
            a0 -= g * rhs[i, c0]
            a1 -= g * rhs[i, c1]
            a2 -= g * rhs[i, c2]
            a3 -= g * rhs[i, c3]
        rhs[row, c0], rhs[row, c1], rhs[row, c2], rhs[row, c3] = flush(a0), flush(a1), flush(a2), flush(a3)
    for b in range(n4, rhs.shape[1]):
        a0 = rhs[row, b] * d
        for t in range(pe - p0):
            a0 -= val[p0 + t] * rhs[base + t, b]
        rhs[row, b] = flush(a0)


@kernel(inline=True)
def add_velocity_step(track, w, z):
    """z += Δt w (columns of (n, B) arrays): the free increment from A0⁻¹ (...)."""
    n, nb = z.shape
    for r in range(n):
        for b in range(nb):
            z[r, b] += track.dt * w[r, b]


@kernel(inline=True)
def _advance_one(track, y, w, y_prev, z, live):
    """:func:`advance_state` for one case (contiguous vectors)."""
    finite = True
    for r in range(y.size):
        x = y[r] + z[r]
        finite &= (x - x) == 0.0  # False for inf and nan; a logical AND has no floating-point chain
    if not finite:
        live[0] = False
        return 1
    dt = track.dt
    for r in range(y.size):
        yn = flush(y[r] + z[r])
        w[r] = flush(2.0 * (yn - y[r]) / dt - w[r])
        y_prev[r] = y[r]
        y[r] = yn
    return 0


@kernel
def advance_state(track, y, w, y_prev, z, live, probe):
    """y, w (columns of (n, B) arrays) to the end of the step: y += z, w = 2 z/Δt - w, for the
    columns with ``live[b]``; a column whose new state is not finite is left as it was and its
    ``live[b]`` cleared. Returns the number of such columns (``probe``: (B,) scratch)."""
    n, nb = y.shape
    if nb == 1:
        return _advance_one(track, y.reshape(n), w.reshape(n), y_prev.reshape(n), z.reshape(n), live) if live[0] else 0
    bad = 0
    for b in range(nb):
        probe[b] = 0.0  # 0 while every y + z of the column is finite (inf * 0 and nan * 0 are nan)
    for r in range(n):
        for b in range(nb):
            probe[b] += (y[r, b] + z[r, b]) * 0.0
    for b in range(nb):
        if live[b] and probe[b] != 0.0:
            live[b] = False
            bad += 1
    dt = track.dt
    for r in range(n):
        for b in range(nb):  # (selects, not branches: the loop over the cases vectorises)
            on, yo = live[b], y[r, b]
            yn = flush(yo + z[r, b])
            wn = flush(2.0 * (yn - yo) / dt - w[r, b])
            w[r, b] = wn if on else w[r, b]
            y_prev[r, b] = yo if on else y_prev[r, b]
            y[r, b] = yn if on else yo
    return bad


@kernel(fastmath={"contract", "reassoc", "nsz"})
def gram(track, ch, act, m, cache, tt, tq, qq):
    """tt = Tᵀ A0⁻¹ T, tq[a, b] = T_aᵀ A0⁻¹ q_b, qq = qᵀ A0⁻¹ q of the active channels, through
    the cached columns of each channel's segment. Channels whose windows do not meet have exact
    zeros; returns the bandwidth, the largest |a - b| of a pair that meets. Not inlined, so that
    its own fastmath flags let the compiler vectorise the sums over a row of the cached columns
    (contiguous: the cache holds them by rows): 1.8x faster with 16 wheels."""
    bw = 0
    for b in range(m):
        cb = act[b]
        sb = ch.seg[cb]
        sl = cache.slot_of[sb]
        lo, hi = cache.lo[sl], cache.hi[sl]
        for a in range(b + 1):
            ca = act[a]
            sa = ch.seg[ca]
            da = track.seg_size[sa]
            t_t = 0.0
            t_q = 0.0
            q_t = 0.0
            q_q = 0.0
            if not (track.seg_dofs[sa, da - 1] < lo or track.seg_dofs[sa, 0] >= hi):
                bw = max(bw, b - a)
                for i in range(da):
                    rr0 = track.seg_dofs[sa, i] - lo
                    if rr0 < 0 or rr0 >= hi - lo:
                        continue
                    rr = np.uint64(rr0)
                    xt = 0.0
                    xq = 0.0
                    for j in range(track.seg_size[sb]):
                        uj = np.uint64(j)
                        zz = cache.pool[sl, rr, uj]
                        xt += zz * ch.t_local[cb, uj]
                        xq += zz * ch.q_local[cb, uj]
                    t_t += ch.t_local[ca, i] * xt
                    t_q += ch.t_local[ca, i] * xq
                    q_t += ch.q_local[ca, i] * xt
                    q_q += ch.q_local[ca, i] * xq
            tt[a, b] = t_t
            tt[b, a] = t_t
            tq[a, b] = t_q  # t_aᵀ A0⁻¹ q_b
            tq[b, a] = q_t  # q_aᵀ A0⁻¹ t_b = t_bᵀ A0⁻¹ q_a
            qq[a, b] = q_q
            qq[b, a] = q_q
    return bw


@compiled(inline=True)
def band_cholesky(a, n, p):
    """a[:n, :n] = L Lᵀ in place for a symmetric a of bandwidth p: its lower band read, L written
    there with its diagonal inverted (the solves multiply by it). False unless a is positive definite."""
    for j in range(n):
        d = a[j, j]
        for k in range(max(0, j - p), j):
            d -= a[j, k] * a[j, k]
        if not d > 0.0:
            return False
        inv = 1.0 / math.sqrt(d)
        a[j, j] = inv
        for i in range(j + 1, min(n, j + p + 1)):
            t = a[i, j]
            for k in range(max(0, i - p), j):
                t -= a[i, k] * a[j, k]
            a[i, j] = t * inv
    return True


@compiled(inline=True)
def _cholesky_forward(l, p, x, i):
    """Row i of L y = x in place (rows i - p .. i - 1 of y already in x)."""
    t = x[i]
    for k in range(max(0, i - p), i):
        t -= l[i, k] * x[k]
    x[i] = t * l[i, i]


@compiled(inline=True)
def _cholesky_backward(l, p, x, i, end):
    """Row i of Lᵀ u = y in place (rows i + 1 .. i + p of u already in x; rows from ``end`` zero)."""
    t = x[i]
    for k in range(i + 1, min(end, i + p + 1)):
        t -= l[k, i] * x[k]
    x[i] = t * l[i, i]


@compiled(inline=True)
def cholesky_solve(l, p, n, x):
    """x := (L Lᵀ)⁻¹ x for the factor of :func:`band_cholesky`."""
    for i in range(n):
        _cholesky_forward(l, p, x, i)
    for i in range(n - 1, -1, -1):
        _cholesky_backward(l, p, x, i, n)


@kernel
def woodbury(track, ch, act, m, z, tq, qq, tz, ty, sol, work, bw):
    """Correct tz = Tᵀ A0⁻¹ T and ty = Tᵀ (y + z) for the hats (A_M = A0 - Σ_h Δt²/4 C_h q_h q_hᵀ).

    The capacitance Cap = 4/(Δt² C) - qᵀ A0⁻¹ q of the hats is a band matrix of bandwidth ``bw``
    (``gram``: the channels' windows meet only that far), positive definite (A_M is): its banded
    Cholesky factor goes to ``sol[:, 1:]``, and ``sol[h, 0]`` = (Cap⁻¹ qᵀ Δy*)_h. The correction
    of tz, X Cap⁻¹ Xᵀ with X[h, b] = tq[b, h], is taken through Y = Cap⁻¹ Xᵀ (in ``work.jac``),
    whose substitutions run along the rows of Y for all its columns at once. Returns (the number
    of hats, -1 if Cap is not positive definite; the bandwidth of S = Tᵀ A_M⁻¹ T beyond which
    its entries are below WINDOW_TOL √(S_aa S_bb), the criterion of the cached columns).
    """
    dt = track.dt
    hats, cnt = work.hats, work.cnt
    nh = 0
    for a in range(m):
        cnt[a] = nh
        if ch.compliance[act[a]] > 0.0:
            hats[nh] = a
            nh += 1
    cnt[m] = nh
    if nh == 0:
        return 0, band_of(tz, m, WINDOW_TOL, bw, work.col)
    lf = sol[:, 1:]
    for h1 in range(nh):  # hats h1, h2 whose windows meet have |h1 - h2| <= bw
        a1 = hats[h1]
        for h2 in range(max(0, h1 - bw), h1 + 1):
            lf[h1, h2] = -qq[a1, hats[h2]]
        lf[h1, h1] += 4.0 / (dt * dt * ch.compliance[act[a1]])
        sol[h1, 0] = local_dot(track, ch.seg[act[a1]], ch.q_local[act[a1]], z)
    if not band_cholesky(lf, nh, bw):
        return -1, 0
    r = sol[:, 0]
    cholesky_solve(lf, bw, nh, r)
    for a in range(m):  # tq[a, hats[h]] vanishes unless |a - hats[h]| <= bw
        for h in range(cnt[max(0, a - bw)], cnt[min(m, a + bw + 1)]):
            ty[a] += tq[a, hats[h]] * r[h]
    y = work.jac
    for h in range(nh):  # Y = Cap⁻¹ Xᵀ: L G = Xᵀ (row h of G vanishes beyond column hats[h] + bw) ...
        b0, end = max(0, hats[h] - bw), min(m, hats[h] + bw + 1)
        for b in range(b0):
            y[h, b] = 0.0
        for b in range(b0, end):
            y[h, b] = tq[b, hats[h]]
        for k in range(max(0, h - bw), h):
            _row_axpy(y, h, k, -lf[h, k], end)
        _row_scale(y, h, lf[h, h], end, m)
    for h in range(nh - 1, -1, -1):  # ... then Lᵀ Y = G
        for k in range(h + 1, min(nh, h + bw + 1)):
            _row_axpy(y, h, k, -lf[k, h], m)
        _row_scale(y, h, lf[h, h], m, m)
    for a in range(m):  # tz += X Y, by rows
        for h in range(cnt[max(0, a - bw)], cnt[min(m, a + bw + 1)]):
            _row_axpy2(tz, a, y, h, tq[a, hats[h]], m)
    return nh, band_of(tz, m, WINDOW_TOL, m - 1, work.col)


@compiled(inline=True)
def _row_axpy(y, h, k, f, end):
    """y[h, :end] += f y[k, :end]."""
    for b in range(end):
        y[h, b] += f * y[k, b]


@compiled(inline=True)
def _row_axpy2(tz, a, y, h, f, m):
    """tz[a, :m] += f y[h, :m]."""
    for b in range(m):
        tz[a, b] += f * y[h, b]


@compiled(inline=True)
def _row_scale(y, h, f, end, m):
    """y[h, :end] *= f and y[h, end:m] = 0."""
    for b in range(end):
        y[h, b] *= f
    for b in range(end, m):
        y[h, b] = 0.0


@kernel
def woodbury_terms(track, ch, act, m, tq, pbar, sol, nh, bw, work):
    """The hats' Woodbury terms β = Cap⁻¹ qᵀ (Δy* + Δt²/2 A0⁻¹ T P̄) into ``work.beta`` (by hat):
    ``sol[:, 0]`` plus one solve with the capacitance's factor (:func:`woodbury`)."""
    hats, beta = work.hats, work.beta
    for h in range(nh):
        t = 0.0
        b0 = hats[h]
        for b in range(max(0, b0 - bw), min(m, b0 + bw + 1)):
            t += tq[b, b0] * pbar[b]
        beta[h] = 0.5 * track.dt * track.dt * t
    cholesky_solve(sol[:, 1:], bw, nh, beta)
    for h in range(nh):
        beta[h] += sol[h, 0]


@kernel
def solve_compressions(track, ch, act, m, old, r0, s, delta, pbar, work, ps):
    """Newton with backtracking on h(δ) + S P̄(δ; δ_old) = r0 for the active channels, S of
    bandwidth ``ps`` (its entries beyond are not read).

    Returns (iterations, status, residual); ``delta`` and ``pbar`` hold the solution.
    """
    tol, g, dpb, dh, gt, pbt, dpbt, dht, trial, dd = work.vec
    jac, rhs = work.jac, work.rhs
    p = jacobian_band(s, m, ps, work.col)
    for a in range(m):
        delta[a] = old[a]
        tol[a] = 8 * _EPS * (abs(r0[a]) + abs(old[a]) + 1e-9)
    _residual(track, ch, act, m, delta, old, s, r0, ps, (g, pbar, dpb, dh))
    for it in range(NEWTON_MAX_ITER):
        for a in range(m):  # the band small_solve reads: p below, 2p above (row exchanges)
            for b in range(max(0, a - p), min(m, a + p + 1)):
                jac[a, b] = s[a, b] * dpb[b]
            for b in range(min(m, a + p + 1), min(m, a + 2 * p + 1)):
                jac[a, b] = 0.0
            jac[a, a] += dh[a]
            rhs[a, 0] = g[a]
        if not small_solve(jac, rhs, m, 1, p):
            return it, SINGULAR, 0.0
        gn = 0.0
        for a in range(m):
            dd[a] = -rhs[a, 0]
            gn += g[a] * g[a]
        gn = math.sqrt(gn)
        lam = 1.0
        while True:
            for a in range(m):
                trial[a] = delta[a] + lam * dd[a]
            _residual(track, ch, act, m, trial, old, s, r0, ps, (gt, pbt, dpbt, dht))
            gtn = 0.0
            small = True
            for a in range(m):
                gtn += gt[a] * gt[a]
                if not abs(lam * dd[a]) <= tol[a]:
                    small = False
            if math.sqrt(gtn) < gn or lam < 1e-6 or small:
                break
            lam *= 0.5
        converged = True
        for a in range(m):
            delta[a], g[a], pbar[a], dpb[a], dh[a] = trial[a], gt[a], pbt[a], dpbt[a], dht[a]
            if not abs(g[a]) <= tol[a]:
                converged = False
        if small or converged:
            return it + 1, OK, 0.0
    res = 0.0
    for a in range(m):
        if not abs(g[a]) <= res:  # NaN propagates
            res = abs(g[a])
    return NEWTON_MAX_ITER, NEWTON_FAIL, res


#: S's entries below this fraction of its diagonal are left out of Newton's Jacobian (not out of
#: the residual, so the solution is unchanged; only the convergence rate could be, negligibly)
JACOBIAN_CUT = 1e-13


@compiled(inline=True)
def band_of(s, m, cut, pmax, diag):
    """The bandwidth of a symmetric S (at most ``pmax``) beyond which |S[a, b]| < cut √(S[a, a] S[b, b])
    (S = Tᵀ A_M⁻¹ T: the coupling of channels far apart along the track decays fast); every entry
    of a row's upper part is tested, whatever the channels' order (``diag``: (m,) scratch)."""
    for a in range(m):
        diag[a] = cut * abs(s[a, a])
    p = 0
    for a in range(m):
        far = a
        for b in range(a + 1, min(m, a + pmax + 1)):  # (a select, not a branch: it vectorises)
            t = s[a, b]
            far = b if t * t > diag[a] * diag[b] else far
        p = max(p, far - a)
    return p


@compiled(inline=True)
def jacobian_band(s, m, ps, diag):
    """The bandwidth of S's entries above JACOBIAN_CUT (:func:`band_of`), within its band ``ps``."""
    return band_of(s, m, JACOBIAN_CUT, ps, diag)


@kernel
def _residual(track, ch, act, m, d, old, s, r0, ps, out):
    """g = h(δ) + S P̄ - r0, with P̄, ∂P̄/∂δ and h'(δ) of every active channel (S of bandwidth ps),
    into ``out`` = (g, P̄, ∂P̄/∂δ, h')."""
    g, pbar, dpbar, dh = out
    for a in range(m):
        c = act[a]
        pbar[a], dpbar[a], g[a], dh[a] = step_force(track.law, ch.coef[c], ch.alpha[c], d[a], old[a],
                                                    series_compliance(ch, c), track.radius, ch.dx2[c])
    for a in range(m):
        t = 0.0
        for b in range(max(0, a - ps), min(m, a + ps + 1)):
            t += s[a, b] * pbar[b]
        g[a] += t - r0[a]


@kernel
def apply_increment(track, ch, act, m, pbar, beta, nh, cache, z, rhs, dy, work):
    """z += A0⁻¹ Σ_c (Δt²/2 P̄_c T_c + β_c q_c), β the hat amplitudes' Woodbury terms (by hat,
    :func:`woodbury_terms`): through the
    cached columns, or, when the windows are long, one more banded solve on the rows the loads
    reach (:func:`band_solve_local`)."""
    half = 0.5 * track.dt * track.dt
    n = z.size
    cost = 0
    r_lo, r_hi = n, 0  # the windows' union, accumulated in dy (contiguous) and added to z once
    first, last = n, 0  # the loaded rows
    for a in range(m):
        seg = ch.seg[act[a]]
        sl = cache.slot_of[seg]
        cost += (cache.hi[sl] - cache.lo[sl]) * track.seg_size[seg]
        r_lo, r_hi = min(r_lo, cache.lo[sl]), max(r_hi, cache.hi[sl])
        first, last = min(first, track.seg_dofs[seg, 0]), max(last, track.seg_dofs[seg, track.seg_size[seg] - 1])
    # the local solve's forward sweep runs from the first loaded row to about the windows' end, its
    # backward sweep over about their union; the windows cost about 0.8 cycles per entry, a sweep
    # about 2 per row and entry of the factor's row (measured: the windows cost less for one or two
    # wheels on the 101 x 3 track, more for any wheel on the 501 x 8 one, with its wider segments)
    windows = cost * n <= 5 * (2 * r_hi - first - r_lo) * (track.factor.lo_val.size + n) // 2
    acc = dy if windows else rhs
    for r in range(r_lo if windows else first, r_hi if windows else last + 1):
        acc[r] = 0.0
    h = 0
    for a in range(m):
        c = act[a]
        seg = ch.seg[c]
        amp = 0.0
        if nh > 0 and ch.compliance[c] > 0.0:
            amp = beta[h]
            h += 1
        sl = cache.slot_of[seg]
        lo = cache.lo[sl]
        d = track.seg_size[seg]
        coef = work.coef
        for q in range(d):
            coef[q] = half * pbar[a] * ch.t_local[c, q] + amp * ch.q_local[c, q]
        if windows:
            window_update(cache.pool[sl], coef, d, lo, cache.hi[sl] - lo, dy)
        else:
            for q in range(d):
                rhs[track.seg_dofs[seg, q]] += coef[q]
    if not windows:
        r_lo, r_hi = band_solve_local(track.factor, rhs, dy, first, last, WINDOW_TOL)
    for r in range(r_lo, r_hi):
        ur = np.uint64(r)
        z[ur] += dy[ur]


@compiled(fastmath={"contract", "reassoc", "nsz"})
def window_update(cols, coef, d, lo, rows, dy):
    """dy[lo + i] += Σ_q cols[i, q] coef[q] for the rows i < ``rows`` of a segment's cached columns
    (stored by rows, so each row's sum is one contiguous dot product, vectorised)."""
    u = np.uint64
    ulo = u(lo)
    for i in range(rows):
        ui = u(i)
        s = 0.0
        for q in range(d):
            s += cols[ui, u(q)] * coef[u(q)]
        dy[ulo + ui] += s


@compiled
def wheel_recursion(u, v, force, mass, dt):
    """Exact integration of m ü = f over a step with f constant (Eq. (10) as a recursion)."""
    acc = force / mass
    return u + dt * v + 0.5 * dt * dt * acc, v + dt * acc


# ---------------------------------------------------------------- statics (once per run)
def static_displacement(stiffness: sp.spmatrix, loads: list, forces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """y with K̃ y = Σ T_i F_i: the bordered system [[K, Q], [Qᵀ, diag(k_hh)]] [y; Δu] = [Σ N F; F]
    for :class:`~solver.hat.PointLoad` ``loads`` (global DOFs); returns y and each load's Δu (0
    without a hat)."""
    hats = [ld for ld in loads if ld.has_hat]
    n = stiffness.shape[0]
    nh = len(hats)
    k = sp.csc_matrix(stiffness)
    if nh:
        rows = np.concatenate([ld.q_idx for ld in hats])
        cols = np.concatenate([np.full(ld.q_idx.size, i) for i, ld in enumerate(hats)])
        q = sp.coo_matrix((np.concatenate([ld.q_val for ld in hats]), (rows, cols)), shape=(n, nh))
        khh = sp.diags([1.0 / ld.compliance for ld in hats])
        k = sp.bmat([[k, q], [q.T, khh]], format="csc")
    rhs = np.zeros(n + nh)
    hi = 0
    for ld, f in zip(loads, forces, strict=True):
        np.add.at(rhs, ld.n_idx, ld.n_val * f)
        if ld.has_hat:
            rhs[n + hi] = f
            hi += 1
    sol = spla.spsolve(k, rhs)
    if not np.all(np.isfinite(sol)):
        raise np.linalg.LinAlgError("static equilibrium has no solution: is the track supported?")
    amp = np.zeros(len(loads))
    amp[[i for i, ld in enumerate(loads) if ld.has_hat]] = sol[n:]
    return sol[:n].copy(), amp
