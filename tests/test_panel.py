"""The viser panel in-process: set the GUI handles from Python, wait for the worker, read the run's
recording back. No browser, no live viewer (tests/test_panel_browser.py has both)."""

from __future__ import annotations

import itertools
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from solver import RunControl, Simulation, simulate
from trackviz.panel import Panel, PanelParams, Waits, build_scenario
from trackviz.panel.chart import Curve, chart_data, scales
from trackviz.panel.layout import compare_path
from trackviz.panel.run import Blocks, concat_rows
from trackviz.panel.worker import Debouncer, LatestRunner
from trackviz.readback import entity_paths, properties, read_scalars, scenario_dict


@pytest.fixture
def panel(tmp_path):
    p = Panel(port=0, out_dir=tmp_path / "recordings", waits=Waits(debounce_s=0.05), run_at_start=False)
    yield p
    p.close()


def _finished(p: Panel):
    return [r for r in p.runs if r.status == "finished"]


# --- streaming ------------------------------------------------------------------------------------------
def test_blocks_pass_the_first_chunk_at_once_then_every_row_once_in_order():
    """The logger sees the first chunk as it comes (first data), then blocks of >= 100 rows, and every row of
    the run exactly once: their concatenation is the whole run kept in memory."""
    sc = build_scenario(PanelParams(speed_kmh=100.0)).replace(run=RunControl(duration=0.01, end_position=None))
    whole = simulate(sc, profile_every=4)
    logged, arrived = [], []
    blocks = Blocks(lambda c: logged.append((len(arrived), c)), rows=100)
    Simulation(sc).run(on_chunk=lambda c: (arrived.append(c), blocks(c)), chunk_rows=32, profile_every=4)
    blocks.flush()
    assert logged[0][0] == 1 and logged[0][1].n_rows == 32  # the first chunk as soon as it arrived
    assert len(logged) >= 3 and all(c.n_rows >= 100 for _, c in logged[1:-1])
    got = concat_rows([c for _, c in logged])
    np.testing.assert_array_equal(got.step, whole.step)
    for name in ("contact_force", "wheel_u", "pad_force", "sleeper_u", "rail_u"):
        np.testing.assert_array_equal(getattr(got, name), getattr(whole, name), err_msg=name)


# --- parameters ------------------------------------------------------------------------------------------
def test_params_build_both_scenarios_and_name_them():
    sc = build_scenario(PanelParams(speed_kmh=80, elements_per_span=4, element="tim7", contact="linear", dt_us=50))
    assert sc.name == "continuous_v80_tim7_e4_linear_dt50us"
    assert sc.wheels.speed == pytest.approx(80 / 3.6)
    assert sc.discretisation.elements_per_span == 4 and sc.discretisation.dt == pytest.approx(50e-6)
    assert sc.contact.law == "linear"
    js = build_scenario(PanelParams(scenario="jointed", gap_mm=3.5))
    assert js.joint.gap == pytest.approx(3.5e-3) and js.name == "jointed_v50_gap3.5_tim7-hat_e3_hertz_dt62.5us"


@pytest.mark.parametrize(("change", "word"), [
    (dict(speed_kmh=0.0), "speed"), (dict(dt_us=1e9), "discretisation.dt"), (dict(elements_per_span=0),
    "elements_per_span"), (dict(gap_mm=-1.0, scenario="jointed"), "joint.gap"), (dict(element="beam"), "element"),
    (dict(contact="glue"), "contact"), (dict(speed_kmh=float("nan")), "speed_kmh"),
])
def test_bad_params_raise_value_error_naming_the_parameter(change, word):
    with pytest.raises(ValueError, match=word):
        build_scenario(PanelParams(**change))


# --- worker and debouncer ------------------------------------------------------------------------------------
def test_latest_runner_runs_the_newest_request_and_never_overlaps():
    active, seen, overlaps = [0], [], []

    def work(req, cancel):
        active[0] += 1
        overlaps.append(active[0] > 1)
        cancel.wait(0.05)
        seen.append((req, cancel.is_set()))
        active[0] -= 1

    r = LatestRunner(work)
    for i in range(20):
        r.submit(i)
    assert r.wait_idle(5)
    r.stop()
    assert not any(overlaps)
    assert seen[-1] == (19, False)  # the last request ran to its end
    assert all(c for _, c in seen[:-1])  # every earlier one that started was cancelled


