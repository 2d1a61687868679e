"""Vehicles above the wheels (issue 15): bogie frames and car bodies on suspensions.

Oracles: the closed-form natural frequencies of symmetric bodies on springs (bounce and pitch
separate by symmetry; each is a two-mass chain or a single oscillator), the statics of a
determinate vehicle (each wheel carries its share of the masses above it), energy conservation
of the trapezoidal rule without dashpots, and the interpreted reference engine.
"""

import dataclasses
import math

import numpy as np
import pytest
from conftest import run_for, short_track

from solver import Contact, Discretisation, Scenario, Simulation, Track, Wheels, koro_table2
from solver.model.presets import koro_table2_bogie, on_vehicle
from solver.model.track_model import TrackModel
from solver.model.vehicle import Vehicle, vehicle_matrices
from solver.run.stepper import Stepper

G = 9.81
MW = 906.5  # Manchester benchmark wheel (half a wheelset)


def chain(m1: float, k1: float, m2: float, k2: float) -> tuple[float, float]:
    """ω of mass m1 on spring k1 to ground, mass m2 on spring k2 on m1 (closed form of the quadratic)."""
    a = (k1 + k2) / m1 + k2 / m2
    disc = math.sqrt(a * a / 4 - k1 * k2 / (m1 * m2))
    return math.sqrt(a / 2 - disc), math.sqrt(a / 2 + disc)


def fixed_wheel_omegas(v: Vehicle) -> np.ndarray:
    """Natural frequencies of the vehicle with its wheels held (eigenvalues of the body block)."""
    mt = vehicle_matrices(v, np.full(v.n_wheels, MW), G)
    nw = v.n_wheels
    k, m = mt.stiffness[nw:, nw:], mt.mass[nw:]
    lam = np.linalg.eigvalsh(k / np.sqrt(np.outer(m, m)))
    return np.sqrt(np.sort(lam))


def test_fixed_wheel_frequencies_match_closed_forms():
    """Manchester benchmark values. Bogie: bounce √(2k_p/m_f), pitch √(2k_p (b/2)²/J_f).
    Half car: frame + body/2 as a two-mass chain (2k_p under the frame, k_s above), frame pitch.
    Car: bounce = the chain with body/2 per bogie; body pitch with the bogies bouncing in
    antiphase = the chain with the body's pitch inertia lumped at the bogies, 2J/L² each; the two
    frame pitches √(2k_p (b/2)²/J_f)."""
    v = Vehicle()
    kp, ks, mf, jf, mc, jc = (v.primary_stiffness, v.secondary_stiffness, v.frame_mass, v.frame_pitch_inertia,
                              v.body_mass, v.body_pitch_inertia)
    a, L = v.wheelbase / 2, v.bogie_distance
    frame_pitch = math.sqrt(2 * kp * a * a / jf)
    bogie = sorted([math.sqrt(2 * kp / mf), frame_pitch])
    np.testing.assert_allclose(fixed_wheel_omegas(v.replace(kind="bogie")), bogie, rtol=1e-12)
    half = sorted([*chain(mf, 2 * kp, mc / 2, ks), frame_pitch])
    np.testing.assert_allclose(fixed_wheel_omegas(v.replace(kind="half-car")), half, rtol=1e-12)
    car = sorted([*chain(mf, 2 * kp, mc / 2, ks), *chain(mf, 2 * kp, 2 * jc / L**2, ks), frame_pitch, frame_pitch])
    np.testing.assert_allclose(fixed_wheel_omegas(v.replace(kind="car")), car, rtol=1e-12)
    # the textbook values of this vehicle: body bounce about 1.1 Hz, frame pitch about 11.6 Hz
    assert 1.0 < car[0] / (2 * math.pi) < 1.2
    assert 11 < frame_pitch / (2 * math.pi) < 12


