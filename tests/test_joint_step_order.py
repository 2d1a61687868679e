"""The jointed track's impact converges at second order in Δt (docs/model.md §7, §8, "The order in Δt").

The modified Hertz law P = κ(s) k_c δ_ref^{3/2} (δ/δ_ref)^{α(s)} changes along the rail, and the
rail changes under the wheel. A step holds the law and the wheel's hats (the moving load) at the
wheels' mid-step position (the midpoint rule in the explicit time dependence); held at the step's
end, the law lagged the wheel by cΔt/2 (the peak at 150 km/h over 14 mm: 105.0 → 107.8 → 109.2 kN
at 1/16000 → 1/64000 s) and the load ran half a step ahead of it (112.37 → 112.01 → 111.81 kN).
The recorded force is P(δ) with the law at the step's end.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from solver import RunControl, simulate
from solver.joint import jointed_table2, simulate_joint, summarise
from solver.model.presets import koro_table2
from solver.model.track_model import LOWER, TrackModel
from solver.run.stepper import Stepper
from solver.step.channels import candidates


def short_150_14(dt: float):
    """The paper's 150 km/h, 14 mm case from 0.15 m before the joint to 0.05 m after it."""
    sc = jointed_table2(speed_kmh=150.0, gap_mm=14.0)
    xj, b = sc.joint_centre, sc.base
    return sc.replace(base=b.replace(wheels=dataclasses.replace(b.wheels, positions=(xj - 0.15,)),
                                     run=RunControl(end_position=xj + 0.05),
                                     discretisation=dataclasses.replace(b.discretisation, dt=dt)))


def peak(dt: float) -> float:
    sc = short_150_14(dt)
    res = simulate_joint(sc, keep="wheels")
    assert res.status == "finished"
    return summarise(sc, res).peak_force_lower_kN


def full_peak(n: int) -> float:
    """The lower rail's peak [kN] of the paper's 150 km/h, 14 mm case (4 spans before the joint) at Δt = 1/n s."""
    sc = jointed_table2(speed_kmh=150.0, gap_mm=14.0)
    b = sc.base
    sc = sc.replace(base=b.replace(discretisation=dataclasses.replace(b.discretisation, dt=1 / n)))
    res = simulate_joint(sc, keep="wheels")
    assert res.status == "finished"
    return summarise(sc, res).peak_force_lower_kN


def test_joint_peak_converges_at_second_order_in_dt():
    """Issue 28's criterion on the full run: from Δt = 1/8000 to 1/64000 s each halving changes the
    peak by at most 1/3.5 of the change before (second order: 1/4), down to the floor the contact
    geometry leaves: a vertical compression on a rail end tilted by θ differs from the true one by
    Rθ²/2 (0.05 µm at the 0.46 mrad of the upper rail's end as the wheel leaves it), α Rθ²/(2δ) =
    0.07 % of the force at δ ≈ 100 µm, and where the kind changes within its step moves the peak by
    that much, irregularly in Δt (docs/model.md §8, "The order in Δt"); so changes below 0.1 % of
    the peak pass. Measured −2.22, +0.06, +0.04 kN (with the tilted plane, before issue 28's energy
    fix: −2.22, +0.15, −0.04). The default Δt (1/16000 s) is within 1 % of the finest (0.09 %).
    Below 1/64000 s the peak keeps moving by 0.01–0.05 kN per halving down to 1/1024000 s. That is
    not the moving load's error: with the consistent pair the run-in's wheel displacement is second
    order, but the force within ±1.5 ms of the impact errs alike with both steps (docs/model.md §7,
    §8)."""
    p = [full_peak(n) for n in (8000, 16000, 32000, 64000)]
    d = np.diff(p)
    floor = 1e-3 * p[3]
    assert abs(d[0]) > floor  # the ladder starts above the floor (the test can fail)
    assert abs(d[1]) <= max(abs(d[0]) / 3.5, floor) and abs(d[2]) <= max(abs(d[1]) / 3.5, floor), (p, d)
    assert abs(p[1] - p[3]) < 0.01 * p[3]


def test_short_run_peak_converges():
    """The short run's peak (the wheel from 0.15 m before the joint): against Δt = 1/256000 s the
    error falls by at least 4× from 1/8000 to 1/16000 s, and is below 0.5 % from 1/16000 s on
    (measured 2.8, 0.34, 0.14 kN of 109.5)."""
    ref = peak(1 / 256000)
    err = [abs(peak(1 / n) - ref) for n in (8000, 16000, 32000)]
    assert err[1] <= err[0] / 4, err
    assert max(err[1:]) < 0.005 * ref, err


