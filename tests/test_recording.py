"""Recordings read back equal the solver's results (rerun.chunk.RrdReader, strict mode)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import rerun as rr

from solver import Result, RunControl, Scenario, Simulation, koro_table2, simulate
from trackviz.events import EventDetector
from trackviz.readback import (
    blueprint_view_contents,
    blueprint_view_names,
    has_footer,
    properties,
    read_component,
    read_scalars,
    scenario_dict,
)
from trackviz.recorder import LogOptions, force_labels, is_partial, tensors_column, vectors_column
from trackviz.runner import RunHooks, record_run

RERUN = str(Path(sys.executable).with_name("rerun"))
EXAG = 250.0
DT = 1 / 16000
V = 50 / 3.6  # koro-table2 speed [m/s]
SPAN, OVERHANG, N_SLEEPERS = 0.58, 0.29, 21  # koro-table2 track (paper Table 2)


@pytest.fixture(autouse=True)
def strict():
    rr.set_strict_mode(True)
    yield
    rr.set_strict_mode(False)


def flat(arr, depth: int, width: int) -> np.ndarray:
    """Row-major values of a nested arrow list array, reshaped to (rows, -1, width)."""
    rows = len(arr)
    for _ in range(depth):
        arr = arr.flatten()
    return np.asarray(arr).reshape(rows, -1, width)


def short(duration: float = 0.05, **run) -> Scenario:
    return koro_table2().replace(run=RunControl(duration=duration, end_position=None, **run))


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> tuple[Scenario, Path, Result]:
    """0.05 s of koro-table2 recorded with geometry every 4th row, and an independent solver run."""
    rr.set_strict_mode(True)
    sc = short(0.05)
    path = tmp_path_factory.mktemp("rec") / "run.rrd"
    out = record_run(sc, path, options=LogOptions(exaggeration=EXAG, geometry_every=4, chunk_rows=128))
    assert out.result.status == "finished"
    rr.set_strict_mode(False)
    return sc, path, simulate(sc)


def test_contact_force_at_every_step_equals_the_solver(recorded):
    _, path, ref = recorded
    steps, F = read_scalars(path, "/series/contact_force")
    n = round(0.05 / DT) + 1  # steps 0..800
    np.testing.assert_array_equal(steps, np.arange(n))
    assert F.shape == (n, 1)
    np.testing.assert_allclose(F[:, 0] * 1e3, ref.contact_force[:, 0], rtol=1e-12)  # logged in kN


def test_timelines_step_time_and_wheel_position(recorded):
    _, path, _ = recorded
    t_ns, _ = read_scalars(path, "/series/contact_force", index="sim_time")
    n = round(0.05 / DT) + 1
    expected_ns = np.rint(np.arange(n) * DT * 1e9)
    np.testing.assert_allclose(t_ns.astype("int64"), expected_ns, atol=1)
    x_mm, _ = read_scalars(path, "/series/contact_force", index="wheel_x_mm")
    x0 = OVERHANG + 3 * SPAN  # the wheel starts over sleeper 3
    np.testing.assert_array_equal(np.sort(x_mm), np.rint((x0 + V * np.arange(n) * DT) * 1e3))


def test_direct_arrow_columns_equal_reruns_own_conversions():
    """The columns the logger builds itself hold the same arrow data as rerun's archetype helpers."""
    rng = np.random.default_rng(1)
    v = rng.normal(size=(5, 7))
    ours = tensors_column(v, rr.BarChart.descriptor_values()).as_arrow_array()
    rows = [rr.BarChart(v[k]).values.as_arrow_array() for k in range(len(v))]  # one chart a row
    assert ours.flatten().equals(pa.concat_arrays(rows))
    pts = rng.normal(size=(12, 3))
    ours = vectors_column(pts, rr.Points3D.descriptor_positions(), per_row=4).as_arrow_array()
    (theirs,) = rr.Points3D.columns(positions=pts).partition([4, 4, 4])
    assert ours.equals(theirs.as_arrow_array())
    pts2 = rng.normal(size=(6, 2))
    ours = vectors_column(pts2, rr.Points2D.descriptor_positions()).as_arrow_array()
    (theirs,) = rr.Points2D.columns(positions=pts2)
    assert ours.equals(theirs.as_arrow_array())


