"""The ``trackviz`` command: run, compare, info, demo on short scenarios; bad arguments exit 2."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
from conftest import growing_partial

from solver import Discretisation, RunControl, koro_table1, koro_table2, simulate
from trackviz.cli import main
from trackviz.readback import entity_paths, properties, read_scalars
from trackviz.recorder import is_partial

BIN = Path(sys.executable).parent
RERUN, TRACKVIZ = str(BIN / "rerun"), str(BIN / "trackviz")
DT2 = 1 / 16000  # koro-table2 time step


@pytest.fixture(autouse=True)
def strict():
    rr.set_strict_mode(True)
    yield
    rr.set_strict_mode(False)


def verify(path: Path) -> None:
    r = subprocess.run([RERUN, "rrd", "verify", str(path)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_run_writes_recording_csv_and_summary(tmp_path, capsys):
    out, csv = tmp_path / "r.rrd", tmp_path / "r.csv"
    code = main(["run", "koro-table2", "--duration", "0.01", "-o", str(out), "--csv", str(csv), "-q"])
    assert code == 0
    text = capsys.readouterr().out
    assert "status      finished" in text and "peak force" in text and str(out) in text
    verify(out)
    ref = simulate(koro_table2().replace(run=RunControl(duration=0.01, end_position=None)))
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    header = csv.read_text().splitlines()[0].split(",")
    assert header == ["step", "time_s", "w0_x_m", "w0_contact_force_N", "w0_wheel_u_m", "w0_rail_u_m"]
    assert data.shape == (161, 6)  # steps 0..160
    np.testing.assert_allclose(data[:, 1], np.arange(161) * DT2, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(data[:, 3], ref.contact_force[:, 0], rtol=1e-15)
    np.testing.assert_allclose(data[:, 5], ref.rail_u_under_wheel[:, 0], rtol=1e-15)


def test_run_default_name_from_parameters_and_overrides(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code = main(["run", "--element", "tim7", "--elements-per-span", "2", "--speed", "80", "--duration", "0.005",
                 "--exaggeration", "300", "--geometry-every", "2", "-q"])
    assert code == 0
    path = tmp_path / "recordings" / "koro-table2_tim7_e2_v80_t0.005.rrd"
    assert sorted(p.name for p in (tmp_path / "recordings").iterdir()) == [path.name]
    props = properties(path)
    assert json.loads(props["scenario/discretisation"]["element"]) == "tim7"
    assert json.loads(props["scenario/discretisation"]["elements_per_span"]) == 2
    assert json.loads(props["scenario/wheels"]["speed"]) == pytest.approx(80 / 3.6, rel=1e-12)
    assert props["trackviz"]["exaggeration"] == 300.0 and props["trackviz"]["geometry_every"] == 2
    assert "--element tim7" in props["trackviz"]["command"]
    steps, _ = read_scalars(path, "/series/contact_force")
    assert len(steps) == 81  # 0.005 s / (1/16000 s) + 1


def test_run_toml_scenario_with_preset_and_set(tmp_path, capsys):
    f = tmp_path / "soft-pads.toml"
    f.write_text('preset = "koro-table2"\n[track]\npad_stiffness = 30e6\n[run]\nduration = 0.004\nend_position = nan\n')
    out = tmp_path / "soft.rrd"
    assert main(["run", str(f), "--set", "wheels.load=40000", "-o", str(out), "-q"]) == 0
    props = properties(out)
    assert props["recording"]["name"] == "soft-pads"
    assert json.loads(props["scenario/track"]["pad_stiffness"]) == 30e6
    assert json.loads(props["scenario/track"]["n_sleepers"]) == 21  # from the preset
    assert json.loads(props["scenario/wheels"]["load"]) == 40000


@pytest.mark.parametrize(
    "argv, words",
    [
        (["run", "--speed", "-5"], "--speed"),
        (["run", "--element", "cubic"], "--element"),
        (["run", "no-such-preset"], "unknown preset"),
        (["run", "--elements-per-span", "99", "--duration", "0.01"], "elements_per_span"),
        (["run", "--set", "track.nope=1"], "nope"),
        (["run", "--set", "oops"], "part.field=value"),
        (["run", "--gap", "60"], "allowed 0 to 50 mm"),
        (["run", "koro-joint", "--set", "joint.gap=nan"], "joint.gap"),
        (["run", "koro-joint", "--gap", "14", "--set", "joint.gap=0.003"], "give one"),
        (["run", "koro-joint", "--set", "wheels.positions=[6.38]", "--duration", "0.001"], "run.start"),
        (["run", "koro-joint", "--set", "joint.bolts.offsets=[-0.065,-0.065,0.065,0.195]"], "distinct"),
        (["run", "--duration", "0.001", "-o", "/proc/x.rrd"], "cannot write"),
        (["run", "--duration", "0.001", "--csv", "."], "is a directory"),
        (["run", "--duration", "0.001", "-o", "a.rrd", "--csv", "a.rrd"], "recording's own file"),
        (["run", "--duration", "0.001", "--csv", "no/such/dir/x.csv"], "does not exist"),
        (["compare", "--speed", "80", "--speeds", "50"], "not both"),
        (["serve", "--port", "70000"], "1..65535"),
        (["run", "--step-mm", "1"], "--step-mm"),
        (["run", "koro-joint", "--edge-table", "nope.csv"], "edge_table"),
        (["run", "koro-joint", "--set", "joint.bar.lengthx=1"], "lengthx"),
        (["run", "koro-joint", "--set", "joint.bolts.offsets=-0.1,0.1"], "joint.bolts.offsets"),
        (["compare", "koro-joint"], "study"),
        (["run", "--duration", "0.1", "--length", "1"], "--length"),
        (["run", "--length", "100"], "beyond the last sleeper"),
        (["run", "missing.toml"], "missing.toml"),
        (["run", "-o", "x.txt"], ".rrd"),
        (["compare", "--elements", "tim7,cubic", "--duration", "0.01"], "cubic"),
        (["compare", "--reference-mesh", "many"], "--reference-mesh"),
        (["info", "nowhere.rrd"], "no such file"),
        (["demo", "--only", "nothing"], "nothing"),
        (["fly"], "invalid choice"),
        ([], "required"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(argv, words, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert words in err and "Traceback" not in err
    assert not (tmp_path / "recordings").exists()  # nothing written


def test_bad_toml_and_non_rrd_file_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[track\n")
    assert main(["run", str(bad)]) == 2
    typo = tmp_path / "typo.toml"
    typo.write_text("[trak]\nspan = 0.6\n")
    assert main(["run", str(typo)]) == 2
    junk = tmp_path / "junk.rrd"
    junk.write_bytes(b"not a recording")
    assert main(["info", str(junk)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 3 and "invalid TOML" in lines[0] and "unknown key(s) trak" in lines[1]
    assert "not a readable" in lines[2]


def test_compare_logs_each_run_and_its_difference_to_the_finest(tmp_path, capsys):
    out = tmp_path / "cmp.rrd"
    code = main(["compare", "koro-table1", "--elements", "tim7-hat,tim7", "--meshes", "2",
                 "--reference-mesh", "6", "--duration", "0.01", "-o", str(out), "-q"])
    assert code == 0
    verify(out)
    labels = ["tim7-hat-e2", "tim7-e2", "tim7-hat-e6"]
    paths = entity_paths(out)
    for lab in labels:
        assert f"/runs/{lab}/series/contact_force" in paths
    assert "/runs/tim7-hat-e6/diff/contact_force" not in paths  # the reference has no difference
    base = koro_table1().replace(run=RunControl(duration=0.01, end_position=None))
    ref = simulate(base.replace(discretisation=Discretisation("tim7-hat", 6, 1 / 8000)))
    tim7 = simulate(base.replace(discretisation=Discretisation("tim7", 2, 1 / 8000)))
    steps, F = read_scalars(out, "/runs/tim7-e2/series/contact_force")
    np.testing.assert_allclose(F[:, 0] * 1e3, tim7.contact_force[:, 0], rtol=1e-12)
    steps, D = read_scalars(out, "/runs/tim7-e2/diff/contact_force")
    np.testing.assert_array_equal(steps, np.arange(81))
    np.testing.assert_allclose(D[:, 0] * 1e3, tim7.contact_force[:, 0] - ref.contact_force[:, 0], atol=1e-6)
    props = properties(out)
    assert json.loads(props["trackviz"]["runs"]) == ["tim7-hat-e6", "tim7-hat-e2", "tim7-e2"]  # reference first
    assert props["runs/tim7-e2/result"]["reference"] == "tim7-hat-e6"
    text = capsys.readouterr().out
    assert "tim7-e2" in text and "(itself)" in text


def test_info_prints_how_the_file_was_made(tmp_path, capsys):
    out = tmp_path / "i.rrd"
    assert main(["run", "--duration", "0.003", "--exaggeration", "123", "-o", str(out), "-q"]) == 0
    capsys.readouterr()
    assert main(["info", str(out)]) == 0  # the short summary, with units
    short = capsys.readouterr().out.splitlines()
    assert len(short) <= 12
    text = "\n".join(short)
    assert "Δt = 62.5 µs, 50 km/h" in text and "peak contact force" in text and " kN at t = " in text
    assert "vertical × 123" in text and "look at it" in text and "info --full" in text
    assert main(["info", "--full", str(out)]) == 0
    text = capsys.readouterr().out
    assert "koro-table2" in text and "exaggeration" in text and "123" in text
    assert "blueprint     stored; footer yes" in text and "Contact force [kN]" in text
    assert main(["info", str(out), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["properties"]["result"]["status"] == "finished"


def test_info_names_the_vehicle_and_the_excitations(tmp_path, capsys):
    out = tmp_path / "x.rrd"
    assert main(["run", "koro-table2-bogie", "--duration", "0.002", "--roughness", "3", "--flat", "0.5",
                 "--corrugation", "20", "--corrugation-um", "15", "-o", str(out), "-q"]) == 0
    capsys.readouterr()
    assert main(["info", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert any(ln.startswith("vehicle      half-car on wheels 0–1, body 16 t") for ln in lines), lines
    line = next(ln for ln in lines if ln.startswith("excitation"))
    assert "roughness ISO 3095, seed 3" in line and "flat 0.5 mm" in line and "on wheel 0" in line
    assert "corrugation 15 µm, wavelength 20 mm" in line


def test_view_dry_run_prints_a_command_that_runs_without_the_venv(tmp_path, capsys, monkeypatch):
    out = tmp_path / "v.rrd"
    assert main(["run", "--duration", "0.002", "-o", str(out), "-q"]) == 0
    hint = capsys.readouterr().out.split("look at it: ")[-1].strip()
    assert hint.split()[0].startswith("/") and hint.endswith(f"view {out}")  # absolute path: no PATH needed
    monkeypatch.chdir(tmp_path)  # a relative -o still gives a hint that runs from any folder
    assert main(["run", "--duration", "0.002", "-o", "rel.rrd", "-q"]) == 0
    assert capsys.readouterr().out.split("look at it: ")[-1].strip().endswith(f"view {tmp_path / 'rel.rrd'}")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["view", str(out), "--dry-run", "--web-port", "9411", "--grpc-port", "9412"]) == 0
    cmd = capsys.readouterr().out.split()
    assert Path(cmd[0]).is_absolute() and os.access(cmd[0], os.X_OK)  # the rerun-sdk's own viewer binary
    assert cmd[1:] == ["--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", "9411", "--port", "9412",
                       str(out.resolve())]
    monkeypatch.setenv("DISPLAY", ":0")
    assert main(["view", str(out), "--dry-run"]) == 0
    assert capsys.readouterr().out.split()[1:] == [str(out.resolve())]  # the native window
    assert main(["view", str(tmp_path / "missing.rrd")]) == 2
    # the hint itself, run from a shell with a bare PATH (no venv activated; PYTHONPATH: this checkout's code)
    env = {"PATH": "/usr/bin:/bin", "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    r = subprocess.run([*hint.split(), "--dry-run"], capture_output=True, text=True, env=env)
    assert r.returncode == 0 and "--serve-web" in r.stdout, r.stderr


def test_demo_writes_the_teaching_set(tmp_path, capsys):
    code = main(["demo", "--out-dir", str(tmp_path), "--duration", "0.004", "-q"])
    assert code == 0
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["demo-car-roughness-flat.rrd", "demo-fictitious-response.rrd", "demo-joint-150kmh-14mm.rrd",
                     "demo-joint-impact.rrd", "demo-koro-table2.rrd", "demo-mesh-convergence.rrd", "demo-speeds.rrd"]
    for p in tmp_path.iterdir():
        verify(p)
    assert "/runs/hermite-e3/diff/contact_force" in entity_paths(tmp_path / "demo-fictitious-response.rrd")
    car = entity_paths(tmp_path / "demo-car-roughness-flat.rrd")
    for path in ("/wheels/vehicles/0/body", "/wheels/vehicles/0/frame_2", "/wheels/vehicles/0/suspension",
                 "/track/surface", "/series/surface_under_wheel"):
        assert path in car
    impact = entity_paths(tmp_path / "demo-joint-impact.rrd")
    for v in (50, 100, 150):  # joint impact at several speeds and gaps
        for g in (3, 6, 14):
            assert f"/runs/v{v}-g{g}/series/contact_by_rail" in impact
    assert "/track/joint/bolts" in entity_paths(tmp_path / "demo-joint-150kmh-14mm.rrd")
    out = capsys.readouterr().out
    assert "not yet" not in out
    # -q: a line naming each case and one with its file, no tables
    lines = out.strip().splitlines()
    assert len(lines) == 2 * len(names) and all(ln.startswith(("== ", "   -> ")) for ln in lines), out


def test_ctrl_c_stops_the_run_and_leaves_a_complete_file(tmp_path):
    out = tmp_path / "long.rrd"
    # a standing wheel for 20 s (320 000 steps): far longer than the test waits
    proc = subprocess.Popen([TRACKVIZ, "run", "--speed", "0", "--duration", "20", "-o", str(out), "-q", "--yes"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    growing_partial(out.parent, is_partial, "the run to write steps into its temporary file")
    assert proc.poll() is None, proc.communicate()
    assert not out.exists()  # still running: only the partial file
    os.kill(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert out.is_file() and not any(is_partial(q) for q in out.parent.iterdir())
    verify(out)
    props = properties(out)
    assert props["result"]["status"] == "cancelled"
    steps, _ = read_scalars(out, "/series/contact_force")
    assert 0 < len(steps) < 320_001 and steps[-1] == props["result"]["last_step"]


def test_serve_binds_localhost_prints_the_url_and_stops_on_ctrl_c(tmp_path):
    import socket
    import urllib.request

    with socket.socket() as s1, socket.socket() as s2:  # two free ports
        s1.bind(("127.0.0.1", 0))
        s2.bind(("127.0.0.1", 0))
        web, grpc = s1.getsockname()[1], s2.getsockname()[1]
    out = tmp_path / "served.rrd"
    proc = subprocess.Popen([TRACKVIZ, "run", "--duration", "0.01", "--serve", "--web-port", str(web),
                             "--grpc-port", str(grpc), "-o", str(out), "-q"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        url = None
        t_end = time.monotonic() + 120
        while url is None and time.monotonic() < t_end:
            line = proc.stderr.readline()
            if line.startswith("serving at "):
                url = line.split()[2]
        assert url == f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"
        with urllib.request.urlopen(url, timeout=10) as r:
            assert r.status == 200
        assert out.is_file()  # the run is finished and its file complete while it serves
        verify(out)
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=30)
    assert proc.returncode == 0
    with socket.socket() as s:
        assert s.connect_ex(("127.0.0.1", web)) != 0  # the viewer was stopped with us


def test_rerun_off_is_a_usage_error(monkeypatch, capsys, tmp_path):
    monkeypatch.setenv("RERUN", "off")
    assert main(["run", "--duration", "0.01", "-o", str(tmp_path / "off.rrd")]) == 2
    assert "RERUN=off" in capsys.readouterr().err and not list(tmp_path.iterdir())


def test_spawn_without_a_display_is_a_usage_error(monkeypatch, capsys, tmp_path):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["run", "--spawn", "--duration", "0.01", "-o", str(tmp_path / "s.rrd")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "display" in err[0] and "--serve" in err[0]
    assert not (tmp_path / "s.rrd").exists()


def test_run_says_how_many_steps_a_landing_took_in_sub_steps(tmp_path, capsys):
    """A flat makes the wheel fly (docs/model.md §8, "Sub-steps around a landing"): the run says so, and
    a bad sub-step count is rejected by name with its range."""
    out = tmp_path / "f.rrd"
    assert main(["run", "koro-table2", "--speed", "100", "--flat", "1", "--duration", "0.04", "-o", str(out)]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("landings"))
    assert line.startswith("landings    1 lost contact; ") and "taken as 16 sub-steps each" in line
    assert main(["run", "--set", "discretisation.landing_substeps=0", "-o", str(tmp_path / "g.rrd")]) == 2
    assert "discretisation.landing_substeps=0 is out of range: allowed integers 1..64" in capsys.readouterr().err