def stiff_track_half_car(damped: bool = False) -> Scenario:
    """A half car standing on a track that is nearly rigid (pads of 10¹² N/m on fixed sleepers, under
    both wheels, linear contact of 10¹² N/m), dropped from unstrained springs ("rest" start)."""
    v = Vehicle(kind="half-car", primary_damping=0.0, secondary_damping=0.0)
    span = v.wheelbase / 4
    track = Track(n_sleepers=7, span=span, overhang=span / 2, pad_stiffness=1e12, pad_damping=0.0,
                  sleeper_mass=0.0, support_stiffness=math.inf, support_damping=0.0)
    x0 = track.sleeper_positions[1]
    return Scenario(track=track, wheels=Wheels(positions=(x0, x0 + v.wheelbase), speed=0.0, mass=MW, load=0.0),
                    contact=Contact(law="linear", stiffness=1e12), discretisation=Discretisation("tim7-hat", 1, 2e-4),
                    run=run_for(3.0, start="rest"), vehicles=(v,), name="stiff")


def test_half_car_on_a_rigid_track_rings_at_the_closed_form_frequencies():
    """The recorded frame and body bounce are spanned, to 1e-4 of their swing, by a constant and the
    two closed-form chain frequencies (3 s, about 3 body periods, Δt = 0.2 ms: the trapezoidal rule's
    period error (ωΔt)²/12 is 6e-6). A frequency 0.5 % off leaves a residual 30x larger."""
    sc = stiff_track_half_car()
    v = sc.vehicles[0]
    res = Simulation(sc).run()
    assert res.status == "finished"
    t = res.time
    w1, w2 = chain(v.frame_mass, 2 * v.primary_stiffness, v.body_mass / 2, v.secondary_stiffness)

    def misfit(omegas):
        basis = np.column_stack([np.ones_like(t)] + [f(w * t) for w in omegas for f in (np.cos, np.sin)])
        worst = 0.0
        for col in (0, 2):  # frame bounce, body bounce
            z = res.body_u[:, col]
            coef, *_ = np.linalg.lstsq(basis, z, rcond=None)
            worst = max(worst, np.max(np.abs(basis @ coef - z)) / np.ptp(z))
        return worst

    assert misfit((w1, w2)) < 1e-4
    assert misfit((w1 * 1.005, w2)) > 3e-3
    assert np.max(np.abs(res.body_u[:, 1])) < 1e-9  # symmetric: no pitch


def test_static_load_sharing_and_a_standing_car_stays_put():
    """A whole car on Table 2's track, static start: every wheel carries (body/4 + frame/2 + wheel) g
    (the closed-form statics of the determinate car, per side), the track the same, and standing
    still the state does not move (the start is the discrete equilibrium of the coupled system)."""
    standing = koro_table2().replace(wheels=Wheels(positions=(2.03,), speed=0.0), run=run_for(0.03))
    sc = on_vehicle(standing, Vehicle(kind="car"), travel=0.0)
    v = sc.vehicles[0]
    share = (v.body_mass / 4 + v.frame_mass / 2 + MW) * G
    model = TrackModel(sc)
    np.testing.assert_allclose(model.static_wheel_load, share, rtol=1e-12)
    st = Stepper(model)
    s0 = st.state
    np.testing.assert_allclose(s0.contact_force, share, rtol=1e-12)
    q0 = st.st.qb.copy()
    st.advance(480)
    np.testing.assert_allclose(st.state.contact_force, share, rtol=1e-9)
    np.testing.assert_allclose(st.st.qb, q0, rtol=0, atol=1e-12)
    assert np.max(np.abs(st.st.wb)) < 1e-9


def test_energy_is_conserved_with_the_dashpots_off():
    """Half car standing on Table 2's track with every dashpot off, dropped from unstrained springs
    with Hertz contact: the discrete total energy (track, contact, wheels, frame, body, suspension,
    gravity) is conserved to round-off over 3000 steps while everything swings by millimetres."""
    v = Vehicle(kind="half-car", primary_damping=0.0, secondary_damping=0.0)
    track = short_track(9, pad_damping=0.0, support_damping=0.0)
    x0 = 1.2
    sc = koro_table2().replace(track=track, wheels=Wheels(positions=(x0, x0 + v.wheelbase), speed=0.0, mass=MW,
                                                          load=0.0),
                               run=run_for(3000 / 16000, start="rest"), vehicles=(v,))
    st = Stepper(TrackModel(sc))
    e0 = st.energy()
    es = []
    for _ in range(30):
        st.advance(100)
        es.append(st.energy())
    scale = sc.vehicles[0].body_mass / 2 * G * np.ptp(np.r_[0.0, st.st.qb[2]])
    assert st.st.qb[2] > 1e-4  # the body really fell
    assert np.max(np.abs(np.array(es) - e0)) <= 1e-9 * max(scale, abs(e0))


