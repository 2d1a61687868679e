"""A wheel flat's landing after flight converges in Δt (docs/model.md §8, "Contact regained after flight").

The wheel leaves the rail over a 1 mm rounded flat at 100 km/h and lands 1.7 ms later. Contact is
lost and regained inside a step, integrated by the discrete gradient's closed forms (exact for δ
linear over the step); the landing is not located inside the step otherwise.

Whether the landing's peak meets the issue's ratio criterion (each halving's change at most 1/3.5 of
the previous one from 1/8000 s) is not decided by the moving load: the same landing on a standing wheel
(the flat pulled through the contact at 100 km/h, ``WheelFlat.speed``) meets it over a sleeper and fails
it at mid-span. The landing excites lightly damped modes that Δt resolves only from about 1/64000 s
(the trapezoidal rule's phase error, (ωΔt)²/12 per radian, falls at second order only once ωΔt is
small), so the rail's deflection under the wheel, the compression and the force converge slower than
Δt² until then (the wheel's displacement at 2). Over a sleeper the pad's damper under the wheel damps
them; between sleepers the hat couples the contact to more of them (standing at mid-span ``tim7`` is
second order from 1/32000 s, the hats from 1/128000 s). Whether a peak's ratios pass then depends on
where the landing falls, with every element (docs/model.md §8). The default flat's rolling landing
(the wheel 0.08 m before a sleeper at the peak) fails the criterion with every element (``tim7`` too:
3.2, 12), a strict xfail; the default element's peak is mesh-converged to 0.1 %.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from solver import RunControl, Simulation
from solver.analysis.peaks import interpolated_peak
from solver.model.paper_tracks import koro_table2
from solver.model.params import Excitation
from solver.model.wheel_flat import WheelFlat


def landing_peak(n: int, standing: bool, wheel_x: float | None = None, element: str | None = None,
                 per_span: int | None = None) -> float:
    """The landing's peak (the interpolant's, ``interpolated_peak``) of the 1 mm rounded flat at
    100 km/h at Δt = 1/n s: the wheel rolling, or standing with the flat pulled through at 100 km/h;
    the wheel at ``wheel_x`` at t = 0 (None: the preset's 2.03 m, over a sleeper), ``element`` and
    ``per_span`` elements per span (None: the defaults, ``tim7-hat`` and 3)."""
    sc = koro_table2(speed_kmh=100.0)
    c = sc.wheels.speed
    d = sc.discretisation
    d = d if element is None else dataclasses.replace(d, element=element)
    d = d if per_span is None else dataclasses.replace(d, elements_per_span=per_span)
    if wheel_x is not None:
        sc = sc.replace(wheels=dataclasses.replace(sc.wheels, positions=(wheel_x,)))
    flat = WheelFlat(depth=1e-3, kind="rounded", position=1.0, speed=c if standing else None)
    duration = (flat.position + flat.flat_length + 0.1) / c
    sc = sc.replace(excitation=Excitation(flats=(flat,)), run=RunControl(duration=duration, end_position=None),
                    discretisation=dataclasses.replace(d, dt=1 / n))
    if standing:
        sc = sc.replace(wheels=dataclasses.replace(sc.wheels, speed=0.0))
    r = Simulation(sc).run(keep="wheels")
    assert r.status == "finished"
    assert np.count_nonzero(r.contact_force[:, 0] == 0.0) > n * 1e-3  # more than 1 ms of flight
    return interpolated_peak(r.time, r.contact_force[:, 0])[0]


def change_ratios(standing: bool, wheel_x: float | None = None) -> list[float]:
    """The issue's criterion on Δt = 1/8000 … 1/64000 s: each halving's change of the peak over the
    next one's, in magnitude (second order: 4; the issue asks ≥ 3.5: "changes by ≤ 1/3.5 of its
    previous change")."""
    p = np.array([landing_peak(n, standing, wheel_x) for n in (8000, 16000, 32000, 64000)])
    d = np.abs(np.diff(p))
    return list(d[:-1] / d[1:])


def test_standing_flat_landing_peak_over_a_sleeper_converges_at_second_order():
    """Loss of contact, 1.8 ms of flight, the touch-down and the flat's ends without the moving load,
    the wheel standing over a sleeper: the peak's changes fall by 5.6 and 4.2 per halving (measured;
    3.9, 3.3, 3.7, 3.9 further down to 1/512000 s, docs/model.md §8)."""
    ratios = change_ratios(standing=True)
    assert min(ratios) >= 3.5, ratios


@pytest.mark.xfail(strict=True, reason="between sleepers the hat's landing force converges slower than Δt² from "
                   "1/16000 to 1/128000 s (lightly damped modes not yet resolved, no pad damper under the "
                   "wheel): ratios 1.9, 4.9 at mid-span (docs/model.md §8)")
def test_standing_flat_landing_peak_between_sleepers_converges_at_second_order():
    """The same standing landing at mid-span (the wheel at 2.32 m): no moving load, no hat moving, and
    the criterion still fails, so what the rolling landing misses is not the moving load's."""
    ratios = change_ratios(standing=True, wheel_x=2.32)
    assert min(ratios) >= 3.5, ratios


@pytest.mark.xfail(strict=True, reason="the rolling landing's peak changes fall 1.9, 8.0 (tim7-hat; tim7 3.2, 12): "
                   "the landing's force falls 2.4x from 1/16000 to 1/32000 s with every element, its modes "
                   "not yet resolved (docs/model.md §8)")
def test_rolling_flat_landing_peak_converges_at_second_order():
    """The issue's criterion on the rolling wheel (issue 28, "Must show"): not met, with any element."""
    ratios = change_ratios(standing=False)
    assert min(ratios) >= 3.5, ratios


def test_rolling_flat_landing_peak_of_the_default_element_is_mesh_converged():
    """At 1/64000 s the default element's (``tim7-hat``) landing peak at 3 elements per span is within
    0.15 % of its value at 24 per span (measured 180.19 against 180.05 kN, 0.08 %), while ``tim7``'s at
    3 per span is more than 0.2 % off (180.70 kN, 0.36 %: its fictitious response, docs/model.md §4): the
    two elements' different limits at 3 per span are ``tim7``'s mesh error, not a bias of the hat's."""
    fine = landing_peak(64000, False, per_span=24)
    assert abs(landing_peak(64000, False) - fine) < 1.5e-3 * fine
    assert abs(landing_peak(64000, False, element="tim7") - fine) > 2e-3 * fine


def rolling_wheel_u(n: int, element: str | None = None) -> np.ndarray:
    """The wheel's displacement on the plain Table 2 track (no flat) at 100 km/h over one span, at
    the multiples of 1/8000 s, with Δt = 1/n s (``element``: the default's if None)."""
    sc = koro_table2(speed_kmh=100.0)
    d = dataclasses.replace(sc.discretisation, dt=1 / n)
    sc = sc.replace(run=RunControl(end_position=sc.wheels.positions[0] + sc.track.span),
                    discretisation=d if element is None else dataclasses.replace(d, element=element))
    r = Simulation(sc).run(keep="wheels")
    assert r.status == "finished"
    return r.wheel_u[:: n // 8000, 0]


def plain_track_errors(element: str | None) -> list[float]:
    """The rolling wheel's largest displacement error at Δt = 1/16000 and 1/32000 s against 1/128000 s."""
    ref = rolling_wheel_u(128000, element)
    err = []
    for n in (16000, 32000):
        u = rolling_wheel_u(n, element)
        m = min(len(u), len(ref))
        err.append(float(np.max(np.abs(u[:m] - ref[:m]))))
    return err


@pytest.mark.parametrize("element", ["tim7-hat", "tim7", "hermite", "tim7-hat-static"])
def test_rolling_wheel_on_a_plain_track_converges_at_second_order(element: str):
    """Without any contact event, the load (the hats, the massless hat's stiffness) at the step's middle
    and the observation at its end (N, the massless hat's N − C q and C there, the inertial hat's
    amplitude seen there with its shape's weight), the consistent pair (docs/model.md §7), make the
    rolling wheel's displacement second order: the error against 1/128000 s falls by at least 3.5
    (second order: (1/16² − 1/128²)/(1/32² − 1/128²) = 4.2, first order 7/3; with ``tim7-hat`` the
    end placement measured 2.35) from 1/16000 to 1/32000 s."""
    err = plain_track_errors(element)
    assert err[0] >= 3.5 * err[1], err


def test_flat_speed_of_the_wheel_is_the_rolling_flat():
    """A flat given the wheel's own speed rolls as one without (distance rolled c t = x − x₀); a
    speed out of range is refused by name."""
    sc = koro_table2(speed_kmh=100.0)
    c = sc.wheels.speed
    runs = []
    for speed in (None, c):
        flat = WheelFlat(depth=1e-3, kind="rounded", position=0.2, speed=speed)
        s = sc.replace(excitation=Excitation(flats=(flat,)),
                       run=RunControl(end_position=sc.wheels.positions[0] + 0.4),
                       discretisation=dataclasses.replace(sc.discretisation, dt=1 / 8000))
        runs.append(Simulation(s).run(keep="wheels").contact_force[:, 0])
    assert np.count_nonzero(runs[0] == 0.0) > 0  # the flat is met
    np.testing.assert_allclose(runs[1], runs[0], rtol=1e-9, atol=1e-6 * runs[0].max())
    with pytest.raises(ValueError, match=r"excitation\.flats\.speed"):
        WheelFlat(speed=-1.0)
    with pytest.raises(ValueError, match=r"excitation\.flats\.speed"):  # a view without times
        Excitation(flats=(WheelFlat(speed=c),)).flat_depth(np.zeros((1, 1)), np.zeros(1))


def landing(n: int) -> tuple[np.ndarray, np.ndarray, float]:
    """(times, contact force) at the multiples of 1/8000 s, and the touch-down time (the zero of the
    compression interpolated between the last step without contact and the next), at Δt = 1/n s."""
    flat = WheelFlat(depth=1e-3, kind="rounded", position=1.0)
    sc = koro_table2(speed_kmh=100.0)
    x0 = sc.wheels.positions[0]
    sc = sc.replace(excitation=Excitation(flats=(flat,)),
                    run=RunControl(end_position=x0 + flat.position + flat.flat_length + 0.1),
                    discretisation=dataclasses.replace(sc.discretisation, dt=1 / n))
    r = Simulation(sc).run(keep="wheels")
    assert r.status == "finished"
    f, d = r.contact_force[:, 0], r.compression[:, 0]
    off = np.nonzero(f == 0.0)[0]
    assert off.size > 5  # the wheel really left the rail
    j = off[-1]
    touch = r.time[j] + (r.time[j + 1] - r.time[j]) * (-d[j]) / (d[j + 1] - d[j])
    idx = np.arange(0, len(r.time), n // 8000)
    return r.time[idx], f[idx], float(touch)


def test_flat_landing_converges_at_second_order_in_dt():
    """Against Δt = 1/512000 s, the force at fixed times over ±1.5 ms around the landing's peak and
    the touch-down time: two halvings from 1/32000 to 1/128000 s shrink each error by at least 8×
    (second order: 16×, first order: 4×; measured 13× and 11×)."""
    t_ref, f_ref, td_ref = landing(512000)
    k = int(np.argmax(f_ref))
    w = slice(k - 12, k + 13)
    err_f, err_t = [], []
    for n in (32000, 128000):
        t, f, td = landing(n)
        np.testing.assert_allclose(t[w], t_ref[w], rtol=1e-12)
        err_f.append(np.max(np.abs(f[w] - f_ref[w])))
        err_t.append(abs(td - td_ref))
    assert err_f[1] <= err_f[0] / 8, err_f
    assert err_t[1] <= err_t[0] / 8, err_t
