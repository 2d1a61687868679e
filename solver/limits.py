"""The inputs' accepted ranges, in one table (docs/model.md §9, "Accepted ranges"): the scenario's
validation, the CLI's options and the study's grid read them (the panel's sliders span narrower
ranges inside them, and the panel's scenarios pass the same validation).

They are the ranges the verification covers: no divergence for 1–32 elements per span at
0–400 km/h (docs/verification.md), joint gaps up to 50 mm."""

from __future__ import annotations

from .units import kmh, mm

__all__ = ["MAX_ELEMENTS_PER_SPAN", "MAX_GAP", "MAX_GAP_MM", "MAX_LANDING_SUBSTEPS", "MAX_SPEED", "MAX_SPEED_KMH"]

MAX_SPEED_KMH = 400.0  #: the fastest wheel [km/h]
MAX_SPEED = kmh(MAX_SPEED_KMH)  #: [m/s]
MAX_GAP_MM = 50.0  #: the widest rail-joint gap [mm]
MAX_GAP = mm(MAX_GAP_MM)  #: [m]
MAX_ELEMENTS_PER_SPAN = 32  #: the finest mesh: elements per sleeper span
MAX_LANDING_SUBSTEPS = 64  #: the most sub-steps of one step around a landing (docs/model.md §8)
