"""Running, recording, streaming and saving (issue 2 §6)."""

import threading

import numpy as np
from conftest import run_for

from solver import Result, Simulation, simulate
from solver.run.result import FIELD_KINDS, ROW_FIELDS


def test_streamed_chunks_reassemble_the_result(table2_short):
    """Chunks held by the observer are never overwritten; a streamed run keeps only the per-wheel
    histories unless asked to keep all, and both give the unstreamed run's rows."""
    full = simulate(table2_short)
    assert full.has_fields
    for keep in ("wheels", "all"):
        chunks = []
        res = Simulation(table2_short).run(on_chunk=chunks.append, chunk_rows=37, keep=keep)
        assert sum(c.n_rows for c in chunks) == res.n_rows == full.n_rows
        assert res.has_fields == (keep == "all")
        for name, dim in ROW_FIELDS.items():
            np.testing.assert_array_equal(np.concatenate([getattr(c, name) for c in chunks]), getattr(full, name))
            kept = getattr(res, name)
            if keep == "all" or dim not in FIELD_KINDS:
                np.testing.assert_array_equal(kept, getattr(full, name))
            else:
                assert kept.shape[0] == 0


def test_iter_steps_equals_run(table2_short):
    res = simulate(table2_short)
    forces = np.array([s.contact_force[0] for s in Simulation(table2_short).iter_steps()])
    np.testing.assert_array_equal(forces, res.contact_force[:, 0])


def test_decimation_records_every_kth_step(table2_short):
    full = simulate(table2_short)
    dec = simulate(table2_short.replace(run=run_for(0.02, output_every=7)))
    np.testing.assert_array_equal(dec.step, np.arange(0, table2_short.n_steps + 1, 7))
    np.testing.assert_array_equal(dec.contact_force, full.contact_force[::7])


def test_cancellation_stops_the_run_and_keeps_what_was_computed(table2_short):
    cancel = threading.Event()

    def on_chunk(chunk):
        if chunk.step[-1] >= 100:
            cancel.set()

    res = Simulation(table2_short).run(on_chunk=on_chunk, chunk_rows=50, cancel=cancel)
    assert res.status == "cancelled"
    assert 100 <= res.step[-1] < table2_short.n_steps
    assert np.all(np.diff(res.step) == 1)


def test_npz_round_trip(tmp_path, table2_short):
    res = simulate(table2_short)
    path = res.save(tmp_path / "run.npz")
    back = Result.load(path)
    assert back.scenario == table2_short
    assert back.status == "finished"
    for name in (*ROW_FIELDS, "x_grid", "sleeper_x"):
        np.testing.assert_array_equal(getattr(back, name), getattr(res, name))


def test_rail_profile_passes_through_the_wheel_contact_point(table2_short):
    """u(x) on the grid, evaluated at the wheel (with the hat), equals the deflection under the wheel."""
    x = table2_short.wheels.positions[0]
    sc = table2_short.replace(run=run_for(0.005, x_grid=(x - 0.1, x, x + 0.1)))
    res = simulate(sc)
    np.testing.assert_allclose(res.rail_u[0, 1], res.rail_u_under_wheel[0, 0], rtol=1e-12)


def test_implausible_results_are_flagged_and_plausible_ones_are_not(table2_short):
    """A railpad of 60 N/m (60 MN/m meant) lets the rail sink by metres: the run warns and says
    which units to check. The Table 2 track (about 1 mm under 63 kN) gives no warning."""
    from solver import Track

    assert simulate(table2_short).extra["warnings"] == []
    t = table2_short.track
    soft = Track(n_sleepers=t.n_sleepers, span=t.span, overhang=t.overhang, pad_stiffness=60.0,
                 pad_damping=t.pad_damping, sleeper_mass=t.sleeper_mass, support_stiffness=t.support_stiffness,
                 support_damping=t.support_damping)
    unit, result = simulate(table2_short.replace(track=soft)).extra["warnings"]
    assert "track.pad_stiffness" in unit and "MN/m" in unit  # before the run, from the input
    assert "implausible" in result and "N/m" in result  # after it, from the result


def test_plausibility_check_copes_with_no_static_load(table2_short):
    """No gravity and no load (a wheel driven only by an irregularity): no force ratio to judge,
    and no crash."""
    from solver import RunControl, Wheels

    sc = table2_short.replace(wheels=Wheels(positions=table2_short.wheels.positions, speed=10.0, load=0.0),
                              run=RunControl(duration=0.005, end_position=None, gravity=0.0, start="rest"))
    assert simulate(sc).extra["warnings"] == []


def test_a_preset_built_for_a_cli_speed_has_track_for_it():
    """--speed rebuilds a preset at that speed: koro-table1 adds sleepers so the wheel's 5000
    steps stay on the track (at 250 km/h the wheel travels 43 m)."""
    from trackviz import scenarios as S

    sc = S.load("koro-table1", speed_kmh=250.0)
    assert sc.wheels.speed * 3.6 == 250.0
    assert sc.wheels.positions[0] + sc.wheels.speed * sc.run.duration < sc.track.sleeper_positions[-1]


def test_profile_every_samples_the_grid_at_its_own_rate(table2_short):
    """The rail profile on every k-th row equals the full run's; between them it is absent (NaN),
    while every per-wheel and sleeper history is still recorded at every row."""
    full = simulate(table2_short)
    chunks = []
    Simulation(table2_short).run(on_chunk=chunks.append, chunk_rows=29, profile_every=4)
    rail_u = np.concatenate([c.rail_u for c in chunks])
    on = np.arange(full.n_rows) % 4 == 0
    np.testing.assert_array_equal(rail_u[on], full.rail_u[on])
    assert np.all(np.isnan(rail_u[~on]))
    for name in ("contact_force", "pad_force", "sleeper_u"):
        np.testing.assert_array_equal(np.concatenate([getattr(c, name) for c in chunks]), getattr(full, name))


def test_rows_record_the_sleeper_outputs_of_the_state_and_states_at_their_own_rate():
    """The step loop records O y (couplings' elongations, sleeper displacements) on every row and
    copies the whole state only on every ``state_every``-th row: the sleeper outputs from O y equal
    those computed from the states themselves (``TrackModel.sleeper_outputs``)."""
    from solver import koro_table2
    from solver.joint import jointed_table2
    from solver.model.track_model import TrackModel
    from solver.run.stepper import Stepper

    for sc in (koro_table2(), jointed_table2()):
        m = TrackModel(sc)
        st = Stepper(m)
        ch = st.advance(400, every=2, keep_states=True, state_every=3)
        r = ch.rows
        full = (r.step // 2) % 3 == 0
        assert full.any() and not full.all()
        assert np.all(r.y[~full] == 0) and np.all(np.any(r.y[full] != 0, axis=1))
        got = m.sleeper_outputs_observed(r.obs[full], r.obs_prev[full])
        want = m.sleeper_outputs(r.y[full], r.y_prev[full])
        for g, w in zip(got, want, strict=True):
            np.testing.assert_allclose(g, w, rtol=0, atol=1e-12 * np.max(np.abs(w)))
