"""Richardson extrapolation (solver/analysis/richardson.py) on synthetic sequences of known order and limit,
and the Δt + mesh estimate (solver/analysis/convergence.py) on a synthetic f(Δt, h)."""

from __future__ import annotations

import math

import pytest

from solver.analysis.convergence import REFINEMENTS, estimate, refine, refinements
from solver.analysis.richardson import SAFETY, richardson
from solver.joint import jointed_table2


@pytest.mark.parametrize("p", [0.7, 1.0, 2.0, 3.0])
@pytest.mark.parametrize("r", [2.0, 3.0])
def test_a_pure_power_law_gives_its_order_and_its_limit(p, r):
    limit, c, h = 110.5, -40.0, 0.3

    def f(x):
        return limit + c * x**p

    e = richardson(f(h), f(h / r), f(h / r**2), ratio=r)
    assert e.order == pytest.approx(p, rel=1e-9)
    assert e.limit == pytest.approx(limit, rel=1e-12)
    assert e.error == pytest.approx(-c * h**p, rel=1e-9)  # the true error of the coarsest value
    assert e.bar == pytest.approx(SAFETY * abs(c) * h**p, rel=1e-9) and e.note == ""


def test_a_higher_order_term_is_inside_the_bar():
    """f = L + a h² + b h³: the observed order is near 2 and the bar contains the true error."""
    def f(h):
        return 100.0 + 30.0 * h**2 + 20.0 * h**3

    h = 0.25
    e = richardson(f(h), f(h / 2), f(h / 4))
    assert 1.8 < e.order < 2.6
    assert abs(f(h) + e.error - 100.0) < abs(f(h) - 100.0) / 10  # the limit is ten times closer than f(h)
    assert abs(100.0 - f(h)) <= e.bar


@pytest.mark.parametrize("vals", [(1.0, 2.0, 1.5), (1.0, 1.5, 2.5), (1.0, 1.5, 2.0)])
def test_changes_that_do_not_shrink_give_no_order_and_no_limit(vals):
    """... and the bar is Roache's bound for an unverified order: 3 × the larger change."""
    e = richardson(*vals)
    assert math.isnan(e.order) and math.isnan(e.limit) and math.isnan(e.error)
    assert e.bar == pytest.approx(3.0 * max(abs(vals[1] - vals[0]), abs(vals[2] - vals[1])))
    assert "do not shrink" in e.note


def test_a_converged_value_has_zero_error_and_no_order():
    e = richardson(75.0, 75.0, 75.0)
    assert e.limit == 75.0 and e.error == 0.0 and e.bar == 0.0 and math.isnan(e.order)


def test_a_failed_refinement_leaves_the_estimate_absent():
    e = richardson(75.0, math.nan, 76.0)
    assert math.isnan(e.error) and math.isnan(e.bar) and "failed" in e.note
    with pytest.raises(ValueError, match=r"richardson\.ratio"):
        richardson(1.0, 2.0, 3.0, ratio=1.0)


def test_dt_and_mesh_errors_are_estimated_apart_and_added():
    """f(Δt, h) = L + a Δt + b h²: refining Δt at fixed h sees only a Δt, refining h only b h²."""
    L, a, b, dt, h = 90.0, 2e5, -300.0, 1 / 16000, 0.58 / 3

    def f(ddt, hh):
        return L + a * ddt + b * hh**2

    fine = {name: f(dt / div, h / fac) for name, (div, fac) in REFINEMENTS.items()}
    c = estimate(f(dt, h), fine)
    assert c.dt.order == pytest.approx(1.0) and c.mesh.order == pytest.approx(2.0)
    assert c.dt.error == pytest.approx(-a * dt) and c.mesh.error == pytest.approx(-b * h**2)
    assert c.limit == pytest.approx(L)
    assert c.bar == pytest.approx(SAFETY * (abs(a * dt) + abs(b * h**2)))
    missing = estimate(f(dt, h), {k: v for k, v in fine.items() if k != "mesh4"})
    assert math.isfinite(missing.dt.error) and math.isnan(missing.mesh.error) and math.isnan(missing.bar)
    assert "mesh4 not run" in missing.mesh.note


def test_refinements_change_only_the_step_or_the_mesh():
    sc = jointed_table2(speed_kmh=150, gap_mm=14)
    d = sc.base.discretisation
    out = refinements(sc)
    assert set(out) == set(REFINEMENTS)
    for name, (div, fac) in REFINEMENTS.items():
        r = out[name].base.discretisation
        assert r.dt == pytest.approx(d.dt / div) and r.elements_per_span == d.elements_per_span * fac
        assert out[name].joint == sc.joint and out[name].base.wheels == sc.base.wheels
    plain = refine(sc.base, 4, 1)
    assert plain.discretisation.dt == pytest.approx(d.dt / 4) and plain.joint is None
    fine = refine(sc, 1, 4)  # 12 per span; ×4 again would exceed 32
    assert set(refinements(fine)) == {"dt2", "dt4", "mesh2"}
    with pytest.raises(ValueError, match="elements_per_span"):
        refine(fine, 1, 4)
