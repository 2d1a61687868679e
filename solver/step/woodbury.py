"""The hats' Woodbury correction of one step (docs/model.md §6, §11), as compiled functions.

A_M differs from the constant A0 by one rank-one term per hat (A_M = A0 - Σ_h Δt²/4 C_h q_h q_hᵀ), so
each step takes, from the free increment Δy* (:mod:`solver.step.hat_state`, ``free_increment``):

1. :func:`gram`: the small matrices Tᵀ A0⁻¹ T, Tᵀ A0⁻¹ q, qᵀ A0⁻¹ q of the channels' load
   vectors T = N - C q and hat couplings q, from the cached columns Z_s = A0⁻¹ E_s of their
   hat segments (``SpanCache``; A0⁻¹ decays fast away from a segment, so a window of rows is kept);
2. :func:`woodbury`: the correction for the hats, giving the increment as an affine function
   Δy = Δy* + Δt²/2 Z P̄ and S = Tᵀ Z (the compressions then follow by :mod:`solver.step.contact_newton`);
3. :func:`woodbury_terms` and :func:`apply_increment`: the rail's increment for the contact forces P̄,
   through the cached columns (:func:`window_update`) or one local banded solve.
"""

from __future__ import annotations

import numpy as np

from ..jit import compiled, kernel
from .contact_newton import band_of
from .linalg import band_cholesky, band_solve_local, cholesky_solve

#: A0⁻¹ columns are kept on the rows where some entry exceeds this fraction of the column's peak
#: (``SpanCache``), and a local solve (:func:`band_solve_local`) stops where its response does
WINDOW_TOL = 2.0**-60


@kernel(inline=True)
def local_dot(track, seg, vec, v):
    """vecᵀ v[basis of segment seg] for a segment-local vector."""
    t = 0.0
    for a in range(track.seg_size[seg]):
        t += vec[a] * v[np.uint64(track.seg_dofs[seg, a])]
    return t


@kernel(fastmath={"contract", "reassoc", "nsz"})
def gram(track, ch, act, m, cache, tt, tq, qq, oq):
    """tt[a, b] = O_aᵀ A0⁻¹ T_b (O the observation vectors ``t_obs``, T the loads), tq[a, b] = T_aᵀ A0⁻¹ q_b,
    oq[a, b] = O_aᵀ A0⁻¹ q_b, qq = qᵀ A0⁻¹ q of the active channels, through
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
            t_o = 0.0
            t_q = 0.0
            o_q = 0.0
            q_o = 0.0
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
                    xo = 0.0
                    xq = 0.0
                    for j in range(track.seg_size[sb]):
                        uj = np.uint64(j)
                        zz = cache.pool[sl, rr, uj]
                        xt += zz * ch.t_local[cb, uj]
                        xo += zz * ch.t_obs[cb, uj]
                        xq += zz * ch.q_local[cb, uj]
                    t_t += ch.t_obs[ca, i] * xt
                    t_o += ch.t_local[ca, i] * xo
                    t_q += ch.t_local[ca, i] * xq
                    o_q += ch.t_obs[ca, i] * xq
                    q_o += ch.q_local[ca, i] * xo
                    q_t += ch.q_local[ca, i] * xt
                    q_q += ch.q_local[ca, i] * xq
            tt[b, a] = t_o  # T_aᵀ A0⁻¹ O_b = O_bᵀ A0⁻¹ T_a (with a hat O = T: tt symmetric)
            tt[a, b] = t_t
            tq[a, b] = t_q  # t_aᵀ A0⁻¹ q_b
            tq[b, a] = q_t  # q_aᵀ A0⁻¹ t_b = t_bᵀ A0⁻¹ q_a
            oq[b, a] = q_o  # q_aᵀ A0⁻¹ O_b
            oq[a, b] = o_q
            qq[a, b] = q_q
            qq[b, a] = q_q
    return bw


@kernel
def woodbury(track, ch, scratch, m, z, bw):
    """Correct tz = Tᵀ A0⁻¹ T and ty = Tᵀ (y + z) for the hats (A_M = A0 - Σ_h Δt²/4 C_h q_h q_hᵀ).

    The capacitance Cap = 4/(Δt² C) - qᵀ A0⁻¹ q of the hats is a band matrix of bandwidth ``bw``
    (``gram``: the channels' windows meet only that far), positive definite (A_M is): its banded
    Cholesky factor goes to ``sol[:, 1:]``, and ``sol[h, 0]`` = (Cap⁻¹ qᵀ Δy*)_h. The correction
    of tz = Oᵀ A0⁻¹ T, X_O Cap⁻¹ Xᵀ with X[h, b] = tq[b, h] and X_O[a, h] = oq[a, h] (the observation
    side; = X with O = T), is taken through Y = Cap⁻¹ Xᵀ (in ``work.jac``),
    whose substitutions run along the rows of Y for all its columns at once. Returns (the number
    of hats, -1 if Cap is not positive definite; the bandwidth of S = Oᵀ A_M⁻¹ T beyond which
    its entries are below WINDOW_TOL √(S_aa S_bb), the criterion of the cached columns).
    ``scratch``: ``kernel.Scratch`` (its act, tq, qq, tz, ty, sol and work).
    """
    act, tq, oq, qq, tz, ty = scratch.act, scratch.tq, scratch.oq, scratch.qq, scratch.tz, scratch.ty
    sol, work = scratch.sol, scratch.work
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
            ty[a] += oq[a, hats[h]] * r[h]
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
            _row_axpy2(tz, a, y, h, oq[a, hats[h]], m)
    return nh, band_of(tz, m, WINDOW_TOL, m - 1, work.col)


@compiled(inline="ir")
def _row_axpy(y, h, k, f, end):
    """y[h, :end] += f y[k, :end]."""
    for b in range(end):
        y[h, b] += f * y[k, b]


@compiled(inline="ir")
def _row_axpy2(tz, a, y, h, f, m):
    """tz[a, :m] += f y[h, :m]."""
    for b in range(m):
        tz[a, b] += f * y[h, b]


@compiled(inline="ir")
def _row_scale(y, h, f, end, m):
    """y[h, :end] *= f and y[h, end:m] = 0."""
    for b in range(end):
        y[h, b] *= f
    for b in range(end, m):
        y[h, b] = 0.0


@kernel
def woodbury_terms(track, ch, scratch, m, nh, bw):
    """The hats' Woodbury terms β = Cap⁻¹ qᵀ (Δy* + Δt²/2 A0⁻¹ T P̄) into ``work.beta`` (by hat):
    ``sol[:, 0]`` plus one solve with the capacitance's factor (:func:`woodbury`)."""
    tq, pbar, sol, work = scratch.tq, scratch.pbar, scratch.sol, scratch.work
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
def apply_increment(track, ch, scratch, m, nh, cache, z):
    """z += A0⁻¹ Σ_c (Δt²/2 P̄_c T_c + β_c q_c), β the hat amplitudes' Woodbury terms (by hat,
    :func:`woodbury_terms`): through the
    cached columns, or, when the windows are long, one more banded solve on the rows the loads
    reach (:func:`band_solve_local`)."""
    act, pbar, rhs, dy, work = scratch.act, scratch.pbar, scratch.rhs, scratch.dy, scratch.work
    beta = work.beta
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
