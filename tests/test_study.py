"""The joint study runs a grid in parallel, locally and on a Dask cluster, with the same table."""

import dataclasses
import math

import numpy as np
import pytest

from solver.joint import RailJoint, jointed_table2, refined
from solver.joint.study import study_cases
from trackviz.sweep import run_study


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
        # the peak of the history's interpolant: the vertex of the parabola through the largest sample
        # and its neighbours (docs/model.md §8), at least the largest sample
        k = int(np.argmax(f[:, 1]))
        a, b, c = np.polyfit([-1.0, 0.0, 1.0], f[k - 1 : k + 2, 1], 2)
        assert r.peak_force_lower_kN * 1e3 == pytest.approx(c - b * b / (4 * a), rel=1e-9)
        assert f[:, 1].max() <= r.peak_force_lower_kN * 1e3 <= 1.02 * f[:, 1].max()
        assert r.peak_ratio == pytest.approx(r.peak_force_lower_kN * 1e3 / static)
        # the wheel leaves the upper rail after passing its edge and before the lower rail's end of the gap + 45 mm
        assert -r.gap_mm / 2 <= r.upper_unloading_position_mm <= 45.0
        assert not math.isnan(r.upper_unloading_time_s)


def test_local_pool_and_inline_give_the_same_table(tmp_path):
    speeds, gaps = (60.0, 120.0), (3.0, 10.0)
    cases = study_cases(speeds, gaps, make=tiny)
    pool = run_study(cases, workers=2)
    inline = run_study(cases, workers=1)
    check_rows(pool, speeds, gaps)
    for r, p in zip(inline.rows, pool.rows, strict=True):  # equal but for the timing (NaN == NaN here)
        a, b = r.__dict__ | {"solver_time_s": 0}, p.__dict__ | {"solver_time_s": 0}
        assert a.keys() == b.keys()
        assert all(a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]) for k in a), (a, b)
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


def test_refined_doubles_the_mesh_and_halves_the_step():
    sc = tiny(50.0, 6.0)
    fine = refined(sc)
    d0, d1 = sc.base.discretisation, fine.base.discretisation
    assert d1.elements_per_span == 2 * d0.elements_per_span and d1.dt == d0.dt / 2
    assert fine.joint == sc.joint and fine.base.wheels == sc.base.wheels
    top = sc.replace(base=sc.base.replace(discretisation=d0.__class__(elements_per_span=32)))
    top_fine = refined(top).base.discretisation
    assert top_fine.elements_per_span == 32 and top_fine.dt == d0.dt / 2  # capped mesh, Δt still halved
    with pytest.raises(ValueError, match=r"study\.refinement_factor"):
        refined(sc, factor=1)


def test_convergence_check_reports_the_dt_and_mesh_errors():
    """Each row gets the peak of the same case at Δt/2, Δt/4 and at 2×, 4× the elements, each from an
    independent run; the base rows and results are those of the unchecked study; at 60 km/h over a
    3 mm gap the impact is mild and resolved at the defaults, so any error estimate stays within 1.5 %."""
    cases = study_cases((60.0,), (3.0,), make=tiny)
    plain = run_study(cases, workers=1)
    checked = run_study(cases, workers=1, check_convergence=True)
    r, p = checked.rows[0], plain.rows[0]
    assert math.isnan(p.error_bar_kN) and not plain.checked
    assert r.peak_force_lower_kN == p.peak_force_lower_kN and len(checked.results) == 1
    d = cases[0].base.discretisation
    for field, dt, n in (("peak_dt2_kN", d.dt / 2, 3), ("peak_dt4_kN", d.dt / 4, 3), ("peak_mesh2_kN", d.dt, 6),
                         ("peak_mesh4_kN", d.dt, 12)):
        sc = cases[0].replace(base=cases[0].base.replace(
            discretisation=dataclasses.replace(d, dt=dt, elements_per_span=n)))
        assert getattr(r, field) == run_study([sc], workers=1).rows[0].peak_force_lower_kN, field
    for err in (r.dt_error_kN, r.mesh_error_kN):
        assert math.isnan(err) or abs(err) < 0.015 * r.peak_force_lower_kN
    assert "dt err" in checked.table() and "dt err" not in plain.table()


def test_a_batch_on_six_elements_per_span_gives_the_single_runs():
    """With 6 elements per span the case that outlived its batch's other case came out wrong: a local
    solve near the track's end started its backward sweep from a row left as the scratch held it
    (``linalg.band_solve_local``; the unit test in tests/test_band_solve.py)."""
    from solver import Simulation
    from solver.joint import run_cases

    cases = [refined_mesh(jointed_table2(speed_kmh=v, gap_mm=14.0).replace(joint=RailJoint(gap=0.014)), 6)
             for v in (150.0, 50.0)]
    alone = [Simulation(sc).run(keep="wheels") for sc in cases]
    batch = run_cases(cases, keep="wheels")
    for sc, res, (row, _) in zip(cases, alone, batch, strict=True):
        assert row.peak_force_lower_kN == pytest.approx(run_case_row(sc, res), rel=1e-9)


def refined_mesh(sc, n):
    d = sc.base.discretisation
    return sc.replace(base=sc.base.replace(discretisation=dataclasses.replace(d, elements_per_span=n)))


def run_case_row(sc, res):
    from solver.joint import summarise

    return summarise(sc, res).peak_force_lower_kN
