"""The vehicle presets show their own static wheel loads (issue 30).

``koro-table2-car`` puts a whole car (one side: half the body, two bogie frames, four wheels; the
wheels carry no extra ``wheels.load``) on Table 2's track. It is statically determinate and
symmetric, so each wheel carries a quarter of the side's weight:

    W = (m_body + 2 m_frame + 4 m_wheel) g / 4,

written here by hand from the preset's own masses: about 54.55 kN, where m_wheel g + P gives
8.89 kN. Every reference value reads that W: the recorder's grey static-load line and the peak's
"× the static load" ratio, the Δt check's contact resonance (Hertz P = C δ^1.5 linearised at W:
k = 1.5 C^(2/3) W^(1/3), f = √(k/m_wheel)/2π ≈ 179 Hz), the plausibility threshold (20 W) and the
static compression (W/C)^(2/3).
"""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest
from conftest import run_for

from solver.analysis.plausibility import BASE_FORCE_RATIO, peak_force_bound, plausibility_warnings, static_compression
from solver.analysis.resolution import resolution
from solver.model.presets import koro_table2_bogie, koro_table2_car
from solver.model.static_load import static_wheel_loads
from solver.model.track_model import TrackModel
from solver.run.simulation import simulate
from trackviz.readback import read_component, read_scalars
from trackviz.runner import record_run


def car_quarter_weight(sc) -> float:
    v = sc.vehicles[0]
    assert v.kind == "car" and sc.wheels.n == 4 and np.all(sc.wheels.load_array() == 0)
    return (v.body_mass + 2 * v.frame_mass + 4 * sc.wheels.mass) * sc.run.gravity / 4


@pytest.fixture(scope="module")
def car():
    return koro_table2_car()


def test_the_car_presets_static_load_is_a_quarter_of_its_weight(car):
    w = car_quarter_weight(car)
    assert w == pytest.approx(54.55e3, rel=1e-3)  # the number; m g + P would be 8.89 kN
    np.testing.assert_allclose(static_wheel_loads(car), w, rtol=1e-12)
    np.testing.assert_allclose(TrackModel(car).static_wheel_load, w, rtol=1e-12)


def test_the_bogie_presets_static_load_is_half_the_frame_and_body_share():
    sc = koro_table2_bogie()
    v = sc.vehicles[0]
    w = (v.body_mass / 2 + v.frame_mass + 2 * sc.wheels.mass) * sc.run.gravity / 2  # kind "bogie": two wheels
    np.testing.assert_allclose(static_wheel_loads(sc), w, rtol=1e-12)


def test_the_dt_checks_contact_resonance_uses_the_cars_load(car):
    w, m, c = car_quarter_weight(car), car.wheels.mass, car.contact.stiffness
    k = 1.5 * c ** (2 / 3) * w ** (1 / 3)
    f = math.sqrt(k / m) / (2 * math.pi)
    assert f == pytest.approx(179.0, abs=0.5)
    assert resolution(car).frequencies["contact resonance"] == pytest.approx(f, rel=1e-9)


def test_plausibility_threshold_and_static_compression_use_the_cars_load(car):
    w = car_quarter_weight(car)
    assert static_compression(car) == pytest.approx((w / car.contact.stiffness) ** (2 / 3), rel=1e-12)
    res = simulate(car.replace(run=run_for(4 / 16000)))

    def with_peak(p: float):
        f = np.full_like(res.contact_force, w)
        f[-1, 0] = p
        return dataclasses.replace(res, contact_force=f)

    # no defect declared: the bound is 3 W of the car's own load; 2.5 W is plausible, which with the lone
    # wheel's 8.89 kN would be 15 × the load
    assert peak_force_bound(car) == pytest.approx(BASE_FORCE_RATIO * w, rel=1e-9)
    assert plausibility_warnings(with_peak(2.5 * w)) == []
    (msg,) = plausibility_warnings(with_peak(1.05 * BASE_FORCE_RATIO * w))
    assert f"({1.05 * BASE_FORCE_RATIO:.3g} × the static wheel load" in msg


def test_the_recordings_static_load_line_and_peak_ratio_are_the_cars(car, tmp_path):
    w = car_quarter_weight(car)
    path = tmp_path / "car.rrd"
    res = record_run(car.replace(run=run_for(40 / 16000)), path).result
    _, lines = read_scalars(path, "/series/static_load")
    np.testing.assert_allclose(lines[:, 0], w / 1e3, rtol=1e-9)  # kN, then the 0 kN line
    np.testing.assert_allclose(lines[:, 1], 0.0)
    _, names = read_component(path, "/series/static_load", "SeriesLines:names", index=None)
    assert f"{w / 1e3:.1f} kN" in names.to_pylist()[0][0]
    _, text = read_component(path, "/events", "TextLog:text")
    peaks = [t[0] for t in text.to_pylist() if t[0].startswith("peak: wheel 0 ")]
    ratio = float(re.search(r"\(([0-9.]+) × the static load\)", peaks[0]).group(1))
    assert ratio == pytest.approx(float(np.max(res.contact_force[:, 0])) / w, abs=0.006)
