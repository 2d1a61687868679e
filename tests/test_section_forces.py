"""The rail's section forces from the element's operators (``solver.analysis.section_forces``) against closed forms.

One span of length L between two railpads (no overhang, sleepers fixed) carries a static point load P at x = a.
The beam is statically determinate whatever the pads' stiffness (two supports): the reactions are P (L − a)/L
and P a/L, so (docs/model.md §2: u down, Q = GAK (u′ − ψ), M = EI ψ′, Q′ = −q, M′ = −Q)

    Q(x) = P (L − a)/L  (x < a),   −P a/L  (x > a):  a jump of −P under the load;
    M(x) = −P (L − a) x/L  (x ≤ a),   −P a (L − x)/L  (x ≥ a):  the simply supported span's moment.

These are independent of EI, GAK and the mesh; the static state comes from the model's own stiffness
(``statics.static_displacement``), the section forces from its grid operators."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from conftest import run_for, short_track

from solver import Simulation, Track, koro_table2
from solver.analysis.section_forces import rail_section_forces
from solver.model.params import Discretisation, RunControl, Wheels
from solver.model.track_model import HatRows, TrackModel
from solver.step.statics import static_displacement
from trackviz.readback import properties, read_component
from trackviz.recorder import LogOptions
from trackviz.runner import record_run

L, P = 0.58, 100e3  # m, N
X = np.linspace(0.0, L, 233)  # grid [m]


def loaded_span(element: str, n_e: int, a: float) -> tuple[TrackModel, np.ndarray, np.ndarray]:
    """The span's model, the grid's M and Q (N m, N) under P at a, statically."""
    track = Track(n_sleepers=2, span=L, overhang=0.0, pad_stiffness=60e6, pad_damping=0.0, sleeper_mass=80.0,
                  support_stiffness=np.inf, support_damping=0.0)
    sc = koro_table2().replace(track=track, wheels=Wheels(positions=(a,)),
                               discretisation=Discretisation(element=element, elements_per_span=n_e),
                               run=RunControl(duration=1e-3, end_position=None, x_grid=tuple(X)))
    m = TrackModel(sc)
    load = m.hats[0].at(a)
    y, amp = static_displacement(m.stiffness, [load], np.array([P]))
    a0, a1 = m.rails[0].mesh.segment_bounds[load.segment]
    hats = HatRows(np.zeros((1, 1), dtype=int), amp[None, :], np.array([[a0]]), np.array([[a1 - a0]]),
                   np.array([[load.x_c]]))
    moment, shear = rail_section_forces(m, y[None, :], hats)
    return m, moment[0], shear[0]


def closed_form(a: float) -> tuple[np.ndarray, np.ndarray]:
    x = X
    q = np.where(x <= a, P * (L - a) / L, -P * a / L)
    mom = np.where(x <= a, -P * (L - a) * x / L, -P * a * (L - x) / L)
    return mom, q


@pytest.mark.parametrize("element", ["tim7-hat", "tim7-hat-static"])
@pytest.mark.parametrize("n_e", [1, 3, 8])
@pytest.mark.parametrize("a", [0.3 * L, 0.61 * L])
def test_shear_jumps_by_the_load_and_is_the_reaction_elsewhere(element: str, n_e: int, a: float) -> None:
    """With the hat (the default element) the shear force is exact at every grid point, at any mesh: the
    hat's slope carries the jump −P under the load, the span's shear is the support reaction."""
    _, _, shear = loaded_span(element, n_e, a)
    _, want = closed_form(a)
    np.testing.assert_allclose(shear, want, rtol=0, atol=1e-9 * P)
    left, right = X[X <= a].size - 1, X[X <= a].size  # the grid points either side of the load
    assert shear[left] - shear[right] == pytest.approx(P, rel=1e-9)


@pytest.mark.parametrize("element", ["tim7-hat", "tim7", "hermite"])
def test_moment_converges_to_the_simply_supported_span(element: str) -> None:
    """M = EI ψ′ converges to the span's triangle as the mesh is refined (the kink under the load sits
    inside an element, where ψ′ is linear): the largest error falls at least as h; TIM7 (u cubic, ψ
    quadratic) is exact outside the loaded element, where the static Timoshenko solution is in its space."""
    a = 0.3 * L
    want, _ = closed_form(a)
    errors = []
    for n_e in (2, 4, 8, 16):
        m, moment, _ = loaded_span(element, n_e, a)
        errors.append(float(np.max(np.abs(moment - want))) / (P * L))
        if element != "hermite":
            mesh = m.rails[0].mesh
            e = int(mesh.locate(np.array([a]))[0][0])
            away = (X < mesh.node_x[e] - 1e-12) | (X > mesh.node_x[e + 1] + 1e-12)
            np.testing.assert_allclose(moment[away], want[away], rtol=0, atol=1e-9 * P * L)
    assert errors[-1] < errors[0] / 4, errors
    assert all(e1 < e0 for e0, e1 in itertools.pairwise(errors)), errors
    assert errors[-1] < 0.01, errors  # 1 % of P L at 16 elements a span


def test_shear_without_the_hat_converges_in_the_mean() -> None:
    """Without the hat (tim7) a load inside an element cannot make the slope kink: the shear is smeared over
    the loaded element and oscillates, but its mean error over the span falls with the mesh."""
    a = 0.3 * L
    _, want = closed_form(a)
    errors = [float(np.mean(np.abs(loaded_span("tim7", n_e, a)[2] - want))) / P for n_e in (2, 16)]
    assert errors[1] < errors[0] / 4, errors


def test_a_run_records_the_section_forces_and_the_shear_jumps_by_the_wheel_load_under_the_wheel() -> None:
    """``Simulation.run(section_forces=True)`` records M and Q on the profile's rows (NaN between). Grid points
    1 µm either side of the wheel at chosen rows: at the static start the shear jumps by the static wheel load
    m g + P_b exactly; later, moving, by the contact force to 0.5 %: the massless hat's equilibrium makes the
    difference of the mean shears either side of the wheel over its span equal P, and the rail's inertia
    makes the shear vary along the span, so the local jump differs a little (measured 0.06–0.2 % here; the
    inertial hat's own inertia adds 2 %, docs/model.md §4). Moving, the last step's load acts where the wheel
    was at its middle (the consistent pair, docs/model.md §7), so the jump sits half a step behind the wheel."""
    sc = koro_table2(element="tim7-hat-static").replace(track=short_track(), wheels=Wheels(positions=(2.3,)),
                                                        run=run_for(0.004, output_every=2))  # mid-span: no pad there
    c, dt, x0 = sc.wheels.speed, sc.discretisation.dt, sc.wheels.positions[0]
    steps = (0, 16, 40)
    xw = np.array([x0 + c * max(s - 0.5, 0.0) * dt for s in steps])  # the load's place: the last step's middle
    grid = np.unique(np.concatenate([np.linspace(0.0, sc.track.length, 81), xw - 1e-6, xw + 1e-6]))
    sc = sc.replace(run=run_for(0.004, output_every=2, x_grid=tuple(grid)))
    res = Simulation(sc).run(profile_every=4, section_forces=True)
    assert res.rail_moment.shape == res.rail_shear.shape == res.rail_u.shape
    profiled = np.isfinite(res.rail_u[:, 0])
    np.testing.assert_array_equal(np.isfinite(res.rail_shear[:, 0]), profiled)
    np.testing.assert_array_equal(np.isfinite(res.rail_moment[:, 0]), profiled)
    assert 3 <= profiled.sum() < len(profiled)
    static_load = sc.wheels.mass * sc.run.gravity + sc.wheels.load
    for s, x in zip(steps, xw, strict=True):
        r = int(np.nonzero(res.step == s)[0][0])
        g = np.searchsorted(res.x_grid, x)
        jump = res.rail_shear[r, g - 1] - res.rail_shear[r, g]
        if s == 0:
            assert jump == pytest.approx(static_load, rel=1e-9)
        else:
            assert jump == pytest.approx(res.contact_force[r, 0], rel=5e-3)
    plain = Simulation(sc).run(profile_every=4)
    assert plain.rail_moment is None and plain.rail_shear is None


def test_the_rail_coloured_by_shear_is_red_behind_the_wheel_and_blue_ahead(tmp_path) -> None:
    """The recorder colours the rail by the solver's shear force: Q > 0 (red) just behind a wheel, Q < 0 (blue)
    just ahead of it (the jump −P under it, docs/model.md §2), and the colour scale is set by the largest
    shear, about half the wheel load on either side of a wheel between sleepers."""
    sc = koro_table2().replace(run=RunControl(duration=0.01, end_position=None))
    path = tmp_path / "shear.rrd"
    res = record_run(sc, path, options=LogOptions(colour_by="shear", geometry_every=16)).result
    steps, colours = read_component(path, "/track/rail", "LineStrips3D:colors")
    c = np.asarray(colours.flatten()).reshape(len(steps), -1)
    red, blue = (c >> 24) & 0xFF, (c >> 8) & 0xFF
    x = res.x_grid
    for row, step in enumerate(steps):
        seg = int(np.searchsorted(x, res.wheel_x[step, 0])) - 1  # the segment holding the wheel
        assert red[row, seg - 1] > blue[row, seg - 1] + 50 and blue[row, seg + 1] > red[row, seg + 1] + 50
    props = properties(path)["rail_colour"]
    assert props["quantity"] == "shear" and props["unit"] == "kN"
    load_kn = float(res.scenario.wheels.mass * res.scenario.run.gravity + res.scenario.wheels.load) / 1e3
    assert 1.25 * 0.3 * load_kn < props["full_scale"] < 1.25 * 0.7 * load_kn
