"""The banded and dense linear algebra of the step (docs/model.md §11), as compiled functions.

A0 = M + Δt²/4 K0 + Δt/2 C is factorised once (banded Cholesky, LAPACK dpbtrf:
:class:`BandedCholesky`) and held by rows of its envelope (:class:`BandFactor`, :func:`band_factor`).
Each step solves with it by forward and backward substitution: one right-hand side
(:func:`band_solve`, by :func:`forward_rows` and :func:`backward_rows`), many (:func:`band_solve_many`,
B cases stepped together) or a load on a few rows, on the rows its response reaches
(:func:`band_solve_local`; the cached columns A0⁻¹ E_s of a segment, :func:`segment_columns`).
:func:`band_product` is the product with K in band rows (the free step's right-hand side);
:func:`small_solve` (Gaussian elimination, dense or banded) and :func:`band_cholesky` /
:func:`cholesky_solve` are the small systems of the contact (Newton's Jacobian, the hats' capacitance); the
Cholesky pair are kernels (``solver.jit.kernel``): only the step's kernels call them, so they are compiled
only to be linked into the loop, once per argument type (a strided column of the scratch, or a vector).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp
from scipy.linalg import lapack

from ..jit import compiled, kernel
from ..jit_views import flat

#: state values below this magnitude are flushed to zero: far from the wheels on a long track the
#: solution decays into subnormal numbers, whose arithmetic is ~100x slower on x86
TINY = 1e-250


@compiled(inline=True)
def flush(x):
    return x if abs(x) >= TINY else 0.0


@compiled(inline=True)
def add_scaled(out, a, col, lo, hi, base):
    """out[i] += a col[i - base] for lo <= i < hi: a multiple of a column held from row ``base``. Compiled
    (inlined into its compiled callers), so that the reference engine, which interprets the kernels that
    call it, does not run the sum element by element in Python."""
    u = np.uint64  # (unsigned indices: the loop is vectorised)
    for i in range(u(lo), u(hi)):
        out[i] += a * col[i - u(base)]


@compiled(inline=True)
def add_multiple(x, c, w, out):
    """out = x + c w, elementwise, for 1-D or 2-D arrays of one shape (``out`` may be ``x``). Compiled, as
    :func:`add_scaled`."""
    if x.ndim == 1:  # (numba compiles the one branch of the arrays' dimension, without a reshape's call)
        for i in range(x.shape[0]):
            out[i] = x[i] + c * w[i]
    else:
        for i in range(x.shape[0]):
            for j in range(x.shape[1]):
                out[i, j] = x[i, j] + c * w[i, j]


@compiled(inline=True)
def subtract_coo_product(row, col, val, x, out):
    """out -= A x for the columns of (n, B) arrays, A given by its entries (COO: ``row``, ``col``, ``val``).
    Compiled, as :func:`add_scaled`."""
    nb = x.shape[1]
    for p in range(row.size):
        r, c, a = np.uint64(row[p]), np.uint64(col[p]), val[p]
        for b in range(nb):
            out[r, b] -= a * x[c, b]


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


@compiled(inline="ir")
def _forward_row(f, r, out, j):
    """Row j of Uᵀ g = r by a plain loop (the first two rows, whose envelope is shorter)."""
    x = r[j] * f.dinv[j]
    p0 = f.lo_ptr[j]
    base = j - (f.lo_ptr[j + 1] - p0)
    for t in range(j - base):
        x -= f.lo_val[p0 + t] * out[base + t]
    out[j] = flush(x)


@compiled(inline="ir")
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


@compiled(inline="ir")
def _band_row_edge(kb, v, out, r):
    n, width = kb.shape
    h = (width - 1) // 2
    s = 0.0
    for k in range(max(0, h - r), min(width, n + h - r)):
        s += kb[r, k] * v[r - h + k]
    out[r] = -s


@compiled(fastmath={"contract"})
def band_solve_many(f, rhs):
    """rhs := A0⁻¹ rhs for the columns of an (n, B) array, in place (``f``: the :class:`BandFactor`):
    the B substitutions interleaved row by row, four columns at a time with their sums in registers."""
    n, nb = rhs.shape
    if nb == 1:
        col = flat(rhs)  # (contiguous; rhs[:, 0] would be compiled for any layout)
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


@compiled(inline="ir", fastmath={"contract"})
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


@kernel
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


@kernel
def _cholesky_forward(l, p, x, i):
    """Row i of L y = x in place (rows i - p .. i - 1 of y already in x)."""
    t = x[i]
    for k in range(max(0, i - p), i):
        t -= l[i, k] * x[k]
    x[i] = t * l[i, i]


@kernel
def _cholesky_backward(l, p, x, i, end):
    """Row i of Lᵀ u = y in place (rows i + 1 .. i + p of u already in x; rows from ``end`` zero)."""
    t = x[i]
    for k in range(i + 1, min(end, i + p + 1)):
        t -= l[k, i] * x[k]
    x[i] = t * l[i, i]


@kernel
def cholesky_solve(l, p, n, x):
    """x := (L Lᵀ)⁻¹ x for the factor of :func:`band_cholesky`."""
    for i in range(n):
        _cholesky_forward(l, p, x, i)
    for i in range(n - 1, -1, -1):
        _cholesky_backward(l, p, x, i, n)


class BandedCholesky:
    """Cholesky factor of a sparse SPD matrix stored in LAPACK upper band form.

    ``solve(B)`` takes a vector or an (n, k) array and solves all k columns in one call.
    """

    def __init__(self, a: sp.spmatrix) -> None:
        a = sp.coo_matrix(a)
        upper = a.row <= a.col
        r, c, v = a.row[upper], a.col[upper], a.data[upper]
        self.n = a.shape[0]
        self.bandwidth = int(np.max(c - r)) if r.size else 0
        ab = np.zeros((self.bandwidth + 1, self.n), order="F")
        np.add.at(ab, (self.bandwidth + r - c, c), v)
        cb, info = lapack.dpbtrf(ab, lower=0)
        if info != 0:
            raise np.linalg.LinAlgError(
                f"matrix is not positive definite (LAPACK dpbtrf info={info}): is the track supported?"
            )
        self.factor = cb  #: LAPACK upper band factor: factor[b + i - j, j] = U[i, j]

    def solve(self, b: np.ndarray) -> np.ndarray:
        x, info = lapack.dpbtrs(self.factor, b, lower=0)
        if info != 0:  # pragma: no cover - only on malformed input
            raise ValueError(f"dpbtrs failed with info={info}")
        return x
