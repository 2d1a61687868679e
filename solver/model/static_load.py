"""The static wheel loads: what each wheel presses on the rail at rest (docs/model.md §1, §15).

A lone wheel carries its own weight and the constant load above it, W = m_b g + P_b
(:func:`lone_wheel_weights`). A wheel under a vehicle carries its share of the vehicle's weights
(:func:`solver.model.vehicle.static_wheel_loads`: the suspensions' equilibrium). :func:`static_wheel_loads`
gives both, per wheel, for a scenario: every reference value (the recorder's static-load line and
"× static" ratios, the Δt check's contact resonance, the plausibility threshold, the summaries) reads it.
"""

from __future__ import annotations

import numpy as np

from ..step.contact import LAW_KINDS, LINEAR, inverse_force
from .params import RunControl, Scenario, Wheels
from .vehicle import static_wheel_loads as vehicle_wheel_loads
from .vehicle import vehicle_matrices

__all__ = ["HERTZ_EXPONENT", "TABLE2_WHEEL_LOAD", "contact_compression", "law_parameters", "lone_wheel_weights",
           "static_compressions", "static_wheel_loads"]

HERTZ_EXPONENT = 1.5  #: α of the Hertz law P = k_c δ^α


def lone_wheel_weights(wheels: Wheels, gravity: float) -> np.ndarray:
    """m_b g + P_b of every wheel [N]: its weight and the constant load ``wheels.load`` above it."""
    return wheels.mass_array() * gravity + wheels.load_array()


#: the static load of Koro et al.'s Table 2 wheel, m_b g + P_b [N] (the default wheels, :class:`solver.Wheels`)
TABLE2_WHEEL_LOAD = float(lone_wheel_weights(Wheels(), RunControl().gravity)[0])


def static_wheel_loads(scenario: Scenario) -> np.ndarray:
    """The static load of every wheel [N], shape (n_wheels,): m_b g + P_b for a lone wheel, its vehicle's
    share of the weights for a wheel under a vehicle. ``scenario`` is a continuous :class:`Scenario`
    (a jointed scenario's ``.base``)."""
    g = scenario.run.gravity
    loads = lone_wheel_weights(scenario.wheels, g)
    mass = scenario.wheels.mass_array()
    for v in scenario.vehicles:
        s = slice(v.first_wheel, v.first_wheel + v.n_wheels)
        loads[s] = vehicle_wheel_loads(vehicle_matrices(v, mass[s], g))[1]
    return loads


def law_parameters(law: str) -> tuple[int, float]:
    """``(kind, alpha)`` of the contact law named ``law`` (``Contact.law``) for :mod:`solver.step.contact`'s
    functions."""
    kind = LAW_KINDS[law]
    return kind, 1.0 if kind == LINEAR else HERTZ_EXPONENT


def contact_compression(law: str, stiffness: float, load: float) -> float:
    """The compression δ [m] at which the contact law carries ``load`` [N]: :func:`solver.step.contact.inverse_force`
    (Hertz: δ = (load/k_c)^{2/3}; linear: load/k_c)."""
    kind, alpha = law_parameters(law)
    # the law's own (compiled) function, called uncompiled: a scalar, no dispatcher to load
    return float(inverse_force.py_func(kind, float(stiffness), alpha, float(load)))


def static_compressions(scenario: Scenario) -> np.ndarray:
    """The static contact compression of every wheel [m], shape (n_wheels,), under :func:`static_wheel_loads`."""
    c = scenario.contact
    return np.array([contact_compression(c.law, c.stiffness, w) for w in static_wheel_loads(scenario)])
