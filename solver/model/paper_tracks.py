"""The paper's two parameter sets (Koro et al. 2004, Tables 1 and 2) as continuous-track scenarios
(the registry of every preset by name, the jointed one included, is :mod:`solver.model.presets`).

Values the paper does not give, and why each default was chosen:

* Section 3 span: 0.58 m, the authors' own Section 4 (JIS) track.
* Section 3 sleepers: the reference is an infinite beam on periodic discrete Voigt
  supports, so the railpads act on rigid ground (``support_stiffness = inf``); 45 sleepers
  keep the wheel at least 5 spans from either rail end during the 5000 steps.
* Section 3 wheel: mass and load of Table 2 (697.5 kg, 56 050 N); speed 100 km/h (the
  speed of the prototype measurements quoted in docs/model.md §4).
* Rail overhang beyond the end sleepers: half a span.
* Hertz constant: Hertz theory for the Table 2 wheel (R = 0.43 m, E = 206 GPa, ν = 0.3, a
  cylindrical tread) on a JIS 50 kg N rail crown (R_c = 300 mm): k_c ≈ 9.07e10 N/m^1.5
  (``solver/model/hertz.py``). Jenkins et al.'s (1974) empirical fit for worn profiles, ≈ 1.14e11
  N/m^1.5, stays available: ``Contact(stiffness="jenkins")`` or :data:`HERTZ_K_JENKINS`.
* Section 4 passage: from sleeper 3 to sleeper 16 of 21 (away from the free rail ends).
* Vehicles (``koro-table2-bogie``, ``koro-table2-car``): the Manchester benchmark passenger
  vehicle, one side (``solver.model.vehicle``), on Table 2's track.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..limits import MAX_ELEMENTS_PER_SPAN
from ..units import kmh
from ..validation import real_number, whole_number
from .hertz import HERTZ_K_JENKINS, HERTZ_K_TABLE2
from .params import ELEMENT_CHOICES as ELEMENTS
from .params import (
    Contact,
    Discretisation,
    RailSection,
    RunControl,
    Scenario,
    Track,
    Wheels,
)
from .vehicle import MANCHESTER_WHEEL_MASS, Vehicle

__all__ = ["HERTZ_K_JENKINS", "HERTZ_K_TABLE2", "SPAN", "koro_table1", "koro_table2", "koro_table2_bogie",
           "koro_table2_car", "on_vehicle"]

SPAN = 0.58


def _check_preset_arguments(elements_per_span: object, element: object, speed_kmh: object) -> None:
    """A preset's own arguments, by their names (the scenario then checks its fields)."""
    whole_number("elements_per_span", elements_per_span, low=1, high=MAX_ELEMENTS_PER_SPAN)
    if not isinstance(element, str) or element not in ELEMENTS:
        raise ValueError(f"element={element!r:.40} is not one of {', '.join(map(repr, ELEMENTS))}")
    kmh(speed_kmh)
    real_number("speed_kmh", speed_kmh, low=0.0)


def koro_table1(elements_per_span: int = 3, element: str = "tim7-hat", speed_kmh: float = 100.0) -> Scenario:
    """Section 3, the fictitious-response study: one wheel, linear contact k_c = 2000 MN/m.

    45 sleepers up to about 130 km/h; faster runs get as many more as keep 5 spans of margin.
    """
    _check_preset_arguments(elements_per_span, element, speed_kmh)
    travel_spans = kmh(speed_kmh) * 5000 / 8000 / SPAN
    n_sleepers = max(45, math.ceil(5 + travel_spans + 5) + 1)
    track = Track(
        n_sleepers=n_sleepers,
        span=SPAN,
        overhang=SPAN / 2,
        pad_stiffness=110e6,
        pad_damping=100e3,
        sleeper_mass=0.0,
        support_stiffness=math.inf,
        support_damping=0.0,
    )
    start = track.sleeper_positions[5]
    return Scenario(
        rail=RailSection(),
        track=track,
        wheels=Wheels(positions=(float(start),), speed=kmh(speed_kmh), mass=697.5, load=56_050.0),
        contact=Contact(law="linear", stiffness=2000e6),
        discretisation=Discretisation(element=element, elements_per_span=elements_per_span, dt=1 / 8000),
        run=RunControl(duration=5000 / 8000, end_position=None),
        name="koro-table1",
    )


