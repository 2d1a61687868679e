"""The contact Newton of one step (docs/model.md §6, §11), as compiled functions.

With the rail's increment an affine function of the contact forces (:mod:`solver.step.woodbury`),
:func:`solve_compressions` solves the channels' compressions δ of h(δ) + S P̄(δ; δ_old) = r0
(``contact.step_force``) by Newton with backtracking, S taken within its band (:func:`band_of`).
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import compiled, kernel
from .contact import step_force
from .hat import series_compliance
from .linalg import small_solve
from .step_status import NEWTON_FAIL, OK, SINGULAR

NEWTON_MAX_ITER = 60
_EPS = float(np.finfo(np.float64).eps)


class ContactSolveError(RuntimeError):
    """Newton iteration of the contact did not converge."""


@kernel
def solve_compressions(track, ch, scratch, m, ps):
    """Newton with backtracking on h(δ) + S P̄(δ; δ_old) = r0 for the active channels, S of
    bandwidth ``ps`` (its entries beyond are not read).

    ``scratch`` (``kernel.Scratch``): the compressions at the step's start in ``old``, r0 and S in
    ``work.r0``, ``work.s``. Returns (iterations, status, residual); ``scratch.delta`` and
    ``scratch.pbar`` hold the solution.
    """
    act, old, delta, pbar, work = scratch.act, scratch.old, scratch.delta, scratch.pbar, scratch.work
    r0, s = work.r0, work.s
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
