"""The unit conversions of the user's inputs and outputs, each written once.

Inside the solver every quantity is SI (m, s, N, kg). The user speaks km/h for speeds, mm for gaps,
steps, dips and flats and µm for a corrugation's amplitude, and reads forces in kN; these functions are
the only places that convert (docs/model.md §9, "Three parameters from the input to the loop").
"""

from __future__ import annotations

import numpy as np

__all__ = ["KMH_PER_MS", "MM_PER_M", "N_PER_KN", "UM_PER_M", "kmh", "mm", "to_kmh", "to_kn", "to_mm", "um"]

KMH_PER_MS = 3.6  #: km/h in one m/s
MM_PER_M = 1e3  #: mm in one metre
N_PER_KN = 1e3  #: N in one kN
UM_PER_M = 1e6  #: µm in one metre


def kmh(v: float) -> float:
    """km/h -> m/s (a ``TypeError`` for anything but a number)."""
    if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
        raise TypeError(f"speed_kmh must be a number (km/h), got {type(v).__name__} {v!r}")
    return v / KMH_PER_MS


def to_kmh(v: float) -> float:
    """m/s -> km/h."""
    return v * KMH_PER_MS


def mm(v: float) -> float:
    """mm -> m."""
    return v / MM_PER_M


def to_mm(v: float) -> float:
    """m -> mm."""
    return v * MM_PER_M


def to_kn(v: float) -> float:
    """N -> kN (numbers or arrays)."""
    return v / N_PER_KN


def um(v: float) -> float:
    """µm -> m."""
    return v / UM_PER_M
