"""What excites the wheels besides the sleepers and joints (docs/model.md §16): rail roughness,
corrugation and wheel flats, as one scenario part (:class:`Excitation`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .roughness import Corrugation, Roughness
from .wheel_flat import WheelFlat

__all__ = ["Excitation"]


@dataclass(frozen=True)
class Excitation:
    """What excites the wheels besides the sleepers and joints (docs/model.md §16): random rail
    roughness, corrugation (both added to ``contact.irregularity``'s r(x)) and wheel flats."""

    roughness: Roughness | None = None
    corrugation: Corrugation | None = None
    flats: tuple[WheelFlat, ...] = ()

    def __post_init__(self) -> None:
        for name, kind in (("roughness", Roughness), ("corrugation", Corrugation)):
            v = getattr(self, name)
            if isinstance(v, dict):
                object.__setattr__(self, name, kind(**v))
            elif v is not None and not isinstance(v, kind):
                raise TypeError(f"excitation.{name} must be a solver.{kind.__name__} or a table of its fields")
        flats = self.flats if isinstance(self.flats, list | tuple) else None
        if flats is None:
            raise TypeError("excitation.flats must be a list of WheelFlat tables")
        object.__setattr__(self, "flats", tuple(WheelFlat(**f) if isinstance(f, dict) else f for f in flats))
        if not all(isinstance(f, WheelFlat) for f in self.flats):
            raise TypeError("excitation.flats must be a list of WheelFlat tables")

    def flat_depth(self, x: np.ndarray, x0: np.ndarray, t: np.ndarray | None = None) -> np.ndarray:
        """Depth of every wheel's flats at its contact point, wheels at x (..., n_wheels) that started
        at x0 (n_wheels,) [m] (``solver.model.wheel_flat``: the distance rolled is x − x0), at the
        times t (x's leading shape) [s], which a flat with its own ``speed`` needs (rolled = speed · t)."""
        x = np.asarray(x, dtype=float)
        f = np.zeros_like(x)
        for flat in self.flats:
            if flat.speed is None:
                rolled = x[..., flat.wheel] - x0[flat.wheel]
            elif t is None:
                raise ValueError("excitation.flats.speed: this view has no times for a flat with its own speed")
            else:
                rolled = flat.speed * np.broadcast_to(np.asarray(t, dtype=float), x.shape[:-1])
            f[..., flat.wheel] += flat.depth_at(rolled)
        return f

    def rail_surface(self, x: np.ndarray, rail_end: float) -> np.ndarray:
        """Roughness + corrugation height at x [m]."""
        x = np.asarray(x, dtype=float)
        r = np.zeros_like(x)
        if self.roughness is not None:
            xs, rs = self.roughness.profile(rail_end)
            r = r + np.interp(x, xs, rs, left=0.0, right=0.0)
        if self.corrugation is not None:
            r = r + self.corrugation.at(x)
        return r
