"""The static wheel loads: what each wheel presses on the rail at rest (docs/model.md §1, §15).

A lone wheel carries its own weight and the constant load above it, W = m_b g + P_b
(:func:`lone_wheel_weights`). A wheel under a vehicle carries its share of the vehicle's weights
(:func:`solver.vehicle.static_wheel_loads`: the suspensions' equilibrium). :func:`static_wheel_loads`
gives both, per wheel, for a scenario: every reference value (the recorder's static-load line and
"× static" ratios, the Δt check's contact resonance, the plausibility threshold, the summaries) reads it.
"""

from __future__ import annotations

import numpy as np

from .params import Scenario, Wheels
from .vehicle import static_wheel_loads as vehicle_wheel_loads
from .vehicle import vehicle_matrices

__all__ = ["lone_wheel_weights", "static_wheel_loads"]


def lone_wheel_weights(wheels: Wheels, gravity: float) -> np.ndarray:
    """m_b g + P_b of every wheel [N]: its weight and the constant load ``wheels.load`` above it."""
    return wheels.mass_array() * gravity + wheels.load_array()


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
