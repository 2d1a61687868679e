"""Views that do not mislead, checked on the recordings' contents (read back with rerun.chunk, strict mode).

* every series keeps min/max when the viewer thins it (a peak survives any zoom level);
* a quantity that does not exist is absent (NaN), never 0: the rail under a wheel over the joint gap,
  the force on a rail the wheel does not touch;
* every series name carries its unit; every row carries the wheel-position timeline;
* the static-load line is m g + P, the peak marker sits on the largest force, the force arrow is as
  long as the force says;
* one colour per quantity: the total force, the two rails and the comparison runs never share one;
* ``trackviz compare`` holds the lesson (text, RMS table, sleeper and element markers against x).
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
import rerun as rr

from solver import RunControl, koro_table1, simulate
from solver.joint import jointed_table2
from trackviz import palette as C
from trackviz.compare import plan, record_compare
from trackviz.entities import ARROW_M_PER_KN
from trackviz.readback import (
    blueprint_legends,
    blueprint_view_contents,
    blueprint_view_names,
    entity_paths,
    path_order_key,
    read_component,
    read_scalars,
)
from trackviz.recorder import DEFAULT_EXAGGERATION, LogOptions
from trackviz.runner import record_run

UNIT = re.compile(r"\[[^\]]+\]$")


@pytest.fixture(autouse=True)
def strict():
    rr.set_strict_mode(True)
    yield
    rr.set_strict_mode(False)


@pytest.fixture(scope="module")
def jointed(tmp_path_factory):
    """150 km/h over a 14 mm gap, from 0.25 m before to 0.25 m past the joint."""
    rr.set_strict_mode(True)
    sc = jointed_table2(speed_kmh=150, gap_mm=14)
    b = sc.base
    sc = sc.replace(base=b.replace(wheels=dataclasses.replace(b.wheels, positions=(sc.joint_centre - 0.25,)),
                                   run=RunControl(end_position=sc.joint_centre + 0.25)))
    path = tmp_path_factory.mktemp("views") / "joint.rrd"
    assert record_run(sc, path, options=LogOptions(geometry_every=4)).result.status == "finished"
    rr.set_strict_mode(False)
    res = simulate(sc)  # every history kept (a recorded run keeps the per-wheel ones only)
    return sc, path, res


def series_entities(path) -> list[str]:
    return [e for e in entity_paths(path) if "/series/" in e or (e.startswith("/runs/") and "/diff/" in e)]


def static_names(path, entity: str) -> list[str]:
    for comp in ("SeriesLines:names", "SeriesPoints:names"):
        _, names = read_component(path, entity, comp, index=None)
        if len(names):
            return names.to_pylist()[-1]
    return []


def test_every_series_keeps_min_and_max(jointed):
    _, path, _ = jointed
    lines = [e for e in series_entities(path) if static_names(path, e) and e != "/series/peak"]
    assert {"/series/contact_force", "/series/contact_by_rail", "/series/pad_force"} <= set(lines)
    for e in lines:
        if e == "/series/static_load":
            continue  # two points a line
        _, pol = read_component(path, e, "SeriesLines:aggregation_policy", index=None)
        assert len(pol) and set(pol.to_pylist()[-1]) == {rr.components.AggregationPolicy.MinMax.value}, e


def test_the_total_force_is_drawn_over_the_per_rail_forces(jointed):
    """At full zoom-out the per-rail lines must not hide the total: the total's path is the last line series of
    the force plot in the order the viewer draws them (rerun 0.41: entity-path order)."""
    _, path, _ = jointed
    force = next(q for name, q in blueprint_view_contents(path).items() if name.startswith("Contact force"))
    assert "/series/contact_force" in force and "/series/contact_by_rail" in force
    refs = {"/series/peak", "/series/static_load"}  # the peak marker and the thin reference lines may go over it
    lines = [e for e in force if e in series_entities(path) and static_names(path, e) and e not in refs]
    assert "/series/contact_by_rail" in lines
    assert max(lines, key=path_order_key) == "/series/contact_force"


COLOUR_WORDS = re.compile(r"\b(red|orange|purple|violet|green|blue|ochre|brown|grey|gray|black|teal|magenta|olive|"
                          r"navy|mustard|sky|dark|lighter)\b", re.IGNORECASE)


def test_titles_carry_no_colour_key_and_plots_with_several_series_have_a_legend(jointed, compared):
    """A colour key in a title gets cut off ("browr" at 1600 px); the viewer's legend names the colours."""
    for path in (jointed[1], compared[1]):
        names = blueprint_view_names(path)
        assert names and not [n for n in names if COLOUR_WORDS.search(n)], [n for n in names if COLOUR_WORDS.search(n)]
        legends = blueprint_legends(path)
        force = [n for n in legends if n.startswith("Contact force")]
        assert force and all(legends[n][0] for n in force)
    legends = blueprint_legends(jointed[1])
    assert any(n.startswith("Railpad and support forces") and v[0] for n, v in legends.items())


