"""Artefact warnings from the discretisation (solver/analysis/resolution.py, docs/model.md §6.3).

Oracles: the trapezoidal rule stepped by hand on an undamped oscillator (its period counted from the
steps, not from the formula), the simply supported span's lowest mode from the FE model's eigenvalues
(tests/test_beam_oracles.py), and the Hertz law's slope in closed form, 3/2 k^{2/3} W^{1/3}.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from solver import Simulation, koro_table1, koro_table2
from solver.analysis.beam_modes import simply_supported_omega
from solver.analysis.resolution import (
    MAX_FREQUENCY_ERROR,
    check_time_step,
    contact_stiffness_at,
    resolution,
    resolution_warnings,
    trapezoidal_frequency_ratio,
)
from solver.model.params import RailSection
from solver.model.presets import koro_joint
from trackviz.cli import main

W = 697.5 * 9.81 + 56_050.0  # static wheel load of the paper's Table 2 wheel [N]
K_HERTZ = (3.86 * 0.43**-0.115 * 1e-8) ** -1.5  # Jenkins et al. (1974), R = 0.43 m (any k_c will do below)


def with_dt(sc, dt: float):
    base = sc.base
    new = base.replace(discretisation=dataclasses.replace(base.discretisation, dt=dt))
    return sc.with_base(new)


def test_trapezoidal_frequency_ratio_matches_a_stepped_oscillator():
    """x'' = -ω² x stepped with the trapezoidal rule: the numerical period, read from the angle the state
    turns per step, over many steps, is 1/r times the true one."""
    for omega_dt in (0.1, 0.6, 1.4, 3.0):
        dt, om = 1.0, omega_dt
        a = np.array([[1 - dt**2 * om**2 / 4, dt], [-dt * om**2, 1 - dt**2 * om**2 / 4]]) / (1 + dt**2 * om**2 / 4)
        x = np.array([1.0, 0.0])
        angles = []
        for _ in range(400):
            x = a @ x
            angles.append(math.atan2(-x[1] / om, x[0]))
        turned = np.unwrap(np.array(angles))[-1]  # 400 steps' worth of phase
        assert trapezoidal_frequency_ratio(omega_dt) == pytest.approx(turned / (400 * omega_dt), rel=1e-9)


def test_pinned_pinned_frequency_matches_the_fe_eigenvalue():
    from test_beam_oracles import fe_modes

    _, _, _, w2, _ = fe_modes("tim7", 16, 0.58)
    fe = math.sqrt(w2[0])  # lowest mode of the simply supported span
    assert simply_supported_omega(RailSection(), 0.58) == pytest.approx(fe, rel=2e-3)


def test_linearised_hertz_stiffness_at_the_static_load():
    closed_form = 1.5 * K_HERTZ ** (2 / 3) * W ** (1 / 3)
    assert contact_stiffness_at("hertz", K_HERTZ, W) == pytest.approx(closed_form, rel=1e-12)
    assert contact_stiffness_at("linear", 2e9, W) == 2e9


def test_default_criteria_values():
    """The numbers behind the thresholds for the paper's tracks (reported in docs/model.md §6.3)."""
    r = resolution(koro_joint())
    k_c = koro_joint().base.contact.stiffness  # the preset's Hertz constant (docs/model.md §9)
    f_c = math.sqrt(1.5 * k_c ** (2 / 3) * W ** (1 / 3) / 697.5) / (2 * math.pi)
    assert r.frequencies["contact resonance"] == pytest.approx(f_c, rel=1e-12)
    assert 990 < r.frequencies["pinned–pinned mode"] < 1000  # 996 Hz; Euler–Bernoulli would give 1321 Hz
    assert r.frequencies["element passage"] == pytest.approx((50 / 3.6) / (0.58 / 3))
    assert r.hard_limit_dt == pytest.approx(0.5 / f_c)
    # the largest Δt within 5 %: the pinned–pinned mode's ωΔt where 2 atan(ωΔt/2)/(ωΔt) = 0.95
    omega = 2 * math.pi * r.frequencies["pinned–pinned mode"]
    assert trapezoidal_frequency_ratio(omega * r.max_dt()) == pytest.approx(1 - MAX_FREQUENCY_ERROR, abs=1e-9)


@pytest.mark.parametrize("dt", [1e-3, 5e-3])
def test_coarse_time_step_warns_on_the_jointed_default(dt):
    sc = with_dt(koro_joint(), dt)
    warnings = Simulation(sc).run().extra["warnings"]
    assert any("time step Δt" in w and "too coarse" in w and "contact resonance" in w for w in warnings)
    assert any("more than the joint gap" in w for w in warnings)  # 13.9 / 69.4 mm per step over a 6 mm gap


def test_paper_time_steps_do_not_warn():
    assert Simulation(koro_joint()).run().extra["warnings"] == []  # 62.5 µs
    assert resolution_warnings(koro_table2()) == []
    assert resolution_warnings(koro_table1()) == []  # the paper's Section 3 step, 1/8000 s (4.7 % at 996 Hz)


def test_hard_limit_refuses_beyond_half_the_contact_period():
    check_time_step(with_dt(koro_joint(), 1e-3))  # warned, not refused
    k_c = koro_joint().base.contact.stiffness
    half_period_ms = 0.5e3 / (math.sqrt(1.5 * k_c ** (2 / 3) * W ** (1 / 3) / 697.5) / (2 * math.pi))
    with pytest.raises(ValueError, match=rf"dt = 5 ms .* allowed 0 < dt ≤ {half_period_ms:.3f} ms"):
        check_time_step(with_dt(koro_joint(), 5e-3))


def test_wheel_stepping_over_the_gap_is_named():
    from trackviz.study import grid_case

    sc = grid_case(koro_joint(), 150.0, 14.0)
    assert resolution_warnings(sc) == []  # 2.6 mm per step
    assert any("more than the joint gap (14 mm)" in w for w in resolution_warnings(with_dt(sc, 4e-4)))


def test_cli_warns_at_1ms_and_refuses_5ms(tmp_path, capsys):
    assert main(["run", "koro-joint", "--dt", "1e-3", "-q", "-o", str(tmp_path / "a.rrd")]) == 0
    err = capsys.readouterr().err
    assert "warning     time step Δt = 1 ms is too coarse" in err
    assert main(["run", "koro-joint", "--dt", "5e-3", "-q", "-o", str(tmp_path / "b.rrd")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("trackviz run: --dt: dt = 5 ms") and len(err.splitlines()) == 1
    assert not (tmp_path / "b.rrd").exists()
