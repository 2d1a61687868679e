"""The rail's flexural modes on rigid pins (docs/model.md §2): the pinned–pinned frequency.

One span L of the rail, simply supported at both ends, is the closed form both the Δt check
(:mod:`solver.analysis.resolution`) and the receptance's peak search (:mod:`solver.analysis.frequency`) read.
"""

from __future__ import annotations

import math

from ..model.params import RailSection
from ..validation import instance_of, real_number

__all__ = ["pinned_pinned_frequency", "simply_supported_omega"]


def simply_supported_omega(rail: RailSection, length: float, mode: int = 1) -> float:
    """Angular frequency [rad/s] of flexural mode ``mode`` of a simply supported Rayleigh–Timoshenko beam.

    With u = U sin kx, ψ = Ψ cos kx, k = nπ/L in GAK(u″ − ψ′) = ρA ü and EIψ″ + GAK(u′ − ψ) = ρI ψ̈
    (docs/model.md §2), λ = ω² solves ρAρI λ² − (ρA EI k² + ρA GAK + ρI GAK k²) λ + EI GAK k⁴ = 0;
    the flexural branch is the lower root, taken as the product of the roots over the upper one.
    """
    k = mode * math.pi / length
    a = rail.rhoA * rail.rhoI
    b = rail.rhoA * rail.EI * k**2 + rail.rhoA * rail.GAK + rail.rhoI * rail.GAK * k**2
    c = rail.EI * rail.GAK * k**4
    if a == 0.0:  # no rotary inertia: one root
        return math.sqrt(c / b)
    upper = (b + math.sqrt(b * b - 4.0 * a * c)) / (2.0 * a)
    return math.sqrt(c / (a * upper))


def pinned_pinned_frequency(rail: RailSection, span: float) -> float:
    """The pinned–pinned frequency [Hz]: one span as a simply supported Rayleigh–Timoshenko beam.

    The rail's wave of length 2 × span has its nodes at every sleeper, so no railpad works on it
    (:func:`simply_supported_omega` with mode 1, over 2π)."""
    instance_of("rail", rail, RailSection, "a solver.RailSection")
    span = real_number("span", span, low=0.0, low_open=True)
    return simply_supported_omega(rail, span) / (2.0 * math.pi)
