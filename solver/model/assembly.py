"""Stiffness and consistent mass of one beam, summed over its elements (docs/model.md §3).

The couplings (railpads, supports, tie springs) are assembled by ``model.py``.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .elements import element_matrices
from .mesh import RailMesh
from .params import RailSection


def assemble_rail(mesh: RailMesh, rail: RailSection) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Rail stiffness and consistent mass, summed over elements."""
    n_el, nd = mesh.elem_dofs.shape
    ks = np.empty((n_el, nd, nd))
    ms = np.empty((n_el, nd, nd))
    lengths = mesh.element_length
    # elements share a handful of lengths: compute each distinct one once
    uniq, inverse = np.unique(np.round(lengths, 12), return_inverse=True)
    for i in range(len(uniq)):
        h = float(lengths[inverse == i][0])  # an actual length of the group, not the rounded key
        k, m = element_matrices(mesh.element, h, rail.EI, rail.GAK, rail.rhoA, rail.rhoI)
        ks[inverse == i] = k
        ms[inverse == i] = m
    rows = np.repeat(mesh.elem_dofs, nd, axis=1).ravel()
    cols = np.tile(mesh.elem_dofs, (1, nd)).ravel()
    shape = (mesh.n_dof, mesh.n_dof)
    K = sp.coo_matrix((ks.ravel(), (rows, cols)), shape=shape).tocsr()
    M = sp.coo_matrix((ms.ravel(), (rows, cols)), shape=shape).tocsr()
    return K, M
