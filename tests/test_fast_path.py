"""The compiled step loop (``engine="fast"``) gives the same histories as the same loop interpreted
(``engine="reference"``, ``step_loop.py_func``): what numba compiles is what the Python source says.

Every test runs both engines on the same scenario in the same test and compares the full
recorded time histories, field by field. No timing is asserted here (``benchmarks/bench.py``).
"""

import numpy as np
import pytest
from conftest import run_for, short_track

from solver import Contact, Discretisation, Simulation, Wheels, kmh, koro_table1, koro_table2
from solver.model.track_model import TrackModel
from solver.run.result import ROW_FIELDS
from solver.run.stepper import Stepper

RTOL = 1e-9


def assert_same_history(sc, rtol=RTOL, **run_kw):
    fast = Simulation(sc, engine="fast").run(**run_kw)
    ref = Simulation(sc, engine="reference").run(**run_kw)
    assert fast.status == ref.status, (fast.message, ref.message)
    assert fast.message == ref.message
    assert fast.n_rows == ref.n_rows
    for name in ROW_FIELDS:
        a, b = getattr(fast, name), getattr(ref, name)
        if name == "step":
            np.testing.assert_array_equal(a, b)
            continue
        # relative to the field's own scale (a field's values pass through zero)
        scale = max(float(np.max(np.abs(b))), 1e-300)
        np.testing.assert_allclose(a, b, rtol=0, atol=rtol * scale, err_msg=name)
    return fast, ref


@pytest.mark.parametrize("element", ["tim7-hat", "tim7", "hermite"])
@pytest.mark.parametrize("n_e", [1, 3])
def test_elements_hertz_static_start(element, n_e):
    sc = koro_table2(n_e, element).replace(track=short_track(9), run=run_for(0.03))
    assert_same_history(sc)


def test_fine_mesh_fast_wheel():
    sc = koro_table2(8, "tim7-hat", speed_kmh=200).replace(track=short_track(9), run=run_for(0.012))
    assert_same_history(sc)


def test_hertz_loss_of_contact_from_rest():
    """A wheel dropped from 0.3 mm bounces: contact is lost and re-established repeatedly."""
    sc = koro_table2().replace(
        track=short_track(9),
        wheels=Wheels(positions=(2.1,), speed=kmh(60), initial_lift=3e-4),
        run=run_for(0.02, start="rest"),  # (320 steps: 42 rows without contact, 118 steps sub-stepped)
    )
    fast, _ = assert_same_history(sc)
    p = fast.contact_force[:, 0]
    assert np.any(p == 0.0) and np.any(p > 0.0)


def test_linear_contact_table1():
    sc = koro_table1(3).replace(run=run_for(300 / 8000))
    assert_same_history(sc)


def test_several_wheels_irregularity_and_decimation():
    """Four wheels (two close pairs, one far), a rail-surface bump that the second wheel rolls over (it was
    placed where no wheel reached it), every 3rd step recorded."""
    bump_x = np.linspace(1.8, 2.1, 31)
    bump = 1e-4 * np.sin(np.pi * (bump_x - 1.8) / 0.3) ** 2
    sc = koro_table2().replace(
        track=short_track(21),
        wheels=Wheels(positions=(1.0, 1.7, 4.0, 4.9), speed=kmh(80), mass=(697.5, 600.0, 697.5, 700.0),
                      load=(56_050.0, 50_000.0, 56_050.0, 40_000.0)),
        contact=Contact(irregularity=(tuple(bump_x), tuple(bump))),
        run=run_for(0.02, output_every=3),
    )
    fast, _ = assert_same_history(sc)
    assert fast.n_rows == sc.n_steps // 3 + 1
    assert fast.wheel_x[0, 1] < bump_x[0] and fast.wheel_x[-1, 1] > bump_x[-1]


def test_chunks_and_cancel_follow_the_reference():
    sc = koro_table2().replace(track=short_track(9), run=run_for(0.02, output_every=2))
    got = {}
    for engine in ("fast", "reference"):
        chunks = []
        Simulation(sc, engine=engine).run(on_chunk=chunks.append, chunk_rows=23)
        got[engine] = [(c.step[0], c.n_rows) for c in chunks]
    assert got["fast"] == got["reference"]


def test_iter_steps_and_step_match_the_reference():
    sc = koro_table2().replace(track=short_track(9), run=run_for(0.01))
    fast = list(Simulation(sc, engine="fast").iter_steps())
    ref = list(Simulation(sc, engine="reference").iter_steps())
    assert len(fast) == len(ref) == sc.n_steps + 1
    for name in ("contact_force", "step_force", "compression", "wheel_u", "wheel_v", "rail_u_under_wheel",
                 "hat_amplitude", "wheel_x"):
        a = np.array([getattr(s, name) for s in fast])
        b = np.array([getattr(s, name) for s in ref])
        np.testing.assert_allclose(a, b, rtol=0, atol=RTOL * max(np.abs(b).max(), 1e-300), err_msg=name)
    # single steps through Stepper.step and the lazily built state
    model = TrackModel(sc)
    fs, st = Stepper(model), Stepper(model, engine="reference")
    for _ in range(5):
        a, b = fs.step(), st.step()
    np.testing.assert_allclose(a.contact_force, b.contact_force, rtol=1e-12)
    np.testing.assert_allclose(fs.y, st.y, rtol=0, atol=1e-12 * np.abs(st.y).max())
    fs._state = None
    np.testing.assert_allclose(fs.state.hat_amplitude, b.hat_amplitude, rtol=1e-9, atol=1e-18)
    assert fs.step_index == 5 and fs.status == "running" and fs.newton_iterations >= 5


def test_large_time_step_uses_long_windows():
    """At a large Δt A0⁻¹ decays slowly: the cached windows cover most of the track."""
    sc = koro_table2(2).replace(track=short_track(9), discretisation=Discretisation("tim7-hat", 2, 1 / 1000),
                                run=run_for(0.05))
    assert_same_history(sc)
    fs = Stepper(TrackModel(sc))
    fs.advance(10)
    assert fs.window_rows > TrackModel(sc).mesh.n_dof // 2


def test_failure_is_reported_like_the_reference():
    """An absurd rail-surface bump makes the contact Newton fail at the same step in both engines."""
    sc = koro_table2().replace(track=short_track(9),
                               contact=Contact(irregularity=((2.1, 2.15, 2.2), (0.0, 1e250, 0.0))),
                               run=run_for(0.02, output_every=3))
    with np.errstate(all="ignore"):
        fast, _ = assert_same_history(sc)
    assert fast.status == "failed"
    assert "did not converge at step" in fast.message
