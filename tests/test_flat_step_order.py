"""A wheel flat's landing after flight converges in Δt (docs/model.md §8, "Contact regained after flight").

The wheel leaves the rail over a 1 mm rounded flat at 100 km/h and lands 1.7 ms later. Contact is
lost and regained inside a step, integrated by the discrete gradient's closed forms (exact for δ
linear over the step); the landing is not located inside the step otherwise.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from solver import RunControl, Simulation
from solver.model.paper_tracks import koro_table2
from solver.model.params import Excitation
from solver.model.wheel_flat import WheelFlat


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
