"""The track's elastic components, one class each (docs/model.md §1, §8, §10): the railpads, the
sleeper supports and the tie springs between a rail and the joint bar.

Every component is a set of two-node Voigt units k, η on sparse rows v of the state (the unit's
deflection is v·y; its other end is a DOF or the ground). A component adds its units through one
method, ``add(model, units)`` (:class:`Component`); the model assembles them once into K += Σ k v vᵀ
and C += Σ η v vᵀ (:class:`Couplings`), and each unit's step force is :func:`voigt`. A new kind of
component is a new class here, listed in :data:`COMPONENTS`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, Protocol

import numpy as np
import scipy.sparse as sp

from .voigt import voigt

if TYPE_CHECKING:
    from .model import TrackModel

__all__ = ["COMPONENTS", "PAD", "SUPPORT", "TIE", "Component", "Couplings", "Railpads", "Supports", "TieSprings",
           "UnitList", "voigt"]

#: coupling kinds (what a unit's force is reported as)
PAD, SUPPORT, TIE = 0, 1, 2


@dataclass(frozen=True)
class Couplings:
    """Voigt units: deflections ``rows @ y``, stiffness ``k``, damping ``c``, ``kind`` and the
    sleeper each belongs to (-1 for tie springs)."""

    rows: sp.csr_matrix
    k: np.ndarray
    c: np.ndarray
    kind: np.ndarray
    sleeper: np.ndarray

    def matrix(self, coefficient: np.ndarray) -> sp.csr_matrix:
        """Σ coefficient_p v_p v_pᵀ."""
        return (self.rows.T @ sp.diags(coefficient) @ self.rows).tocsr()


class UnitList:
    """The Voigt units the components add while a model is assembled."""

    def __init__(self) -> None:
        self.rows: list[tuple[np.ndarray, np.ndarray]] = []
        self.k: list[float] = []
        self.c: list[float] = []
        self.kind: list[int] = []
        self.sleeper: list[int] = []

    def add(self, idx: np.ndarray, val: np.ndarray, k: float, c: float, kind: int, sleeper: int) -> None:
        """One unit: deflection Σ val_i y[idx_i], stiffness k, damping c."""
        self.rows.append((np.asarray(idx, dtype=np.int64), np.asarray(val, dtype=float)))
        self.k.append(k)
        self.c.append(c)
        self.kind.append(kind)
        self.sleeper.append(sleeper)

    def couplings(self, n: int) -> Couplings:
        r = np.concatenate([np.full(len(i), p) for p, (i, _) in enumerate(self.rows)])
        col = np.concatenate([i for i, _ in self.rows])
        val = np.concatenate([v for _, v in self.rows])
        rows = sp.csr_matrix((val, (r, col)), shape=(len(self.rows), n))
        return Couplings(rows, np.array(self.k), np.array(self.c), np.array(self.kind), np.array(self.sleeper))


class Component(Protocol):
    """A track component: adds its Voigt units for ``model`` (its beams, sleeper DOFs and scenario)."""

    kind: ClassVar[int]

    def add(self, model: TrackModel, units: UnitList) -> None: ...


@dataclass(frozen=True)
class Railpads:
    """A railpad k_p, η_p per sleeper from the rail node above it to the sleeper (to the ground where
    the sleeper is fixed); at a supported joint half a pad under each rail end (docs/model.md §8)."""

    kind: ClassVar[int] = PAD

    def add(self, model: TrackModel, units: UnitList) -> None:
        t = model.base.track
        ks, cs = t.pad_stiffness_array(), t.pad_damping_array()
        for beam in model.rails:
            mesh = beam.mesh
            for local, j in enumerate(beam.sleepers):
                rail_dof = int(mesh.u_dof[mesh.sleeper_node[local]]) + beam.offset
                s = int(model.sleeper_dof[j])
                idx, val = ([rail_dof, s], [1.0, -1.0]) if s >= 0 else ([rail_dof], [1.0])
                units.add(idx, val, ks[j], cs[j], PAD, j)
        j = model.joint_sleeper
        if j < 0:
            return
        s = model.joint_sleeper_dof
        for rail, x_e in zip(model.rails, model.gap_edges, strict=True):
            r_idx, r_val = rail.row(x_e)
            idx = np.concatenate([r_idx, [s]]) if s >= 0 else r_idx
            val = np.concatenate([r_val, [-1.0]]) if s >= 0 else r_val
            units.add(idx, val, ks[j] / 2, cs[j] / 2, PAD, j)


@dataclass(frozen=True)
class Supports:
    """The ballast under every sleeper that has a DOF (an elastic support): k_b, η_b to the ground."""

    kind: ClassVar[int] = SUPPORT

    def add(self, model: TrackModel, units: UnitList) -> None:
        t = model.base.track
        kb, cb = t.support_stiffness_array(), t.support_damping_array()
        for j, s in enumerate(model.sleeper_dof):
            if s >= 0:
                units.add([int(s)], [1.0], kb[j], cb[j], SUPPORT, j)


@dataclass(frozen=True)
class TieSprings:
    """The joint bar's tie springs ("bolts", docs/model.md §8): u_rail(x) − u_bar(x) at each, no damping."""

    kind: ClassVar[int] = TIE

    def add(self, model: TrackModel, units: UnitList) -> None:
        if model.joint is None:
            return
        k = model.joint.bolts.stiffness
        for xb, on_lower in zip(model.tie_x, model.tie_lower, strict=True):
            r_idx, r_val = model.rails[1 if on_lower else 0].row(xb)
            b_idx, b_val = model.bar.row(xb)
            units.add(np.concatenate([r_idx, b_idx]), np.concatenate([r_val, -b_val]), k, 0.0, TIE, -1)


#: the components every track model assembles, in this order
COMPONENTS: tuple[Component, ...] = (Railpads(), Supports(), TieSprings())
