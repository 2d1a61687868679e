"""The joint study runs a grid in parallel, locally and on a Dask cluster, with the same table."""

import math

import numpy as np
import pytest

from solver.joint import RailJoint, jointed_table2, run_study
from solver.joint.study import study_cases


def tiny(speed_kmh: float, gap_mm: float):
    """A short passage over the joint (1.5 spans), so that the study tests run in seconds."""
    sc = jointed_table2(speed_kmh=speed_kmh, gap_mm=gap_mm)
    span = sc.base.track.span
    run = sc.base.run.__class__(end_position=sc.joint_centre + 0.5 * span, output_every=2)
    base = sc.base.replace(wheels=sc.base.wheels.__class__(positions=(sc.joint_centre - span,), speed=speed_kmh / 3.6),
                           run=run)
    return sc.replace(base=base, joint=RailJoint(gap=gap_mm * 1e-3))


def check_rows(study, speeds, gaps):
    got = [(r.speed_kmh, r.gap_mm) for r in study.rows]
    assert got == [(pytest.approx(v), pytest.approx(g)) for v in speeds for g in gaps]
    static = 697.5 * 9.81 + 56_050.0
    for r, res in zip(study.rows, study.results, strict=True):
        assert r.status == "finished"
        f = res.rail_contact_force[:, 0]
        assert r.peak_force_lower_kN * 1e3 == pytest.approx(f[:, 1].max())
        assert r.peak_ratio == pytest.approx(f[:, 1].max() / static)
        # the wheel leaves the upper rail after passing its edge and before the lower rail's end of the gap + 45 mm
        assert -r.gap_mm / 2 <= r.upper_unloading_position_mm <= 45.0
        assert not math.isnan(r.upper_unloading_time_s)


def test_local_pool_and_inline_give_the_same_table(tmp_path):
    speeds, gaps = (60.0, 120.0), (3.0, 10.0)
    cases = study_cases(speeds, gaps, make=tiny)
    pool = run_study(cases, workers=2)
    inline = run_study(cases, workers=1)
    check_rows(pool, speeds, gaps)
    assert pool.rows == [r.__class__(**{**r.__dict__, "solver_time_s": p.solver_time_s})
                         for r, p in zip(inline.rows, pool.rows, strict=True)]
    text = pool.to_csv(tmp_path / "study.csv").read_text().splitlines()
    assert text[0].startswith("speed_kmh,gap_mm,peak_force_lower_kN") and len(text) == 5
    assert "peak lower" in pool.table()


def test_dask_local_cluster_runs_the_study():
    distributed = pytest.importorskip("dask.distributed")
    speeds, gaps = (80.0,), (0.0, 6.0)
    cases = study_cases(speeds, gaps, make=tiny)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        study = run_study(cases, scheduler=cl.scheduler_address)
    assert study.engine.startswith("dask")
    check_rows(study, speeds, gaps)
    local = run_study(cases, workers=1)
    np.testing.assert_allclose([r.peak_force_lower_kN for r in study.rows], [r.peak_force_lower_kN for r in local.rows],
                               rtol=1e-12)


def test_bad_grid_is_rejected():
    with pytest.raises(ValueError, match=r"study\.speeds_kmh"):
        study_cases((0.0,), (3.0,))
    with pytest.raises(ValueError, match=r"study\.gaps_mm"):
        study_cases((50.0,), (-1.0,))
    with pytest.raises(ValueError, match="study"):
        study_cases((), (3.0,))