def test_every_series_name_has_a_unit(jointed):
    _, path, _ = jointed
    names = [n for e in series_entities(path) for n in static_names(path, e)]
    assert len(names) > 20 and all(UNIT.search(n) for n in names), [n for n in names if not UNIT.search(n)]


def test_nothing_is_zero_where_it_does_not_exist(jointed):
    sc, path, res = jointed
    _, ru = read_scalars(path, "/series/rail_u_under_wheel")
    x = res.wheel_x[:, 0] - sc.joint_centre
    over_gap = np.abs(x) < sc.joint.gap / 2 - 3e-3  # the wheel's centre over the gap, > 3 mm from both ends
    assert over_gap.sum() >= 3
    assert np.all(np.isnan(ru[over_gap, 0])) and not np.any(ru[:, 0] == 0.0)
    _, per_rail = read_scalars(path, "/series/contact_by_rail")  # [upper, lower]
    assert np.all(np.isnan(per_rail[x > sc.joint.gap, 0]))  # the upper rail, once the wheel is on the lower one
    assert np.all(np.isnan(per_rail[x < -sc.joint.gap, 1]))  # the lower rail before the wheel reaches it
    assert not np.any(per_rail == 0.0)


def test_every_row_carries_the_wheel_position(jointed):
    _, path, res = jointed
    for e in ("/series/contact_force", "/series/rail_u_under_wheel", "/wheels/0/force"):
        comp = "Arrows3D:vectors" if e.endswith("force") and "wheels" in e else "Scalars:scalars"
        x_mm, _ = read_component(path, e, comp, index="wheel_x_mm")
        np.testing.assert_array_equal(np.sort(x_mm), np.sort(np.rint(res.wheel_x[:, 0] * 1e3)))


def test_static_load_line_peak_marker_and_force_arrow(jointed):
    _, path, res = jointed
    _, ref = read_scalars(path, "/series/static_load")
    np.testing.assert_allclose(ref[0], [(697.5 * 9.81 + 56_050.0) / 1e3, 0.0], rtol=1e-12)  # W = m g + P, and 0
    x_mm, pk = read_scalars(path, "/series/peak", index="wheel_x_mm")
    i = int(np.argmax(res.contact_force[:, 0]))
    assert pk[0, 0] == pytest.approx(res.contact_force[i, 0] / 1e3, rel=1e-12) and pk[0, 0] > 100
    assert x_mm[0] == round(res.wheel_x[i, 0] * 1e3)
    _, text = read_component(path, "/events", "TextLog:text")
    assert any(t[0].startswith(f"peak: wheel 0 contact force {res.contact_force[i, 0] / 1e3:.2f} kN")
               for t in text.to_pylist())
    steps, vec = read_component(path, "/wheels/0/force", "Arrows3D:vectors")
    v = np.asarray(vec.flatten().flatten()).reshape(len(steps), 3)
    np.testing.assert_allclose(-v[:, 2], res.contact_force[steps, 0] * 1e-3 * ARROW_M_PER_KN, rtol=1e-5, atol=1e-6)


def test_one_colour_per_quantity():
    quantities = [C.CONTACT_FORCE, C.FORCE_UPPER, C.FORCE_LOWER, C.RAIL, C.WHEEL, C.REFERENCE, C.PAD, C.SUPPORT]
    assert len(set(quantities)) == len(quantities)
    assert len(set(C.RUNS)) == len(C.RUNS) and not set(C.RUNS) & set(quantities)

    def distance(a, b):
        return float(np.linalg.norm(np.subtract(a, b)))

    # runs share plots with the forces, the rail, the wheel and the reference lines: keep them apart
    assert min(distance(r, q) for r in C.RUNS for q in quantities[:6]) > 60
    # nor may a run look like the sleepers (their markers on the plots against x), the exact receptance or the
    # receptance's frequency marks, which share views with the runs
    assert min(distance(r, q) for r in C.RUNS for q in (C.SLEEPER, C.MARKER_SLEEPER, C.EXACT, C.FREQUENCY_MARK)) > 60