def test_force_labels_read_as_the_force_to_a_tenth_of_a_kn():
    f = np.r_[np.random.default_rng(2).uniform(0.0, 300.0, 2000), 0.0, 62.5, 149.96, 1e-9]  # contact: F >= 0
    assert force_labels(f).to_pylist() == [f"P = {x:.1f} kN" for x in f]
    assert force_labels(np.array([np.nan])).to_pylist() == ["P = nan kN"]


def test_sleeper_boxes_move_with_the_solver_displacements(recorded):
    _, path, ref = recorded
    steps, centres = read_component(path, "/track/sleepers", "Boxes3D:centers")
    np.testing.assert_array_equal(steps, np.arange(0, 801, 4))  # every 4th recorded row
    c = flat(centres, 2, 3)  # (rows, 21, 3)
    assert c.shape == (len(steps), N_SLEEPERS, 3)
    np.testing.assert_allclose(c[0, :, 0], OVERHANG + SPAN * np.arange(N_SLEEPERS), atol=1e-6)
    # z-up scene, u down: a sleeper at rest sits at z = -0.30 m and moves to -0.30 - EXAG * u
    np.testing.assert_allclose(c[:, :, 2] + 0.30, -EXAG * ref.sleeper_u[steps], atol=2e-6)
    assert np.max(np.abs(ref.sleeper_u)) > 1e-4  # the check is not vacuous: sleepers move > 0.1 mm


def test_rail_strip_is_the_exaggerated_deflection(recorded):
    _, path, ref = recorded
    steps, strips = read_component(path, "/track/rail", "LineStrips3D:strips")
    pts = flat(strips, 3, 3)
    np.testing.assert_allclose(pts[:, :, 0], np.broadcast_to(ref.x_grid, pts[:, :, 0].shape), atol=1e-5)
    np.testing.assert_allclose(pts[:, :, 2], -EXAG * ref.rail_u[steps], atol=2e-6)
    _, wheel = read_component(path, "/wheels/0/body", "Transform3D:translation")
    tr = flat(wheel, 2, 3)[:, 0, :]
    np.testing.assert_allclose(tr[:, 0], ref.wheel_x[steps, 0], atol=1e-6)


