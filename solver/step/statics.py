"""The static deflection of the track under the wheels' loads, for the static start (scipy, once per run)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla


def static_displacement(stiffness: sp.spmatrix, loads: list, forces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """y with K̃ y = Σ T_i F_i: the bordered system [[K, Q], [Qᵀ, diag(k_hh)]] [y; Δu] = [Σ N F; F]
    for :class:`~solver.step.hat.PointLoad` ``loads`` (global DOFs); returns y and each load's Δu (0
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
