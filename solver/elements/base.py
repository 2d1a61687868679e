"""What every beam element provides, and the element matrices by Gauss quadrature.

An element of length ``h`` interpolates the deflection ``u = N(x) q[u_slice]`` and the
cross-section rotation ``psi = phi(x) q[psi_slice]`` from its local DOF vector ``q``.
Stiffness and mass (docs/model.md §3)::

    K_e = ∫ EI phi'ᵀ phi' + ∫ GAK [N', -phi]ᵀ [N', -phi]
    M_e = ∫ rhoA Nᵀ N + ∫ rhoI phiᵀ phi
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from functools import lru_cache

import numpy as np


@lru_cache(maxsize=16)
def gauss_legendre(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Legendre points and weights on [0, 1]."""
    xi, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (xi + 1.0), 0.5 * w


class BeamElement(ABC):
    """A two-node beam element; subclasses give the DOF layout and the shape functions."""

    name: str
    n_dof: int
    u_slice: slice
    psi_slice: slice
    #: number of Gauss points that integrates the element matrices exactly
    quadrature_order: int = 5

    @abstractmethod
    def deflection_shape(self, x: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
        """N(x) and N'(x) for the deflection DOFs, each of shape (len(x), n_u)."""

    @abstractmethod
    def rotation_shape(self, x: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
        """phi(x) and phi'(x) for the rotation DOFs, each of shape (len(x), n_psi)."""

    def shear_strain_operator(self, x: np.ndarray, h: float) -> np.ndarray:
        """Rows B(x) with gamma = u' - psi = B(x) q, shape (len(x), n_dof)."""
        b = np.zeros((len(x), self.n_dof))
        b[:, self.u_slice] = self.deflection_shape(x, h)[1]
        b[:, self.psi_slice] = -self.rotation_shape(x, h)[0]
        return b

    def shear_strain_integral(self, lo: float, hi: float, h: float) -> np.ndarray:
        """∫_lo^hi B(x) dx (local coordinates, 0 <= lo <= hi <= h), exact for polynomial B."""
        if hi <= lo:
            return np.zeros(self.n_dof)
        xg, wg = gauss_legendre(self.quadrature_order)
        x = lo + (hi - lo) * xg
        return (hi - lo) * (wg @ self.shear_strain_operator(x, h))


def element_matrices(
    element: BeamElement, h: float, EI: float, GAK: float, rhoA: float, rhoI: float
) -> tuple[np.ndarray, np.ndarray]:
    """Element stiffness and (consistent) mass matrices, local DOF order of ``element``."""
    xg, wg = gauss_legendre(element.quadrature_order)
    x = h * xg
    w = h * wg
    n, _ = element.deflection_shape(x, h)
    phi, dphi = element.rotation_shape(x, h)
    b = element.shear_strain_operator(x, h)
    k = GAK * (b.T * w) @ b
    m = np.zeros((element.n_dof, element.n_dof))
    us, ps = element.u_slice, element.psi_slice
    k[ps, ps] += EI * (dphi.T * w) @ dphi
    m[us, us] = rhoA * (n.T * w) @ n
    m[ps, ps] = rhoI * (phi.T * w) @ phi
    return k, m
