"""What every beam element provides, and the element matrices by Gauss quadrature.

An element of length ``h`` interpolates the deflection ``u = N(x) q[u_slice]`` and the
cross-section rotation ``psi = phi(x) q[psi_slice]`` from its local DOF vector ``q``.
Stiffness and mass (docs/model.md §3)::

    K_e = ∫ EI phi'ᵀ phi' + ∫ GAK [N', -phi]ᵀ [N', -phi]
    M_e = ∫ rhoA Nᵀ N + ∫ rhoI phiᵀ phi

The shape functions are compiled, once, in :mod:`solver.model.elements.shapes`; the methods here
evaluate them at many points.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from .shapes import N_U, shape_values


@lru_cache(maxsize=16)
def gauss_legendre(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Legendre points and weights on [0, 1]."""
    xi, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (xi + 1.0), 0.5 * w


class BeamElement:
    """A two-node beam element. A subclass defines ``name``, ``n_dof`` and ``kind``
    (``shapes.TIM7`` / ``shapes.HERMITE``, which selects the rotation shape functions); the
    deflection DOFs are local DOFs 0..3, the rotation DOFs the rest.

    Its DOF layout, which the mesh numbers (``solver/model/mesh.py``), as scikit-fem's elements declare it:
    ``nodal_dofs`` at every node (in numbering order), ``jump_dofs`` among them that split in two at an
    interior support node (``name-`` seen by the element on the left, ``name+`` by the one on the right),
    ``interior_dofs`` per element, and ``local_dofs``: for each local DOF, ``(where, name)`` with
    ``where`` one of ``left``, ``right`` (a node's DOF, ``name±`` for a jump DOF's side) or ``interior``;
    ``dofnames`` names the local DOFs."""

    name: str
    kind: int
    n_dof: int
    nodal_dofs: tuple[str, ...]
    jump_dofs: tuple[str, ...] = ()
    interior_dofs: tuple[str, ...] = ()
    dofnames: tuple[str, ...]
    local_dofs: tuple[tuple[str, str], ...]
    u_slice = slice(0, N_U)
    #: number of Gauss points that integrates the element matrices exactly
    quadrature_order: int = 5
    #: ... and the shear strain B (degree <= 3: N' is quadratic, phi at most cubic)
    shear_quadrature_order: int = 2

    def __init_subclass__(cls, **kw: object) -> None:
        super().__init_subclass__(**kw)
        missing = [a for a in ("name", "kind", "n_dof", "nodal_dofs", "dofnames", "local_dofs") if not hasattr(cls, a)]
        if missing:
            raise TypeError(f"{cls.__name__} must define {', '.join(missing)}")
        if not len(cls.local_dofs) == len(cls.dofnames) == cls.n_dof:
            raise TypeError(f"{cls.__name__}: local_dofs and dofnames must list its {cls.n_dof} local DOFs")

    @property
    def psi_slice(self) -> slice:
        return slice(N_U, self.n_dof)

    def deflection_shape(self, x: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
        """N(x) and N'(x) for the deflection DOFs, each of shape (len(x), n_u)."""
        return shape_values(self.kind, 0, x, h, N_U)

    def rotation_shape(self, x: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
        """phi(x) and phi'(x) for the rotation DOFs, each of shape (len(x), n_psi)."""
        return shape_values(self.kind, 1, x, h, self.n_dof - N_U)

    def shear_strain_operator(self, x: np.ndarray, h: float) -> np.ndarray:
        """Rows B(x) with gamma = u' - psi = B(x) q, shape (len(x), n_dof)."""
        return shape_values(self.kind, 2, x, h, self.n_dof)[0]

    def shear_strain_integral(self, lo: float, hi: float, h: float) -> np.ndarray:
        """∫_lo^hi B(x) dx (local coordinates, 0 <= lo <= hi <= h), exact (B is at most cubic)."""
        gauss = gauss_legendre(self.shear_quadrature_order)
        return shape_values(self.kind, 3, np.array([hi]), h, self.n_dof, lo, gauss)[0][0]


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
