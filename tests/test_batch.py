"""Cases stepped together (issue 16): ``solver.run.batch.run_batch`` against one run per case.

The oracle is the single-case step loop (``kernel.run_steps`` through ``Simulation``): a batch
steps the same equations with every case's free increment in one multi-right-hand-side banded
solve, so every history must agree to round-off, case by case — also when the cases end at
different steps, at a joint (edge contacts and both rails), with a vehicle on the wheels, with
every field kept, and when one case of the batch fails.
"""

import dataclasses
import inspect
import time

import numpy as np
import pytest

from solver import Simulation, koro_table2
from solver.joint import jointed_table2
from solver.model.presets import koro_table2_bogie
from solver.run.batch import Batch, groups, run_batch

#: agreement of a batch with single runs: round-off, amplified by the contact Newton's tolerance
RTOL = 1e-9


def speeds(sc, kmh):
    """``sc`` at each speed (km/h)."""
    base = sc.base
    out = []
    for v in kmh:
        b = base.replace(wheels=dataclasses.replace(base.wheels, speed=v / 3.6), name=f"{base.name}-{v}")
        out.append(sc.with_base(b))
    return out


def short(sc, steps):
    base = sc.base
    b = base.replace(run=dataclasses.replace(base.run, duration=steps * base.discretisation.dt, end_position=None))
    return sc.with_base(b)


def assert_same(batch, singles, fields=("contact_force", "wheel_u", "compression", "rail_u_under_wheel")):
    assert len(batch) == len(singles)
    for b, s in zip(batch, singles, strict=True):
        assert (b.status, b.n_rows) == (s.status, s.n_rows), (b.message, s.message)
        np.testing.assert_array_equal(b.step, s.step)
        for name in fields:
            x, y = getattr(b, name), getattr(s, name)
            scale = np.nanmax(np.abs(y))
            np.testing.assert_allclose(x, y, rtol=0, atol=RTOL * scale, err_msg=name)
            np.testing.assert_array_equal(np.isnan(x), np.isnan(y), err_msg=name)


def test_continuous_speeds_match_single_runs_and_end_at_their_own_steps():
    """Table 2 track, 5 speeds with an end position: the slow cases run longer than the fast ones."""
    cases = speeds(koro_table2(), [70, 90, 110, 130, 150])
    assert groups(cases) == [[0, 1, 2, 3, 4]]
    singles = [Simulation(sc).run(keep="wheels") for sc in cases]
    assert len({s.n_rows for s in singles}) == 5  # different lengths
    assert_same(run_batch(cases), singles)
    # the cases that ended left the batch, and the loop ran on with the state of C arrays it was compiled
    # for: numpy's f[:, keep] is F-ordered, and the loop compiled a second time for it (about 45 s)
    from solver.step.batch_kernel import _run_steps_batch_at, batch_loop

    at = list(inspect.signature(batch_loop.py_func).parameters).index("st")
    layouts = {t.layout for sig in _run_steps_batch_at.signatures for t in sig[1].instance_type[at].types[:3]}
    assert layouts == {"C"}, layouts


def test_jointed_speeds_match_single_runs():
    """At the joint: edge contacts, two rails, the modified Hertz law, the tie springs."""
    cases = speeds(jointed_table2(gap_mm=6.0), [80, 120, 150])
    singles = [Simulation(sc).run(keep="wheels") for sc in cases]
    batch = run_batch(cases)
    assert_same(batch, singles)
    for b, s in zip(batch, singles, strict=True):
        np.testing.assert_allclose(b.rail_contact_force, s.rail_contact_force, rtol=0,
                                   atol=RTOL * np.max(np.abs(s.rail_contact_force)))
        assert np.max(b.rail_contact_force[:, 0, 1]) > 0  # the lower rail was reached


