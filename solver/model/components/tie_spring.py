"""The joint bar's tie springs ("bolts", docs/model.md §8): an undamped unit k on u_rail(x) − u_bar(x) at
each bolt position. Its parameter is ``JointParams.bolts.stiffness`` (``solver/joint/params.py``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from .base import TIE, UnitList

if TYPE_CHECKING:
    from ..track_model import TrackModel

__all__ = ["TieSprings"]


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