def test_latest_runner_survives_an_exception():
    errors, done = [], []

    def work(req, cancel):
        if req == "boom":
            raise RuntimeError("boom")
        done.append(req)

    r = LatestRunner(work, on_error=lambda req, err: errors.append(str(err)))
    r.submit("boom")
    assert r.wait_idle(5)
    r.submit("ok")
    assert r.wait_idle(5)
    r.stop()
    assert errors == ["boom"] and done == ["ok"]


def test_debouncer_calls_once_after_a_burst():
    """Ten triggers in a burst (well within the delay, also on a busy machine) give one call, and none
    of the superseded timers calls later: checked once every timer thread has ended."""
    calls = []
    d = Debouncer(1.0, lambda: calls.append(time.perf_counter()))
    for _ in range(10):
        d.trigger()
    assert d.wait(60)
    t_end = time.monotonic() + 60
    while any(isinstance(t, threading.Timer) and t.is_alive() for t in threading.enumerate()):
        assert time.monotonic() < t_end, "the debouncer's timers did not end"
        time.sleep(0.05)
    assert len(calls) == 1


# --- the panel -----------------------------------------------------------------------------------------------
def test_slider_change_reruns_with_the_new_values_and_the_recording_holds_them(panel):
    panel.gui_speed.value = 80.0
    panel.gui_elements.value = 4
    assert panel.wait_idle(120)
    runs = _finished(panel)
    assert len(runs) == 1, [(r.label, r.status) for r in panel.runs]
    r = runs[0]
    assert r.params == PanelParams(speed_kmh=80.0, elements_per_span=4)
    assert r.path.exists() and r.first_data_latency is not None and r.first_data_latency < r.total_latency
    props = properties(r.path)
    assert props["panel"]["speed_kmh"] == 80.0 and props["panel"]["n_elements_per_span"] == 4
    assert props["recording"]["name"] == f"#{r.number} continuous_v80_tim7-hat_e4_hertz_dt62.5us"
    assert props["result"]["status"] == "finished"
    sc = scenario_dict(r.path)
    assert sc["wheels"]["speed"] == pytest.approx(80 / 3.6) and sc["discretisation"]["elements_per_span"] == 4
    steps, force = read_scalars(r.path, "/series/contact_force")
    assert len(steps) == r.n_steps + 1 and np.array_equal(steps, np.arange(r.n_steps + 1))
    assert force.max() == pytest.approx(r.peak()[0], rel=1e-9)
    assert "finished" in panel.gui_status.content and "peak force" in panel.gui_status.content
    assert panel.gui_progress.value == 100.0
    x, f = panel.gui_chart.data[:2]
    assert len(x) > 100 and np.nanmax(f) == pytest.approx(r.peak()[0], rel=0.02)


def test_rapid_changes_end_with_exactly_one_finished_run_carrying_the_last_values(panel):
    for v, law in ((60.0, "linear"), (70.0, "hertz"), (90.0, "linear"), (110.0, "hertz"), (120.0, "linear")):
        panel.gui_speed.value = v
        panel.gui_contact.value = law
        time.sleep(0.08)  # some of these runs start and are cancelled by the next change
    assert panel.wait_idle(120)
    statuses = [r.status for r in panel.runs]
    assert statuses.count("finished") == 1 and statuses[-1] == "finished", statuses
    assert set(statuses[:-1]) <= {"cancelled"}
    last = panel.runs[-1]
    assert last.params == PanelParams(speed_kmh=120.0, contact="linear")
    assert properties(last.path)["panel"]["speed_kmh"] == 120.0
    for r in panel.runs[:-1]:  # cancelled runs still leave complete recordings
        assert properties(r.path)["result"]["status"] == "cancelled"


