"""Wheel flats (docs/model.md §16): a local loss of wheel radius that meets the rail once per revolution.

A flat is described by its depth f(s) ≥ 0 below the round wheel as a function of the arc length s
from its leading end, 0 ≤ s ≤ L. At the wheel's contact point the flat lowers the wheel's surface,
so it **subtracts** f from the contact compression: δ = u_b − u_c + r(x) − f(s). The wheel rolls
without slip, so the arc length at the contact point is s = (x − x₀ − position) mod 2πR (x₀ the
wheel's start, ``position`` the distance rolled before the flat first reaches the rail), and the
flat recurs every 2πR.

* ``kind="new"``: a freshly ground chord of depth d on a wheel of radius R. Its length is the chord's,
  L = 2√(2Rd − d²), and f(s) = √(R² − (s − L/2)²) − (R − d), the height of the circle above the chord
  (here measured radially below the contact point; the wheel pivoting about the flat's edges is not
  modelled, so the ``new`` shape is the geometric input, not the wheel centre's path).
* ``kind="rounded"``: a flat worn round, f(s) = d/2 (1 − cos(2π s/L)), of a given length L
  (default: twice the new flat's of the same depth, a common choice for a worn flat).

These are the two shapes of the wheel-flat literature (e.g. the haversine of a rounded flat, as in
T. X. Wu and D. J. Thompson, "A hybrid model for the noise generation due to railway wheel flats",
J. Sound Vib. 251 (2002) 115–139).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..limits import MAX_SPEED
from ..validation import check_choice, check_int, check_range

FLAT_KINDS = ("new", "rounded")


@dataclass(frozen=True)
class WheelFlat:
    """A flat on wheel ``wheel`` (module docstring). SI units."""

    wheel: int = 0
    depth: float = 1e-3  #: d [m]
    kind: str = "rounded"
    length: float | None = None  #: L [m] (``rounded``; None: twice the new flat's length)
    radius: float = 0.43  #: wheel radius R [m]
    position: float = 0.0  #: distance rolled before the flat's leading end first reaches the rail, < 2πR [m]
    #: speed [m/s] at which the flat's surface passes the contact point; None: the wheel's own (the
    #: distance rolled is x − x₀). A value on a standing wheel is the flat's *moving-irregularity*
    #: form: the wheel and its load stay put while the flat is pulled through the contact, distance
    #: rolled = speed · t (docs/model.md §8, "Contact regained after flight").
    speed: float | None = None

    def __post_init__(self) -> None:
        check_int("excitation.flats.wheel", self.wheel, low=0)
        check_choice("excitation.flats.kind", self.kind, FLAT_KINDS)
        check_range("excitation.flats.radius", self.radius, low=0.1, high=1.0)
        check_range("excitation.flats.depth", self.depth, low=0.0, high=0.01 * self.radius, low_open=True)
        check_range("excitation.flats.position", self.position, low=0.0, high=2 * math.pi * self.radius,
                    high_open=True)
        if self.speed is not None:
            check_range("excitation.flats.speed", self.speed, low=0.0, high=MAX_SPEED * 1.0000001, low_open=True)
        if self.length is not None:
            if self.kind == "new":
                raise ValueError("excitation.flats.length: a new flat's length follows from its depth "
                                 "(L = 2√(2Rd − d²)); give length only for kind='rounded'")
            check_range("excitation.flats.length", self.length, low=0.0, high=0.5 * math.pi * self.radius,
                        low_open=True)

    @property
    def chord(self) -> float:
        """The new flat's length 2√(2Rd − d²) [m]."""
        d, r = self.depth, self.radius
        return 2 * math.sqrt(2 * r * d - d * d)

    @property
    def flat_length(self) -> float:
        """L [m]."""
        if self.kind == "new":
            return self.chord
        return 2 * self.chord if self.length is None else float(self.length)

    def depth_at(self, rolled: np.ndarray) -> np.ndarray:
        """f at the contact point after the wheel rolled ``rolled`` [m] (0 off the flat)."""
        s = np.mod(np.asarray(rolled, dtype=float) - self.position, 2 * math.pi * self.radius)
        length = self.flat_length
        on = s < length
        if self.kind == "new":
            d, r = self.depth, self.radius
            f = np.sqrt(np.maximum(r * r - (s - length / 2) ** 2, 0.0)) - (r - d)
        else:
            f = 0.5 * self.depth * (1 - np.cos(2 * math.pi * s / length))
        return np.where(on, np.maximum(f, 0.0), 0.0)
