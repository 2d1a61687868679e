"""Richardson extrapolation from three refinements, with the order they show (docs/verification.md).

A discretised value f(h) = f₀ + c hᵖ + … computed at h, h/r and h/r² gives two changes,
d₁ = f(h/r) − f(h) and d₂ = f(h/r²) − f(h/r), whose ratio is rᵖ: the *observed* order is
p = log(d₁/d₂) / log r, and the extrapolated limit f(h/r²) + d₂ / (rᵖ − 1) = f(h/r²) + d₂² / (d₁ − d₂).
Nothing is assumed about p. When the changes do not shrink (d₁/d₂ ≤ 1: they grow, keep their size
or change sign) the values are not in the asymptotic range and there is no order and no limit
(NaN: absent, not 0). When both changes are at round-off the value is converged: the limit is the
finest value and the order is undefined.

The error bar :data:`SAFETY` × |error| is Roache's grid convergence index with its factor 1.25 for
a study of three or more refinements that shows its order (P. J. Roache, *Verification and
Validation in Computational Science and Engineering*, Hermosa, 1998). Without an observed order
(changes that do not shrink, e.g. that change sign at the level of round-off in the peak's sampling)
there is no error estimate, only a bound: the bar is then Roache's factor for an unverified order,
:data:`UNVERIFIED` × the larger change.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..validation import check_range

#: Roache's safety factor for three refinements with an observed order (module docstring)
SAFETY = 1.25
#: Roache's safety factor when the order is not verified (the bar: this × the larger change)
UNVERIFIED = 3.0
#: changes below this share of the value's size are round-off: the value is converged
ROUND_OFF = 1e-9


@dataclass(frozen=True)
class Richardson:
    """The extrapolation of three values at h, h/ratio and h/ratio² (:func:`richardson`)."""

    values: tuple[float, float, float]
    ratio: float
    order: float  #: observed order p (NaN: none; converged or not asymptotic)
    limit: float  #: extrapolated h → 0 value (NaN: none)
    note: str = ""  #: why there is no order or no limit ("" when both exist)

    @property
    def error(self) -> float:
        """limit − the coarsest value (signed; NaN without a limit)."""
        return self.limit - self.values[0]

    @property
    def bar(self) -> float:
        """Half-width of the coarsest value's error bar: :data:`SAFETY` × |error|; without a limit,
        :data:`UNVERIFIED` × the larger change (NaN if a value is absent)."""
        if math.isfinite(self.limit):
            return SAFETY * abs(self.error)
        changes = (abs(self.values[1] - self.values[0]), abs(self.values[2] - self.values[1]))
        return UNVERIFIED * max(changes) if all(math.isfinite(c) for c in changes) else math.nan


def richardson(f0: float, f1: float, f2: float, ratio: float = 2.0) -> Richardson:
    """Richardson extrapolation of ``f0``, ``f1``, ``f2`` computed at h, h/``ratio``, h/``ratio``²
    (module docstring): the observed order, the limit and the error of ``f0``."""
    check_range("richardson.ratio", ratio, low=1.0, high=100.0, low_open=True)
    vals = (float(f0), float(f1), float(f2))
    if not all(math.isfinite(v) for v in vals):
        return Richardson(vals, ratio, math.nan, math.nan, "a refinement gave no value (a run failed)")
    d1, d2 = vals[1] - vals[0], vals[2] - vals[1]
    scale = max(abs(v) for v in vals)
    if abs(d1) <= ROUND_OFF * scale and abs(d2) <= ROUND_OFF * scale:
        return Richardson(vals, ratio, math.nan, vals[2], "unchanged to round-off: converged")
    if d2 == 0.0 or d1 / d2 <= 1.0:
        q = math.inf if d2 == 0.0 else d1 / d2
        return Richardson(vals, ratio, math.nan, math.nan,
                          f"the changes do not shrink (ratio {q:.3g}): no observed order, bar = {UNVERIFIED:g} x the "
                          "larger change")
    order = math.log(d1 / d2) / math.log(ratio)
    return Richardson(vals, ratio, order, vals[2] + d2 * d2 / (d1 - d2))