def law(model: TrackModel, rail: int, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """c, α of the wheel at x on a rail, from the κ/α table directly (docs/model.md §8)."""
    j, e = model.joint, model.edges[rail]
    s = (e.x - x) * e.direction
    kappa = np.interp(s, j.edge_table.s, j.edge_table.kappa, right=1.0)
    alpha = np.interp(s, j.edge_table.s, j.edge_table.alpha, right=1.5)
    kc = model.base.contact.stiffness
    w = 697.5 * 9.81 + 56_050.0
    d_ref = (w / kc) ** (2 / 3)
    return kappa * kc * d_ref ** (1.5 - alpha), alpha


def test_step_law_is_the_mid_step_one_and_the_recorded_force_the_end_one():
    """A step's κ, α are the table's at the wheel position of t_k − Δt/2 (the start state's at
    t = 0); the recorded force is P(δ_k) with the table's κ, α at the wheel position of t_k."""
    dt = 1 / 16000
    m = TrackModel(short_150_14(dt))
    steps = np.arange(0, 80)
    cand = candidates(m, steps)
    x_mid = m.wheel_positions(np.maximum(steps - 0.5, 0.0) * dt)[:, 0]
    for rail in (0, 1):
        c, a = law(m, rail, x_mid)
        np.testing.assert_allclose(cand.coef[:, rail], c, rtol=1e-12)
        np.testing.assert_allclose(cand.alpha[:, rail], a, rtol=1e-12)
    np.testing.assert_allclose(cand.x[:, 0], m.wheel_positions(steps * dt)[:, 0], rtol=1e-15)
    # the hat (the moving load) at the middle too, where the wheel is over the upper rail
    on = cand.seg[:, 0] >= 0
    assert on.sum() > 50
    np.testing.assert_allclose((cand.seg_start + cand.x_c)[on, 0], x_mid[on], rtol=1e-13)
    st = Stepper(m)
    chunk = st.advance(10**6)
    r = chunk.rows
    x_end = m.wheel_positions(r.step * dt)[:, 0]
    np.testing.assert_allclose(chunk.wheel_x[:, 0], x_end, rtol=1e-15)
    checked = 0
    for rail in (0, 1):
        c, a = law(m, rail, x_end)
        on = r.mode[:, rail] > 0
        expected = np.where(on, c * np.maximum(r.delta[:, rail], 0.0) ** a, 0.0)
        np.testing.assert_allclose(r.force[:, rail], expected, rtol=1e-12, atol=1e-9)
        checked += int(np.sum(on & (r.force[:, rail] > 0)))
    assert checked > 50
    # the row of the current state (``Stepper.state``) is the last recorded one
    assert st.state.rail_force[0, LOWER] == pytest.approx(r.force[-1, LOWER], rel=1e-12)


def test_plain_track_law_is_hertz_at_every_step():
    """A continuous track's law is the same everywhere: every step's c, α are k_c and 3/2, its hats
    (the moving load) are at the step's middle (the consistent pair, docs/model.md §7; step 0, the
    static start, at t = 0), and the recorded force is the Hertz force k_c δ^{3/2} of the recorded
    compression (nothing re-evaluated)."""
    sc = koro_table2(speed_kmh=150.0).replace(run=RunControl(duration=60 / 16000, end_position=None))
    m = TrackModel(sc)
    cand = candidates(m, np.arange(0, 61))
    assert np.all(cand.coef == sc.contact.stiffness) and np.all(cand.alpha == 1.5)
    # the hats at the step's middle (channels.hat_positions), except a step across a sleeper (at its end)
    mid = m.wheel_positions(np.maximum(np.arange(0, 61) - 0.5, 0.0) * m.dt)[:, 0]
    end = m.wheel_positions(np.arange(0, 61) * m.dt)[:, 0]
    at = (cand.seg_start + cand.x_c)[:, 0]
    assert np.all(np.isclose(at, mid, rtol=1e-13) | np.isclose(at, end, rtol=1e-13))
    assert np.count_nonzero(np.isclose(at, mid, rtol=1e-13) & (mid != end)) > 50
    chunk = Stepper(m).advance(10**6)
    d = chunk.rows.delta[:, 0]
    assert chunk.n_rows == 60 and np.all(d > 0)
    np.testing.assert_allclose(chunk.rows.force[:, 0], sc.contact.stiffness * d**1.5, rtol=1e-12)
    res = simulate(sc)
    np.testing.assert_array_equal(res.contact_force[1:, 0], chunk.rows.force[:, 0])