def test_run_button_runs_at_once_and_two_tabs_cannot_corrupt_a_run(panel):
    """Two "tabs" (threads, as viser's thread pool would call them) change different controls
    and press Run concurrently: runs never overlap and every run's recording holds exactly the
    values of its own snapshot."""
    def tab_a():
        for v in (60.0, 80.0, 100.0, 140.0):
            panel.gui_speed.value = v
            panel.gui_run.value = True  # a click
            time.sleep(0.03)

    def tab_b():
        for n in (2, 4, 5, 3):
            panel.gui_elements.value = n
            time.sleep(0.04)

    threads = [threading.Thread(target=tab_a), threading.Thread(target=tab_b)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert panel.wait_idle(120)
    runs = [r for r in panel.runs if r.path is not None]
    assert runs and panel.runs[-1].status == "finished"
    assert panel.runs[-1].params == PanelParams(speed_kmh=140.0, elements_per_span=3)
    spans = sorted((r.started_at, r.finished_at) for r in panel.runs)
    assert all(a_end <= b_start for (_, a_end), (b_start, _) in itertools.pairwise(spans))
    for r in runs:
        p = properties(r.path)
        assert p["panel"]["speed_kmh"] == r.params.speed_kmh
        assert p["panel"]["n_elements_per_span"] == r.params.elements_per_span
        sc = json.loads(p["scenario"]["json"])
        assert sc["wheels"]["speed"] == pytest.approx(r.params.speed_kmh / 3.6)
        assert sc["discretisation"]["elements_per_span"] == r.params.elements_per_span
        steps, _ = read_scalars(r.path, "/series/contact_force")
        assert p["result"]["status"] == r.status
        if r.status == "finished":
            assert len(steps) == r.n_steps + 1


def test_bad_value_goes_to_the_status_line_and_the_server_keeps_running(panel):
    panel.gui_dt.value = 1e9
    assert panel.wait_idle(120)
    assert panel.runs[-1].status == "invalid"
    assert "invalid input" in panel.gui_status.content and "discretisation.dt" in panel.gui_status.content
    with urllib.request.urlopen(panel.url, timeout=5) as resp:
        assert resp.status == 200
    panel.gui_dt.value = 62.5
    assert panel.wait_idle(120)
    assert panel.runs[-1].status == "finished"


def test_a_solver_failure_goes_to_the_status_line(panel, monkeypatch):
    import trackviz.panel.run as run_mod

    class Broken:
        def __init__(self, sc):
            raise np.linalg.LinAlgError("matrix is not positive definite")

    monkeypatch.setattr(run_mod, "Simulation", Broken)
    panel.run_now()
    assert panel.wait_idle(120)
    assert panel.runs[-1].status == "failed"
    assert "failed" in panel.gui_status.content and "positive definite" in panel.gui_status.content


def test_a_run_warning_goes_to_the_status_line(panel, monkeypatch):
    import trackviz.panel.run as run_mod

    real = run_mod.Simulation

    class Warned(real):
        def run(self, **kwargs):
            res = super().run(**kwargs)
            res.extra["warnings"] = ["implausible for a railway track: check the units"]
            return res

    monkeypatch.setattr(run_mod, "Simulation", Warned)
    panel.run_now()
    assert panel.wait_idle(120)
    assert panel.runs[-1].status == "finished"
    assert "**warning:** implausible" in panel.gui_status.content


def test_save_current_run(panel):
    with pytest.raises(ValueError, match="no complete run"):
        panel.save_current()
    panel.run_now()
    assert panel.wait_idle(120)
    p = panel.save_current()
    assert p == panel.out_dir / "continuous_v50_tim7-hat_e3_hertz_dt62.5us.rrd"
    assert properties(p)["panel"]["speed_kmh"] == 50.0
    panel.gui_save_name.value = "../evil"
    panel.gui_save.value = True
    assert "not saved" in panel.gui_save_status.content
    panel.gui_save_name.value = "my-run.rrd"
    panel.gui_save.value = True
    assert (panel.out_dir / "my-run.rrd").exists() and "saved" in panel.gui_save_status.content
    assert not list(panel.out_dir.glob(".*partial*"))


def _after_new_run(panel, n_before: int, timeout: float = 120.0):
    """The run started after ``n_before`` runs, once it is done (a slider's callback may be delivered
    a moment after the value is set)."""
    t_end = time.monotonic() + timeout
    while len(panel.runs) <= n_before and time.monotonic() < t_end:
        time.sleep(0.01)
    assert panel.wait_idle(timeout)
    return panel.runs[-1]


def test_compare_keeps_previous_runs_in_the_chart_and_the_recording(panel):
    panel.run_now()
    assert panel.wait_idle(120)
    first = panel.runs[-1]
    assert first.status == "finished", (first.status, first.message)
    panel.gui_compare.value = True
    assert len(panel.gui_chart.data) == 3  # x, the current run (not drawn twice), the static load
    n = len(panel.runs)
    panel.gui_speed.value = 100.0
    second = _after_new_run(panel, n)
    assert second.kept == (first.label,)
    assert compare_path(first.label) in entity_paths(second.path)
    _, kept_force = read_scalars(second.path, compare_path(first.label), index="sim_time")
    assert kept_force.max() == pytest.approx(first.peak()[0], rel=1e-9)
    assert len(panel.gui_chart.data) == 4 and [s["label"] for s in panel.gui_chart.series[1:]] == [
        second.label, first.label, "static wheel load W [kN]"]
    panel.gui_compare.value = False
    assert len(panel.gui_chart.data) == 3


def test_jointed_run(panel):
    panel.gui_scenario.value = "jointed"
    assert not panel.gui_gap.disabled
    panel.gui_speed.value = 150.0
    panel.gui_gap.value = 3.0
    assert panel.wait_idle(60)
    r = panel.runs[-1]
    assert r.status == "finished" and r.name == "jointed_v150_gap3_tim7-hat_e3_hertz_dt62.5us"
    props = properties(r.path)
    assert props["panel"]["gap_mm"] == 3.0 and props["joint"]["gap_mm"] == pytest.approx(3.0)
    paths = entity_paths(r.path)  # the joint's own entities, as for `trackviz run`
    assert "/track/joint/bar" in paths and "/series/contact_by_rail" in paths


def test_chart_data_resamples_runs_onto_one_grid():
    a = Curve("a", np.linspace(1, 5, 50), np.linspace(0, 1, 50), np.full(50, 60.0))
    b = Curve("b", np.linspace(3, 9, 30), np.linspace(0, 1, 30), np.full(30, 70.0))
    x, fa, fb = chart_data(a, [b], points=200)
    assert x[0] == 1 and x[-1] == 9 and len(x) == 50
    assert np.isnan(fa[x > 5.01]).all() and np.isnan(fb[x < 2.99]).all()
    lo, hi = scales((x, fa, fb))["y"]["range"]
    assert lo < 60 < 70 < hi


def test_chart_keeps_a_one_step_peak_and_a_loss_of_contact_when_zoomed_out():
    """10 000 samples onto 200 positions: the one-sample spike and the one-sample drop to zero are
    drawn at their true heights and places, not averaged away by the resampling."""
    n = 10_000
    x = np.linspace(0.0, 10.0, n)
    f = 60.0 + np.sin(x)
    f[3_333], f[7_777] = 145.0, 0.0
    f[5_000] = np.nan  # a row without a value stays absent, it does not pull the bin down
    x_c, f_c = chart_data(Curve("a", x, x / 10.0, f), points=200)
    assert len(x_c) == 200
    assert np.nanmax(f_c) == 145.0 and np.nanmin(f_c) == 0.0
    assert abs(x_c[np.nanargmax(f_c)] - x[3_333]) < 10.0 / 100 and abs(x_c[np.nanargmin(f_c)] - x[7_777]) < 10.0 / 100
    inner = np.isfinite(f_c)
    assert inner.all() and np.all(f_c[f_c > 1.0] >= 59.0)  # between the extremes: the curve's own range


# --- the command ---------------------------------------------------------------------------------------------
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_port(port: int, timeout: float = 60.0) -> None:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.1)
    raise AssertionError(f"nothing listens on 127.0.0.1:{port}")


