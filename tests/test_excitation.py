"""Excitations (issue 15): random roughness from the ISO 3095 spectrum, corrugation, wheel flats.

Oracles: the target one-third-octave levels of the standard with the chi-square error of a
finite record; the linearised receptance formula P = r / (α_wheel + α_contact + α_rail) with the
rail's receptance from the frequency-domain solver (an independent harmonic solve, no time
stepping); the geometry of a circle's chord and of the haversine; the rigid-track loss-of-contact
speed of a rounded flat, v_c = (L/2π) √(2W/(m_b d)) (the flat's downward acceleration d/2 (2πv/L)²
equals W/m_b), as the scale that separates the two regimes.
"""

import math

import numpy as np
import pytest

from solver import RunControl, Scenario, Simulation, Track, Wheels, kmh, koro_table2
from solver.analysis.frequency import receptance
from solver.model.params import Excitation
from solver.model.roughness import ISO3095_LIMIT_DB, Corrugation, Roughness, band_edges
from solver.model.track_model import TrackModel
from solver.model.wheel_flat import WheelFlat


def test_roughness_band_levels_match_the_iso3095_limit_within_the_statistical_error():
    """A 40 m profile: each one-third-octave band's mean square (from its periodogram) is within
    3.5 σ of the target, σ = 1/√N of the power for the N independent complex bins of the band."""
    rough = Roughness(seed=7)
    x, r = rough.profile(40.0)
    n, dx = len(r), x[1] - x[0]
    spec = np.fft.rfft(r)
    k = 2 * np.pi * np.fft.rfftfreq(n, dx)
    power = 2 * np.abs(spec) ** 2 / n**2  # mean square of each bin's cosine
    for lam, level in ISO3095_LIMIT_DB.items():
        lo, hi = band_edges(lam)
        band = (k >= lo) & (k < hi)
        target = (1e-6 * 10 ** (level / 20)) ** 2
        got = power[band].sum()
        sigma = 1 / math.sqrt(band.sum())
        assert abs(got / target - 1) < 3.5 * sigma, (lam, got / target, sigma)


def test_roughness_is_reproducible_from_its_seed_and_stored_in_the_scenario():
    a = Roughness(seed=3, end=5.0).profile(11.0)[1]
    b = Roughness(seed=3, end=5.0).profile(11.0)[1]
    c = Roughness(seed=4, end=5.0).profile(11.0)[1]
    np.testing.assert_array_equal(a, b)
    assert np.max(np.abs(a - c)) > 1e-6
    sc = koro_table2().replace(excitation=Excitation(roughness=Roughness(seed=3)))
    back = Scenario.from_dict(sc.to_dict())
    assert back.excitation == sc.excitation
    with pytest.raises(ValueError, match=r"excitation\.roughness\.dx"):
        Roughness(dx=0.01)


