"""The step force of a Voigt unit (spring k and dashpot η in parallel), Eqs. (16)–(17).

Compiled, so that the step loop records the railpad and support forces with the same function
the Python outputs use (``rows.sleeper_fields``, ``TrackModel.sleeper_outputs_observed``).
"""

from __future__ import annotations

from ..jit import compiled


@compiled
def voigt(k, c, new, old, dt):
    """Step force of a Voigt unit, Eqs. (16)–(17): k (Δ_M + Δ_M-1)/2 + η (Δ_M - Δ_M-1)/Δt."""
    return 0.5 * k * (new + old) + c * (new - old) / dt
