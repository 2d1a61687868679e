"""When a typed number is complete: the panel's number boxes send every keystroke.

viser's number boxes (and the boxes beside its sliders) send their value on every keystroke and have no
"commit on Enter/blur" option (viser 1.1.1). Typing 1000 into Δt therefore sends 1, 10, 100, 1000, and
typing 150 into the speed sends 1 (out of range), 15, 150. :func:`may_grow` says whether a value could
still be the first digits of a longer one inside its range; the panel then waits :data:`TYPING_S` of
quiet (instead of its short debounce) before it runs, and does not stop the run in progress, so a partial
value never starts a run and never shows as invalid input.
"""

from __future__ import annotations

import math

from .params import Bound

#: quiet time after a value that may still grow [s]: a typist's pause between two keys is well under a second
TYPING_S = 1.2


def decimals(step: float) -> int:
    """Digits after the point of a control's step (0.5 → 1, 5 → 0, 0.25 → 2)."""
    for d in range(10):
        if abs(step * 10**d - round(step * 10**d)) < 1e-9 * max(1.0, step * 10**d):
            return d
    return 10


def may_grow(value: float, bound: Bound, step: float) -> bool:
    """Whether one more digit typed after ``value`` could give a value within ``bound``.

    A whole number v grows to 10 v + k (k = 0..9, away from 0 for a negative v), or, when the step allows a
    fraction, to v.k; a fraction with fewer decimals than the step's grows by one more decimal. A value
    with the step's full decimals, or one whose longer forms all leave the range, is complete (valid or
    not).
    """
    if not math.isfinite(value):
        return False
    d = decimals(step)
    sign = -1.0 if value < 0 else 1.0
    if float(value).is_integer():
        longer = [10 * value + sign * k for k in range(10)]
        if d > 0:
            longer += [value + sign * k / 10 for k in range(1, 10)]
    else:
        have = len(f"{abs(value):.10f}".rstrip("0").split(".")[1])
        if have >= d:
            return False
        longer = [value + sign * k / 10 ** (have + 1) for k in range(10)]
    return any(bound.low <= v <= bound.high for v in longer)