def test_joint_series_use_the_quantity_colours(jointed):
    _, path, _ = jointed
    _, col = read_component(path, "/series/contact_by_rail", "SeriesLines:colors", index=None)
    _, tot = read_component(path, "/series/contact_force", "SeriesLines:colors", index=None)

    def rgb(packed):
        return tuple((int(packed) >> s) & 0xFF for s in (24, 16, 8))

    assert [rgb(c) for c in col.to_pylist()[-1]] == [C.FORCE_UPPER, C.FORCE_LOWER]
    assert rgb(tot.to_pylist()[-1][0]) == C.CONTACT_FORCE


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    rr.set_strict_mode(True)
    base = koro_table1().replace(run=RunControl(duration=0.05, end_position=None))
    runs = plan(base, ("tim7-hat", "tim7"), (3,), None, 6)
    path = tmp_path_factory.mktemp("cmp") / "cmp.rrd"
    out = record_compare(runs, path)
    rr.set_strict_mode(False)
    return base, path, out


def test_compare_holds_the_lesson(compared):
    base, path, out = compared
    _, text = read_component(path, "/lesson/text", "TextDocument:text", index=None)
    lesson = text.to_pylist()[-1][0]
    assert "slope jump" in lesson and "e3" in lesson and "hat" in lesson
    _, rms = read_component(path, "/lesson/rms", "TextDocument:text", index=None)
    table = rms.to_pylist()[-1][0]
    for r in out.runs:
        if r.reference:
            assert f"| {r.label} | {r.reference} |" in table and f"{r.rms_diff / 1e3:.3f}" in table
    x0 = base.wheels.positions[0]
    x1 = x0 + base.wheels.speed * base.duration
    sx = base.track.sleeper_positions
    x_mm, _ = read_scalars(path, "/lesson/sleepers", index="wheel_x_mm")
    np.testing.assert_array_equal(x_mm, np.rint(sx[(sx >= x0) & (sx <= x1)] * 1e3))
    x_mm, _ = read_scalars(path, "/lesson/elements_e3", index="wheel_x_mm")
    q = (x_mm * 1e-3 - sx[0]) / (base.track.span / 3)  # in element lengths from the first sleeper
    assert len(q) >= 4 and np.all(np.abs(q - np.rint(q)) < 1e-2)  # on element boundaries (mm rounding)
    assert np.all(np.rint(q) % 3 != 0)  # and none on a sleeper


def test_bar_view_holds_the_railpad_and_support_forces_against_x(jointed):
    _, path, res = jointed
    ns = len(res.sleeper_x)
    for name, colour in (("pad_force", C.PAD), ("support_force", C.SUPPORT)):
        steps, v = read_component(path, f"/bars/{name}", "BarChart:values")
        np.testing.assert_array_equal(steps, res.step[res.step % 4 == 0])  # with the 3D geometry
        bars = np.array([t[0]["buffer"] for t in v.to_pylist()])
        np.testing.assert_allclose(bars * 1e3, getattr(res, name)[steps], rtol=1e-12, atol=1e-9)
        # where the bars stand, how wide and in which colour: static (logged once; they never change)
        _, x = read_component(path, f"/bars/{name}", "BarChart:abscissa", index=None)
        np.testing.assert_allclose(x.to_pylist()[0][0]["buffer"], res.sleeper_x, atol=0.03)  # beside each sleeper
        _, w = read_component(path, f"/bars/{name}", "BarChart:widths", index=None)
        np.testing.assert_allclose(w.to_pylist()[0], np.full(ns, 0.06), rtol=1e-6)
        _, c = read_component(path, f"/bars/{name}", "BarChart:color", index=None)
        assert c.to_pylist()[0] == [(colour[0] << 24) | (colour[1] << 16) | (colour[2] << 8) | 0xFF]
        for comp in ("BarChart:abscissa", "BarChart:widths", "BarChart:color"):  # never logged per row
            assert len(read_component(path, f"/bars/{name}", comp)[0]) == 0


def test_force_arrow_label_and_contact_point_at_every_row(jointed):
    _, path, res = jointed
    steps, labels = read_component(path, "/wheels/0/force", "Arrows3D:labels")
    np.testing.assert_array_equal(steps, res.step)
    f = res.contact_force[steps, 0]
    assert np.all(np.isfinite(f))
    assert [t[0] for t in labels.to_pylist()] == [f"P = {v / 1e3:.1f} kN" for v in f]
    steps, pos = read_component(path, "/wheels/0/contact_point", "Points3D:positions")
    np.testing.assert_array_equal(steps, res.step[res.step % 4 == 0])
    p = np.asarray(pos.flatten().flatten()).reshape(len(steps), 3)
    np.testing.assert_allclose(p[:, 0], res.wheel_x[steps, 0], atol=1e-6)
    # z = -e u of the contact: the rail under the wheel where there is one, else the wheel's lowest point less
    # the compression (over the gap)
    ru, wu, d = res.rail_u_under_wheel[steps, 0], res.wheel_u[steps, 0], res.compression[steps, 0]
    u = np.where(np.isfinite(ru), ru, wu - np.where(np.isfinite(d), np.maximum(d, 0.0), 0.0))
    np.testing.assert_allclose(p[:, 2], -DEFAULT_EXAGGERATION * u, atol=2e-6)