def test_trackviz_serve_binds_loopback_and_stops_on_sigterm(tmp_path):
    port, web, grpc = _free_port(), _free_port(), _free_port()
    exe = Path(sys.executable).parent / "trackviz"
    proc = subprocess.Popen([str(exe), "serve", "--port", str(port), "--web-port", str(web), "--grpc-port", str(grpc),
                             "--out-dir", str(tmp_path)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stderr.readline, "")), daemon=True)
    reader.start()
    try:
        t_end = time.monotonic() + 120
        while not any("Ctrl-C to stop" in line for line in lines) and time.monotonic() < t_end:
            assert proc.poll() is None, "".join(lines)
            time.sleep(0.05)
        for p in (port, web, grpc):
            _wait_port(p)
        ss = subprocess.run(["ss", "-ltnH"], capture_output=True, text=True).stdout
        for p in (port, web, grpc):
            addrs = [line.split()[3] for line in ss.splitlines() if line.split()[3].endswith(f":{p}")]
            assert addrs and all(a.startswith("127.0.0.1:") for a in addrs), (p, addrs)
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=5) as resp:
            assert resp.status == 200
        with urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=5) as resp:
            assert resp.status == 200
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=20)
        reader.join(5)
    err = "".join(lines)
    assert proc.returncode == 130, err  # stopped by a signal: 130, as every command (issue 24)
    assert f"http://127.0.0.1:{port}/" in err and f"http://127.0.0.1:{web}/?url=" in err
    with socket.socket() as s:
        assert s.connect_ex(("127.0.0.1", web)) != 0  # the viewer was stopped with the panel


