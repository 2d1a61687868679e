"""A wheel flat's landing after flight converges in Δt (docs/model.md §8, "Contact regained after flight",
"Sub-steps around a landing").

The wheel leaves the rail over a 1 mm rounded flat at 100 km/h and lands 1.7 ms later. Contact is
lost and regained inside a step, integrated by the discrete gradient's closed forms (exact for δ
linear over the step). The landing excites lightly damped modes of 13–16 kHz that a step of Δt
resolves only from about 1/64000 s (the trapezoidal rule's phase error, (ωΔt)²/12 per radian, falls
at second order only once ωΔt is small): with steps of Δt alone the peak's changes per halving fall
1.9, 8.0 from 1/8000 s, and where the landing falls decides whether a ladder passes. So from the loss
of contact to one contact-resonance period after the landing each step is taken as
``discretisation.landing_substeps`` (16) sub-steps; the rows stay those of the steps of Δt.

The issue's criterion (each halving's change at most 1/3.5 of the one before, from 1/8000 to
1/64000 s) counts changes below 0.1 % of the peak as converged, as the joint's does
(``test_joint_step_order``): below it is the sampled peak's own error, which is irregular in Δt
(the peak's phase against the steps; ``analysis.peaks``). Sampling the 1/512000 s run's history at the
ladder's steps alone changes its interpolated peak by 1259, 115, 36 N (0.70, 0.06, 0.02 %).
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
from solver.run.batch import run_batch

LADDER = (8000, 16000, 32000, 64000)


def flat_scenario(n: int, standing: bool = False, wheel_x: float | None = None, element: str | None = None,
                  per_span: int | None = None, substeps: int | None = None):
    """The 1 mm rounded flat at 100 km/h on the Table 2 track at Δt = 1/n s: the wheel rolling, or
    standing with the flat pulled through at 100 km/h; the wheel at ``wheel_x`` at t = 0 (None: the
    preset's 2.03 m, over a sleeper), ``element``, ``per_span`` elements per span and
    ``substeps`` around the landing (None: the defaults, ``tim7-hat``, 3 and 16)."""
    sc = koro_table2(speed_kmh=100.0)
    c = sc.wheels.speed
    d = dataclasses.replace(sc.discretisation, dt=1 / n)
    d = d if element is None else dataclasses.replace(d, element=element)
    d = d if per_span is None else dataclasses.replace(d, elements_per_span=per_span)
    d = d if substeps is None else dataclasses.replace(d, landing_substeps=substeps)
    if wheel_x is not None:
        sc = sc.replace(wheels=dataclasses.replace(sc.wheels, positions=(wheel_x,)))
    flat = WheelFlat(depth=1e-3, kind="rounded", position=1.0, speed=c if standing else None)
    duration = (flat.position + flat.flat_length + 0.1) / c
    sc = sc.replace(excitation=Excitation(flats=(flat,)), run=RunControl(duration=duration, end_position=None),
                    discretisation=d)
    if standing:
        sc = sc.replace(wheels=dataclasses.replace(sc.wheels, speed=0.0))
    return sc


def landing_peak(n: int, standing: bool = False, wheel_x: float | None = None, element: str | None = None,
                 per_span: int | None = None, substeps: int | None = None) -> float:
    """The landing's peak (the interpolant's, ``interpolated_peak``) of :func:`flat_scenario`."""
    r = Simulation(flat_scenario(n, standing, wheel_x, element, per_span, substeps)).run(keep="wheels")
    assert r.status == "finished"
    assert np.count_nonzero(r.contact_force[:, 0] == 0.0) > n * 1e-3  # more than 1 ms of flight
    return interpolated_peak(r.time, r.contact_force[:, 0])[0]


def ladder(standing: bool = False, wheel_x: float | None = None, substeps: int | None = None) -> np.ndarray:
    return np.array([landing_peak(n, standing, wheel_x, substeps=substeps) for n in LADDER])


def meets_criterion(p: np.ndarray) -> bool:
    """The issue's criterion on a ladder of peaks: each halving's change at most 1/3.5 of the one
    before, a change below 0.1 % of the finest peak counting as converged (the module docstring)."""
    d = np.abs(np.diff(p))
    floor = 1e-3 * p[-1]
    return bool(all(d[k + 1] <= max(d[k] / 3.5, floor) for k in range(len(d) - 1)))


def test_rolling_flat_landing_peak_converges_at_second_order():
    """The issue's criterion on the rolling wheel (issue 28, "Must show"), with the sub-steps: the peak
    179.03 / 180.165 / 180.044 / 180.096 kN (changes 1135, 121, 52 N), the default Δt 0.04 % from the
    finest (the issue: within 1 %); without them 183.87 / 181.54 / 180.34 / 180.19 kN (changes 2323,
    1199, 149 N: the criterion fails, and the default Δt is 0.8 % off)."""
    p = ladder()
    assert abs(p[1] - p[0]) > 1e-3 * p[-1]  # the ladder starts above the floor (the test can fail)
    assert meets_criterion(p), p
    assert abs(p[1] - p[-1]) < 0.01 * p[-1]
    plain = ladder(substeps=1)
    assert not meets_criterion(plain), plain  # what the sub-steps are for
    assert abs(p[1] - p[-1]) < abs(plain[1] - plain[-1]) / 5  # measured 22x closer at the default Δt


@pytest.mark.parametrize("wheel_x", [None, 2.32], ids=["over-a-sleeper", "mid-span"])
def test_standing_flat_landing_peak_converges_at_second_order(wheel_x: float | None):
    """Loss of contact, 1.8 ms of flight, the touch-down and the flat's ends without the moving load,
    the wheel standing over a sleeper (changes 1115, 38, 18 N) and at mid-span (236, 120, 13 N; with
    steps of Δt alone the mid-span ladder's ratios were 1.9 and 4.9)."""
    p = ladder(standing=True, wheel_x=wheel_x)
    assert abs(p[1] - p[0]) > 1e-3 * p[-1]
    assert meets_criterion(p), p


def test_sub_steps_cover_the_flight_and_one_contact_period_after_the_landing():
    """One lift; the steps taken as sub-steps are the flight (1.6–1.9 ms) and one period of the contact
    resonance after the landing (``analysis.resolution``), no more; on the plain track there are none
    and the run is the one without sub-steps, bit for bit."""
    from solver.analysis.resolution import resolution

    n = 16000
    sc = flat_scenario(n)
    r = Simulation(sc).run(keep="wheels")
    f = r.contact_force[:, 0]
    off = np.nonzero(f == 0.0)[0]
    period = 1.0 / resolution(sc).frequencies["contact resonance"]
    assert r.extra["lifts"] == 1
    assert off.size - 1 + period * n <= r.extra["sub_stepped"] <= off.size + 2 + period * n + 1, (
        off.size, period * n, r.extra["sub_stepped"])
    plain = sc.replace(excitation=Excitation())
    without = plain.replace(discretisation=dataclasses.replace(plain.discretisation, landing_substeps=1))
    a, b = (Simulation(p).run(keep="wheels") for p in (plain, without))
    assert a.extra["sub_stepped"] == 0
    np.testing.assert_array_equal(a.contact_force, b.contact_force)


def test_a_batched_case_that_flies_is_the_single_run():
    """A batch's cases share one Δt: a case whose wheel flies runs alone, with its sub-steps, and its
    result is the single run's; the case that does not fly stays in the batch."""
    fly = flat_scenario(16000)
    calm = fly.replace(wheels=dataclasses.replace(fly.wheels, speed=fly.wheels.speed / 4))
    out = run_batch([fly, calm])
    single = Simulation(fly).run(keep="wheels")
    np.testing.assert_array_equal(out[0].contact_force, single.contact_force)
    assert out[0].extra["sub_stepped"] == single.extra["sub_stepped"] > 0
    assert out[1].extra["batch_size"] == 2 and out[1].extra["lifts"] == 0


def test_rolling_flat_landing_peak_of_the_default_element_is_mesh_converged():
    """At 1/64000 s the default element's (``tim7-hat``) landing peak at 3 elements per span is within
    0.15 % of its value at 24 per span, while ``tim7``'s at 3 per span is more than 0.2 % off (its
    fictitious response, docs/model.md §4): the two elements' different limits at 3 per span are
    ``tim7``'s mesh error, not a bias of the hat's."""
    fine = landing_peak(64000, per_span=24)
    assert abs(landing_peak(64000) - fine) < 1.5e-3 * fine
    assert abs(landing_peak(64000, element="tim7") - fine) > 2e-3 * fine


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
