"""Global sparse matrices of the rail and the track (MODEL.md §1–3, §6).

The unknown vector y holds the rail DOFs and the elastic sleepers' displacements. The
railpad k_s, eta_s acts between the rail deflection at sleeper j and the sleeper (or the
ground, for a fixed sleeper); the support k_b, eta_b between the sleeper and the ground.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .elements import element_matrices
from .mesh import RailMesh
from .params import RailSection, Track


@dataclass(frozen=True)
class TrackMatrices:
    """Constant M, K, C of rail + sleepers (CSR, n_dof × n_dof), without the moving hat."""

    mass: sp.csr_matrix
    stiffness: sp.csr_matrix
    damping: sp.csr_matrix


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


def _two_node(n: int, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> sp.csr_matrix:
    """Sum of c_j (e_a - e_b)(e_a - e_b)ᵀ; b = -1 means ground."""
    grounded = b < 0
    r = [a, a[~grounded], b[~grounded], b[~grounded]]
    s = [a, b[~grounded], a[~grounded], b[~grounded]]
    v = [c, -c[~grounded], -c[~grounded], c[~grounded]]
    return sp.coo_matrix((np.concatenate(v), (np.concatenate(r), np.concatenate(s))), shape=(n, n)).tocsr()


def pad_matrix(mesh: RailMesh, coefficient: np.ndarray) -> sp.csr_matrix:
    """Railpad matrix for per-sleeper coefficients (stiffness or damping)."""
    return _two_node(mesh.n_dof, mesh.u_dof[mesh.sleeper_node], mesh.sleeper_dof, coefficient)


def support_matrix(mesh: RailMesh, coefficient: np.ndarray) -> sp.csr_matrix:
    """Sleeper-support matrix (sleeper DOF to ground) for the elastic sleepers."""
    el = mesh.sleeper_dof >= 0
    d = mesh.sleeper_dof[el]
    return _two_node(mesh.n_dof, d, np.full(d.size, -1), coefficient[el])


def assemble_track(mesh: RailMesh, rail: RailSection, track: Track) -> TrackMatrices:
    K, M = assemble_rail(mesh, rail)
    el = mesh.sleeper_dof >= 0
    m_s = sp.coo_matrix(
        (track.sleeper_mass_array()[el], (mesh.sleeper_dof[el], mesh.sleeper_dof[el])), shape=K.shape
    )
    K = K + pad_matrix(mesh, track.pad_stiffness_array()) + support_matrix(mesh, track.support_stiffness_array())
    C = pad_matrix(mesh, track.pad_damping_array()) + support_matrix(mesh, track.support_damping_array())
    return TrackMatrices(mass=(M + m_s).tocsr(), stiffness=K.tocsr(), damping=C.tocsr())