# --- typed numbers -------------------------------------------------------------------------------------------
def test_a_value_may_grow_while_a_longer_one_in_range_can_follow():
    from trackviz.panel.params import BOUNDS
    from trackviz.panel.settle import decimals, may_grow

    assert (decimals(0.5), decimals(5.0), decimals(0.25)) == (1, 0, 2)
    speed, gap, dt = BOUNDS["speed_kmh"], BOUNDS["gap_mm"], BOUNDS["dt_us"]  # 10-300 km/h, 0-20 mm, 1-1000 µs
    assert may_grow(1, speed, 5) and may_grow(15, speed, 5)  # on the way to 150 (1 is out of range)
    assert not may_grow(150, speed, 5) and not may_grow(50, speed, 5)  # 1500, 500: out of range
    assert not may_grow(400, speed, 5)  # out of range and stays so: plainly invalid
    assert may_grow(1, gap, 0.5) and may_grow(14, gap, 0.5)  # 1 → 14 (10..19 in range) → 14.5 (step 0.5)
    assert not may_grow(20, gap, 0.5) and not may_grow(6.5, gap, 0.5)  # 200, 20.5 out; all the step's decimals
    assert may_grow(1, dt, 0.5) and may_grow(100, dt, 0.5)  # 1 → 10 → 100 → 1000
    assert not may_grow(1000, dt, 0.5) and not may_grow(62.5, dt, 0.5)
    assert may_grow(6.2, dt, 0.25) and not may_grow(6.25, dt, 0.25)


def _type(panel, handle, text: str, pause: float) -> None:
    """Type ``text`` into a number box as the browser sends it: the value after each key, ``pause`` s apart
    (a typist's pace: longer than the panel's debounce, shorter than its typing wait)."""
    for k in range(1, len(text) + 1):
        handle.value = float(text[:k])
        time.sleep(pause)


