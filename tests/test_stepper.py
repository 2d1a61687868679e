"""Time integration: conservation, exact limits, equilibrium, slow-wheel limit (issue 2).

Every expected value is independent of the stepper: a conservation law, a closed-form
trajectory, Newton's third law, or the limit speed -> 0 computed by the separate static
solver (a bordered sparse solve of K, the hat and the loads, no time stepping).
"""

import numpy as np
import pytest
from conftest import run_for, short_track

from solver import Contact, Discretisation, Simulation, Wheels, kmh, koro_table2, simulate
from solver.model.track_model import TrackModel
from solver.run.stepper import Stepper

ELEMENTS = ["tim7-hat", "tim7-hat-static", "tim7", "hermite"]
G = 9.81
M_B, P_B = 697.5, 56_050.0
W = M_B * G + P_B


@pytest.mark.slow
@pytest.mark.parametrize("element", ELEMENTS)
def test_undamped_energy_is_conserved_through_loss_of_contact(element):
    """No dashpots, wheel standing (off a node and off a sleeper), dropped from 0.2 mm above the
    rail: it bounces, loses and regains contact. The discrete total energy is conserved exactly
    by the scheme (trapezoidal rule + discrete-gradient contact force): drift <= 1e-8 over 5 000 steps
    (measured: about 1e-12, with contact lost on some 730 of them)."""
    track = short_track(7, pad_damping=0.0, support_damping=0.0)
    sc = koro_table2().replace(
        track=track,
        wheels=Wheels(positions=(1.93,), speed=0.0, initial_lift=2e-4),
        discretisation=Discretisation(element, 3, 1 / 16000),
        run=run_for(5_000 / 16000, start="rest"),
    )
    st = Stepper(TrackModel(sc))
    e0 = st.energy()
    energies, lost = [], 0
    for _ in range(5_000):
        s = st.step()
        energies.append(st.energy())
        lost += s.contact_force[0] == 0.0
    drift = np.max(np.abs(np.array(energies) - e0)) / abs(e0)
    assert drift <= 1e-8
    assert lost > 100  # contact really was lost (the test exercises it)
    assert lost < 4900  # and re-established


def test_free_flight_is_an_exact_parabola():
    """A wheel lifted 5 mm above the rail falls (W/m = 90 m/s²) 2.9 mm in 8 ms, never touching
    it: u_b = (W/m) t²/2 - lift,
    exactly (the constant-force recursion is exact), and the rail stays at rest."""
    sc = koro_table2().replace(
        track=short_track(), wheels=Wheels(positions=(2.3,), speed=kmh(80), initial_lift=5e-3),
        run=run_for(0.008, start="rest"),
    )
    res = simulate(sc)
    t = res.time
    expected = 0.5 * (W / M_B) * t**2 - 5e-3
    np.testing.assert_allclose(res.wheel_u[:, 0], expected, rtol=0, atol=1e-15)
    assert np.all(res.contact_force == 0.0)
    assert np.all(res.rail_u == 0.0)


@pytest.mark.parametrize("element", ELEMENTS)
@pytest.mark.parametrize("law", ["hertz", "linear"])
def test_static_equilibrium_balances_the_wheel_loads(element, law):
    """Two wheels, static start: the supports' reactions add up to the wheels' weight plus load
    (to 1e-9), each contact force equals its wheel's weight plus load, and a standing wheel
    stays in equilibrium when stepped."""
    loads = (56_050.0, 40_000.0)
    contact = Contact(law=law, stiffness=2e9 if law == "linear" else Contact().stiffness)
    sc = koro_table2().replace(
        track=short_track(),
        wheels=Wheels(positions=(1.5, 3.35), speed=0.0, load=loads),
        contact=contact,
        discretisation=Discretisation(element, 3, 1 / 16000),
        run=run_for(50 / 16000),
    )
    res = simulate(sc)
    total = 2 * M_B * G + sum(loads)
    np.testing.assert_allclose(res.support_force.sum(axis=1), total, rtol=1e-9)
    np.testing.assert_allclose(res.contact_force[0], [M_B * G + loads[0], M_B * G + loads[1]], rtol=1e-12)
    np.testing.assert_allclose(res.contact_force, res.contact_force[:1].repeat(res.n_rows, 0), rtol=1e-9)
    assert np.max(np.abs(res.rail_u - res.rail_u[0])) <= 1e-12 * np.max(np.abs(res.rail_u[0]))


