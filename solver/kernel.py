"""Compiled stepping kernel for the fast path (numba, ``cache=True``); see ``fast_stepper.py``.

``run_steps`` advances the state of :class:`~solver.fast_stepper.FastStepper` by many steps
per call with the same arithmetic as :meth:`solver.stepper.Stepper.step` (MODEL.md §6–7):

* z = A0⁻¹ rhs for rhs = Δt M w − Δt²/2 K y + Σ_h Δt²/2 C_h (q_hᵀ y) q_h, computed as
  z = Δt w − A0⁻¹ (Δt²/2 K (y + Δt/2 w) + Δt²/2 C w − hat terms) (the same thing, as
  A0 = M + Δt²/4 K + Δt/2 C): one CSR pass with K and the few damper entries, then
  forward/back substitution on LAPACK's ``dpbtrf`` factor (upper band);
* the small matrices Tᵀ A0⁻¹ T, Tᵀ A0⁻¹ q, qᵀ A0⁻¹ q of the wheels' load vectors T = N − C q
  and hat couplings q, which live on the DOFs of one sleeper span each, come from the cached
  columns Z_s = A0⁻¹ E_s of that span (E_s: unit vectors of the span's DOFs, computed once
  per span by the caller and kept on the rows where they are not negligible — A0⁻¹ decays
  exponentially away from the span);
* Woodbury for the hats, Newton (with the reference's backtracking and tolerances) for the
  compressions, and y_M = y + z + Σ_s Z_s c_s (or one more banded solve when the cached
  windows are long).

The kernel stops early (returning a status code) when a wheel enters a span whose Z_s is
not cached, when Newton fails, or when the state turns non-finite; the state is then that
of the last completed step.
"""

from __future__ import annotations

import numpy as np
from numba import njit

OK = 0
MISS = 1  #: a wheel is on a span without cached columns (info: the span)
NEWTON_FAIL = 2  #: contact Newton did not converge (info: step, value: residual)
NONFINITE = 3  #: non-finite rail state
SINGULAR = 4  #: singular small matrix (Woodbury capacitance or Newton Jacobian)

LINEAR, HERTZ = 0, 1
#: state values below this magnitude are flushed to zero: far from the wheels on a long track the
#: solution decays into subnormal numbers, whose arithmetic is ~100x slower on x86
TINY = 1e-250
NEWTON_MAX_ITER = 60
_EPS = float(np.finfo(np.float64).eps)

#: fields of the per-step wheel record ``wrec[row, field, wheel]``
REC_FIELDS = ("contact_force", "step_force", "compression", "wheel_u", "wheel_v", "rail_u_under_wheel",
              "hat_amplitude")


@njit(cache=True, inline="always")
def _flush(x):
    return x if abs(x) >= TINY else 0.0


@njit(cache=True)
def band_solve(lo, up, dinv, r, out):
    """Solve UᵀU x = r for the upper band Cholesky factor U of half-bandwidth b (LAPACK dpbtrf).

    ``lo[j, k] = U[j - b + k, j]`` (row j of Uᵀ left of the diagonal), ``up[i, k] = U[i, i + 1 + k]``
    (row i of U right of the diagonal), ``dinv = 1 / diag(U)``; fixed-length inner loops.
    """
    n, b = lo.shape
    for j in range(min(b, n)):  # Uᵀ g = r
        s = r[j]
        for i in range(j):
            s -= lo[j, b - j + i] * out[i]
        out[j] = _flush(s * dinv[j])
    for j in range(b, n):
        s = 0.0
        base = j - b
        for k in range(b):
            s += lo[j, k] * out[base + k]
        out[j] = _flush((r[j] - s) * dinv[j])
    last = n - 1 - b if n - 1 - b >= -1 else -1
    for i in range(n - 1, last, -1):  # U x = g
        s = out[i]
        for k in range(n - 1 - i):
            s -= up[i, k] * out[i + 1 + k]
        out[i] = _flush(s * dinv[i])
    for i in range(n - 1 - b, -1, -1):
        s = 0.0
        base = i + 1
        for k in range(b):
            s += up[i, k] * out[base + k]
        out[i] = _flush((out[i] - s) * dinv[i])


@njit(cache=True)
def neg_matvec(indptr, indices, vals, v, out):
    """out = −A v for a CSR matrix A."""
    n = indptr.size - 1
    for i in range(n):
        s = 0.0
        for p in range(indptr[i], indptr[i + 1]):
            s += vals[p] * v[indices[p]]
        out[i] = -s


