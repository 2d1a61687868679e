"""The panel's receptance chart, in-process (handles set from Python, no browser): what it shows is the
solver's receptance of the current track, it is recomputed only when the track changes, and its uPlot
configuration is log–log with units."""

from __future__ import annotations

import time

import numpy as np
import pytest

from solver.analysis.frequency import middle_points, pinned_pinned_frequency, receptance
from solver.model.track_model import TrackModel
from trackviz.panel import Panel, PanelParams, Waits, build_scenario
from trackviz.panel import receptance_view as rv


@pytest.fixture
def panel(tmp_path):
    p = Panel(port=0, out_dir=tmp_path / "recordings", waits=Waits(debounce_s=0.05), run_at_start=False)
    p.gui_auto.value = False  # no time-domain runs: only the receptance
    yield p
    p.close()


def _settle(p: Panel, timeout: float = 60.0) -> None:
    """Wait until the last control change has reached the receptance (viser calls the input callbacks
    on its thread pool) and its computation is done."""
    t_end = time.monotonic() + timeout
    while p.receptance.requested != p.params():
        assert time.monotonic() < t_end, f"timed out after {timeout:g} s waiting for the input callback"
        time.sleep(0.01)
    assert p.receptance.wait_idle(max(0.0, t_end - time.monotonic())), "timed out waiting for the receptance"


def _shown(p: Panel) -> tuple[np.ndarray, ...]:
    return tuple(np.asarray(d) for d in p.receptance.gui_chart.data)


def test_the_chart_is_the_solvers_receptance_of_the_current_track(panel):
    _settle(panel)
    f, over, mid = _shown(panel)
    sc = build_scenario(panel.params())
    model = TrackModel(sc)
    expected = receptance(model, middle_points(model), f).magnitude  # m/N
    assert over == pytest.approx(expected[:, 0] * 1e12, rel=1e-12)  # nm/kN
    assert mid == pytest.approx(expected[:, 1] * 1e12, rel=1e-12)
    assert f[0] == rv.F_MIN and f[-1] == rv.F_MAX and np.all(np.diff(f) > 0)
    assert rv.N_FREQ <= len(f) <= rv.N_FREQ + 4
    assert np.allclose(np.diff(np.log(np.geomspace(rv.F_MIN, rv.F_MAX, rv.N_FREQ))), np.log(150) / 199)
    # the characteristic frequencies are on the grid, so the drawn peaks keep their height
    tf = panel.receptance.shown.frequencies
    assert tf.full_track in f and tf.pinned_pinned in f
    window = (f > 0.6 * tf.pinned_pinned) & (f < 1.6 * tf.pinned_pinned)
    assert mid[window].max() == mid[f == tf.pinned_pinned][0]
    text = panel.receptance.gui_info.content
    assert f"Full-track resonance **{tf.full_track:.1f} Hz**" in text
    assert f"pinned–pinned **{tf.pinned_pinned:.1f} Hz**" in text and "computed in" in text


def test_tim7_pinned_pinned_peak_is_the_closed_form_and_the_full_track_resonance_near_100_hz(panel):
    """Independent oracles: a span of the rail as a simply supported Timoshenko beam (docs/model.md §14),
    and the Table 2 track bouncing on pads and ballast (two masses: the rail's share per sleeper and the
    sleeper, springs k_s in series with k_b)."""
    panel.gui_element.value = "tim7"
    _settle(panel)
    tf = panel.receptance.shown.frequencies
    base = build_scenario(panel.params())
    f_pp = pinned_pinned_frequency(base.rail, base.track.span)
    assert tf.pinned_pinned == pytest.approx(f_pp, rel=0.01)
    t = base.track
    k = t.pad_stiffness * t.support_stiffness / (t.pad_stiffness + t.support_stiffness)
    f_sdof = np.sqrt(k / (base.rail.rhoA * t.span + t.sleeper_mass)) / (2 * np.pi)
    # the rail spreads the load over several sleepers, so the full-track mode sits a little above the
    # one-sleeper estimate, never an octave away
    assert f_sdof < tf.full_track < 1.5 * f_sdof