def test_typing_a_number_runs_once_with_the_whole_value_and_never_shows_a_partial_one(tmp_path):
    """Δt 1000 typed key by key must not first run Δt = 1, 10 or 100 µs; speed 150 must not first report
    "invalid input … got 1" or run 15 km/h."""
    with Panel(port=0, out_dir=tmp_path, waits=Waits(debounce_s=0.05, typing_s=1.5), run_at_start=False) as p:
        _type(p, p.gui_dt, "1000", pause=0.25)
        assert p.wait_idle(120)
        assert [r.params.dt_us for r in p.runs] == [1000.0], [(r.label, r.status) for r in p.runs]
        assert p.runs[-1].status == "finished"
        _type(p, p.gui_speed, "150", pause=0.25)
        assert p.wait_idle(120)
        assert [r.params.speed_kmh for r in p.runs[1:]] == [150.0], [(r.label, r.status) for r in p.runs]
        assert "invalid" not in p.gui_status.content and p.runs[-1].status == "finished"
        p.gui_speed.value = 400.0  # a complete value out of range is reported at once (after the debounce)
        assert p.wait_idle(120)
        assert p.runs[-1].status == "invalid" and "got 400" in p.gui_status.content


def test_chart_starts_at_zero_and_draws_the_static_load(panel):
    """The chart's y range starts at 0 kN (a 3 % ripple must not fill it) and holds the static-load line at
    W = m g + P of the Table 2 wheel (Koro et al. 2004: 697.5 kg, 56.05 kN)."""
    panel.run_now()
    assert panel.wait_idle(120) and panel.runs[-1].status == "finished"
    _, f, w = panel.gui_chart.data
    W = (697.5 * 9.81 + 56_050.0) / 1e3
    np.testing.assert_allclose(w, W, rtol=1e-12)
    lo, hi = panel.gui_chart.scales["y"]["range"]
    assert lo == 0.0 and hi > np.nanmax(f) > W
    labels = [s["label"] for s in panel.gui_chart.series]
    assert labels[-1] == "static wheel load W [kN]" and len(labels) == 3


def test_without_a_viewer_the_charts_fill_the_left_panel(panel, tmp_path):
    """No live viewer: the charts sit in a wide panel docked left (where the viewer would be), not under the
    controls beside an empty 3D canvas; with a viewer they stay with the controls."""
    tab = panel.gui_charts_tab
    assert panel.gui_charts_panel is not None and tab is not None
    assert panel.gui_chart._impl.parent_container_id == tab._id
    assert panel.receptance.gui_chart._impl.parent_container_id == tab._id

    class FakeViewer:
        web_url, grpc_url = "http://127.0.0.1:9/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9%2Fproxy", None

    with Panel(port=0, out_dir=tmp_path, viewer=FakeViewer(), run_at_start=False) as p:
        assert p.gui_charts_panel is None and p.gui_viewer_frame is not None
        assert p.gui_chart._impl.parent_container_id == "root"
        p.gui_speed.value = 80.0
        p.gui_speed.value = 90.0
        assert p.wait_idle(120)
        assert f"**#{p.runs[-1].number}**" in p.gui_viewer_link.content  # which run the viewer should show


def test_the_software_rendering_notice_is_closed_by_its_viser_id():
    """The id the panel closes is the one viser's page gives its "Software WebGL rendering detected" notice."""
    import viser

    from trackviz.panel.app import SOFTWARE_RENDERING_NOTICE, hide_software_rendering_notice

    src = Path(viser.__file__).parent / "client" / "src" / "BrowserWarning.tsx"
    assert f'id: "{SOFTWARE_RENDERING_NOTICE}"' in src.read_text()
    sent = []

    class Client:
        class _websock_connection:
            queue_message = staticmethod(sent.append)

    hide_software_rendering_notice(Client())
    assert [(type(m).__name__, m.uuid) for m in sent] == [("RemoveNotificationMessage", SOFTWARE_RENDERING_NOTICE)]