def test_every_field_kept_matches():
    """keep="all": the sleeper histories and the rail profile on the grid as well."""
    cases = [short(sc, 400) for sc in speeds(koro_table2(), [50, 90])]
    singles = [Simulation(sc).run() for sc in cases]
    assert_same(run_batch(cases, keep="all"), singles,
                fields=("contact_force", "wheel_u", "sleeper_u", "pad_force", "support_force", "rail_u"))


def test_vehicle_batch_matches():
    """A bogie above two wheels: the vehicle recursion of each case in the batch."""
    cases = speeds(short(koro_table2_bogie(), 600), [60, 120])
    singles = [Simulation(sc).run(keep="wheels") for sc in cases]
    batch = run_batch(cases)
    assert_same(batch, singles)
    for b, s in zip(batch, singles, strict=True):
        np.testing.assert_allclose(b.body_u, s.body_u, rtol=0, atol=RTOL * np.max(np.abs(s.body_u)))


def test_one_failing_case_stops_alone():
    """A case whose state is not finite (here: made so before the first step) fails with the
    single loop's message; the other cases of the batch go on as if alone."""
    cases = [short(sc, 300) for sc in speeds(koro_table2(), [50, 70, 90])]
    batch = Batch(cases)
    batch.st.y[7, 1] = np.inf
    out = batch.run()
    assert out[1].status == "failed" and "non-finite state at step 1" in out[1].message
    assert out[1].n_rows == 1  # the start row only
    assert_same([out[0], out[2]], [Simulation(sc).run(keep="wheels") for sc in (cases[0], cases[2])])


def test_cases_that_do_not_share_a_model_are_refused():
    a = koro_table2()
    b = a.replace(track=dataclasses.replace(a.track, pad_stiffness=2 * a.track.pad_stiffness))
    assert groups([a, b, a]) == [[0, 2], [1]]
    with pytest.raises(ValueError, match=r"differ only in wheels\.speed"):
        run_batch([a, b])
    gaps = [jointed_table2(gap_mm=g) for g in (3.0, 6.0)]
    assert groups(gaps) == [[0], [1]]


def test_a_batch_too_large_for_memory_is_refused_before_it_starts(monkeypatch):
    """The kept rows of all cases together are checked against the memory available."""
    import solver.run.batch as B

    cases = speeds(koro_table2(), [50, 60])
    per_case = B.memory_estimate(cases[0], B.TrackModel(cases[0]), "all")
    monkeypatch.setattr(B, "available_memory", lambda: int(1.5 * per_case / B.MEMORY_SHARE))
    with pytest.raises(B.OutputTooLarge, match="2 cases"):
        run_batch(cases, keep="all")
    run_batch(cases[:1], keep="all")  # one case fits


def test_more_cases_than_one_batch_run_as_further_batches_in_order(monkeypatch):
    """Beyond BATCH_CASES the cases run as further batches on the same model: every result in its
    place, equal to a single run, and ``on_done`` called once with each case's own index."""
    import solver.run.batch as B

    monkeypatch.setattr(B, "BATCH_CASES", 2)
    cases = [short(sc, 150) for sc in speeds(koro_table2(), [60, 80, 100, 120, 140])]
    seen, times = [], []
    t0 = time.perf_counter()
    out = run_batch(cases, on_done=lambda k, r: (seen.append((k, r.scenario.name)), times.append(r.elapsed)))
    wall = time.perf_counter() - t0
    assert sorted(seen) == [(k, sc.name) for k, sc in enumerate(cases)]
    # each case's share of its batch's time is known when on_done sees it (the study prints it), and the
    # shares add up to no more than the wall time
    assert all(t > 0 for t in times) and sum(times) <= wall
    by_case = dict(zip([k for k, _ in seen], times, strict=True))
    assert [r.elapsed for r in out] == [by_case[k] for k in range(len(cases))]  # the same value afterwards
    assert [r.extra["batch_size"] for r in out] == [2, 2, 2, 2, 1]
    assert_same(out, [Simulation(sc).run(keep="wheels") for sc in cases])