def test_recomputed_when_the_track_changes_and_not_for_speed_dt_or_contact(panel):
    _settle(panel)
    rec = panel.receptance
    assert len(rec.computed) == 1
    first = _shown(panel)
    panel.gui_speed.value = 120.0
    panel.gui_dt.value = 50.0
    panel.gui_contact.value = "linear"
    _settle(panel)
    assert len(rec.computed) == 1
    assert all(np.array_equal(a, b) for a, b in zip(first, _shown(panel), strict=True))

    panel.gui_elements.value = 2.0
    _settle(panel)
    assert len(rec.computed) == 2 and "2 elements per span" in rec.gui_info.content
    assert not np.array_equal(first[2], _shown(panel)[2])  # the mid-span curve depends on the mesh

    panel.gui_scenario.value = "jointed"  # with the linear contact law: not a valid jointed scenario
    _settle(panel)
    assert len(rec.computed) == 2 and "skipped, invalid input" in rec.gui_info.content
    panel.gui_contact.value = "hertz"
    _settle(panel)
    assert len(rec.computed) == 3 and "jointed track (gap 6 mm)" in rec.gui_info.content
    panel.gui_gap.value = 3.0
    _settle(panel)
    assert len(rec.computed) == 4
    panel.gui_speed.value = 60.0
    _settle(panel)
    assert len(rec.computed) == 4

    panel.gui_scenario.value = "continuous"  # seen before: from the cache
    _settle(panel)
    assert len(rec.computed) == 4 and "continuous track" in rec.gui_info.content


def test_track_key_ignores_what_the_track_model_does_not_read():
    key = rv.track_key(build_scenario(PanelParams()))
    for change in (dict(speed_kmh=200.0), dict(dt_us=20.0), dict(contact="linear")):
        assert rv.track_key(build_scenario(PanelParams(**change))) == key
    for change in (dict(elements_per_span=4), dict(element="hermite"), dict(scenario="jointed")):
        assert rv.track_key(build_scenario(PanelParams(**change))) != key
    joint = rv.track_key(build_scenario(PanelParams(scenario="jointed")))
    assert rv.track_key(build_scenario(PanelParams(scenario="jointed", gap_mm=2.0))) != joint
    assert rv.track_key(build_scenario(PanelParams(scenario="continuous", gap_mm=2.0))) == key


def test_an_invalid_scenario_is_skipped_with_a_status_and_the_chart_empties(panel):
    _settle(panel)
    panel.gui_dt.value = 1e9
    _settle(panel)
    assert "skipped, invalid input" in panel.receptance.gui_info.content
    assert "discretisation.dt" in panel.receptance.gui_info.content
    assert all(len(d) == 0 for d in _shown(panel))  # no curve of a scenario that cannot run
    panel.gui_dt.value = 62.5
    _settle(panel)
    assert len(_shown(panel)[0]) > rv.N_FREQ - 1 and len(panel.receptance.computed) == 1


def test_log_log_chart_with_units_and_its_own_colours(panel):
    _settle(panel)
    ch = panel.receptance.gui_chart
    for axis in ("x", "y"):
        assert ch.scales[axis]["distr"] == 3 and ch.scales[axis]["log"] == 10
    assert ch.scales["x"]["time"] is False and ch.scales["x"]["range"] == (rv.F_MIN, rv.F_MAX)
    lo, hi = ch.scales["y"]["range"]
    data = _shown(panel)
    assert 0 < lo < min(d.min() for d in data[1:]) and max(d.max() for d in data[1:]) < hi
    labels = [s["label"] for s in ch.series]
    assert labels[0] == "frequency [Hz]"
    assert labels[1].startswith("over a sleeper, x = ") and labels[1].endswith(" m [nm/kN]")
    assert labels[2].startswith("mid-span, x = ") and labels[2].endswith(" m [nm/kN]")
    assert [a["label"] for a in ch.axes] == ["frequency [Hz]", "receptance |u/F| [nm/kN]"]
    # a colour means one thing: not a run's, a wheel's, a rail's or the contact force's
    from trackviz.entities import PALETTE
    from trackviz.joint import LOWER_RAIL, UPPER_RAIL
    from trackviz.panel.chart import CURRENT_COLOUR

    taken = {"#{:02x}{:02x}{:02x}".format(*c) for c in (*PALETTE, UPPER_RAIL, LOWER_RAIL)} | {CURRENT_COLOUR}
    strokes = [ch.series[1]["stroke"], ch.series[2]["stroke"]]
    assert len(set(strokes)) == 2 and not set(strokes) & taken
