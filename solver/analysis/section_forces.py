"""The rail's section forces on the output grid (docs/model.md §2): the bending moment M = EI ψ′ and
the shear force Q = GAK γ, γ = u′ − ψ, from the element's own operators (``BeamElement.rotation_shape``'s
φ′ and ``BeamElement.shear_strain_operator``'s B: ψ′ = φ′(x) q_ψ, γ = B(x) q), not from differences of
the sampled profile. A wheel's hat enters u only (docs/model.md §4): it adds Δu w′(x − a) to γ
(``hat.hat_slope``) and nothing to M.

Signs as in docs/model.md §2 (u down): M < 0 where the rail sags under a load; Q jumps by −P where a
load P acts (Q′ = −q)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

from ..step.hat import hat_slope

if TYPE_CHECKING:
    from ..model.track_model import Beam, HatRows, TrackModel

__all__ = ["SectionSampler", "bending_moment", "rail_section_forces", "section_samplers", "shear_force"]


def bending_moment(EI: float, curvature: np.ndarray) -> np.ndarray:
    """M = EI ψ′ [N m] from the rotation's derivative ψ′ [1/m]."""
    return EI * curvature


def shear_force(GAK: float, shear_strain: np.ndarray) -> np.ndarray:
    """Q = GAK γ [N] from the shear strain γ = u′ − ψ."""
    return GAK * shear_strain


@dataclass(frozen=True)
class SectionSampler:
    """ψ′(x) = ``curvature`` y and γ(x) = ``shear_strain`` y (without the hats) on a fixed x grid of one
    beam (global DOFs): the element's φ′ on its rotation DOFs and its B on all of its DOFs."""

    x: np.ndarray
    curvature: sp.csr_matrix
    shear_strain: sp.csr_matrix

    @classmethod
    def on(cls, beam: Beam, x: np.ndarray, n_dof: int | None = None) -> SectionSampler:
        """The operators at ``x`` on ``beam`` (each x in the element ``mesh.locate`` gives it; a node's
        point takes one side of a jump there)."""
        mesh, el = beam.mesh, beam.mesh.element
        x = np.asarray(x, dtype=float)
        e, xi = mesh.locate(x)
        h = mesh.element_length[e]
        dphi = np.empty((len(x), el.psi_slice.stop - el.psi_slice.start))
        b = np.empty((len(x), el.n_dof))
        for hh in np.unique(h):
            sel = h == hh
            dphi[sel] = el.rotation_shape(xi[sel], float(hh))[1]
            b[sel] = el.shear_strain_operator(xi[sel], float(hh))
        n = n_dof if n_dof is not None else beam.offset + mesh.n_dof
        dofs = mesh.elem_dofs[e] + beam.offset
        return cls(x, _rows(dphi, dofs[:, el.psi_slice], n), _rows(b, dofs, n))


def _rows(values: np.ndarray, dofs: np.ndarray, n: int) -> sp.csr_matrix:
    """The sparse rows with ``values[i, k]`` at column ``dofs[i, k]`` (duplicates summed)."""
    rows = np.repeat(np.arange(len(values)), values.shape[1])
    return sp.csr_matrix((values.ravel(), (rows, dofs.ravel())), shape=(len(values), n))


def section_samplers(model: TrackModel) -> tuple[SectionSampler, ...]:
    """Each rail's :class:`SectionSampler` on its grid points (``model.grid_rail``), built once per model."""
    got = getattr(model, "_section_samplers", None)
    if got is None:
        got = tuple(SectionSampler.on(r, model.grid[model.grid_rail == i], model.n_dof)
                    for i, r in enumerate(model.rails))
        model._section_samplers = got
    return got


def rail_section_forces(model: TrackModel, y: np.ndarray, hats: HatRows) -> tuple[np.ndarray, np.ndarray]:
    """The rail's bending moment M [N m] and shear force Q [N] on the grid (each (R, n_grid)) for rows of
    states y (R, n) and the rows' hats (as ``TrackModel.rail_profile``)."""
    y = np.atleast_2d(y)
    rail = model.base.rail
    moment = np.zeros((y.shape[0], len(model.grid)))
    shear = np.zeros_like(moment)
    for r, smp in enumerate(section_samplers(model)):
        sel = model.grid_rail == r
        gamma = np.asarray(smp.shear_strain @ y.T).T
        for i in range(hats.amplitude.shape[1]):
            for k in np.nonzero((hats.amplitude[:, i] != 0.0) & (hats.rail[:, i] == r))[0]:
                s = smp.x - hats.start[k, i]
                on = np.nonzero((s >= 0.0) & (s <= hats.length[k, i]))[0]
                gamma[k, on] += hats.amplitude[k, i] * np.array([hat_slope(s[g], hats.length[k, i], hats.x_c[k, i])
                                                                 for g in on])
        moment[:, sel] = bending_moment(rail.EI, np.asarray(smp.curvature @ y.T).T)
        shear[:, sel] = shear_force(rail.GAK, gamma)
    return moment, shear