@njit(cache=True)
def small_solve(a, b, m, k):
    """Solve a[:m, :m] x = b[:m, :k] in place (Gaussian elimination, partial pivoting). False if singular."""
    for c in range(m):
        p = c
        big = abs(a[c, c])
        for r in range(c + 1, m):
            if abs(a[r, c]) > big:
                big = abs(a[r, c])
                p = r
        if big == 0.0:
            return False
        if p != c:
            for q in range(m):
                t = a[c, q]
                a[c, q] = a[p, q]
                a[p, q] = t
            for q in range(k):
                t = b[c, q]
                b[c, q] = b[p, q]
                b[p, q] = t
        for r in range(c + 1, m):
            f = a[r, c] / a[c, c]
            if f != 0.0:
                for q in range(c + 1, m):
                    a[r, q] -= f * a[c, q]
                for q in range(k):
                    b[r, q] -= f * b[c, q]
    for c in range(m - 1, -1, -1):
        for q in range(k):
            s = b[c, q]
            for r in range(c + 1, m):
                s -= a[c, r] * b[r, q]
            b[c, q] = s / a[c, c]
    return True


# ---------------------------------------------------------------- contact laws (contact.py)
@njit(cache=True)
def contact_force(law, k, d):
    if law == LINEAR:
        return k * d
    dp = max(d, 0.0)
    return k * dp * np.sqrt(dp)


@njit(cache=True)
def _force_derivative(law, k, d):
    if law == LINEAR:
        return k
    return 1.5 * k * np.sqrt(max(d, 0.0))


@njit(cache=True)
def _quotients(law, k, a, b):
    if law == LINEAR:
        return 0.5 * k * (a + b), 0.5 * k, k, 0.0
    if a > 0 and b > 0:
        s, t = np.sqrt(a), np.sqrt(b)
        st = s + t
        s2, t2 = s * s, t * t
        dphi = 0.4 * k * (s2 * s2 + s2 * s * t + s2 * t2 + s * t2 * t + t2 * t2) / st
        ddphi = 0.2 * k * (3 * s2 * s + 6 * s2 * t + 4 * s * t2 + 2 * t2 * t) / (st * st)
        dp = k * (s * s + s * t + t * t) / st
        ddp = k * (s + 2 * t) / (2 * st * st)
        return dphi, ddphi, dp, ddp
    if a > 0:  # contact established inside the step
        ra, den = np.sqrt(a), a - b
        return (0.4 * k * a * a * ra / den, 0.4 * k * a * ra * (1.5 * a - 2.5 * b) / (den * den),
                k * a * ra / den, k * ra * (0.5 * a - 1.5 * b) / (den * den))
    if b > 0:  # contact lost inside the step
        rb, den = np.sqrt(b), b - a
        return (0.4 * k * b * b * rb / den, 0.4 * k * b * b * rb / (den * den),
                k * b * rb / den, k * b * rb / (den * den))
    return 0.0, 0.0, 0.0, 0.0


@njit(cache=True)
def step_force(law, k, a, b, c):
    """P̄, ∂P̄/∂a, P(a), P'(a) with the series compliance c (ContactLaw.step_force)."""
    dphi, ddphi, dp, ddp = _quotients(law, k, a, b)
    pa = contact_force(law, k, a)
    pb = contact_force(law, k, b)
    dpa = _force_derivative(law, k, a)
    denom = 1.0 + c * dp
    pbar = (dphi + 0.5 * c * (pa + pb) * dp) / denom
    dpbar = (ddphi + 0.5 * c * dpa * dp + c * ddp * (0.5 * (pa + pb) - pbar)) / denom
    return pbar, dpbar, pa, dpa


@njit(cache=True)
def _residual(law, kc, d, old, c, s, r0, g, pbar, dpbar, pa, dpa):
    nw = d.size
    for i in range(nw):
        pbar[i], dpbar[i], pa[i], dpa[i] = step_force(law, kc, d[i], old[i], c[i])
    for i in range(nw):
        acc = d[i] + c[i] * pa[i]
        t = 0.0
        for j in range(nw):
            t += s[i, j] * pbar[j]
        g[i] = acc + t - r0[i]


