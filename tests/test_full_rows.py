"""Full output rows computed in the step loop (issue 29): the same histories as the Python path
that sampled the recorded states, the profile at its own rate, and memory bounded by what is kept."""

import tracemalloc

import numpy as np
import pytest
from conftest import run_for, short_track

from solver import Simulation, Track, koro_table2
from solver.joint import jointed_table2
from solver.model.track_model import HatRows, TrackModel
from solver.run.result import OPTIONAL_ROW_FIELDS, ROW_FIELDS
from solver.run.simulation import row_bytes, row_cost
from solver.run.stepper import Stepper


def python_fields(m: TrackModel, r) -> dict:
    """The field histories as the Python path computed them from recorded states (before issue 29):
    the sleeper outputs from y and y_prev through scipy's O, the grid profiles through the samplers'
    sparse matrices and numpy hat values over the whole grid."""
    out = dict(zip(("sleeper_u", "pad_force", "support_force"), m.sleeper_outputs(r.y, r.y_prev), strict=True))
    nr = len(m.rails)
    rail = np.broadcast_to(np.arange(r.force.shape[1]) % nr, r.force.shape)
    hats = HatRows(rail, r.hat_amplitude, r.seg_start, r.seg_length, r.x_c)
    out["rail_u"], out["rail_psi"] = m.rail_profile(r.y, hats)
    out["bar_u"] = m.bar_profile(r.y) if m.bar is not None else np.zeros((len(r.y), 0))
    return out


def fixed_sleepers_track() -> Track:
    """Table 2's track with every other sleeper fixed to the ground (its support force is its pad force)."""
    k = np.where(np.arange(9) % 2 == 0, np.inf, 60e6)
    return short_track(support_stiffness=tuple(k.tolist()))


CASES = {
    "inertial hat": lambda: koro_table2().replace(track=short_track(), run=run_for(0.01)),
    "massless hat": lambda: koro_table2(element="tim7-hat-static").replace(track=short_track(), run=run_for(0.01)),
    "fixed sleepers": lambda: koro_table2().replace(track=fixed_sleepers_track(), run=run_for(0.01)),
    "jointed": lambda: jointed_table2(),
}


@pytest.mark.parametrize("name", list(CASES))
def test_fields_recorded_in_the_loop_equal_the_python_path_on_the_states(name):
    """Every field of every row, as the step loop writes it, equals what the Python path computes
    from the same row's states (hats, two rails and the joint bar, fixed sleepers included)."""
    m = TrackModel(CASES[name]())
    st = Stepper(m)
    ch = st.advance(160, every=2, keep_states=True, fields=True)
    r = ch.rows
    assert ch.error is None and ch.n_rows == 80
    want = python_fields(m, r)
    for f, w in want.items():
        got = getattr(r, f)
        assert got.shape == w.shape, f
        scale = np.max(np.abs(w)) if w.size else 0.0
        np.testing.assert_allclose(got, w, rtol=0, atol=1e-13 * scale, err_msg=f)
    assert np.any(r.hat_amplitude != 0)  # the hats were in the profile
    if m.bar is not None:
        assert np.all(np.any(r.bar_u != 0, axis=1))


