"""Pre-factorised symmetric positive-definite banded solves (LAPACK pbtrf/pbtrs)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.linalg import lapack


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