@njit(cache=True)
def solve_contact(law, kc, old, r0, s, c, delta, pbar_out, jac, rhs1):
    """Newton on g(δ) = δ + C P(δ) + S P̄(δ; δ_old) − r0 = 0, as Stepper._solve_contact.

    Returns (iterations, status, residual); delta and pbar_out hold the solution.
    """
    nw = old.size
    tol = np.empty(nw)
    for i in range(nw):
        tol[i] = 8 * _EPS * (abs(r0[i]) + abs(old[i]) + 1e-9)
        delta[i] = old[i]
    g = np.empty(nw)
    pbar = np.empty(nw)
    dpbar = np.empty(nw)
    pa = np.empty(nw)
    dpa = np.empty(nw)
    gt = np.empty(nw)
    pbt = np.empty(nw)
    dpbt = np.empty(nw)
    pat = np.empty(nw)
    dpat = np.empty(nw)
    step = np.empty(nw)
    trial = np.empty(nw)
    _residual(law, kc, delta, old, c, s, r0, g, pbar, dpbar, pa, dpa)
    for it in range(NEWTON_MAX_ITER):
        for i in range(nw):
            for j in range(nw):
                jac[i, j] = s[i, j] * dpbar[j]
            jac[i, i] += 1.0 + c[i] * dpa[i]
            rhs1[i, 0] = g[i]
        if not small_solve(jac, rhs1, nw, 1):
            return it, SINGULAR, 0.0
        gn = 0.0
        for i in range(nw):
            step[i] = -rhs1[i, 0]
            gn += g[i] * g[i]
        gn = np.sqrt(gn)
        lam = 1.0
        while True:
            for i in range(nw):
                trial[i] = delta[i] + lam * step[i]
            _residual(law, kc, trial, old, c, s, r0, gt, pbt, dpbt, pat, dpat)
            gtn = 0.0
            small = True
            for i in range(nw):
                gtn += gt[i] * gt[i]
                if not abs(lam * step[i]) <= tol[i]:
                    small = False
            if np.sqrt(gtn) < gn or lam < 1e-6 or small:
                break
            lam *= 0.5
        conv_g = True
        for i in range(nw):
            delta[i] = trial[i]
            g[i], pbar[i], dpbar[i], pa[i], dpa[i] = gt[i], pbt[i], dpbt[i], pat[i], dpat[i]
            if not abs(g[i]) <= tol[i]:
                conv_g = False
        if small or conv_g:
            for i in range(nw):
                pbar_out[i] = pbar[i]
            return it + 1, OK, 0.0
    res = 0.0
    for i in range(nw):
        if not abs(g[i]) <= res:  # NaN propagates, as np.abs(g).max()
            res = abs(g[i])
    return NEWTON_MAX_ITER, NEWTON_FAIL, res