def test_the_profile_is_recorded_on_its_rows_only_and_absent_between():
    """``state_every`` = k: the grid profiles on every k-th recorded row (equal to a run recording
    them on every row), NaN between; the sleeper outputs on every row."""
    m = TrackModel(jointed_table2())
    every = Stepper(m).advance(90, every=3, fields=True).rows
    some = Stepper(m).advance(90, every=3, state_every=4, fields=True).rows
    on = (some.step // 3) % 4 == 0
    assert on.any() and not on.all()
    for f in ("rail_u", "rail_psi", "bar_u"):
        np.testing.assert_array_equal(getattr(some, f)[on], getattr(every, f)[on])
        assert np.all(np.isnan(getattr(some, f)[~on]))
    for f in ("sleeper_u", "pad_force", "support_force"):
        np.testing.assert_array_equal(getattr(some, f), getattr(every, f))


def test_the_loop_writes_into_the_arrays_it_is_given():
    """``advance(fields=FieldRows)`` writes the rows into the caller's arrays (no copy); arrays
    without room for the rows are refused, naming them."""
    from solver.run.step_output import FieldRows
    from solver.step.track_arrays import field_widths

    m = TrackModel(koro_table2().replace(track=short_track(), run=run_for(0.01)))
    widths = field_widths(m)
    out = FieldRows(*(np.zeros((12, w)) for w in widths))
    ch = Stepper(m).advance(10, fields=out)
    assert np.shares_memory(ch.rows.rail_u, out.rail_u)
    np.testing.assert_array_equal(out.rail_u[:10], Stepper(m).advance(10, fields=True).rows.rail_u)
    assert np.all(out.rail_u[10:] == 0)
    small = FieldRows(*(np.zeros((3, w)) for w in widths))
    with pytest.raises(ValueError, match=r"fields\.sleeper_u"):
        Stepper(m).advance(10, fields=small)


def test_histories_equal_the_reference_engine_and_the_python_path():
    """A run keeping every row (and one sampling the profile on every 3rd row) gives the reference
    engine's histories, and its field histories equal the Python path's on the states."""
    sc = koro_table2().replace(track=short_track(), run=run_for(0.005, output_every=2))
    for pe in (1, 3):
        fast = Simulation(sc).run(profile_every=pe)
        ref = Simulation(sc, engine="reference").run(profile_every=pe)
        for f in (*ROW_FIELDS, *OPTIONAL_ROW_FIELDS):
            a, b = getattr(fast, f), getattr(ref, f)
            if a is not None:  # to round-off of the field's scale: the reference engine runs the step's Python
                scale = float(np.nanmax(np.abs(b))) if np.issubdtype(b.dtype, np.floating) and b.size else 0.0
                np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * scale + 1e-300, err_msg=f)
    m = TrackModel(sc)
    r = Stepper(m).advance(sc.n_steps, every=2, keep_states=True).rows
    want = python_fields(m, r)
    full = Simulation(sc).run()
    for f, w in want.items():
        if f != "bar_u":
            got = getattr(full, f)[1:]  # (row 0: the start)
            np.testing.assert_allclose(got, w, rtol=0, atol=1e-13 * np.max(np.abs(w)), err_msg=f)


def _peak(run) -> int:
    tracemalloc.start()
    try:
        run()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_memory_is_bounded_by_what_is_kept():
    """A dense grid (64 points a span): a run keeping the per-wheel histories needs no more memory
    than on the default grid (no field is held), and a run keeping every row needs its rows and no
    more working memory than the run keeping none (no states, no temporaries per row)."""
    Simulation(koro_table2().replace(track=short_track(), run=run_for(0.002))).run()  # warm (first-call state)
    peaks = {}
    for g in (8, 64):
        sc = koro_table2().replace(track=short_track(), run=run_for(0.02, grid_points_per_span=g))
        wheels, fields = row_bytes(TrackModel(sc))
        n_rows = sc.n_steps + 1
        sim = Simulation(sc)
        peak_wheels = _peak(lambda sim=sim: sim.run(keep="wheels"))
        sim = Simulation(sc)
        peak_all = _peak(lambda sim=sim: sim.run())
        peaks[g] = peak_wheels, peak_all, n_rows * wheels, n_rows * (wheels + fields)
    peak_wheels, peak_all, kept_wheels, kept_all = peaks[64]
    assert kept_all > 2 << 20  # the fields of every row: megabytes
    assert peak_wheels < peaks[8][0] + 0.02 * kept_all
    assert kept_all <= peak_all < kept_all + (peak_wheels - kept_wheels) + 0.05 * kept_all


def test_a_run_whose_rows_would_dominate_says_what_to_change():
    """256 grid points a span on one element a span: a row costs more than a step, and the run says so
    (keep="wheels", profile_every); the default grid does not, nor does a run that keeps no fields."""
    dense = koro_table2(elements_per_span=1).replace(track=short_track(),
                                                      run=run_for(0.002, grid_points_per_span=256))
    m = TrackModel(dense)
    assert row_cost(m) > 1 > row_cost(m, profile_every=64)
    warned = Simulation(dense).run().extra["warnings"]
    assert any("keep='wheels'" in w and "profile_every" in w for w in warned)
    assert not any("recording:" in w for w in Simulation(dense).run(keep="wheels").extra["warnings"])
    assert not any("recording:" in w for w in Simulation(dense).run(profile_every=64).extra["warnings"])
    plain = koro_table2().replace(track=short_track(), run=run_for(0.002))
    assert not any("recording:" in w for w in Simulation(plain).run().extra["warnings"])
