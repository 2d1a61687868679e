"""The sleeper supports (ballast, docs/model.md §1): a Voigt unit k_b, η_b from every sleeper that has a DOF
to the ground (a sleeper with k_b = ∞ is fixed and has none). Its parameters are ``Track.support_stiffness``
and ``Track.support_damping`` (``solver/model/params.py``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from .base import SUPPORT, UnitList

if TYPE_CHECKING:
    from ..params import Track
    from ..track_model import TrackModel

__all__ = ["Supports"]


@dataclass(frozen=True)
class Supports:
    """The ballast under every sleeper that has a DOF (an elastic support): k_b, η_b to the ground."""

    kind: ClassVar[int] = SUPPORT

    @staticmethod
    def dynamic_stiffness(track: Track, omega: np.ndarray) -> np.ndarray:
        """(n_f, n_sleepers) k_b + iω η_b [N/m] of every sleeper's support at ``omega`` [rad/s] (0 + iω η_b
        where the sleeper is fixed, k_b = ∞: the caller treats those sleepers as the ground)."""
        w = np.atleast_1d(np.asarray(omega, dtype=float))[:, None]
        kb = track.support_stiffness_array()
        return np.where(np.isinf(kb), 0.0, kb) + 1j * w * track.support_damping_array()

    def add(self, model: TrackModel, units: UnitList) -> None:
        t = model.base.track
        kb, cb = t.support_stiffness_array(), t.support_damping_array()
        for j, s in enumerate(model.sleeper_dof):
            if s >= 0:
                units.add([int(s)], [1.0], kb[j], cb[j], SUPPORT, j)
