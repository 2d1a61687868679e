"""Jointed track: the compiled step loop gives the histories of the same loop interpreted (``engine="reference"``).

Every Result field (incl. the per-rail contact force and the joint bar) agrees to 1e-9 of the
field's scale; the NaN/-inf pattern of the compression is the same; streaming, ``output_every``
and cancellation behave as with the reference engine.
"""

from __future__ import annotations

import dataclasses
import threading

import numpy as np
import pytest

from solver import Result, RunControl, Wheels
from solver.joint import JointScenario, JointSimulation, RailJoint, jointed_table2
from solver.model.track_model import TrackModel
from solver.run.result import ROW_FIELDS
from solver.run.stepper import Stepper
from solver.step.channels import EDGE, NORMAL, PLANE

FIELDS = (*ROW_FIELDS, "rail_contact_force", "bar_u")
RTOL = 1e-9


def short(sc: JointScenario, before: float, after: float, **run) -> JointScenario:
    xj = sc.joint_centre
    b = sc.base
    return sc.replace(base=b.replace(wheels=dataclasses.replace(b.wheels, positions=(xj - before,)),
                                     run=RunControl(end_position=xj + after, **run)))


def default() -> JointScenario:
    """The default jointed scenario over the joint's passage (its 2.3 m approach rolls over sleepers as
    the continuous track does, interpreted at about 10 ms a step)."""
    return short(jointed_table2(), 0.6, 0.6, start="static")


def fast_150_14() -> JointScenario:
    return short(jointed_table2(speed_kmh=150.0, gap_mm=14.0), 0.6, 0.6, start="static")


def supported() -> JointScenario:
    sc = jointed_table2(gap_mm=6.0).replace(joint=RailJoint(gap=0.006, location="supported"))
    return short(sc, 0.3, 0.3)


def rest_over_gap() -> JointScenario:
    sc = jointed_table2(speed_kmh=80.0, gap_mm=10.0)
    xj = sc.joint_centre
    return sc.replace(base=sc.base.replace(
        wheels=Wheels(positions=(xj - 0.002,), speed=80.0 / 3.6, mass=697.5, load=56_050.0),
        run=RunControl(duration=0.01, end_position=None, start="rest")))


def step_up() -> JointScenario:
    sc = jointed_table2().replace(joint=RailJoint(gap=0.006, height_mismatch=1e-3, dip_depth=3e-4, dip_length=0.4))
    return short(sc, 0.3, 0.3)  # the dip: 0.2 m either side


def gap_zero() -> JointScenario:
    return short(jointed_table2(gap_mm=0.0).replace(joint=RailJoint(gap=0.0)), 0.3, 0.3)


def two_wheels() -> JointScenario:
    sc = jointed_table2(speed_kmh=100.0)
    xj = sc.joint_centre
    return sc.replace(base=sc.base.replace(
        wheels=Wheels(positions=(xj - 0.3, xj - 1.1), speed=100 / 3.6, mass=697.5, load=56_050.0),
        run=RunControl(end_position=xj + 0.4)))


CASES = {f.__name__: f for f in (default, fast_150_14, supported, rest_over_gap, step_up, gap_zero, two_wheels)}


def assert_same(fast: Result, ref: Result) -> None:
    assert fast.status == ref.status and fast.n_rows == ref.n_rows
    for name in FIELDS:
        a, b = np.asarray(getattr(fast, name)), np.asarray(getattr(ref, name))
        assert a.shape == b.shape, name
        fin = np.isfinite(b)
        assert np.array_equal(np.isfinite(a), fin), name
        assert np.array_equal(a[~fin], b[~fin], equal_nan=True), name  # NaN: no rail under the wheel
        scale = float(np.max(np.abs(b[fin]), initial=0.0)) or 1.0
        err = float(np.max(np.abs(a[fin] - b[fin]), initial=0.0))
        assert err <= RTOL * scale, f"{name}: max difference {err:.3g} vs scale {scale:.3g}"


@pytest.mark.parametrize("case", list(CASES))
def test_fast_engine_matches_reference(case):
    sc = CASES[case]()
    fast = JointSimulation(sc).run()
    ref = JointSimulation(sc, engine="reference").run()
    assert fast.status == "finished", fast.message
    assert_same(fast, ref)
    assert abs(fast.extra["newton_iterations"] - ref.extra["newton_iterations"]) <= 0.01 * ref.extra[
        "newton_iterations"] + 5


def test_cases_exercise_every_contact_kind():
    """The compared passages hold two-point contact and both channel kinds (here the step-up joint);
    the tilted plane is no longer produced (``channels``: the kind follows the wheel's position)."""
    sc = step_up()
    fs = Stepper(TrackModel(sc))
    chunk = fs.advance(sc.n_steps, 1)
    assert chunk.error is None and fs.status == "finished"
    kinds = set(np.unique(chunk.rows.mode).tolist())
    assert {NORMAL, EDGE} <= kinds and PLANE not in kinds
    f = chunk.rows.force  # slots: wheel 0 on the upper (0) and the lower (1) rail
    assert np.any((f[:, 0] > 0) & (f[:, 1] > 0))
    assert fs.contact_changes >= 3


def test_default_engine_is_fast():
    assert JointSimulation(default()).engine == "fast"
    with pytest.raises(ValueError, match="engine"):
        JointSimulation(default(), engine="gpu")


def test_streaming_and_output_every():
    sc = short(fast_150_14(), 0.3, 0.3, output_every=3)
    chunks: list[Result] = []
    fast = JointSimulation(sc).run(on_chunk=chunks.append, chunk_rows=17, keep="all")
    ref = JointSimulation(sc, engine="reference").run()
    assert_same(fast, ref)
    assert all(c.n_rows == 17 for c in chunks[:-1])
    glued = np.concatenate([c.rail_contact_force for c in chunks])
    assert np.array_equal(glued, fast.rail_contact_force)
    assert np.array_equal(np.concatenate([c.step for c in chunks]), ref.step)


def test_cancel_returns_the_rows_so_far():
    ev = threading.Event()
    sc = short(fast_150_14(), 0.3, 0.3)

    def stop(chunk: Result) -> None:
        ev.set()

    res = JointSimulation(sc).run(on_chunk=stop, chunk_rows=50, cancel=ev)
    assert res.status == "cancelled"
    assert res.n_rows == 50
    assert res.message == f"cancelled at step 49 of {sc.n_steps}"


def test_channel_data_in_reused_storage_equal_fresh_arrays():
    """The blocks' channel data are written into storage reused from block to block
    (``channels.CandidateStore``). A block must leave no trace in the next: with the wheel over the
    upper rail, then over the lower one, then across the gap and back (rows of a rail the wheel has
    left are cleared), every array equals the one built in fresh storage."""
    from solver.step.channels import Candidates, CandidateStore, candidates_at

    m = TrackModel(jointed_table2())
    xj = m.centre
    store = CandidateStore()
    blocks = [np.linspace(xj - 2.0, xj - 0.5, 300), np.linspace(xj + 0.5, xj + 2.0, 200),
              np.linspace(xj - 0.3, xj + 0.3, 400), np.linspace(xj - 1.0, xj - 0.9, 50)]
    for xs in blocks:
        x = xs[:, None]
        reused, fresh = candidates_at(m, x, store), candidates_at(m, x)
        for f in Candidates._fields:
            assert np.array_equal(getattr(reused, f), getattr(fresh, f), equal_nan=True), f
    assert (fresh.seg >= 0).sum(axis=1).min() >= 1  # every position has a rail under the wheel