def railpad_envelope(step: np.ndarray, pad: np.ndarray, every: int) -> tuple[list[int], np.ndarray]:
    """The railpad-force plot's rows written out by hand: for each block of ``every`` steps (cut where
    step % every == 0), its largest value per railpad at its first step, its smallest at its middle step."""
    starts = [i for i in range(len(step)) if i == 0 or step[i] % every == 0]
    at, rows = [], []
    for a, b in zip(starts, [*starts[1:], len(step)], strict=True):
        at += [int(step[a])] if b - a == 1 else [int(step[a]), int(step[a + (b - a) // 2])]
        rows += [pad[a:b].max(axis=0)] if b - a == 1 else [pad[a:b].max(axis=0), pad[a:b].min(axis=0)]
    return at, np.array(rows)


def test_other_series_in_display_units(recorded):
    """The railpad forces [kN] are each block's extremes (a quarter of the rows here): every railpad's largest
    and smallest force of the run are there, at the step of their block."""
    _, path, ref = recorded
    steps, pad = read_scalars(path, "/series/pad_force")
    at, expected = railpad_envelope(ref.step, ref.pad_force, every=4)
    np.testing.assert_array_equal(steps, at)
    np.testing.assert_allclose(pad * 1e3, expected, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(pad.max(axis=0) * 1e3, ref.pad_force.max(axis=0), rtol=1e-12)  # peaks survive
    np.testing.assert_allclose(pad.min(axis=0) * 1e3, ref.pad_force.min(axis=0), rtol=1e-12, atol=1e-9)
    assert len(steps) < 0.6 * len(ref.step)
    _, names = read_component(path, "/series/pad_force", "SeriesLines:names", index=None)
    names = names.to_pylist()[-1]
    assert all(n.endswith(", max and min of each 4 rows [kN]") for n in names), names[:2]
    _, wu = read_scalars(path, "/series/wheel_u")
    np.testing.assert_allclose(-wu * 1e-3, ref.wheel_u, rtol=1e-12)  # plotted as −u (up +)


def test_displacement_plot_draws_down_as_down_with_a_zero_line(recorded):
    """The solver's u is down +; the plot's y axis points up, so the plot holds −u: the rail pressed down by the
    static load (u > 0 under the wheel) is below the 0 mm line, on the same side as the 3D rail under the wheel."""
    _, path, ref = recorded
    _, ru = read_scalars(path, "/series/rail_u_under_wheel")
    assert np.all(ref.rail_u_under_wheel[:, 0] > 0)  # a loaded rail is pushed down
    assert np.all(ru[:, 0] < 0)  # ... and drawn below 0
    g_steps, strips = read_component(path, "/track/rail", "LineStrips3D:strips")
    pts = flat(strips, 3, 3)
    z_under = np.array([np.interp(ref.wheel_x[s, 0], p[:, 0], p[:, 2]) for s, p in zip(g_steps, pts, strict=True)])
    assert np.all(z_under < 0)  # the 3D rail under the wheel is below its rest line too
    _, rest = read_scalars(path, "/series/at_rest")
    assert rest.size and np.all(rest == 0.0)
    views = blueprint_view_contents(path)
    (name,) = [n for n in views if n.startswith("Wheel and rail under the wheel")]
    assert "/series/at_rest" in views[name] and "down +" not in name and "−u" in name


def test_blueprint_properties_and_verify(recorded):
    sc, path, _ = recorded
    views = blueprint_view_names(path)
    assert any(v.startswith("Contact force [kN]") for v in views) and "Events" in views
    assert any(v.startswith("Track 3D (vertical × 250") for v in views)
    props = properties(path)
    assert props["recording"]["name"] == "koro-table2"
    assert props["trackviz"]["exaggeration"] == EXAG
    assert props["trackviz"]["geometry_every"] == 4
    assert json.loads(props["scenario/discretisation"]["element"]) == "tim7-hat"
    assert json.loads(props["scenario/track"]["n_sleepers"]) == N_SLEEPERS
    assert props["result"]["status"] == "finished"
    assert Scenario.from_dict(scenario_dict(path)) == sc  # the file says how it was made
    assert has_footer(path)
    r = subprocess.run([RERUN, "rrd", "verify", str(path)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_events_sleeper_passage_at_the_right_step(recorded):
    _, path, _ = recorded
    steps, text = read_component(path, "/events", "TextLog:text")
    texts = [t[0] for t in text.to_pylist()]
    x4 = OVERHANG + 4 * SPAN
    k = math.ceil((x4 - (OVERHANG + 3 * SPAN)) / (V * DT) - 1e-9)  # first step with the wheel past sleeper 4
    passes = [(s, t) for s, t in zip(steps, texts, strict=True) if "passes sleeper" in t]
    assert passes == [(k, "wheel 0 passes sleeper 4 (x = 2.610 m)")]
    assert texts[0].startswith("start: koro-table2") and texts[-1] == "run finished"


def _fake_chunk(compression: list[float], x: list[float]) -> Result:
    sx = np.array([1.0, 2.0, 3.0])
    sc = koro_table2()
    res = Result.allocate(sc, np.linspace(0, 4, 5), sx, len(compression))
    res.step[:] = np.arange(len(compression))
    res.compression[:, 0] = compression
    res.wheel_x[:, 0] = x
    return res


def test_event_detector_contact_lost_and_back_across_chunks():
    full = _fake_chunk([1e-5, 1e-5, -1e-6, -1e-6, 2e-6, 3e-6], [1.5, 1.6, 1.7, 2.1, 2.2, 3.4])
    det = EventDetector(np.array([1.0, 2.0, 3.0]))
    evs = det.feed(full.rows(0, 3)) + det.feed(full.rows(3, 6))  # boundary between steps 2 and 3
    got = [(e.step, e.text, e.level) for e in evs]
    assert got == [
        (2, "wheel 0: contact lost", "WARN"),
        (3, "wheel 0 passes sleeper 1 (x = 2.000 m)", "INFO"),
        (4, "wheel 0: contact re-established", "INFO"),
        (5, "wheel 0 passes sleeper 2 (x = 3.000 m)", "INFO"),
    ]


def test_cancelled_run_leaves_a_complete_file_under_the_final_name(tmp_path):
    sc = short(0.1)
    path = tmp_path / "cancelled.rrd"
    cancel = threading.Event()
    seen = []

    def progress(step: int) -> None:
        seen.append(step)
        cancel.set()  # stop after the first chunk

    out = record_run(sc, path, options=LogOptions(chunk_rows=64), hooks=RunHooks(cancel, progress))
    assert out.result.status == "cancelled"
    assert path.is_file() and not any(is_partial(q) for q in path.parent.iterdir())
    assert list(tmp_path.iterdir()) == [path]
    assert has_footer(path)
    steps, F = read_scalars(path, "/series/contact_force")
    assert 64 <= len(steps) < round(0.1 / DT) + 1  # some rows, not all
    np.testing.assert_allclose(F[:, 0] * 1e3, simulate(sc).contact_force[: len(steps), 0], rtol=1e-12)
    assert properties(path)["result"]["status"] == "cancelled"
    assert subprocess.run([RERUN, "rrd", "verify", str(path)], capture_output=True).returncode == 0


def test_keyboard_interrupt_inside_the_run_still_writes_the_footer(tmp_path):
    path = tmp_path / "interrupted.rrd"

    def progress(step: int) -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        record_run(short(0.05), path, options=LogOptions(chunk_rows=64), hooks=RunHooks(on_progress=progress))
    assert path.is_file() and not any(is_partial(q) for q in path.parent.iterdir())
    assert has_footer(path)
    assert properties(path)["result"]["status"] == "interrupted"
    assert len(read_scalars(path, "/series/contact_force")[0]) >= 64


def test_properties_are_json_decodable_for_sequences(tmp_path):
    sc = short(0.005)
    sc = sc.replace(track=sc.track.__class__(**{**sc.track.__dict__, "pad_stiffness": tuple([70e6] * N_SLEEPERS)}))
    path = tmp_path / "seq.rrd"
    record_run(sc, path)
    assert json.loads(properties(path)["scenario/track"]["pad_stiffness"]) == [70e6] * N_SLEEPERS


def test_rail_coloured_by_deflection_is_reddest_under_the_wheel(tmp_path):
    sc = short(0.01)
    path = tmp_path / "colour.rrd"
    record_run(sc, path, options=LogOptions(colour_by="deflection", geometry_every=16))
    ref = simulate(sc)
    steps, colours = read_component(path, "/track/rail", "LineStrips3D:colors")
    np.testing.assert_array_equal(steps, np.arange(0, 161, 16))
    c = np.asarray(colours.flatten()).reshape(len(steps), -1)  # one colour per segment
    assert c.shape[1] == len(ref.x_grid) - 1
    red = (c >> 24) & 0xFF
    for row, step in enumerate(steps):
        seg = int(np.argmin(np.abs(0.5 * (ref.x_grid[1:] + ref.x_grid[:-1]) - ref.wheel_x[step, 0])))
        assert red[row].max() - red[row, seg] <= 8  # the segment under the wheel is (nearly) the reddest
    props = properties(path)
    assert props["rail_colour"]["quantity"] == "deflection" and props["rail_colour"]["unit"] == "mm"
    # full scale: 1.25 x the largest segment deflection of the first chunk (here: the whole run), in mm
    u = ref.rail_u[steps]
    assert props["rail_colour"]["full_scale"] == pytest.approx(1.25e3 * np.max(np.abs(0.5 * (u[:, 1:] + u[:, :-1]))),
                                                               rel=1e-9)


def test_default_recording_sends_3d_at_a_coarser_stride_and_every_scalar_row(tmp_path):
    """What makes a file slow to open is its 3D strips (rail, railpads, supports: most of its bytes): by default
    they go at one row in 16, while the plotted histories and the force arrow keep every row, so no peak is
    lost."""
    sc = short(0.03)
    path = tmp_path / "d.rrd"
    res = record_run(sc, path).result
    steps, force = read_scalars(path, "/series/contact_force")
    np.testing.assert_array_equal(steps, res.step)
    assert np.nanmax(force) == pytest.approx(res.peak()["force"] / 1e3, rel=1e-12)
    arrow_steps, _ = read_component(path, "/wheels/0/force", "Arrows3D:vectors")
    np.testing.assert_array_equal(arrow_steps, res.step)
    rail_steps, _ = read_component(path, "/track/rail", "LineStrips3D:strips")
    assert 0 < len(rail_steps) <= math.ceil(len(res.step) / 16)
    assert np.all(np.diff(rail_steps) >= 16 * sc.run.output_every)


def test_static_scene_reaches_the_stream_before_the_first_columns(tmp_path):
    """``send_columns`` bypasses rerun's micro-batcher, ``log`` does not: without a flush after the static scene, a
    run's first rail strips and sleeper centres reached the viewer before their static colours and box sizes (the
    rail drawn in the viewer's fallback colour, with an error, until those came). In the file, as in the stream,
    every entity's static chunk comes before its first temporal one."""
    from trackviz.recorder import RecordingFile, RunLogger

    sc = short(0.01)
    path = tmp_path / "order.rrd"
    with RecordingFile(path, name="order") as rf:
        logger = RunLogger(rf.rec, sc, options=LogOptions(geometry_every=2))
        Simulation(sc).run(on_chunk=logger.on_chunk, chunk_rows=64, profile_every=2)
        rf.status = "finished"
    from rerun.chunk import RrdReader

    first: dict[str, tuple[int | None, int | None]] = {}
    for i, c in enumerate(RrdReader(str(path)).stream().to_chunks()):
        s, t = first.get(c.entity_path, (None, None))
        first[c.entity_path] = (s if s is not None or not c.is_static else i, t if t is not None or c.is_static else i)
    both = {e: st for e, st in first.items() if None not in st}
    assert {"/track/rail", "/track/sleepers", "/track/railpads", "/wheels/0/body"} <= set(both)
    late = {e: st for e, st in both.items() if st[0] > st[1]}
    assert not late, late


def test_jointed_static_scene_reaches_the_stream_before_the_first_columns(tmp_path):
    from rerun.chunk import RrdReader

    from solver.joint import JointSimulation, jointed_table2
    from trackviz.joint import JointRunLogger
    from trackviz.recorder import RecordingFile

    sc = jointed_table2(speed_kmh=100, gap_mm=6)
    b = sc.base
    sc = sc.replace(base=b.replace(run=RunControl(duration=0.005, end_position=None)))
    path = tmp_path / "order.rrd"
    with RecordingFile(path, name="order") as rf:
        logger = JointRunLogger(rf.rec, sc, options=LogOptions(geometry_every=2))
        JointSimulation(sc).run(on_chunk=logger.on_chunk, chunk_rows=32, profile_every=2)
        rf.status = "finished"
    seen_static, late = set(), []
    for c in RrdReader(str(path)).stream().to_chunks():
        if c.is_static:
            seen_static.add(c.entity_path)
        elif c.entity_path.startswith(("/track", "/series", "/wheels")) and c.entity_path not in seen_static:
            late.append(c.entity_path)
    assert "/series/contact_by_rail" in seen_static and not late, late


def test_a_stop_signal_at_the_end_of_a_deferred_recordings_closing_leaves_no_temporary_file(tmp_path, monkeypatch):
    """A stop signal that arrives while a deferred recording closes is held until the closing ends, then raised
    (``signals_held``). The file was then complete but not yet the caller's, and stayed as a ``.partial.rrd``
    (seen once in ``test_a_signal_while_study_writes_exits_130_and_keeps_the_earlier_set``). Now the caller's
    list holds it from its creation, and a closing that raises discards it."""
    from trackviz.atomic import discard_all
    from trackviz.recorder import RecordingFile

    def interrupted(self):
        raise KeyboardInterrupt

    monkeypatch.setattr(RecordingFile, "_compact", interrupted)
    files: list = []
    with pytest.raises(KeyboardInterrupt):
        with RecordingFile(tmp_path / "set.rrd", name="set", deferred=files) as rf:
            assert files == [rf.pending]  # the caller knows of it before anything is written
            rf.rec.log("/x", rr.Scalars(1.0))
            rf.status = "finished"
    assert not [p for p in tmp_path.iterdir() if is_partial(p)], list(tmp_path.iterdir())
    discard_all(files)  # what the caller's set does on the way out: nothing left to remove, no error
    assert list(tmp_path.iterdir()) == []
