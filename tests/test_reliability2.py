"""Nothing lost, crashed or opened by mistake: the second round (issue 24). One test, or more, per item.

Signal tests use real subprocesses; they wait for a condition with a timeout, never a fixed sleep.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import old_output_set

from trackviz.atomic import OutputSet
from trackviz.cli import main
from trackviz.recorder import is_partial

BIN = Path(sys.executable).parent
TRACKVIZ = str(BIN / "trackviz")
ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}
#: how long a stopped process may take to exit: generous, for a machine loaded several times over (a
#: panel under two busy loops and a test suite took over 30 s once)
STOP_TIMEOUT_S = 180


def partials(folder: Path) -> list[Path]:
    return [p for p in folder.iterdir() if is_partial(p) or ".partial." in p.name]


def wait_for(condition, timeout: float, proc: subprocess.Popen | None = None, poll: float = 0.005) -> bool:
    t_end = time.monotonic() + timeout
    while not condition():
        if proc is not None and proc.poll() is not None:
            return False
        if time.monotonic() > t_end:
            return False
        time.sleep(poll)
    return True


# --- 1. receptance writes its CSV, PNG and .rrd as one set -------------------------------------------------------
def test_an_output_set_is_replaced_whole_or_not_at_all(tmp_path):
    old = old_output_set(tmp_path, "s")
    with pytest.raises(KeyboardInterrupt), OutputSet() as files:
        for n in ("csv", "png"):
            files.add(tmp_path / f"s.{n}").tmp.write_text(f"new {n}")
        raise KeyboardInterrupt  # before the .rrd is complete
    assert all(p.read_text() == f"old {n}" for n, p in old.items()) and not partials(tmp_path)
    with OutputSet() as files:
        for n in ("csv", "png", "rrd"):
            files.add(tmp_path / f"s.{n}").tmp.write_text(f"new {n}")
    assert all(p.read_text() == f"new {n}" for n, p in old.items()) and not partials(tmp_path)
    assert all(f.existed for f in files.files)


@pytest.fixture
def ctrl_c_as_a_temporary_file_is_made(monkeypatch):
    """A Ctrl-C (SIGINT to this process) the instant ``mkstemp`` has made a temporary file: the moment a
    signal test's poll first sees the file, and the one that left an interrupted study's partial file once."""
    import tempfile

    made = tempfile.mkstemp

    def mkstemp(*args, **kwargs):
        out = made(*args, **kwargs)
        os.kill(os.getpid(), signal.SIGINT)
        return out

    monkeypatch.setattr(tempfile, "mkstemp", mkstemp)
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)


def test_a_signal_as_a_temporary_file_is_made_leaves_none(tmp_path, ctrl_c_as_a_temporary_file_is_made):
    """The file and the caller's record of it are made with the stop signals held, so the interrupt comes
    when the caller can discard it: an output set, a single file, a recording (deferred or not)."""
    from trackviz.atomic import atomic_path
    from trackviz.recorder import RecordingFile

    def output_set():
        with OutputSet() as files:
            files.add(tmp_path / "s.csv")

    def single():
        with atomic_path(tmp_path / "a.csv"):
            pass

    def recording():
        with RecordingFile(tmp_path / "r.rrd", name="r"):
            pass

    def deferred():
        files = []
        try:
            with RecordingFile(tmp_path / "d.rrd", name="d", deferred=files):
                pass
        finally:
            assert all(f.done for f in files)

    for write in (output_set, single, recording, deferred):
        with pytest.raises(KeyboardInterrupt):
            write()
        assert not list(tmp_path.iterdir()), write.__name__


def test_a_signal_while_receptance_writes_leaves_the_earlier_set(tmp_path):
    """SIGTERM the moment the recording exists under its temporary name (the CSV and PNG are complete
    by then): the CSV, PNG and .rrd are the earlier run's, all three, and no temporary file is left."""
    old = old_output_set(tmp_path, "r")
    proc = subprocess.Popen([TRACKVIZ, "receptance", "--points", "40", "--out-dir", str(tmp_path), "--name", "r"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=ENV)
    try:
        assert wait_for(lambda: [p for p in partials(tmp_path) if p.suffix == ".rrd"], 240, proc), proc.communicate()[1]
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert {n: p.read_bytes()[:8] for n, p in old.items()} == {n: f"old {n}".encode() for n in old}
    assert not partials(tmp_path)


def test_a_finished_receptance_replaces_the_whole_set(tmp_path, capsys):
    old = old_output_set(tmp_path, "r")
    assert main(["receptance", "--points", "20", "--out-dir", str(tmp_path), "--name", "r"]) == 0
    out = capsys.readouterr().out
    assert all(p.read_bytes()[:4] != b"old " for p in old.values())
    assert out.count("replaced the earlier") == 3 and not partials(tmp_path)


# --- 2. every public API entry checks its arguments before compiled code runs -------------------------------------
NAN, INF = float("nan"), float("inf")
NOT_INTEGERS = [None, "10", 2.5, np.float64(10), NAN, INF, True, [1], object()]
NOT_NUMBERS = [None, "1", NAN, INF, -INF, True, [1.0], object()]


def _api_cases():
    """(label, call(value), argument name, bad values): every argument of the public entries."""
    from conftest import run_for, short_track

    from solver import Simulation, Stepper, koro_table2
    from solver.analysis.frequency import (
        characteristic_frequencies,
        decay_rate,
        operating_shape,
        pinned_pinned_frequency,
        receptance,
    )
    from solver.model.hertz import hertz_ellipse
    from solver.model.track_model import TrackModel

    sc = koro_table2().replace(track=short_track(), run=run_for(0.002))
    model = TrackModel(sc)
    st = Stepper(model)
    sim = Simulation(sc)
    rail = sc.rail
    f = [100.0, 200.0]
    xm = 0.58 * 4.5
    return [
        ("advance", lambda v: st.advance(v), "n_steps", [*NOT_INTEGERS, -5, -1]),
        ("advance", lambda v: st.advance(5, every=v), "every", [*NOT_INTEGERS, -1, 0, 2 ** 40]),
        ("advance", lambda v: st.advance(5, keep_states=True, state_every=v), "state_every",
         [*NOT_INTEGERS, 0, -3, 2 ** 40]),
        ("advance", lambda v: st.advance(5, keep_states=v), "keep_states", ["yes", 1, None, NAN, [True]]),
        ("Stepper", lambda v: Stepper(model, start=v), "start", ["later", "", 5, NAN, ["static"]]),
        ("Stepper", lambda v: Stepper(model, engine=v), "engine", ["slow", None, 5]),
        ("Stepper", lambda v: Stepper(v), "model", [None, "koro-table2", 5, sc]),
        ("edge_slope", lambda v: st.edge_slope(v), "rail", [-1, 2, 2.5, "0", None, NAN]),
        ("channels_at", lambda v: st.channels_at(v), "x", [None, "a", NAN, [NAN], [1.0, 2.0, 3.0], [], INF]),
        ("snapshot", lambda v: st.snapshot(v), "keep_state", ["yes", None, 1]),
        ("setup_cache", lambda v: st.setup_cache(v), "slots", [0, -1, 2.5, "3", NAN]),
        ("load_segment", lambda v: st.load_segment(v, np.array([0])), "seg", [-1, 10**6, 2.5, "0", None, NAN]),
        ("pinned_pinned_frequency", lambda v: pinned_pinned_frequency(rail, v), "span",
         [*NOT_NUMBERS, -1.0, 0.0, -0.6]),
        ("pinned_pinned_frequency", lambda v: pinned_pinned_frequency(v, 0.6), "rail", [None, "uic60", 5]),
        ("receptance", lambda v: receptance(model, [xm], v), "frequency", [NAN, -1.0, "a", None, [], INF, [[1.0]]]),
        ("receptance", lambda v: receptance(model, v, f), "x", [NAN, -5.0, 1e9, "a", None, []]),
        ("receptance", lambda v: receptance(v, [xm], f), "model", ["x", None, sc]),
        ("characteristic_frequencies", lambda v: characteristic_frequencies(model, v), "n",
         [0, -1, 2.5, "400", None, NAN, 10**12]),
        ("operating_shape", lambda v: operating_shape(model, v, 100.0), "x_force", [NAN, "a", None, -1e9]),
        ("operating_shape", lambda v: operating_shape(model, xm, v), "frequency", [NAN, -1.0, [1.0, 2.0], "a", None]),
        ("decay_rate", lambda v: decay_rate(model, f_low=v), "f_low", [NAN, -1.0, "a", None]),
        ("decay_rate", lambda v: decay_rate(model, per_band=v), "per_band", [0, 2.5, "a"]),
        ("decay_rate", lambda v: decay_rate(model, x_force=v), "x_force", [NAN, "a", -1e9]),
        ("Simulation", lambda v: Simulation(sc, engine=v), "engine", ["slow", None, 5]),
        ("Simulation", lambda v: Simulation(v), "scenario", ["koro-table2", None, 5, model]),
        ("Simulation.run", lambda v: sim.run(chunk_rows=v), "chunk_rows", [0, -1, 2.5, "1", NAN, None]),
        ("Simulation.run", lambda v: sim.run(keep=v), "keep", ["some", 5]),
        ("Simulation.run", lambda v: sim.run(profile_every=v), "profile_every", [0, 2.5, "1", NAN]),
        ("Simulation.run", lambda v: sim.run(cancel=v), "cancel", ["yes", 5]),
        ("Simulation.run", lambda v: sim.run(on_chunk=v), "on_chunk", ["f", 5]),
        ("koro_table2", lambda v: koro_table2(elements_per_span=v), "elements_per_span", [0, -1, 2.5, "3", NAN]),
        ("koro_table2", lambda v: koro_table2(element=v), "element", ["tim9", None, 5]),
        ("koro_table2", lambda v: koro_table2(speed_kmh=v), "speed_kmh", ["50", NAN, -50.0, INF, None]),
        ("hertz_ellipse", lambda v: hertz_ellipse(v, 0.43, 0.3), "load", [-1.0, 0.0, NAN, "1", None]),
        ("hertz_ellipse", lambda v: hertz_ellipse(1e5, v, 0.3), "wheel_radius", [-1.0, NAN, "1", None]),
        ("TrackModel", lambda v: TrackModel(v), "scenario", ["x", None, 5]),
    ]


def test_the_public_api_refuses_bad_arguments_by_name():
    """Wrong types, NaN, negative and huge values for every argument: each a TypeError or ValueError naming
    the argument, the process alive, the stepper still usable afterwards."""
    import re

    cases = [(label, call, name, v) for label, call, name, values in _api_cases() for v in values]
    assert len(cases) >= 100
    wrong = []
    for label, call, name, v in cases:
        try:
            call(v)
        except (TypeError, ValueError) as err:
            if not re.search(rf"(?<![\w.]){re.escape(name)}\b", str(err)):
                wrong.append(f"{label}({name}={v!r:.30}): {type(err).__name__}: {str(err)[:120]}")
        except Exception as err:
            wrong.append(f"{label}({name}={v!r:.30}): {type(err).__name__}: {str(err)[:120]}")
        else:
            wrong.append(f"{label}({name}={v!r:.30}): accepted")
    assert not wrong, f"{len(wrong)} of {len(cases)}:\n" + "\n".join(wrong)


def test_numpy_integers_are_counts_and_a_refused_call_changes_nothing(table2_short):
    from solver import Stepper
    from solver.model.track_model import TrackModel

    st = Stepper(TrackModel(table2_short))
    for bad in (-1, 2.5, np.float64(10)):
        with pytest.raises((TypeError, ValueError), match="every"):
            st.advance(10, every=bad)
    assert st.step_index == 0 and st.status == "running"
    ch = st.advance(np.int64(4), every=np.int64(2))
    assert st.step_index == 4 and ch.rows.step.tolist() == [2, 4]


# --- 3. beyond loopback the panel needs a secret --------------------------------------------------------------------
def test_loopback_names():
    from trackviz.panel.guard import is_loopback

    assert all(is_loopback(h) for h in ("127.0.0.1", "127.1.2.3", "::1", "[::1]", "localhost", "LOCALHOST"))
    assert not any(is_loopback(h) for h in ("0.0.0.0", "::", "192.168.1.5", "example.com", ""))


@pytest.fixture
def token_panel(tmp_path):
    from trackviz.panel import Panel

    p = Panel(port=0, out_dir=tmp_path, run_at_start=False, token="s3cret-token")
    yield p
    p.close()


def _http_get(url: str, cookie: str | None = None) -> tuple[int, dict]:
    import urllib.error
    import urllib.request

    req = urllib.request.Request(url, headers={"Cookie": cookie} if cookie else {})
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            return r.status, dict(r.headers)
    except urllib.error.HTTPError as err:
        return err.code, dict(err.headers)


def test_the_panel_with_a_token_refuses_every_request_without_it(token_panel):
    import viser
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    base = f"http://127.0.0.1:{token_panel.port}/"
    assert token_panel.url.endswith("/?token=s3cret-token")
    assert _http_get(base)[0] == 403
    assert _http_get(base + "?token=wrong")[0] == 403
    assert _http_get(base, cookie="trackviz_token=wrong")[0] == 403
    status, headers = _http_get(base + "?token=s3cret-token")
    assert status == 200 and "trackviz_token=s3cret-token" in headers.get("Set-Cookie", "")
    assert "HttpOnly" in headers["Set-Cookie"] and "SameSite=Strict" in headers["Set-Cookie"]
    assert _http_get(base, cookie="trackviz_token=s3cret-token")[0] == 200  # the page's own assets
    ws, proto = f"ws://127.0.0.1:{token_panel.port}", [f"viser-v{viser.__version__}"]
    for origin in (None, f"http://127.0.0.1:{token_panel.port}"):  # no Origin, or the panel's own: no token, no entry
        with pytest.raises(InvalidStatus) as err:
            connect(ws, origin=origin, subprotocols=proto, open_timeout=10)
        assert err.value.response.status_code == 403
    with connect(ws + "/?token=s3cret-token", subprotocols=proto, open_timeout=10) as c:
        assert c.subprotocol == proto[0]
    with connect(ws, additional_headers={"Cookie": "trackviz_token=s3cret-token"}, subprotocols=proto,
                 open_timeout=10) as c:
        assert c.subprotocol == proto[0]
    with pytest.raises(InvalidStatus):  # the token does not let a foreign page in
        connect(ws + "/?token=s3cret-token", origin="http://evil.example.com", subprotocols=proto, open_timeout=10)


def _serve(args: list[str]) -> tuple[subprocess.Popen, list[str]]:
    """``trackviz serve --no-viewer`` started, and its stderr lines up to "Ctrl-C to stop"."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.Popen([TRACKVIZ, "serve", "--no-viewer", "--port", str(port), *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, env=ENV)
    lines = []
    for line in proc.stderr:
        lines.append(line)
        if "Ctrl-C to stop" in line:
            break
    return proc, lines


@pytest.mark.parametrize("extra", [[], ["--no-token"]])
def test_serve_beyond_loopback_warns_and_prints_a_token_and_exits_130(extra):
    proc, lines = _serve(["--host", "0.0.0.0", *extra])
    try:
        text = "".join(lines)
        assert "warning" in text and "0.0.0.0" in text, text
        url = next(ln.split()[-1] for ln in lines if "trackviz panel:" in ln)
        if extra:
            assert "token" not in url and "ANYONE" in text
        else:
            token = url.split("?token=")[1]
            assert len(token) >= 20
            port = url.split(":")[2].split("/")[0]
            assert _http_get(f"http://127.0.0.1:{port}/")[0] == 403
            assert _http_get(f"http://127.0.0.1:{port}/?token={token}")[0] == 200
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=STOP_TIMEOUT_S)
    finally:
        proc.kill()
    assert proc.returncode == 130


# --- 4. signals ------------------------------------------------------------------------------------------------------
_OTHER_THREAD_GETS_SIGINT = """
import signal, sys, threading, time
from trackviz.signals import interrupts, wait_for_stop

def other():  # the kernel may give a process's signal to any thread: here, one that is not the main one
    time.sleep(0.3)
    signal.pthread_kill(threading.get_ident(), signal.SIGINT)

try:
    with interrupts():
        threading.Thread(target=other, daemon=True).start()
        wait_for_stop()
except KeyboardInterrupt:
    print("stopped")
    sys.exit(130)
"""


def test_the_main_thread_waiting_for_a_stop_notices_a_signal_another_thread_received():
    """``trackviz serve`` slept an hour at a time in its main thread: a Ctrl-C that the kernel gave to
    viser's or a worker's thread only set Python's flag, and the server ran on (once in a busy suite).
    ``wait_for_stop`` wakes and raises it (a one-hour sleep in the same script never returns)."""
    out = subprocess.run([sys.executable, "-c", _OTHER_THREAD_GETS_SIGINT], capture_output=True, text=True,
                         env=ENV, timeout=STOP_TIMEOUT_S)
    assert out.returncode == 130 and out.stdout.strip() == "stopped", out.stderr


def test_waiting_for_a_stop_ends_when_its_condition_holds():
    from trackviz.signals import wait_for_stop

    ended = threading.Event()
    threading.Timer(0.1, ended.set).start()
    wait_for_stop(ended.is_set)  # (a viewer process that exits: ``Viewer.wait``)
    assert ended.is_set()


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_stale_partial_files_of_dead_processes_are_removed_at_start(tmp_path, capsys):
    from trackviz.atomic import PID_MARK, Pending, partial_owner

    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        dead = tmp_path / f".r.{_dead_pid()}{PID_MARK}abc123.partial.rrd"
        alive = tmp_path / f".r.{live.pid}{PID_MARK}def456.partial.rrd"
        foreign = tmp_path / ".r.notours.partial.rrd"  # no process id: not ours to judge
        for p in (dead, alive, foreign):
            p.write_text("half")
        own = Pending.create(tmp_path / "x.csv")
        assert partial_owner(own.tmp) == os.getpid()
        own.discard()
        assert not dead.exists() and alive.exists() and foreign.exists()
        dead.write_text("half")  # and at the start of a command, before any work
        assert main(["study", "--out-dir", str(tmp_path), "--speeds", "1e9"]) == 2
        assert not dead.exists() and alive.exists()
    finally:
        live.kill()
        live.wait()


def test_a_signal_during_the_imports_exits_130_with_a_message():
    proc = subprocess.Popen([TRACKVIZ, "info", "/nonexistent.rrd"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, env=ENV)

    def importing_numpy() -> bool:  # the imports have begun (numpy comes long before the CLI is ready)
        try:
            return "numpy" in Path(f"/proc/{proc.pid}/maps").read_text()
        except OSError:
            return False

    try:
        assert wait_for(importing_numpy, 60, proc, poll=0.001)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=STOP_TIMEOUT_S)
    finally:
        proc.kill()
    assert proc.returncode == 130 and "interrupted" in err and "Traceback" not in err, err


def test_a_second_ctrl_c_ends_a_run_at_once_with_a_complete_file(tmp_path):
    from trackviz.readback import has_footer

    out = tmp_path / "twice.rrd"
    proc = subprocess.Popen([TRACKVIZ, "run", "--speed", "0", "--duration", "20", "--yes", "-o", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=ENV)
    try:
        assert wait_for(lambda: sum(p.stat().st_size for p in partials(tmp_path)) > 100_000, 120, proc)  # stepping
        proc.send_signal(signal.SIGINT)
        assert any("stopping" in proc.stderr.readline() for _ in range(5))  # the first one was heard
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        took = time.monotonic() - t0
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert took < 15, took  # completing the file and stopping; no interpreter shutdown after it
    assert has_footer(out) and not partials(tmp_path)


def test_a_signal_while_study_writes_exits_130_and_keeps_the_earlier_set(tmp_path):
    from solver.joint import jointed_table2

    xj = jointed_table2().joint_centre
    toml = tmp_path / "tiny.toml"
    toml.write_text(f'preset = "koro-joint"\nname = "tiny"\n[wheels]\npositions = [{xj - 0.02!r}]\n'
                    f'[run]\nend_position = {xj + 0.02!r}\n')
    old = old_output_set(tmp_path, "study")
    proc = subprocess.Popen([TRACKVIZ, "study", str(toml), "--speeds", "150", "--gaps", "6", "--workers", "1",
                             "--out-dir", str(tmp_path), "-q"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, env=ENV)
    try:
        assert wait_for(lambda: [p for p in partials(tmp_path) if p.suffix == ".rrd"], 240, proc)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130 and "interrupted" in err, err
    assert {n: p.read_bytes()[:8] for n, p in old.items()} == {n: f"old {n}".encode() for n in old}
    assert not partials(tmp_path)


# --- 5. a long run is stated before it starts; inputs are read with limits --------------------------------------------
def test_a_long_run_is_refused_without_yes_and_a_short_one_is_stated(tmp_path, capsys):
    out = tmp_path / "long.rrd"
    t0 = time.monotonic()
    assert main(["run", "-q", "--dt", "1e-7", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--yes" in err and "min" in err and "MB" in err and len(err.strip().splitlines()) == 1, err
    assert time.monotonic() - t0 < 60 and not out.exists() and not partials(tmp_path)
    assert main(["run", "--duration", "0.005", "-o", str(tmp_path / "short.rrd")]) == 0
    err = capsys.readouterr().err
    assert "estimate    about" in err and "80 steps" in err, err


def test_the_run_estimate_scales_with_steps_and_unknowns():
    from conftest import run_for, short_track

    from solver import Simulation
    from trackviz.runner import DOF_STEPS_PER_S, run_estimate

    sc = __import__("solver").koro_table2().replace(track=short_track(), run=run_for(0.01))
    sim = Simulation(sc)
    seconds, size = run_estimate(sim, 10)
    assert seconds == pytest.approx(sc.n_steps * sim.model.n_dof / DOF_STEPS_PER_S)
    sim2 = Simulation(sc.replace(run=run_for(0.02)))
    assert run_estimate(sim2, 10)[0] == pytest.approx(2 * seconds, rel=0.02)
    assert run_estimate(sim2, 10)[1] == pytest.approx(2 * size, rel=0.05)


@pytest.mark.parametrize(("make", "words"), [
    (lambda p: p.symlink_to("/dev/zero"), "not a regular file"),
    (lambda p: p.write_bytes(b"# " + b"x" * 2_000_000 + b"\n"), "larger than 1 MB"),
    (lambda p: p.write_text("".join(f"k{i} = {i}\n" for i in range(50_000))), "and 49995 more"),
])
def test_a_scenario_file_is_read_with_limits(tmp_path, capsys, make, words):
    path = tmp_path / "bad.toml"
    make(path)
    t0 = time.monotonic()
    assert main(["run", str(path), "-o", str(tmp_path / "x.rrd")]) == 2
    err = capsys.readouterr().err
    assert words in err and len(err) < 600 and time.monotonic() - t0 < 20, err[:600]


def test_a_scenario_file_with_a_byte_order_mark_is_read(tmp_path):
    from trackviz import scenarios as S

    path = tmp_path / "bom.toml"
    path.write_bytes("\ufeffname = \"bom\"\n[wheels]\nload = 50000.0\n".encode())
    sc = S.load(str(path))
    assert sc.name == "bom" and sc.wheels.load == 50000.0


@pytest.mark.parametrize("argv", [
    ["study", "--name", "a\x01b"],
    ["receptance", "--name", "tab\there"],
    ["edge-table", "--name", "bell\x07"],
    ["run", "SCENARIO", "--duration", "0.001", "-o"],
])
def test_control_characters_in_names_are_refused(tmp_path, capsys, argv):
    out = tmp_path / "out"
    toml = tmp_path / "ctl.toml"
    toml.write_text('name = "a\\u001bb"\n')  # a scenario named with an escape character
    argv = [str(toml) if v == "SCENARIO" else v for v in argv]
    assert main([*argv, str(out / "x.rrd") if argv[-1] == "-o" else "--out-dir", *([] if argv[-1] == "-o" else
                                                                                   [str(out)])]) == 2
    err = capsys.readouterr().err
    assert "control characters" in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


# --- 6. the unit-slip table grows ------------------------------------------------------------------------------------
def _cli_warnings(argv: list[str], tmp_path: Path, capsys) -> str:
    """The stderr of a very short ``trackviz run`` with ``argv``."""
    assert main(["run", *argv, "--duration", "0.001", "-q", "-o", str(tmp_path / "w.rrd")]) == 0
    return capsys.readouterr().err


@pytest.mark.parametrize(("argv", "words"), [
    (["--set", "run.gravity=981"], ["run.gravity", "cm/s²"]),
    (["--flat", "0.001"], ["excitation.flats[0].depth", "mm"]),
    (["--corrugation", "50", "--corrugation-um", "0.00001"], ["excitation.corrugation.amplitude", "µm"]),
    (["--gap", "6", "--step-mm", "0.001"], ["joint.height_mismatch", "--step-mm"]),
    (["--set", "track.sleeper_mass=0.08"], ["track.sleeper_mass", "tonnes"]),
    (["--set", "track.pad_damping=98"], ["track.pad_damping", "kN·s/m"]),
])
def test_more_unit_slips_warn_naming_the_parameter_and_the_likely_unit(argv, words, tmp_path, capsys):
    err = _cli_warnings(argv, tmp_path, capsys)
    line = next((ln for ln in err.splitlines() if words[0] in ln), "")
    assert all(w in line for w in words), err


def test_the_paper_values_raise_none_of_the_new_warnings(tmp_path, capsys):
    paper = ["--flat", "1", "--corrugation", "50", "--corrugation-um", "10", "--gap", "6", "--step-mm", "1"]
    err = _cli_warnings(paper, tmp_path, capsys)
    assert "warning" not in err, err


def test_an_unsorted_x_grid_is_refused_by_name():
    from solver import RunControl

    with pytest.raises(ValueError, match=r"run.x_grid must increase.*x_grid\[2\]=1 m follows 2 m"):
        RunControl(x_grid=(0.5, 2.0, 1.0))
    assert RunControl(x_grid=(0.5, 1.0, 2.0)).x_grid == (0.5, 1.0, 2.0)


@pytest.mark.parametrize(("argv", "option"), [(["--f-max", "1e12"], "--f-max"), (["--shapes", "1e9"], "--shapes"),
                                              (["--shapes", "100,2e5"], "--shapes")])
def test_receptance_refuses_frequencies_beyond_the_model(argv, option, tmp_path, capsys):
    t0 = time.monotonic()
    assert main(["receptance", *argv, "--out-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert option in err and "Hz" in err and len(err.strip().splitlines()) == 1, err
    assert time.monotonic() - t0 < 30 and list(tmp_path.iterdir()) == []


# --- smaller problems -----------------------------------------------------------------------------------------------
def test_info_on_a_truncated_file_is_one_line_without_a_warning(tmp_path, capsys):
    from conftest import run_for, short_track

    from trackviz import record_run

    good = tmp_path / "good.rrd"
    record_run(__import__("solver").koro_table2().replace(track=short_track(), run=run_for(0.002)), good)
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    assert main(["info", str(cut)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "truncated" in err and "Warning" not in err, err


def test_serve_refuses_an_unwritable_out_dir_at_start(capsys):
    t0 = time.monotonic()
    assert main(["serve", "--out-dir", "/proc/x", "--no-viewer"]) == 2
    err = capsys.readouterr().err
    assert "/proc/x" in err and len(err.strip().splitlines()) == 1 and time.monotonic() - t0 < 20, err


def test_demo_duration_cuts_only_runs_longer_than_it():
    from trackviz.demo import CASES, StudyPlan, shorten

    case = next(c for c in CASES if c.name == "speeds")
    item = case.build()
    cut = shorten(item, 0.3)  # the fastest run is shorter than 0.3 s: it keeps its own length (no error)
    runs = [sc for _, sc in cut.runs] if isinstance(cut, StudyPlan) else [r.scenario for r in cut]
    full = [sc for _, sc in item.runs] if isinstance(item, StudyPlan) else [r.scenario for r in item]
    assert [sc.duration for sc in runs] == pytest.approx([min(0.3, sc.duration) for sc in full])
    assert any(sc.duration < 0.3 for sc in full)


# --- the peak-force judge comes from the declared defects ---------------------------------------------
def test_the_impact_bound_is_the_energy_balance_of_a_mass_on_the_contact_spring():
    """Independent: integrate m x'' = -P(x) from x = 0, x' = v and take the largest force."""
    from scipy.integrate import solve_ivp

    from solver.analysis.plausibility import impact_force

    m, v = 697.5, 2.0
    for law, k, p in (("hertz", 9.07e10, lambda x: 9.07e10 * max(x, 0.0) ** 1.5), ("linear", 2e9, lambda x: 2e9 * x)):
        sol = solve_ivp(lambda t, y, p=p: [y[1], -p(y[0]) / m], (0, 5e-3), [0.0, v], max_step=1e-7, rtol=1e-10)
        assert impact_force(law, k, m, v) == pytest.approx(max(p(x) for x in sol.y[0]), rel=1e-4)


def test_the_peak_force_bound_follows_the_deepest_defect():
    from solver import koro_table2
    from solver.analysis.plausibility import BASE_FORCE_RATIO, approach_velocity, peak_force_bound
    from solver.model.params import Excitation
    from solver.model.wheel_flat import WheelFlat

    sc = koro_table2(speed_kmh=150)
    w = sc.wheels
    weight = w.mass * sc.run.gravity + w.load
    assert approach_velocity(sc) == 0 and peak_force_bound(sc) == pytest.approx(BASE_FORCE_RATIO * weight)
    flat = WheelFlat(depth=4e-3, kind="new")
    s = np.linspace(0, 1e-4, 3)  # the flat's slope at its leading edge, by finite differences
    slope = float(np.gradient(flat.depth_at(s + flat.position), s)[0])
    fall = np.sqrt(2 * weight / w.mass * 4e-3)
    with_flat = sc.replace(excitation=Excitation(flats=(flat,)))
    assert approach_velocity(with_flat) == pytest.approx(w.speed * slope + fall, rel=1e-3)
    shallow = sc.replace(excitation=Excitation(flats=(WheelFlat(depth=0.5e-3, kind="new"),)))
    assert BASE_FORCE_RATIO * weight < peak_force_bound(shallow) < peak_force_bound(with_flat)


def test_an_impact_beyond_what_the_defects_give_is_flagged(table2_short):
    from solver import simulate
    from solver.analysis.plausibility import plausibility_warnings
    from solver.model.params import Excitation
    from solver.model.wheel_flat import WheelFlat

    res = simulate(table2_short)
    weight = table2_short.wheels.mass * table2_short.run.gravity + table2_short.wheels.load
    assert plausibility_warnings(res) == []
    res.contact_force[1] = 3.5 * weight  # no defect declared: 3.5 × static is no railway force
    assert "implausible" in plausibility_warnings(res)[0]
    flat = table2_short.replace(excitation=Excitation(flats=(WheelFlat(depth=2e-3, kind="new"),)))
    assert plausibility_warnings(res, flat) == []  # a 2 mm flat can give that


def test_an_interrupted_edge_table_leaves_the_earlier_set(tmp_path, monkeypatch):
    from conftest import interrupted

    import trackviz.edge_table as et

    old = old_output_set(tmp_path, "edge-table")
    monkeypatch.setattr(et, "record_patches", interrupted)  # the CSV and PNG are complete by then
    from trackviz.cli import build_parser

    a = build_parser().parse_args(["edge-table", "--s-mm=-5,10", "--n-delta", "3", "--grid", "coarse",
                                   "--out-dir", str(tmp_path), "-q"])
    with pytest.raises(KeyboardInterrupt):
        et.cmd_edge_table(a, "test")
    assert {n: p.read_bytes()[:8] for n, p in old.items()} == {n: f"old {n}".encode() for n in old}
    assert not partials(tmp_path)
