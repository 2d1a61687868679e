"""Nothing lost, nothing hung, nobody else in (issue 13): one test, or more, per numbered problem.

Signal tests use real subprocesses and check that no child process survives.
"""

from __future__ import annotations

import os
import signal
import socket
import stat
import subprocess
import sys
import threading
import time
import tracemalloc
from pathlib import Path

import pytest
import viser
from conftest import growing_partial, interrupted, old_output_set, run_for, short_track, wait_until
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

import solver.run.simulation as simulation
import trackviz.study as study_mod
from solver import OutputTooLarge, Simulation, koro_table2
from solver.analysis.plausibility import scenario_warnings
from solver.joint import EdgeContactTable, jointed_table2
from trackviz import LogOptions, RunHooks, record_run
from trackviz.atomic import Pending, atomic_path, check_writable_folder
from trackviz.cli import main
from trackviz.panel import Panel, Waits
from trackviz.panel.params import PanelParams, build_scenario
from trackviz.readback import has_footer, properties
from trackviz.recorder import is_partial

BIN = Path(sys.executable).parent
TRACKVIZ = str(BIN / "trackviz")
ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}


def short(duration: float = 0.02):
    return koro_table2().replace(track=short_track(), run=run_for(duration))


def partials(folder: Path) -> list[Path]:
    return [p for p in folder.iterdir() if is_partial(p) or ".partial." in p.name]


def children(pid: int) -> set[int]:
    """Every descendant of ``pid`` (from /proc)."""
    parent_of = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                parent_of[int(d.name)] = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
    found, frontier = set(), {pid}
    while frontier:
        frontier = {c for c, p in parent_of.items() if p in frontier} - found
        found |= frontier
    return found


def alive(pids: set[int]) -> set[int]:
    out = set()
    for p in pids:
        try:
            state = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            out.add(p)
    return out


def wait_gone(pids: set[int], timeout: float = 60.0) -> set[int]:
    t_end = time.monotonic() + timeout
    while alive(pids) and time.monotonic() < t_end:
        time.sleep(0.05)
    return alive(pids)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# --- 1. a good file is never destroyed by a failed run ---------------------------------------------------------
@pytest.fixture
def good(tmp_path) -> tuple[Path, bytes]:
    path = tmp_path / "good.rrd"
    record_run(short(0.005), path)
    return path, path.read_bytes()


def test_a_refused_run_leaves_the_earlier_file_and_writes_nothing(good, monkeypatch, capsys):
    path, before = good
    monkeypatch.setattr(simulation, "available_memory", lambda: 10_000_000)  # 10 MB: the run cannot fit
    assert main(["run", "--duration", "0.05", "-o", str(path)]) == 2
    err = capsys.readouterr().err
    assert "GB of memory" in err and "--output-every" in err and "Traceback" not in err
    assert path.read_bytes() == before and sorted(path.parent.iterdir()) == [path]


def test_an_interrupted_run_keeps_the_earlier_file_and_its_own_next_to_it(good):
    path, before = good

    def progress(step: int) -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        record_run(short(0.05), path, options=LogOptions(chunk_rows=64), hooks=RunHooks(on_progress=progress))
    assert path.read_bytes() == before
    kept = path.with_name("good.interrupted.rrd")
    assert has_footer(kept) and properties(kept)["result"]["status"] == "interrupted"
    assert not partials(path.parent)


def test_a_finished_run_replaces_the_earlier_file_and_says_so(good, capsys):
    path, before = good
    assert main(["run", "--duration", "0.005", "-o", str(path), "-q"]) == 0
    assert f"replaced the earlier {path.name}" in capsys.readouterr().out
    assert path.read_bytes() != before and has_footer(path) and not partials(path.parent)


def test_a_failed_solver_run_does_not_replace_the_earlier_file(good, monkeypatch):
    path, before = good
    monkeypatch.setattr(simulation, "record_chunked", _failing_loop(simulation.record_chunked))
    out = record_run(short(0.02), path)
    assert out.result.status == "failed" and out.path == path.with_name("good.failed.rrd")
    assert path.read_bytes() == before


def _failing_loop(real):
    def loop(sink, n_steps, every, step_index, advance, **kw):
        def failing(k):
            advance(k)
            return RuntimeError("injected solver failure")
        return real(sink, n_steps, every, step_index, failing, **kw)
    return loop


# --- 2. memory bounded by the output ---------------------------------------------------------------------------
def _peak_streamed(duration: float) -> int:
    sim = Simulation(short(duration))
    tracemalloc.start()
    sim.run(on_chunk=lambda chunk: None, chunk_rows=64)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak


def test_a_streamed_run_holds_the_per_wheel_rows_only():
    """Four times the steps: the peak grows by the per-wheel rows (56 B each), not the fields (1.4 kB)."""
    short_peak, long_peak = _peak_streamed(0.02), _peak_streamed(0.08)
    n_extra = round(0.06 * 16000)
    wheels, fields = simulation.row_bytes(Simulation(short(0.02)).model)
    assert long_peak - short_peak < n_extra * wheels + 0.2 * n_extra * fields


def test_a_run_that_cannot_fit_is_refused_before_it_starts(monkeypatch):
    monkeypatch.setattr(simulation, "available_memory", lambda: 1_000_000)
    with pytest.raises(OutputTooLarge, match=r"GB of memory .*run\.output_every"):
        Simulation(short(0.02)).run()


def test_the_panel_refuses_a_time_step_below_its_minimum_on_the_server():
    with pytest.raises(ValueError, match="between 1 and 1000 µs"):
        build_scenario(PanelParams(dt_us=0.1))


# --- 3. no hangs ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("host", ["999.1.1.1", "192.0.2.1"])  # not an address / not on this machine
def test_serve_on_an_unusable_host_fails_at_once(host, tmp_path):
    t0 = time.monotonic()
    r = subprocess.run([TRACKVIZ, "serve", "--host", host, "--no-viewer", "--port", str(free_port()),
                        "--out-dir", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and time.monotonic() - t0 < 60  # a bind that hung would wait minutes (TCP)
    assert "--host" in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_chunk_rows_below_one_is_refused(tmp_path):
    with pytest.raises(ValueError, match="chunk_rows"):
        Simulation(short()).run(on_chunk=lambda c: None, chunk_rows=0)
    with pytest.raises(ValueError, match="chunk_rows"):
        record_run(short(), tmp_path / "x.rrd", options=LogOptions(chunk_rows=0))
    assert list(tmp_path.iterdir()) == []


# --- 4. signals ----------------------------------------------------------------------------------------------
def _long_study_toml(path: Path) -> Path:
    xj = jointed_table2().joint_centre
    path.write_text(f'preset = "koro-joint"\nname = "long"\n[wheels]\npositions = [{xj - 3.0!r}]\n'
                    f'[run]\nend_position = {xj + 0.3!r}\n[discretisation]\ndt = 5e-6\n')  # ~50 000 steps a case
    return path


def test_sigterm_stops_a_study_and_its_pool_workers(tmp_path):
    toml = _long_study_toml(tmp_path / "long.toml")
    proc = subprocess.Popen([TRACKVIZ, "study", str(toml), "--speeds", "50,100", "--gaps", "3,6", "--workers", "2",
                             "--out-dir", str(tmp_path), "--no-recording"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=ENV)
    def two_workers() -> bool:
        assert proc.poll() is None, f"the study ended before the signal: {proc.stderr.read()}"
        return len(children(proc.pid)) >= 2

    wait_until(two_workers, "the study's two pool workers")
    workers = children(proc.pid)
    assert proc.poll() is None, "the study ended before the signal"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert wait_gone(workers) == set()
    assert not (tmp_path / "study.csv").exists() and not partials(tmp_path)


def _start_run(args: list[str], out: Path) -> subprocess.Popen:
    """A long run (a standing wheel for 20 s), waited for until it writes steps into its temporary file."""
    proc = subprocess.Popen([TRACKVIZ, "run", "--speed", "0", "--duration", "20", "-o", str(out), "-q", "--yes", *args],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=ENV)
    growing_partial(out.parent, lambda q: q in partials(out.parent), "the run to write steps into its temporary file",
                    proc=proc)
    return proc


def test_sighup_stops_a_run_with_a_complete_file(tmp_path):
    out = tmp_path / "hup.rrd"
    proc = _start_run([], out)
    proc.send_signal(signal.SIGHUP)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert has_footer(out) and properties(out)["result"]["status"] == "cancelled"
    assert not partials(tmp_path)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_run_serve_ends_on_one_signal_and_takes_the_viewer_along(sig, tmp_path):
    out = tmp_path / "served.rrd"
    proc = _start_run(["--serve", "--web-port", str(free_port()), "--grpc-port", str(free_port())], out)
    kids = children(proc.pid)
    assert kids, "no viewer process"
    proc.send_signal(sig)
    proc.communicate(timeout=30)
    assert proc.returncode == (130 if sig == signal.SIGTERM else -signal.SIGKILL)
    assert wait_gone(kids) == set()
    if sig == signal.SIGTERM:
        assert has_footer(out) and not partials(tmp_path)


# --- 5. partial or mixed outputs -------------------------------------------------------------------------------
def test_an_interrupted_study_leaves_the_earlier_set_unchanged(tmp_path, monkeypatch):
    old = old_output_set(tmp_path, "study")
    monkeypatch.setattr(study_mod, "record_study", interrupted)
    toml = _tiny_toml(tmp_path / "tiny.toml")
    with pytest.raises(KeyboardInterrupt):
        _study_with_interrupt(toml, tmp_path)
    for n, p in old.items():
        assert p.read_text() == f"old {n}"
    assert not partials(tmp_path)


def _tiny_toml(path: Path) -> Path:
    xj = jointed_table2().joint_centre
    path.write_text(f'preset = "koro-joint"\nname = "tiny"\n[wheels]\npositions = [{xj - 0.02!r}]\n'
                    f'[run]\nend_position = {xj + 0.02!r}\n')
    return path


def _study_with_interrupt(toml: Path, out: Path) -> None:
    """``main`` turns KeyboardInterrupt into exit 130; call the command itself to see it."""
    from trackviz.cli import build_parser
    from trackviz.study import cmd_study

    a = build_parser().parse_args(["study", str(toml), "--speeds", "150", "--gaps", "6", "--workers", "1",
                                   "--out-dir", str(out), "-q"])
    cmd_study(a, "test")


def test_an_interrupted_csv_leaves_the_earlier_file(tmp_path):
    path = tmp_path / "out.csv"
    path.write_text("old\n")
    with pytest.raises(KeyboardInterrupt), atomic_path(path) as f:
        f.tmp.write_text("half a fi")
        raise KeyboardInterrupt
    assert path.read_text() == "old\n" and not partials(tmp_path)


def test_two_writers_of_one_path_never_share_a_temporary_file(tmp_path):
    a, b = Pending.create(tmp_path / "same.rrd"), Pending.create(tmp_path / "same.rrd")
    assert a.tmp != b.tmp and a.tmp.exists() and b.tmp.exists()
    a.discard(), b.discard()


def test_two_concurrent_runs_into_one_path_leave_a_readable_file(tmp_path):
    path = tmp_path / "same.rrd"
    threads = [threading.Thread(target=record_run, args=(short(0.01), path)) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert main(["info", str(path)]) == 0 and not partials(tmp_path)


# --- 6. overwritten without notice ---------------------------------------------------------------------------
@pytest.fixture
def panel(tmp_path):
    p = Panel(port=0, out_dir=tmp_path / "recordings", waits=Waits(debounce_s=0.05), run_at_start=False)
    yield p
    p.close()


def test_panel_save_refuses_an_existing_name_and_keeps_the_cli_file_mode(panel, tmp_path):
    panel.run_now()
    assert panel.wait_idle(60)
    first = panel.save_current("mine")
    with pytest.raises(ValueError, match="exists"):
        panel.save_current("mine")
    cli = tmp_path / "cli.rrd"
    record_run(short(0.005), cli)
    mode = 0o666 & ~_umask()
    assert stat.S_IMODE(first.stat().st_mode) == stat.S_IMODE(cli.stat().st_mode) == mode


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


# --- 7. the panel accepts only its own origin ------------------------------------------------------------------
def test_panel_websocket_refuses_other_origins(panel):
    url = f"ws://127.0.0.1:{panel.port}"
    proto = [f"viser-v{viser.__version__}"]
    with pytest.raises(InvalidStatus) as err:
        connect(url, origin="http://evil.example.com", subprotocols=proto, open_timeout=10)
    assert err.value.response.status_code == 403
    for origin in (f"http://127.0.0.1:{panel.port}", f"http://localhost:{panel.port}"):
        with connect(url, origin=origin, subprotocols=proto, open_timeout=10) as ws:
            assert ws.subprotocol == proto[0]
    with pytest.raises(InvalidStatus):  # the same host on another port is another origin
        connect(url, origin=f"http://127.0.0.1:{panel.port + 1}", subprotocols=proto, open_timeout=10)


def test_panel_values_are_checked_on_the_server_without_rounding():
    with pytest.raises(ValueError, match="whole number"):
        build_scenario(PanelParams(elements_per_span=2.5))
    with pytest.raises(ValueError, match="between 1 and 1000 µs"):
        build_scenario(PanelParams(dt_us=5000.0))


# --- 8. unit slips ----------------------------------------------------------------------------------------------
def _joint(**changes):
    import dataclasses

    js = jointed_table2()
    return js.replace(joint=dataclasses.replace(js.joint, **changes))


@pytest.mark.parametrize(("scenario", "words"), [
    (lambda: _base(rail=dict(area=64.05)), ["rail.area", "cm²"]),
    (lambda: _base(rail=dict(second_moment=1960.0)), ["rail.second_moment", "cm⁴"]),
    (lambda: _base(wheels=dict(load=56.05)), ["wheels.load", "kN"]),
    (lambda: _base(contact=dict(stiffness=1.0)), ["contact.stiffness", "mm"]),
    (lambda: _base(track=dict(pad_stiffness=60.0)), ["track.pad_stiffness", "MN/m"]),
    (lambda: _joint(gap=0.014e-3), ["joint.gap", "mm"]),
    (lambda: _joint(bar=_bar(E=206.0)), ["joint.bar.E", "GPa"]),
    (lambda: _joint(bolts=_bolts(stiffness=1.0)), ["joint.bolts.stiffness"]),
    (lambda: _joint(edge_table=EdgeContactTable(s=(-45e-3, 0.0, 10e-3), kappa=(35.0, 50.0, 100.0),
                                                alpha=(1.3, 1.4, 1.5))), ["κ", "per cent"]),
])
def test_unit_slips_warn_naming_the_parameter_and_the_likely_unit(scenario, words):
    warnings = scenario_warnings(scenario())
    assert len(warnings) >= 1 and all(w in warnings[0] for w in words), warnings


def test_the_paper_scenarios_raise_no_unit_warning():
    assert scenario_warnings(koro_table2()) == [] and scenario_warnings(jointed_table2()) == []


def _base(**parts):
    import dataclasses

    sc = koro_table2()
    return sc.replace(**{k: dataclasses.replace(getattr(sc, k), **v) for k, v in parts.items()})


def _bar(**kw):
    import dataclasses

    return dataclasses.replace(jointed_table2().joint.bar, **kw)


def _bolts(**kw):
    import dataclasses

    return dataclasses.replace(jointed_table2().joint.bolts, **kw)


def test_cli_prints_the_unit_warning_and_refuses_an_infinite_exaggeration(tmp_path, capsys):
    assert main(["run", "--gap", "0.014", "--duration", "0.002", "-o", str(tmp_path / "g.rrd"), "-q"]) == 0
    assert "joint.gap" in capsys.readouterr().err
    assert main(["run", "--exaggeration", "1e300", "-o", str(tmp_path / "e.rrd")]) == 2
    assert "--exaggeration" in capsys.readouterr().err and not (tmp_path / "e.rrd").exists()


# --- 9. API misuse names the argument ---------------------------------------------------------------------------
@pytest.mark.parametrize(("call", "words"), [
    (lambda: Simulation("koro-table2"), "scenario must be"),
    (lambda: record_run("koro-table2", "x.rrd"), "scenario must be"),
    (lambda: koro_table2().replace(wheels=None), "Scenario.wheels"),
    (lambda: Simulation(short()).run(cancel="yes"), "cancel must"),
    (lambda: koro_table2(speed_kmh="50"), "speed_kmh"),
])
def test_api_misuse_gives_a_type_error_naming_the_argument(call, words, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(TypeError, match=words):
        call()
    assert list(tmp_path.iterdir()) == []


# --- 10. smaller problems ---------------------------------------------------------------------------------------
def test_smaller_problems_give_one_clear_line(tmp_path, capsys):
    utf16 = tmp_path / "wide.toml"
    utf16.write_text('name = "x"\n', encoding="utf-16")
    afile = tmp_path / "somefile.rrd"
    afile.write_text("x")
    cases = [
        (["run", str(utf16)], "wide.toml"),
        (["run", "--dt", "-1e-5"], "positive"),
        (["run", "-o", str(afile / "x.rrd")], "is not a folder"),
        (["study", "--out-dir", "/proc/x"], "/proc/x"),
    ]
    for argv, words in cases:
        t0 = time.monotonic()
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert words in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err, (argv, err)
        assert time.monotonic() - t0 < 10, argv  # refused before any work


def test_check_writable_folder_creates_nothing(tmp_path):
    target = tmp_path / "a" / "b"
    assert check_writable_folder(target, "folder") == target and not (tmp_path / "a").exists()
    assert not partials(tmp_path)