def test_compare_plots_against_x_name_their_units(compared):
    from conftest import assert_position_axes_have_units

    assert_position_axes_have_units(compared[1], "/lesson/text")


def test_compare_3d_tabs_follow_their_own_wheel(compared):
    """A comparison opens paused at the start: each 3D tab's camera tracks its run's wheel (the invisible frame
    around it), so the wheel is in view, not the middle of the track."""
    from trackviz.readback import blueprint_view_property

    _, path, out = compared
    tracked = blueprint_view_property(path, "EyeControls3D:tracking_entity")
    assert {n: tracked.get(n) for n in tracked if n.startswith("3D ")} == {
        f"3D {r.label}": f"/runs/{r.label}/wheels/0/body/camera_frame" for r in out.runs}
    assert set(entity_paths(path)) >= set(tracked.values())  # the frames are there to follow
    # near: a tab is a low strip of the page; the camera within 3 m of the wheel (a run's 3D view: 6.3 m)
    eye = blueprint_view_property(path, "EyeControls3D:position")
    target = blueprint_view_property(path, "EyeControls3D:look_target")
    for name in tracked:
        assert 1.0 < float(np.linalg.norm(np.subtract(eye[name], target[name]))) < 3.0, name



def test_series_in_no_view_are_sent_at_the_geometry_rows_and_say_so(jointed):
    """What a view shows keeps every recorded row (peaks survive); a per-sleeper or per-wheel series that no view
    of the layout shows is sent at the 3D geometry's rows only (the viewer takes in every row of a file), holds
    the solver's values there, and its names say "1 row in 4"."""
    from trackviz.recorder import SPARSE_SERIES

    _, path, res = jointed
    shown = {q for qs in blueprint_view_contents(path).values() for q in qs}
    every = 4  # the fixture's geometry_every
    geometry_rows = res.step[res.step % every == 0]
    for name in ("contact_force", "wheel_u", "rail_u_under_wheel", "pad_force", *SPARSE_SERIES):
        entity = f"/series/{name}"
        steps, _ = read_scalars(path, entity)
        if name == "pad_force":  # (each block's extremes: tests/test_recording.py)
            assert entity in shown and set(geometry_rows) <= set(steps) and len(steps) < len(res.step)
        elif name in SPARSE_SERIES:
            assert entity not in shown
            np.testing.assert_array_equal(steps, geometry_rows)
            assert all(n.endswith(f", 1 row in {every} [{n.rsplit('[', 1)[1]}") for n in static_names(path, entity))
        else:
            assert entity in shown
            np.testing.assert_array_equal(steps, res.step)
    _, sup = read_scalars(path, "/series/support_force")
    np.testing.assert_allclose(sup * 1e3, res.support_force[res.step % every == 0], rtol=1e-12)


def test_rigid_supports_log_the_sleepers_and_supports_once(compared):
    """koro-table1's supports are rigid (k = ∞): its sleepers never move (u_s ≡ 0), so the supports' springs and
    the sleepers are static scene geometry, at rest, with no rows on the timelines."""
    from trackviz.entities import GROUND_Z, SLEEPER_HALF, SLEEPER_Z

    base, path, out = compared
    assert np.all(np.isinf(base.track.support_stiffness_array()))
    assert all(np.all(r.result.sleeper_u == 0.0) for r in out.runs)  # the premise, from the solver
    run = f"/runs/{out.runs[0].label}"
    steps, _ = read_component(path, f"{run}/track/supports", "LineStrips3D:strips")
    assert len(steps) == 0
    _, strips = read_component(path, f"{run}/track/supports", "LineStrips3D:strips", index=None)
    springs = [np.asarray(s) for s in strips.to_pylist()[-1]]
    assert len(springs) == base.track.n_sleepers
    for sx, spring in zip(base.track.sleeper_positions, springs, strict=True):
        assert spring[0][2] == pytest.approx(SLEEPER_Z - SLEEPER_HALF[2]) and spring[-1][2] == pytest.approx(GROUND_Z)
        assert spring[0][0] == pytest.approx(sx)
    steps, _ = read_component(path, f"{run}/track/sleepers", "Boxes3D:centers")
    assert len(steps) == 0
    steps, _ = read_component(path, f"{run}/track/railpads", "LineStrips3D:strips")  # the pads still move
    assert len(steps) > 0