def koro_table2(elements_per_span: int = 3, element: str = "tim7-hat", speed_kmh: float = 50.0) -> Scenario:
    """Section 4's continuous track and wheel (JIS 50 kg N, Table 2), Hertz contact."""
    _check_preset_arguments(elements_per_span, element, speed_kmh)
    track = Track(
        n_sleepers=21,
        span=SPAN,
        overhang=SPAN / 2,
        pad_stiffness=60e6,
        pad_damping=98e3,
        sleeper_mass=80.0,
        support_stiffness=60e6,
        support_damping=42e3,
    )
    a = track.sleeper_positions
    return Scenario(
        rail=RailSection(),
        track=track,
        wheels=Wheels(positions=(float(a[3]),), speed=kmh(speed_kmh), mass=697.5, load=56_050.0),
        contact=Contact(law="hertz", stiffness=HERTZ_K_TABLE2),
        discretisation=Discretisation(element=element, elements_per_span=elements_per_span, dt=1 / 16000),
        run=RunControl(end_position=float(a[16])),
        name="koro-table2",
    )


def on_vehicle(sc: Scenario, vehicle: Vehicle, travel: float | None = None) -> Scenario:
    """``sc`` with its wheels replaced by ``vehicle`` (the Manchester benchmark's wheels, 906.5 kg each,
    no extra load), its first wheel where ``sc``'s was. The track grows at its end to hold the vehicle
    over ``travel`` [m] (default: the distance ``sc``'s first wheel travels) with 3 spans to spare."""
    w, t = sc.wheels, sc.track
    x0 = w.positions[0]
    travel = sc.wheels.speed * sc.duration if travel is None else travel
    offsets = vehicle.replace(first_wheel=0).wheel_offsets()
    need = x0 + offsets[-1] + travel + 3 * t.span
    n_sleepers = max(t.n_sleepers, math.ceil((need - t.overhang) / t.span - 1e-9) + 1)
    per_sleeper = {f: getattr(t, f) for f in ("pad_stiffness", "pad_damping", "sleeper_mass", "support_stiffness",
                                              "support_damping")}
    if any(np.ndim(v) for v in per_sleeper.values()) and n_sleepers != t.n_sleepers:
        raise ValueError(f"the vehicle needs {n_sleepers} sleepers, but the track's parameters are given per sleeper "
                         f"for {t.n_sleepers}: give track.n_sleepers >= {n_sleepers}")
    track = dataclasses.replace(t, n_sleepers=n_sleepers)
    wheels = Wheels(positions=tuple(x0 + o for o in offsets), speed=w.speed, mass=MANCHESTER_WHEEL_MASS, load=0.0)
    duration = travel / w.speed if w.speed > 0 and travel > 0 else sc.duration
    run = dataclasses.replace(sc.run, duration=duration, end_position=None)
    return sc.replace(track=track, wheels=wheels, run=run, vehicles=(vehicle.replace(first_wheel=0),))


def koro_table2_bogie(elements_per_span: int = 3, element: str = "tim7-hat", speed_kmh: float = 50.0) -> Scenario:
    """Table 2's track under half a Manchester benchmark car on one bogie (``Vehicle(kind="half-car")``),
    the first wheel from sleeper 3 to sleeper 16 as in ``koro-table2`` (the track grows to hold the
    second wheel)."""
    sc = on_vehicle(koro_table2(elements_per_span, element, speed_kmh), Vehicle(kind="half-car"))
    return sc.replace(name="koro-table2-bogie")


def koro_table2_car(elements_per_span: int = 3, element: str = "tim7-hat", speed_kmh: float = 50.0) -> Scenario:
    """Table 2's track under a whole Manchester benchmark car (two bogies, 19 m apart), the first wheel
    from sleeper 3 to sleeper 16; the track is as long as the car needs."""
    sc = on_vehicle(koro_table2(elements_per_span, element, speed_kmh), Vehicle(kind="car"))
    return sc.replace(name="koro-table2-car")
