"""The two pieces of one trapezoidal step shared by every track model (``stepper.py``).

1. ``condensed_increment``: the rail/sleeper increment Δy = Δy* + Δt²/2 Z P̄ as an affine
   function of the contact step forces P̄, from one multi-column banded solve with the
   constant A0 and the Woodbury identity for the condensed hats (A_M = A0 - Σ Δt²/4 C q qᵀ).
2. ``solve_compressions``: Newton with backtracking on the contact compressions δ of
   h(δ) + S P̄(δ; δ_old) = r0, with h(δ) = g(δ) + C P(δ) (g = identity, or the rail-edge
   geometry).
3. ``static_displacement``: the static deflection under the wheel loads, with the hats.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .banded import BandedCholesky
from .contact import ContactLaw, EdgeGeometry
from .hat import PointLoad
from .model import tdot

NEWTON_MAX_ITER = 60


class ContactSolveError(RuntimeError):
    """Newton iteration of the contact did not converge."""


def condensed_increment(
    factor: BandedCholesky,
    mass: sp.csr_matrix,
    stiffness: sp.csr_matrix,
    dt: float,
    y: np.ndarray,
    w: np.ndarray,
    loads: list[PointLoad],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Δy*, Z = A_M⁻¹ T (one column per load), and S_rail = T_iᵀ A_M⁻¹ T_j.

    Solves A_M Δy = Δt M w - Δt²/2 K̃ y + Δt²/2 Σ T_i P̄_i for P̄ = 0 (Δy*) and for unit loads (Z).
    """
    hats = [ld for ld in loads if ld.has_hat]
    nl, nh = len(loads), len(hats)
    n = y.shape[0]
    half = 0.5 * dt * dt
    rhs = dt * (mass @ w) - half * (stiffness @ y)
    cols = np.zeros((n, 1 + nl + nh), order="F")
    for h, ld in enumerate(hats):
        rhs[ld.q_idx] += (half * ld.compliance * (ld.q_val @ y[ld.q_idx])) * ld.q_val
        cols[ld.q_idx, 1 + nl + h] = ld.q_val
    cols[:, 0] = rhs
    for i, ld in enumerate(loads):
        np.add.at(cols[:, 1 + i], ld.n_idx, ld.n_val)  # sums repeated DOFs
    z = factor.solve(cols)
    u = z[:, : 1 + nl]
    hat_of = {id(ld): h for h, ld in enumerate(hats)}
    for i, ld in enumerate(loads):  # A0⁻¹ T_i = A0⁻¹ N_i - C_i A0⁻¹ q_i
        if ld.has_hat:
            u[:, 1 + i] -= ld.compliance * z[:, 1 + nl + hat_of[id(ld)]]
    if nh:  # Woodbury: A_M = A0 - Σ (Δt²/4) C_h q_h q_hᵀ
        yq = z[:, 1 + nl :]
        qy = np.array([ld.q_val @ yq[ld.q_idx] for ld in hats])  # (nh, nh)
        cap = np.diag([4.0 / (dt * dt * ld.compliance) for ld in hats]) - qy
        qu = np.array([ld.q_val @ u[ld.q_idx] for ld in hats])  # (nh, 1 + nl)
        u = u + yq @ np.linalg.solve(cap, qu)
    dy0, zt = u[:, 0], u[:, 1:]
    tz = np.array([tdot(ld, zt) for ld in loads]).reshape(nl, nl)
    return dy0, zt, tz


def solve_compressions(
    law: ContactLaw,
    old: np.ndarray,
    r0: np.ndarray,
    s: np.ndarray,
    compliance: np.ndarray,
    edge: EdgeGeometry | None = None,
    step: int = 0,
) -> tuple[np.ndarray, np.ndarray, int]:
    """δ, P̄ and the iteration count for h(δ) + S P̄(δ; old) = r0; raises ContactSolveError."""
    c = compliance
    delta = old.copy()
    scale = np.abs(r0) + np.abs(old) + 1e-9
    tol = 8 * np.finfo(float).eps * scale

    def residual(d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        pbar, dpbar, pa, dpa = law.step_force(d, old, c, edge)
        if edge is None:
            geo, dgeo = d, 1.0
        else:
            geo, dgeo = edge.kinematic(d), edge.derivative(d)
        return geo + c * pa + s @ pbar - r0, pbar, dpbar, dgeo + c * dpa

    g, pbar, dpbar, dh = residual(delta)
    for it in range(1, NEWTON_MAX_ITER + 1):
        jac = np.diag(dh) + s * dpbar[None, :]
        dd = -np.linalg.solve(jac, g)
        lam, gn = 1.0, np.linalg.norm(g)
        while True:
            trial = delta + lam * dd
            g_t, pbar_t, dpbar_t, dh_t = residual(trial)
            if np.linalg.norm(g_t) < gn or lam < 1e-6 or np.all(np.abs(lam * dd) <= tol):
                break
            lam *= 0.5
        delta, g, pbar, dpbar, dh = trial, g_t, pbar_t, dpbar_t, dh_t
        if np.all(np.abs(lam * dd) <= tol) or np.all(np.abs(g) <= tol):
            return delta, pbar, it
    raise ContactSolveError(
        f"contact Newton iteration did not converge at step {step} "
        f"(residual {np.abs(g).max():.3g} m); try a smaller discretisation.dt"
    )


def static_displacement(stiffness: sp.spmatrix, loads: list[PointLoad], forces: np.ndarray) -> np.ndarray:
    """y with K̃ y = Σ T_i F_i: the bordered system [[K, Q], [Qᵀ, diag(k_hh)]] [y; Δu] = [Σ N F; F]."""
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
    return sol[:n].copy()
