"""Sweeps that batch: which cases share a model, and the study run in batches gives the rows and
histories of each case run on its own (``solver.joint.run_case``, an independent path)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from solver import kmh, koro_table2
from solver.joint import RailJoint, jointed_table2, refined, run_case
from solver.joint.study import study_cases
from solver.run.batch import groups
from trackviz.sweep import batches, run_study


def tiny(speed_kmh: float, gap_mm: float):
    """The jointed default at this speed and gap, on a short path over the joint (0.3 m)."""
    sc = jointed_table2(speed_kmh=speed_kmh, gap_mm=gap_mm)
    b = sc.base
    run = dataclasses.replace(b.run, end_position=sc.joint_centre + 0.15)
    wheels = dataclasses.replace(b.wheels, positions=(sc.joint_centre - 0.15,))
    return sc.replace(base=b.replace(wheels=wheels, run=run), joint=RailJoint(gap=gap_mm * 1e-3))


def test_cases_that_differ_only_in_speed_share_a_model():
    a, b = jointed_table2(speed_kmh=50.0, gap_mm=6.0), jointed_table2(speed_kmh=150.0, gap_mm=6.0)
    other_gap = jointed_table2(speed_kmh=50.0, gap_mm=3.0)
    track = a.base.track
    softer = a.replace(base=a.base.replace(track=dataclasses.replace(track, pad_stiffness=0.5 * track.pad_stiffness)))
    finer = refined(a)
    run = a.base.run
    longer = a.replace(base=a.base.replace(run=dataclasses.replace(run, end_position=run.end_position + 0.1)))
    assert groups([a, b]) == [[0, 1]]  # same gap, two speeds (and names): one model
    assert groups([a, longer]) == [[0, 1]]  # the run's length may differ too
    assert groups([a, other_gap, b]) == [[0, 2], [1]]  # another gap: another mesh (the joint's nodes)
    assert groups([a, softer, b]) == [[0, 2], [1]]  # another pad stiffness: another stiffness matrix
    assert groups([a, finer]) == [[0], [1]]  # another mesh and time step
    c50 = koro_table2(speed_kmh=50.0)
    c80 = c50.replace(wheels=dataclasses.replace(c50.wheels, speed=kmh(80.0)))
    assert groups([c50, a, c80]) == [[0, 2], [1]]  # continuous and jointed never share


def test_a_grid_is_split_by_gap_and_big_batches_are_shared_among_workers():
    cases = study_cases((50.0, 100.0, 150.0), (3.0, 6.0), make=tiny)  # speed-major: gaps alternate
    assert batches(cases) == [[0, 2, 4], [1, 3, 5]]
    one_gap = study_cases((40.0, 80.0, 120.0, 160.0), (6.0,), make=tiny)
    split = batches(one_gap, tasks=2)
    assert sorted(i for b in split for i in b) == [0, 1, 2, 3] and len(split) == 2
    steps = [sum(one_gap[i].n_steps for i in b) for b in split]
    assert steps == sorted(steps, reverse=True)  # costliest first
    assert all(groups([one_gap[i] for i in b]) == [list(range(len(b)))] for b in split)
    checked = cases + [refined(sc) for sc in cases]  # the convergence check: refined cases batch apart
    assert all(all(i < len(cases) for i in b) or all(i >= len(cases) for i in b) for b in batches(checked, 2))


@pytest.mark.parametrize("workers", [1, 2])
def test_the_study_in_batches_gives_each_case_as_run_alone(workers):
    speeds, gaps = (60.0, 140.0), (0.0, 8.0)
    cases = study_cases(speeds, gaps, make=tiny)
    seen = []
    study = run_study(cases, workers=workers, on_done=seen.append)
    assert len(study.batches) == 2 and sorted(i for b in study.batches for i in b) == [0, 1, 2, 3]
    assert sorted((r.speed_kmh, r.gap_mm) for r in seen) == sorted((r.speed_kmh, r.gap_mm) for r in study.rows)
    for sc, row, res in zip(cases, study.rows, study.results, strict=True):
        alone_row, alone = run_case(sc)
        a, b = dataclasses.asdict(row), dataclasses.asdict(alone_row)
        for k in a:
            if k == "solver_time_s":
                continue
            if isinstance(a[k], float):
                assert (math.isnan(a[k]) and math.isnan(b[k])) or a[k] == pytest.approx(b[k], rel=1e-9, abs=1e-9), k
            else:
                assert a[k] == b[k], k
        assert res.n_rows == alone.n_rows and res.status == alone.status == "finished"
        scale = np.abs(alone.rail_contact_force).max()
        np.testing.assert_allclose(res.rail_contact_force, alone.rail_contact_force, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(res.wheel_u, alone.wheel_u, rtol=0, atol=1e-9 * np.abs(alone.wheel_u).max())


def _bench_batch():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_batch.py"
    spec = importlib.util.spec_from_file_location("bench_batch", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("case", ["jointed", "continuous"])
def test_the_batch_benchmark_times_one_model_at_several_speeds(case):
    bench = _bench_batch()
    cases = bench.speed_cases(case, 3, 40)
    assert groups(cases) == [[0, 1, 2]] and {sc.n_steps for sc in cases} == {40}
    assert [round(sc.base.wheels.speed * 3.6, 6) for sc in cases] == [50.0, 100.0, 150.0]
    res = bench.batch_costs(case, counts=(1, 2), steps=20, repeats=1)
    assert [r["cases"] for r in res["rows"]] == [1, 2] and res["floor_us"] > 0
    assert all(r["ratio"] == pytest.approx(r["per_case_us"] / res["floor_us"]) for r in res["rows"])
    assert "per case/floor" in bench.table(res)