# --- the vehicle and the excitations (the CLI's --vehicle, --roughness, --flat, --corrugation) ----------------
def test_each_vehicle_and_excitation_control_changes_the_scenario_a_run_gets(panel):
    """Each new control reaches the scenario by the function a run calls (build_scenario of the panel's snapshot):
    the car is the koro-table2-car preset's, the excitations the values typed, in SI units."""
    from solver import PRESETS

    panel.gui_auto.value = False  # no runs here: only the scenario each snapshot gives
    plain = build_scenario(panel.params())
    assert plain.excitation == PRESETS["koro-table2"]().excitation and len(plain.wheels.positions) == 1
    panel.gui_vehicle.value = "car"
    car = build_scenario(panel.params())
    assert car.replace(name="x") == PRESETS["koro-table2-car"](speed_kmh=50.0).replace(name="x")
    panel.gui_vehicle.value = "none"
    panel.gui_rough.value = True
    panel.gui_rough_seed.value = 7.0
    panel.gui_flat.value = 1.5
    panel.gui_corr.value = 50.0
    panel.gui_corr_um.value = 20.0
    ex = build_scenario(panel.params()).excitation
    assert ex.roughness.spectrum == "iso3095" and ex.roughness.seed == 7
    assert len(ex.flats) == 1 and ex.flats[0].wheel == 0 and ex.flats[0].depth == pytest.approx(1.5e-3)
    assert ex.corrugation.wavelength == pytest.approx(0.050) and ex.corrugation.amplitude == pytest.approx(20e-6)
    panel.gui_rough.value = False  # the seed box stays, the roughness goes
    assert build_scenario(panel.params()).excitation.roughness is None
    assert panel.gui_rough_seed.disabled and not panel.gui_corr_um.disabled


def test_a_run_with_excitations_records_them(panel):
    panel.gui_rough.value = True
    panel.gui_rough_seed.value = 3.0
    panel.gui_corr.value = 40.0
    assert panel.wait_idle(180)
    r = panel.runs[-1]
    assert r.status == "finished", (r.label, r.status, r.message)
    ex = scenario_dict(r.path)["excitation"]
    assert ex["roughness"]["seed"] == 3 and ex["corrugation"]["wavelength"] == pytest.approx(0.040)
    assert properties(r.path)["panel"]["roughness_seed"] == 3 and "rough3" in r.name and "corr40" in r.name


@pytest.mark.parametrize(("change", "words"), [
    (dict(flat_mm=5.0), "flat depth (0: none) must be between 0 and 4 mm, got 5"),
    (dict(corrugation_mm=0.5), "corrugation wavelength must be 0 (none) or between 1 and 2000 mm, got 0.5"),
    (dict(corrugation_mm=3000.0), "corrugation wavelength (0: none) must be between 0 and 2000 mm"),
    (dict(corrugation_mm=50.0, corrugation_um=1e4), "corrugation amplitude must be between 0 and 1000 µm"),
    (dict(roughness_seed=-1), "roughness seed must be between 0 and"),
    (dict(roughness_seed=2.5), "roughness seed must be a whole number, got 2.5"),
    (dict(vehicle="train"), "vehicle must be one of none, bogie, half-car, car, got 'train'"),
    (dict(flat_mm=float("nan")), "flat_mm must be a finite number"),
])
def test_a_bad_vehicle_or_excitation_names_the_parameter_and_its_range(change, words):
    with pytest.raises(ValueError) as err:
        build_scenario(PanelParams(**change))
    assert words in str(err.value)


def test_a_bad_excitation_from_a_client_goes_to_the_status_line(panel):
    panel.gui_flat.value = 9.0  # past the slider's range: a websocket client can send it
    assert panel.wait_idle(60)
    assert panel.runs[-1].status == "invalid" and "flat depth" in panel.gui_status.content
    assert "between 0 and 4 mm" in panel.gui_status.content


def test_the_new_number_boxes_wait_while_a_value_may_still_be_typed_on(panel):
    """Number boxes commit a complete value only (trackviz.panel.settle): 5 may become 50 mm, 1 mm of flat 1.5."""
    panel.gui_auto.value = False
    for handle, partial, whole in ((panel.gui_corr, 5.0, 1500.0), (panel.gui_flat, 1.0, 1.5),
                                   (panel.gui_corr_um, 2.0, 20.5), (panel.gui_rough_seed, 3.0, None)):
        handle.value = partial
        assert panel.settle_s(handle) == panel.typing_s, handle.label
        if whole is not None:
            handle.value = whole
            assert panel.settle_s(handle) < panel.typing_s, handle.label