# ---------------------------------------------------------------- the step loop
@njit(cache=True)
def run_steps(n_steps, dt, law, kc,
              indptr, indices, ak, c_row, c_col, c_val, lo_f, up_f, dinv,
              y, w, y_prev, wu, wv, comp, sforce,
              span, nloc, qloc, cmpl, irr,
              sdofs, sdn, span_slot, zpool, zlo, zhi,
              mb, wt, step0, every, rec_y, ybuf, ypbuf, wrec,
              counters, rhs, z, dy):
    """Advance up to ``n_steps`` steps; returns (steps done, status, rows recorded, info, value).

    Per-step wheel data (index m of the call): ``span[m, i]``, span-local N and q vectors
    ``nloc[m, i, :]``, ``qloc[m, i, :]``, compliance ``cmpl[m, i]`` (0 without a hat),
    irregularity ``irr[m, i]``. Rows are recorded at global steps divisible by ``every``
    (``wrec[row, field, wheel]``, and y / y_prev into ybuf / ypbuf when ``rec_y``).
    ``counters[0]`` accumulates Newton iterations.
    """
    n = y.size
    nw = wu.size
    b1 = lo_f.shape[1] + 1
    v = np.empty(n)
    dmax = sdofs.shape[1]
    half = 0.5 * dt * dt
    tl = np.zeros((nw, dmax))
    ql = np.zeros((nw, dmax))
    cl = np.zeros((nw, dmax))
    ty = np.empty(nw)
    tzv = np.empty(nw)
    qz = np.empty(nw)
    TT = np.empty((nw, nw))
    TQ = np.empty((nw, nw))
    QQ = np.empty((nw, nw))
    tz = np.empty((nw, nw))
    smat = np.empty((nw, nw))
    hats = np.empty(nw, dtype=np.int64)
    cap = np.empty((nw, nw))
    sol = np.empty((nw, 1 + nw))
    beta = np.zeros(nw)
    r0 = np.empty(nw)
    cc = np.empty(nw)
    delta = np.empty(nw)
    pbar = np.empty(nw)
    jac = np.empty((nw, nw))
    rhs1 = np.empty((nw, 1))
    rows = 0
    for m in range(n_steps):
        for i in range(nw):
            if span_slot[span[m, i]] < 0:
                return m, MISS, rows, span[m, i], 0.0
        # ---- z = A0⁻¹ rhs with rhs = Δt M w − Δt²/2 K̃ y, written (A0 = M + Δt²/4 K + Δt/2 C) as
        # z = Δt w − A0⁻¹ (Δt²/2 K (y + Δt/2 w) + Δt²/2 C w − hat terms): one matvec, with K
        for r in range(n):
            v[r] = y[r] + (0.5 * dt) * w[r]
        neg_matvec(indptr, indices, ak, v, rhs)
        for p in range(c_row.size):
            rhs[c_row[p]] -= c_val[p] * w[c_col[p]]
        nh = 0
        for i in range(nw):
            s_i = span[m, i]
            d_i = sdn[s_i]
            c = cmpl[m, i]
            cc[i] = c
            for a in range(d_i):
                ql[i, a] = qloc[m, i, a]
                tl[i, a] = nloc[m, i, a] - c * ql[i, a]
            if c > 0.0:
                hats[nh] = i
                nh += 1
                qy = 0.0
                for a in range(d_i):
                    qy += ql[i, a] * y[sdofs[s_i, a]]
                f = half * c * qy
                for a in range(d_i):
                    rhs[sdofs[s_i, a]] += f * ql[i, a]
        band_solve(lo_f, up_f, dinv, rhs, z)
        for r in range(n):
            z[r] += dt * w[r]
        for i in range(nw):
            s_i = span[m, i]
            a1 = 0.0
            a2 = 0.0
            a3 = 0.0
            for a in range(sdn[s_i]):
                g = sdofs[s_i, a]
                a1 += tl[i, a] * y[g]
                a2 += tl[i, a] * z[g]
                a3 += ql[i, a] * z[g]
            ty[i] = a1
            tzv[i] = a2
            qz[i] = a3
        # ---- Gram matrices of the wheels' vectors through the cached columns
        for i in range(nw):
            for j in range(nw):
                TT[i, j] = 0.0
                TQ[i, j] = 0.0
                QQ[i, j] = 0.0
        for j in range(nw):
            s_j = span[m, j]
            sl = span_slot[s_j]
            lo = zlo[sl]
            hi = zhi[sl]
            d_j = sdn[s_j]
            for i in range(j + 1):
                s_i = span[m, i]
                d_i = sdn[s_i]
                if sdofs[s_i, d_i - 1] < lo or sdofs[s_i, 0] >= hi:
                    continue
                hat_i = cc[i] > 0.0
                tt = 0.0
                tq = 0.0
                qt = 0.0
                qq = 0.0
                for a in range(d_i):
                    rr = sdofs[s_i, a] - lo
                    if rr < 0 or rr >= hi - lo:
                        continue
                    xt = 0.0
                    xq = 0.0
                    for bb in range(d_j):
                        zz = zpool[sl, rr, bb]
                        xt += zz * tl[j, bb]
                        xq += zz * ql[j, bb]
                    tt += tl[i, a] * xt
                    tq += tl[i, a] * xq
                    if hat_i:
                        qt += ql[i, a] * xt
                        qq += ql[i, a] * xq
                TT[i, j] = tt
                TT[j, i] = tt
                TQ[i, j] = tq  # t_iᵀ A0⁻¹ q_j
                TQ[j, i] = qt  # q_iᵀ A0⁻¹ t_j = t_jᵀ A0⁻¹ q_i
                QQ[i, j] = qq
                QQ[j, i] = qq
        # ---- Woodbury for the hats: A_M = A0 − Σ_h (Δt²/4) C_h q_h q_hᵀ
        for i in range(nw):
            for j in range(nw):
                tz[i, j] = TT[i, j]
            ty[i] += tzv[i]
        if nh > 0:
            for h1 in range(nh):
                for h2 in range(nh):
                    cap[h1, h2] = -QQ[hats[h1], hats[h2]]
                cap[h1, h1] += 4.0 / (dt * dt * cc[hats[h1]])
                sol[h1, 0] = qz[hats[h1]]
                for i in range(nw):
                    sol[h1, 1 + i] = TQ[i, hats[h1]]
            if not small_solve(cap, sol, nh, 1 + nw):
                return m, SINGULAR, rows, step0 + m + 1, 0.0
            for i in range(nw):
                for h in range(nh):
                    tqh = TQ[i, hats[h]]
                    ty[i] += tqh * sol[h, 0]
                    for j in range(nw):
                        tz[i, j] += tqh * sol[h, 1 + j]
        # ---- contact
        for i in range(nw):
            r0[i] = wu[i] + dt * wv[i] + half * wt[i] / mb[i] - ty[i] + irr[m, i]
            for j in range(nw):
                smat[i, j] = half * tz[i, j]
            smat[i, i] += half / mb[i]
        its, status, resid = solve_contact(law, kc, comp, r0, smat, cc, delta, pbar, jac, rhs1)
        if status != OK:
            return m, status, rows, step0 + m + 1, resid
        # ---- rail update: y_M − y = z + A0⁻¹ Σ_i (Δt²/2 P̄_i T_i + β_i q_i)
        for i in range(nw):
            beta[i] = 0.0
        for h in range(nh):
            bsum = sol[h, 0]
            for j in range(nw):
                bsum += half * sol[h, 1 + j] * pbar[j]
            beta[hats[h]] = bsum
        cost = 0
        for i in range(nw):
            s_i = span[m, i]
            sl = span_slot[s_i]
            cost += (zhi[sl] - zlo[sl]) * sdn[s_i]
            for a in range(sdn[s_i]):
                cl[i, a] = half * pbar[i] * tl[i, a] + beta[i] * ql[i, a]
        if cost <= 2 * n * b1:
            for i in range(nw):
                s_i = span[m, i]
                sl = span_slot[s_i]
                lo = zlo[sl]
                d_i = sdn[s_i]
                for rr in range(zhi[sl] - lo):
                    acc = 0.0
                    for a in range(d_i):
                        acc += zpool[sl, rr, a] * cl[i, a]
                    z[lo + rr] += acc
        else:  # long windows: one more banded solve is cheaper
            for r in range(n):
                rhs[r] = 0.0
            for i in range(nw):
                s_i = span[m, i]
                for a in range(sdn[s_i]):
                    rhs[sdofs[s_i, a]] += cl[i, a]
            band_solve(lo_f, up_f, dinv, rhs, dy)
            for r in range(n):
                z[r] += dy[r]
        finite = True
        for r in range(n):
            finite &= np.isfinite(y[r] + z[r])
        if not finite:
            return m, NONFINITE, rows, step0 + m + 1, 0.0
        for r in range(n):
            yn = _flush(y[r] + z[r])
            w[r] = _flush(2.0 * (yn - y[r]) / dt - w[r])
            y_prev[r] = y[r]
            y[r] = yn
        for i in range(nw):
            acc = (wt[i] - pbar[i]) / mb[i]
            wu[i] = wu[i] + dt * wv[i] + half * acc
            wv[i] = wv[i] + dt * acc
            comp[i] = delta[i]
            sforce[i] = pbar[i]
        counters[0] += its
        # ---- record
        if (step0 + m + 1) % every == 0:
            if rec_y:
                for r in range(n):
                    ybuf[rows, r] = y[r]
                    ypbuf[rows, r] = y_prev[r]
            for i in range(nw):
                s_i = span[m, i]
                p = contact_force(law, kc, comp[i])
                ut = 0.0
                uq = 0.0
                for a in range(sdn[s_i]):
                    g = sdofs[s_i, a]
                    ut += tl[i, a] * y[g]
                    uq += ql[i, a] * y[g]
                wrec[rows, 0, i] = p
                wrec[rows, 1, i] = sforce[i]
                wrec[rows, 2, i] = comp[i]
                wrec[rows, 3, i] = wu[i]
                wrec[rows, 4, i] = wv[i]
                wrec[rows, 5, i] = ut + cc[i] * p
                wrec[rows, 6, i] = cc[i] * (p - uq) if cc[i] > 0.0 else 0.0
            rows += 1
    return n_steps, OK, rows, 0, 0.0
