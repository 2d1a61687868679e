"""The peak of a sampled history (docs/model.md §8, "The sampled peak").

A force history is known at the step ends only. Its largest sample misses the continuous peak by
up to ½|F''|(Δt/2)², which is second order in Δt but not smooth in it: the peak's phase against
the steps changes with Δt, and at the jointed track's impact (|F''| ≈ 3·10¹² N/s² at 150 km/h over
a 14 mm gap) that is up to 1.5 kN at Δt = 1/16000 s. The vertex of the parabola through the
largest sample and its two neighbours is the peak of the continuous interpolant, with an error of
third order for a smooth peak. A peak sharper than the sampling (a landing after flight on a new
wheel flat) is not a parabola: the vertex then overshoots the largest sample, by at most an eighth
of the drop to its lower neighbour.
"""

from __future__ import annotations

import numpy as np


def interpolated_peak(time: np.ndarray, values: np.ndarray) -> tuple[float, float, int]:
    """(peak, its time, index of the largest sample) of ``values`` sampled at equally spaced ``time``.

    The peak is the vertex of the parabola through the largest sample and its neighbours when that
    sample is a strict local maximum inside the history (the vertex then lies within half a sample
    of it, and the peak is at least the largest sample); otherwise (an end of the history, a flat
    top) the largest sample itself."""
    f = np.asarray(values, dtype=float)
    t = np.asarray(time, dtype=float)
    k = int(np.argmax(f))
    if 0 < k < f.size - 1:
        a, b, c = f[k - 1], f[k], f[k + 1]
        curvature = a - 2.0 * b + c
        if curvature < 0.0 and b > a and b >= c:
            x = 0.5 * (a - c) / curvature  # the vertex, in samples from k (|x| <= 1/2)
            return float(b - 0.25 * (a - c) * x), float(t[k] + x * (t[k + 1] - t[k])), k
    return float(f[k]), float(t[k]), k
