"""Compiled jointed step (numba, ``cache=True``): :meth:`JointStepper.step` many steps per call.

Same arithmetic as ``solver/joint/stepper.py`` + ``solver/step_algebra.py`` + ``solver/contact.py``
(``PowerLawContact`` with ``EdgeGeometry``). The state-independent parts of the channel
construction (κ, α, coefficients, normal-contact loads with their hats, surface offsets) come
precomputed per step from ``fast.py``; the edge test, the surface slope, the condensed increment
(banded solves of the right-hand side and of each load column,
Woodbury for the hats) and the contact Newton run here. Channel slot c = 2 wheel + rail keeps
the reference's channel order.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..kernel import NEWTON_FAIL, NEWTON_MAX_ITER, NONFINITE, OK, SINGULAR, band_solve, small_solve

_EPS = float(np.finfo(np.float64).eps)
MODE_NONE, MODE_NORMAL, MODE_EDGE, MODE_PLANE = 0, 1, 2, 3


@njit(cache=True)
def _pq(a, b, p):
    """PowerLawContact._power_quotient for one pair."""
    ap = max(a, 0.0)
    bp = max(b, 0.0)
    hi = max(ap, bp)
    lo = min(ap, bp)
    out = 0.0
    dout = 0.0
    if lo > 0.0:
        big_l = math.log(hi / lo)
        ratio = p if big_l <= 1e-12 else math.expm1(p * big_l) / math.expm1(big_l)
        out = lo ** (p - 1.0) * ratio
        diff = a - b
        if abs(diff) <= 1e-6 * hi:
            dout = 0.5 * p * (p - 1.0) * ap ** (p - 2.0)
        else:
            dout = (p * ap ** (p - 1.0) * diff - (ap**p - bp**p)) / diff**2
    elif hi > 0.0:
        diff = a - b
        if ap > 0.0:
            out = ap**p / diff
            dout = (p * ap ** (p - 1.0) * diff - ap**p) / diff**2
        else:
            out = -(bp**p) / diff
            dout = bp**p / diff**2
    return out, dout


@njit(cache=True)
def _force(c, alpha, d):
    return c * max(d, 0.0) ** alpha


@njit(cache=True)
def _step_force(c, alpha, a, b, cmpl, R, dx2):
    """ContactLaw.step_force for PowerLawContact with EdgeGeometry."""
    q1, dq1 = _pq(a, b, alpha + 1.0)
    q0, dq0 = _pq(a, b, alpha)
    k = c / (alpha + 1.0)
    dphi, ddphi, dp, ddp = k * q1, k * dq1, c * q0, c * dq0
    pa = c * max(a, 0.0) ** alpha
    pb = c * max(b, 0.0) ** alpha
    dpa = c * alpha * max(a, 0.0) ** (alpha - 1.0)
    ra = np.sqrt((R - a) ** 2 - dx2)
    rb = np.sqrt((R - b) ** 2 - dx2)
    da = (R - a) + ra
    db = (R - b) + rb
    dgeo = 1.0 + dx2 * (1.0 + (2 * R - a - b) / (ra + rb)) / (da * db)
    ddgeo = (-1.0 + (R - a) / ra * (2 * R - a - b) / (ra + rb)) / (ra + rb)
    denom = dgeo + cmpl * dp
    pbar = (dphi + 0.5 * cmpl * (pa + pb) * dp) / denom
    dpbar = (ddphi + 0.5 * cmpl * dpa * dp + cmpl * ddp * (0.5 * (pa + pb) - pbar) - pbar * ddgeo) / denom
    return pbar, dpbar, pa, dpa


@njit(cache=True)
def _residual(m, d, old, coef, alpha, cmpl, dx2, R, s, r0, g, pbar, dpbar, dh):
    pa = np.empty(m)
    for i in range(m):
        pbar[i], dpbar[i], pa[i], dpa = _step_force(coef[i], alpha[i], d[i], old[i], cmpl[i], R, dx2[i])
        r = R - d[i]
        geo = d[i] + dx2[i] / (r + np.sqrt(r * r - dx2[i]))
        dh[i] = r / np.sqrt(r * r - dx2[i]) + cmpl[i] * dpa
        pa[i] = geo + cmpl[i] * pa[i]
    for i in range(m):
        t = 0.0
        for j in range(m):
            t += s[i, j] * pbar[j]
        g[i] = pa[i] + t - r0[i]


@njit(cache=True)
def _norm(v, m):
    t = 0.0
    for i in range(m):
        t += v[i] * v[i]
    return np.sqrt(t)


@njit(cache=True)
def _all_small(v, lam, tol, m):
    for i in range(m):
        if not abs(lam * v[i]) <= tol[i]:
            return False
    return True


@njit(cache=True)
def _newton(m, old, r0, s, cmpl, dx2, coef, alpha, R, delta, pbar_out):
    """solve_compressions; returns (iterations, status, residual)."""
    tol = np.empty(m)
    for i in range(m):
        delta[i] = old[i]
        tol[i] = 8 * _EPS * (abs(r0[i]) + abs(old[i]) + 1e-9)
    g, pbar, dpbar, dh = np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    g_t, pbar_t, dpbar_t, dh_t = np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    trial, dd = np.empty(m), np.empty(m)
    jac = np.empty((m, m))
    rhs = np.empty((m, 1))
    _residual(m, delta, old, coef, alpha, cmpl, dx2, R, s, r0, g, pbar, dpbar, dh)
    for it in range(1, NEWTON_MAX_ITER + 1):
        for i in range(m):
            for j in range(m):
                jac[i, j] = s[i, j] * dpbar[j]
            jac[i, i] += dh[i]
            rhs[i, 0] = g[i]
        if not small_solve(jac, rhs, m, 1):
            return it, SINGULAR, 0.0
        for i in range(m):
            dd[i] = -rhs[i, 0]
        lam = 1.0
        gn = _norm(g, m)
        while True:
            for i in range(m):
                trial[i] = delta[i] + lam * dd[i]
            _residual(m, trial, old, coef, alpha, cmpl, dx2, R, s, r0, g_t, pbar_t, dpbar_t, dh_t)
            if _norm(g_t, m) < gn or lam < 1e-6 or _all_small(dd, lam, tol, m):
                break
            lam *= 0.5
        for i in range(m):
            delta[i] = trial[i]
            g[i], pbar[i], dpbar[i], dh[i] = g_t[i], pbar_t[i], dpbar_t[i], dh_t[i]
        if _all_small(dd, lam, tol, m) or _all_small(g, 1.0, tol, m):
            for i in range(m):
                pbar_out[i] = pbar[i]
            return it, OK, 0.0
    big = 0.0
    for i in range(m):
        big = max(big, abs(g[i]))
    return NEWTON_MAX_ITER, NEWTON_FAIL, big


@njit(cache=True)
def _tdot(nidx, nval, qidx, qval, cmpl, v):
    t = 0.0
    for k in range(nidx.size):
        t += nval[k] * v[nidx[k]]
    if cmpl > 0.0:
        u = 0.0
        for k in range(qidx.size):
            u += qval[k] * v[qidx[k]]
        t = t - cmpl * u
    return t


@njit(cache=True)
def _csr_mv(indptr, indices, vals, v, out):
    for i in range(indptr.size - 1):
        s = 0.0
        for p in range(indptr[i], indptr[i + 1]):
            s += vals[p] * v[indices[p]]
        out[i] = s


@njit(cache=True)
def _solve_column(lo, up, dinv, idx, val, scratch, out):
    """out = A0⁻¹ v for the sparse v = Σ val e_idx (``scratch`` is all zeros before and after)."""
    for q in range(idx.size):
        scratch[idx[q]] += val[q]
    band_solve(lo, up, dinv, scratch, out)
    for q in range(idx.size):
        scratch[idx[q]] = 0.0


@njit(cache=True)
def run_joint(
    n_steps, step0, every, dt, R,
    k_ptr, k_ind, k_val, m_ptr, m_ind, m_val, lo, up, dinv,
    e_x, e_dir, e_off, e_idx, e_uval, e_tval,
    mb, wt,
    pv_valid, pv_spos, pv_coef, pv_alpha, pv_x, pv_idx, pv_nval, pv_qval, pv_cmpl, pv_sa, pv_sb, pv_xc, pv_off,
    y, w, y_prev, wheel_u, wheel_v, delta,
    s_act, s_mode, s_nidx, s_nval, s_qidx, s_qval, s_cmpl, s_sa, s_sb, s_xc, s_dx, s_off, s_coef, s_alpha,
    r_step, r_y, r_yp, r_wu, r_wv, r_force, r_delta, r_mode, r_under, r_amp, r_sa, r_sb, r_xc,
    counters,
):
    """Advance n_steps steps; returns (steps done, status, rows recorded, failing step, residual)."""
    n = y.size
    nw = wheel_u.size
    ns = 2 * nw
    L = s_nidx.shape[1]
    half = 0.5 * dt * dt
    rhs = np.empty(n)
    tmp = np.empty(n)
    z0 = np.empty(n)
    yd = np.empty(n)
    vin = np.zeros(n)  # a load column, scattered, for its banded solve
    hp_r = np.empty(ns, dtype=np.int64)
    hp_a, hp_b, hp_xc, hp_amp = np.empty(ns), np.empty(ns), np.empty(ns), np.empty(ns)
    cl = np.empty(ns, dtype=np.int64)  # active slots of this step, in order
    zc = np.zeros((n, 2 * ns + 1))
    rows = 0
    for k in range(n_steps):
        step = step0 + k + 1
        # ---------------- previous hats (hat_amplitudes of the start-of-step state)
        nh_p = 0
        for c in range(ns):
            if s_act[c] and s_cmpl[c] > 0.0:
                p = _force(s_coef[c], s_alpha[c], delta[c // 2, c % 2])
                qy = 0.0
                for q in range(L):
                    qy += s_qval[c, q] * y[s_qidx[c, q]]
                hp_r[nh_p] = c % 2
                hp_a[nh_p], hp_b[nh_p], hp_xc[nh_p] = s_sa[c], s_sb[c], s_xc[c]
                hp_amp[nh_p] = s_cmpl[c] * (p - qy)
                nh_p += 1
        # ---------------- channels
        m = 0
        for i in range(nw):
            for r in range(2):
                c = 2 * i + r
                olddelta = delta[i, r]
                s_act[c] = False
                if not pv_valid[k, i, r]:
                    continue
                xw = pv_x[k, i]
                s_pos = pv_spos[k, i, r]
                uy = 0.0
                th = 0.0
                for q in range(4):
                    uy += e_uval[r, q] * y[e_idx[r, q]]
                    th += e_tval[r, q] * y[e_idx[r, q]]
                s_kin = wheel_u[i] - uy + e_off[r]
                xe = e_x[r]
                for h in range(nh_p):
                    if hp_r[h] != r:
                        continue
                    sx = xe - hp_a[h]
                    if 0.0 <= sx and sx <= hp_xc[h]:
                        th += hp_amp[h] / hp_xc[h]
                    elif hp_xc[h] < sx and sx <= hp_b[h] - hp_a[h]:
                        th -= hp_amp[h] / (hp_b[h] - hp_a[h] - hp_xc[h])
                a_dot_v = -s_pos - e_dir[r] * th * (R - s_kin)
                s_act[c] = True
                s_coef[c] = pv_coef[k, i, r]
                s_alpha[c] = pv_alpha[k, i, r]
                s_nidx[c, :] = 0
                s_nval[c, :] = 0.0
                s_qidx[c, :] = 0
                s_qval[c, :] = 0.0
                if a_dot_v > 0:
                    s_mode[c] = MODE_EDGE
                    for q in range(4):
                        s_nidx[c, q] = e_idx[r, q]
                        s_nval[c, q] = e_uval[r, q]
                    s_cmpl[c] = 0.0
                    s_dx[c] = xw - xe
                    s_off[c] = e_off[r]
                elif s_pos >= 0:
                    s_mode[c] = MODE_NORMAL
                    for q in range(L):
                        s_nidx[c, q] = pv_idx[k, i, r, q]
                        s_nval[c, q] = pv_nval[k, i, r, q]
                        s_qidx[c, q] = pv_idx[k, i, r, q]
                        s_qval[c, q] = pv_qval[k, i, r, q]
                    s_cmpl[c] = pv_cmpl[k, i, r]
                    s_sa[c], s_sb[c], s_xc[c] = pv_sa[k, i, r], pv_sb[k, i, r], pv_xc[k, i, r]
                    s_dx[c] = 0.0
                    s_off[c] = pv_off[k, i, r]
                else:
                    s_mode[c] = MODE_PLANE
                    for q in range(4):
                        s_nidx[c, q] = e_idx[r, q]
                        s_nval[c, q] = e_uval[r, q] + (xw - xe) * e_tval[r, q]
                    s_cmpl[c] = 0.0
                    s_dx[c] = 0.0
                    s_off[c] = e_off[r]
                cl[m] = c
                m += 1
                delta[i, r] = olddelta
        old = np.empty(m)
        for a in range(m):
            c = cl[a]
            d = delta[c // 2, c % 2]
            if np.isfinite(d):
                old[a] = d
            else:
                sk = wheel_u[c // 2] - _tdot(s_nidx[c], s_nval[c], s_qidx[c], s_qval[c], s_cmpl[c], y) + s_off[c]
                dx2 = s_dx[c] ** 2
                rr = R - sk
                old[a] = sk - dx2 / (rr + np.sqrt(dx2 + rr * rr))
        # ---------------- condensed increment
        _csr_mv(m_ptr, m_ind, m_val, w, rhs)
        _csr_mv(k_ptr, k_ind, k_val, y, tmp)
        for j in range(n):
            rhs[j] = dt * rhs[j] - half * tmp[j]
        nh = 0
        hat_col = np.full(m, -1, dtype=np.int64)
        for a in range(m):
            c = cl[a]
            if s_cmpl[c] > 0.0:
                qy = 0.0
                for q in range(L):
                    qy += s_qval[c, q] * y[s_qidx[c, q]]
                f = half * s_cmpl[c] * qy
                for q in range(L):
                    if s_qval[c, q] != 0.0:
                        rhs[s_qidx[c, q]] += f * s_qval[c, q]
                hat_col[a] = nh
                nh += 1
        band_solve(lo, up, dinv, rhs, z0)
        # columns: 0 .. m-1 loads (A0⁻¹ N), m .. m+nh-1 hats (A0⁻¹ q)
        for a in range(m):  # A0⁻¹ N and A0⁻¹ q by banded solves (no dense inverse)
            c = cl[a]
            _solve_column(lo, up, dinv, s_nidx[c], s_nval[c], vin, zc[:, a])
            if hat_col[a] >= 0:
                h = m + hat_col[a]
                _solve_column(lo, up, dinv, s_qidx[c], s_qval[c], vin, zc[:, h])
                for j in range(n):
                    zc[j, a] -= s_cmpl[c] * zc[j, h]
        if nh:
            cap = np.empty((nh, nh))
            qu = np.empty((nh, 1 + m))
            hs = np.empty(nh, dtype=np.int64)
            for a in range(m):
                if hat_col[a] >= 0:
                    hs[hat_col[a]] = cl[a]
            for h in range(nh):
                c = hs[h]
                for g2 in range(nh):
                    t = 0.0
                    for q in range(L):
                        t += s_qval[c, q] * zc[s_qidx[c, q], m + g2]
                    cap[h, g2] = -t
                cap[h, h] += 4.0 / (dt * dt * s_cmpl[c])
                t = 0.0
                for q in range(L):
                    t += s_qval[c, q] * z0[s_qidx[c, q]]
                qu[h, 0] = t
                for a in range(m):
                    t = 0.0
                    for q in range(L):
                        t += s_qval[c, q] * zc[s_qidx[c, q], a]
                    qu[h, 1 + a] = t
            if not small_solve(cap, qu, nh, 1 + m):
                return k, SINGULAR, rows, step, 0.0
            for j in range(n):
                t = 0.0
                for h in range(nh):
                    t += zc[j, m + h] * qu[h, 0]
                z0[j] += t
                for a in range(m):
                    t = 0.0
                    for h in range(nh):
                        t += zc[j, m + h] * qu[h, 1 + a]
                    zc[j, a] += t
        force = np.zeros(nw)
        dnew = np.empty(m)
        if m:
            for j in range(n):
                yd[j] = y[j] + z0[j]
            r0 = np.empty(m)
            s = np.empty((m, m))
            cm = np.empty(m)
            dx2 = np.empty(m)
            co = np.empty(m)
            al = np.empty(m)
            for a in range(m):
                c = cl[a]
                i = c // 2
                ty = _tdot(s_nidx[c], s_nval[c], s_qidx[c], s_qval[c], s_cmpl[c], yd)
                r0[a] = wheel_u[i] + dt * wheel_v[i] + half * wt[i] / mb[i] - ty + s_off[c]
                for b in range(m):
                    cb = cl[b]
                    t = _tdot(s_nidx[c], s_nval[c], s_qidx[c], s_qval[c], s_cmpl[c], zc[:, b])
                    s[a, b] = half * t + ((half / mb[cb // 2]) if cb // 2 == i else 0.0)
                cm[a] = s_cmpl[c]
                dx2[a] = s_dx[c] ** 2
                co[a] = s_coef[c]
                al[a] = s_alpha[c]
            pbar = np.empty(m)
            its, status, value = _newton(m, old, r0, s, cm, dx2, co, al, R, dnew, pbar)
            counters[0] += its
            if status != OK:
                return k, status, rows, step, value
            for j in range(n):
                t = 0.0
                for a in range(m):
                    t += zc[j, a] * pbar[a]
                tmp[j] = y[j] + z0[j] + half * t
            for a in range(m):
                force[cl[a] // 2] += pbar[a]
        else:
            for j in range(n):
                tmp[j] = y[j] + z0[j]
        for j in range(n):
            if not np.isfinite(tmp[j]):
                return k, NONFINITE, rows, step, 0.0
        for j in range(n):
            w[j] = 2.0 * (tmp[j] - y[j]) / dt - w[j]
            y_prev[j] = y[j]
            y[j] = tmp[j]
        for i in range(nw):
            acc = (wt[i] - force[i]) / mb[i]
            wheel_u[i] = wheel_u[i] + dt * wheel_v[i] + half * acc
            wheel_v[i] = wheel_v[i] + dt * acc
            delta[i, 0] = np.nan
            delta[i, 1] = np.nan
        for a in range(m):
            c = cl[a]
            delta[c // 2, c % 2] = dnew[a]
        # ---------------- record
        if step % every == 0:
            r_step[rows] = step
            for j in range(n):
                r_y[rows, j] = y[j]
                r_yp[rows, j] = y_prev[j]
            for i in range(nw):
                r_wu[rows, i] = wheel_u[i]
                r_wv[rows, i] = wheel_v[i]
                r_under[rows, i] = 0.0
            for c in range(ns):
                i, r = c // 2, c % 2
                r_delta[rows, i, r] = delta[i, r]
                r_force[rows, i, r] = 0.0
                r_mode[rows, i, r] = MODE_NONE
                r_amp[rows, i, r] = 0.0
                if s_act[c]:
                    p = _force(s_coef[c], s_alpha[c], delta[i, r])
                    r_force[rows, i, r] = p
                    r_mode[rows, i, r] = s_mode[c]
                    if s_mode[c] == MODE_NORMAL:
                        r_under[rows, i] = _tdot(s_nidx[c], s_nval[c], s_qidx[c], s_qval[c], s_cmpl[c], y) + (
                            s_cmpl[c] * p)
                    if s_cmpl[c] > 0.0:
                        qy = 0.0
                        for q in range(L):
                            qy += s_qval[c, q] * y[s_qidx[c, q]]
                        r_amp[rows, i, r] = s_cmpl[c] * (p - qy)
                        r_sa[rows, i, r], r_sb[rows, i, r], r_xc[rows, i, r] = s_sa[c], s_sb[c], s_xc[c]
            rows += 1
    return n_steps, OK, rows, 0, 0.0
