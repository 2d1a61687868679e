"""What every elastic component of the track shares (docs/model.md §1, §8, §10): the Voigt units it
adds (:class:`UnitList`), their assembled form (:class:`Couplings`) and the :class:`Component` protocol.

Every component is a set of two-node Voigt units k, η on sparse rows v of the state (the unit's
deflection is v·y; its other end is a DOF or the ground). A component adds its units through one
method, ``add(model, units)`` (:class:`Component`); the model assembles them once into K += Σ k v vᵀ
and C += Σ η v vᵀ (:class:`Couplings`), and each unit's step force is :func:`voigt`. Each component is a module of
:mod:`solver.model.components` (``railpad``, ``support``, ``tie_spring``), listed in ``COMPONENTS``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, Protocol

import numpy as np
import scipy.sparse as sp

from ...step.voigt import voigt

if TYPE_CHECKING:
    from ..track_model import TrackModel

__all__ = ["PAD", "SUPPORT", "TIE", "Component", "Couplings", "UnitList", "voigt"]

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