def test_reference_engine_agrees_on_a_vehicle_run():
    """The compiled loop and the interpreted one give the same vehicle history (50 km/h, half car)."""
    sc = koro_table2_bogie().replace(run=run_for(40 / 16000))
    a = Simulation(sc, engine="fast").run()
    b = Simulation(sc, engine="reference").run()
    np.testing.assert_allclose(a.body_u, b.body_u, rtol=0, atol=1e-15)
    np.testing.assert_allclose(a.contact_force, b.contact_force, rtol=1e-12)


def test_scenario_round_trip_and_errors():
    sc = koro_table2_bogie()
    back = Scenario.from_dict(sc.to_dict())
    assert back.vehicles == sc.vehicles
    with pytest.raises(ValueError, match=r"wheels\.load must be 0"):
        sc.replace(wheels=Wheels(positions=sc.wheels.positions, load=1000.0))
    with pytest.raises(ValueError, match=r"wheels.positions\[0:2\] must be"):
        sc.replace(wheels=Wheels(positions=(2.03, 4.0), load=0.0))
    with pytest.raises(ValueError, match=r"needs wheels 0\.\.3"):
        sc.replace(vehicles=(Vehicle(kind="car"),))
    with pytest.raises(ValueError, match=r"vehicle\.kind"):
        Vehicle(kind="tram")
    with pytest.raises(ValueError, match="unknown field"):
        Scenario.from_dict(sc.to_dict() | {"vehicles": [{"mass": 1.0}]})


def test_a_train_of_two_half_cars_shares_its_loads_and_loads_from_toml(tmp_path):
    """Two half cars one behind the other (a list of vehicles): every wheel carries
    (body/4 + frame/2 + wheel) g of its own vehicle; the same train from a TOML file."""
    from trackviz import scenarios as S

    light = Vehicle(kind="half-car", first_wheel=2, body_mass=8000.0)
    sc = on_vehicle(koro_table2().replace(wheels=Wheels(positions=(2.03,), speed=0.0), run=run_for(0.01)),
                    Vehicle(kind="half-car"), travel=0.0)
    x = sc.wheels.positions
    pos = (*x, x[1] + 1.5, x[1] + 1.5 + light.wheelbase)
    track = dataclasses.replace(sc.track, n_sleepers=sc.track.n_sleepers + 8)
    train = sc.replace(track=track, wheels=Wheels(positions=pos, speed=0.0, mass=MW, load=0.0),
                       vehicles=(sc.vehicles[0], light))
    loads = TrackModel(train).static_wheel_load
    heavy = (16_000 / 4 + 1307.5 / 2 + MW) * G
    np.testing.assert_allclose(loads, [heavy, heavy, heavy - 2000 * G, heavy - 2000 * G], rtol=1e-12)
    st = Stepper(TrackModel(train))
    st.advance(100)
    np.testing.assert_allclose(st.state.contact_force, loads, rtol=1e-9)
    f = tmp_path / "train.toml"
    f.write_text('preset = "koro-table2"\n[wheels]\npositions = [2.03, 4.59]\nmass = 906.5\nload = 0.0\n'
                 '[[vehicles]]\nkind = "bogie"\n[excitation.roughness]\nseed = 5\n[[excitation.flats]]\n'
                 'depth = 0.0005\nkind = "new"\n[run]\nend_position = 7.0\n', encoding="utf-8")
    toml = S.load(str(f))
    assert toml.vehicles[0].kind == "bogie" and toml.excitation.roughness.seed == 5
    assert toml.excitation.flats[0].kind == "new"
    assert TrackModel(toml).static_wheel_load == pytest.approx([(1307.5 / 2 + 8000 / 2 + MW) * G] * 2, rel=1e-12)