def _static_deflection(sc, x):
    """The rail deflection line of a wheel standing at x (static solver, no stepping)."""
    static = sc.replace(wheels=Wheels(positions=(x,), speed=0.0), run=run_for(1 / 16000))
    return Simulation(static).run().rail_u[0]


@pytest.mark.slow
def test_slow_wheel_follows_the_quasi_static_deflection_line():
    """At walking pace the deflection line equals the static one for the wheel's current position;
    the remaining difference is the viscous lag, proportional to the speed (halving the speed
    halves it)."""
    errs = []
    for v in (2.0, 1.0):
        sc = koro_table2().replace(
            wheels=Wheels(positions=(5.51,), speed=kmh(v)), run=run_for(0.3, output_every=100)
        )
        res = simulate(sc)
        ref = _static_deflection(sc, res.wheel_x[-1, 0])
        errs.append(np.max(np.abs(res.rail_u[-1] - ref)) / np.max(np.abs(ref)))
    assert errs[1] < 5e-4
    assert 1.7 < errs[0] / errs[1] < 2.3


def test_wheel_follows_its_prescribed_path_and_deflection_under_wheel_is_consistent(table2_short):
    """x_i = x0 + c t at every step; δ = u_b - u_c (no irregularity); P = k δ^1.5."""
    res = simulate(table2_short)
    sc = table2_short
    np.testing.assert_allclose(res.wheel_x[:, 0], sc.wheels.positions[0] + sc.wheels.speed * res.time, atol=1e-12)
    np.testing.assert_allclose(res.compression, res.wheel_u - res.rail_u_under_wheel, atol=1e-15)
    np.testing.assert_allclose(res.contact_force, sc.contact.stiffness * res.compression**1.5, rtol=1e-12)


def test_irregularity_adds_to_the_compression():
    """A uniform raise r of the rail surface under a standing wheel shifts the wheel up by r and
    changes nothing else (the compression is u_b - u_c + r)."""
    base = koro_table2().replace(track=short_track(), wheels=Wheels(positions=(2.5,), speed=0.0), run=run_for(0.001))
    raised = base.replace(contact=Contact(irregularity=((0.0, 10.0), (1e-3, 1e-3))))
    a, b = simulate(base), simulate(raised)
    np.testing.assert_allclose(b.wheel_u, a.wheel_u - 1e-3, atol=1e-14)
    np.testing.assert_allclose(b.contact_force, a.contact_force, rtol=1e-10)


def test_setup_cache_rejects_a_slot_count_below_one():
    """The cache of A0⁻¹ columns needs at least one slot; a bad count is refused by name."""
    s = Stepper(TrackModel(koro_table2()))
    for bad in (0, -3, 2.5):
        with pytest.raises(ValueError, match="slots"):
            s.setup_cache(bad)
    s.setup_cache(1)
    assert s.n_cache_slots == 1


def test_a_finished_run_lets_its_block_scratch_go():
    """The column solves' scratch (n x width) and the channel data are reused from block to block
    while a run goes on, and let go when it has finished: a finished stepper does not hold them."""
    sc = koro_table2()
    s = Stepper(TrackModel(sc))
    s.advance(50)
    assert s._columns is not None and s._columns[2].shape == (s.model.n_dof, s.model.width)
    while s.status == "running":
        s.advance(4000)
    assert s.status == "finished" and s._columns is None


def test_the_wheels_order_does_not_matter():
    """Eight wheels 1.2 m apart, numbered along the track and then shuffled: the same forces for the
    same wheels (relabelling is a symmetry). The step algebra's band matrices (Gram, capacitance, S)
    are banded in the channels' order only when it follows the track; shuffled, their bands widen
    and every coupling must still be kept."""
    import dataclasses

    base = koro_table2()
    track = dataclasses.replace(base.track, n_sleepers=41)
    x0 = track.sleeper_positions[4] + 0.13
    pos = [x0 + 1.2 * i for i in range(8)]
    perm = [5, 0, 7, 2, 6, 1, 4, 3]
    forces = []
    for p in (pos, [pos[i] for i in perm]):
        sc = base.replace(track=track, wheels=dataclasses.replace(base.wheels, positions=tuple(p)),
                          run=dataclasses.replace(base.run, duration=1500 * base.discretisation.dt, end_position=None))
        forces.append(Simulation(sc).run().contact_force)
    in_order, shuffled = forces
    assert np.abs(in_order).max() > 1e4  # the wheels are loaded
    np.testing.assert_allclose(shuffled, in_order[:, perm], rtol=0, atol=1e-11 * np.abs(in_order).max())
