"""The unit conversions of the user's inputs and outputs, each written once.

Inside the solver every quantity is SI (m, s, N, kg). The user speaks km/h for speeds and mm for
gaps, steps, dips and flats; these functions are the only places that convert.
"""

from __future__ import annotations

import numpy as np

__all__ = ["KMH_PER_MS", "MM_PER_M", "kmh", "mm", "to_kmh", "to_mm"]

KMH_PER_MS = 3.6  #: km/h in one m/s
MM_PER_M = 1e3  #: mm in one metre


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