def test_wheel_flat_geometry():
    """New flat: the chord of depth d has length 2√(2Rd − d²) and f = d at its middle; rounded: the
    haversine of depth d; both recur every 2πR of rolling and are 0 off the flat."""
    new = WheelFlat(depth=1e-3, kind="new", radius=0.43)
    assert new.flat_length == pytest.approx(2 * math.sqrt(2 * 0.43 * 1e-3 - 1e-6), rel=1e-14)
    assert new.depth_at(np.array([new.flat_length / 2]))[0] == pytest.approx(1e-3, rel=1e-9)
    assert new.depth_at(np.array([0.0, new.flat_length]))[:] == pytest.approx([0.0, 0.0], abs=1e-12)
    rnd = WheelFlat(depth=1e-3, kind="rounded", length=0.1, position=0.2)
    s = 0.2 + np.array([0.0, 0.025, 0.05, 0.1, 0.3])
    np.testing.assert_allclose(rnd.depth_at(s), [0.0, 0.5e-3, 1e-3, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(rnd.depth_at(s + 2 * math.pi * 0.43), rnd.depth_at(s), atol=1e-15)


def flat_run(speed_kmh: float, flat: WheelFlat):
    sc = koro_table2(speed_kmh=speed_kmh)
    x0 = sc.wheels.positions[0]
    sc = sc.replace(excitation=Excitation(flats=(flat,)),
                    run=RunControl(end_position=x0 + flat.position + flat.flat_length + 0.4))
    res = Simulation(sc).run()
    assert res.status == "finished"
    return res.contact_force[:, 0]


@pytest.mark.slow
def test_wheel_flat_impact_rises_with_speed_then_the_wheel_loses_contact():
    """A 1 mm rounded flat (L = 117 mm) on Table 2's track and wheel. Below the rigid-track critical
    speed v_c = 28.5 km/h the wheel keeps contact and the impact grows with speed; well above it
    (100 km/h, 3.5 v_c) the wheel leaves the rail and lands with a larger impact: the subcritical and
    transcritical regimes of Steenbergen (2008). (v_c is a scale, not a bound: the elastic track
    moves the onset, to between 50 and 60 km/h for this flat; docs/model.md §16.)"""
    flat = WheelFlat(depth=1e-3, kind="rounded", position=1.0)
    w = 697.5 * 9.81 + 56_050
    vc = flat.flat_length / (2 * math.pi) * math.sqrt(2 * w / 697.5 / flat.depth) * 3.6
    assert 28 < vc < 29
    p10, p20, p100 = (flat_run(v, flat) for v in (10.0, 20.0, 100.0))
    assert p10.min() > 0 and p20.min() > 0  # subcritical: contact kept
    assert w < p10.max() < p20.max()  # and the impact grows with speed
    assert np.sum(p100 == 0.0) > 5  # transcritical: contact lost for several steps
    assert p100.max() > p20.max()


@pytest.mark.slow
def test_corrugation_force_matches_the_linearised_receptance_formula():
    """0.5 µm, λ = 0.1 m corrugation at 50 km/h (138.9 Hz, between the 5th and 6th sleeper-passing
    harmonics) on a track with fixed sleepers. The contact force with corrugation minus the force
    without (which removes the sleeper-passing response) is projected (Hann window) on the
    corrugation frequency; it agrees with r / (α_w + α_c + ᾱ_r), α_w = −1/(m_b ω²), α_c = 1/k_H with
    k_H = 3/2 k_c^{2/3} W^{1/3}, ᾱ_r the span average of the rail's point receptance
    (``solver.analysis.frequency.receptance``), to 1.5 % in amplitude and 1° in phase."""
    span, lam, amp = 0.58, 0.1, 0.5e-6
    track = Track(n_sleepers=41, span=span, overhang=span / 2, pad_stiffness=60e6, pad_damping=98e3,
                  sleeper_mass=0.0, support_stiffness=math.inf, support_damping=0.0)
    a = track.sleeper_positions
    base = koro_table2().replace(track=track, wheels=Wheels(positions=(float(a[5]),), speed=kmh(50)),
                                 run=RunControl(end_position=float(a[35])))
    corr = base.replace(excitation=Excitation(corrugation=Corrugation(wavelength=lam, amplitude=amp)))
    r0, r1 = Simulation(base).run(), Simulation(corr).run()
    dp = r1.contact_force[:, 0] - r0.contact_force[:, 0]
    x, t = r1.wheel_x[:, 0], r1.time
    sel = (x >= a[8]) & (x <= a[8] + lam * math.floor((a[32] - a[8]) / lam))
    win = np.hanning(sel.sum())
    omega = 2 * math.pi * kmh(50) / lam
    ph = np.exp(-1j * omega * t[sel])
    p_sim = 2 * np.sum(win * dp[sel] * ph) / np.sum(win)
    r_amp = 2 * np.sum(win * amp * np.sin(2 * math.pi * x[sel] / lam) * ph) / np.sum(win)
    model = TrackModel(base)
    w = model.static_wheel_load[0]
    k_h = 1.5 * base.contact.stiffness ** (2 / 3) * w ** (1 / 3)
    alpha_r = receptance(model, a[20] + np.linspace(0, span, 24, endpoint=False), [omega / (2 * math.pi)]).value[0]
    p_lin = r_amp / (-1 / (697.5 * omega**2) + 1 / k_h + alpha_r.mean())
    assert abs(p_sim) / abs(p_lin) == pytest.approx(1.0, abs=0.015)
    assert abs(np.degrees(np.angle(p_sim / p_lin))) < 1.0


def test_command_line_options_build_the_vehicle_and_excitations():
    from trackviz import scenarios as S

    sc = S.apply(S.load(None), S.Overrides(vehicle="car", roughness_seed=2, flat_mm=0.5, flat_kind="new",
                                            corrugation_mm=50.0))
    assert sc.vehicles[0].kind == "car" and sc.wheels.n == 4
    assert sc.excitation.roughness.seed == 2
    assert sc.excitation.flats[0].kind == "new" and sc.excitation.flats[0].depth == pytest.approx(5e-4)
    assert sc.excitation.corrugation.wavelength == pytest.approx(0.05)
    with pytest.raises(S.ScenarioError, match="--flat 10"):
        S.apply(S.load(None), S.Overrides(flat_mm=10.0))
    with pytest.raises(S.ScenarioError, match="--corrugation-um needs"):
        S.apply(S.load(None), S.Overrides(corrugation_um=5.0))


def test_flat_study_command_writes_csv_and_png(tmp_path, capsys):
    from trackviz.cli import main

    code = main(["flat-study", "--speeds", "20,100", "--depths", "1", "--out-dir", str(tmp_path), "--name", "fs"])
    assert code == 0
    lines = (tmp_path / "fs.csv").read_text(encoding="utf-8").splitlines()
    assert lines[0].startswith("speed_kmh,depth_mm,peak_force_kN,steps_without_contact")
    no_loss, loss = (int(row.split(",")[3]) for row in lines[1:])
    assert no_loss == 0 and loss > 5  # the same regimes as the direct runs above
    assert (tmp_path / "fs.png").stat().st_size > 1000
    assert main(["flat-study", "--depths", "9", "--out-dir", str(tmp_path)]) == 2
    assert "allowed (0, 4] mm" in capsys.readouterr().err
