"""``trackviz study`` on a tiny grid: table, CSV rows equal to ``run_study``, PNG, one .rrd; bad args exit 2.

The expected rows come from :func:`trackviz.sweep.run_study` on scenarios built here with the solver's
API (``jointed_table2`` with a short wheel path), not from trackviz's planning.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from solver import RunControl
from solver.joint import jointed_table2, run_case
from solver.model.track_model import LOWER
from solver.units import to_kn
from trackviz.cli import main
from trackviz.readback import blueprint_view_names, entity_paths, properties, read_component, read_scalars
from trackviz.sweep import run_study

SPEEDS, GAPS = (100.0, 150.0), (0.0, 6.0)
BEFORE, AFTER = 0.12, 0.10  # wheel path around the joint [m]


@pytest.fixture(autouse=True)
def strict():
    rr.set_strict_mode(True)
    yield
    rr.set_strict_mode(False)


def expected_scenarios():
    out = []
    for v in SPEEDS:
        for g in GAPS:
            sc = jointed_table2(speed_kmh=v, gap_mm=g)
            xj, b = sc.joint_centre, sc.base
            out.append(sc.replace(base=b.replace(wheels=dataclasses.replace(b.wheels, positions=(xj - BEFORE,)),
                                                 run=RunControl(end_position=xj + AFTER))))
    return out


def tiny_toml(path: Path) -> Path:
    xj = jointed_table2().joint_centre
    path.write_text(f'preset = "koro-joint"\nname = "tiny"\n[wheels]\npositions = [{xj - BEFORE!r}]\n'
                    f'[run]\nend_position = {xj + AFTER!r}\n')
    return path


@pytest.fixture(scope="module")
def study_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("study")
    toml = tiny_toml(d / "tiny.toml")
    rr.set_strict_mode(True)
    code = main(["study", str(toml), "--speeds", ",".join(f"{v:g}" for v in SPEEDS),
                 "--gaps", ",".join(f"{g:g}" for g in GAPS), "--workers", "1", "--out-dir", str(d / "out")])
    rr.set_strict_mode(False)
    return code, d / "out", run_study(expected_scenarios(), workers=1)


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        return list(csv.DictReader(fh))


def test_study_csv_rows_match_run_study(study_run, capsys):
    code, out, expected = study_run
    assert code == 0
    rows = _rows(out / "study.csv")
    assert len(rows) == len(expected.rows) == len(SPEEDS) * len(GAPS)
    assert "error_bar_kN" not in rows[0]  # no convergence check: no (NaN) columns for it
    for got, exp in zip(rows, expected.row_dicts(), strict=True):
        for field, value in exp.items():
            if field == "solver_time_s":
                continue
            if isinstance(value, float):
                g = float(got[field])
                assert (math.isnan(g) and math.isnan(value)) or g == value, (field, got[field], value)
            else:
                assert got[field] == str(value)


def test_study_writes_a_png_figure(study_run):
    _, out, _ = study_run
    png = out / "study.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000


def test_study_recording_has_every_run_and_an_overlay_blueprint(study_run):
    _, out, expected = study_run
    rrd = out / "study.rrd"
    paths = set(entity_paths(rrd))
    for k, (v, g) in enumerate((v, g) for v in SPEEDS for g in GAPS):
        lab = f"v{v:g}-g{g:g}"
        assert {f"/runs/{lab}/series/contact_by_rail", f"/runs/{lab}/track/joint/bar",
                f"/runs/{lab}/track/joint/bolts", f"/runs/{lab}/events"} <= paths
        steps, F = read_scalars(rrd, f"/runs/{lab}/series/contact_by_rail")
        res = expected.results[k]
        np.testing.assert_array_equal(steps, res.step)
        f = res.rail_contact_force[:, 0]
        np.testing.assert_array_equal(F, to_kn(np.where(f > 0, f, np.nan)))  # absent on a rail not touched
        props = properties(rrd)
        assert props[f"runs/{lab}/joint"]["gap_mm"] == pytest.approx(g)
        assert props[f"runs/{lab}/result"]["peak_force_lower_kN"] == expected.rows[k].peak_force_lower_kN
    assert "/study/table" in paths
    _, doc = read_component(rrd, "/study/table", "TextDocument:text", index=None)
    assert "v150-g6" in doc.to_pylist()[-1][0]
    assert "| v100-g0 | teal |" in doc.to_pylist()[-1][0]  # the table names each run's colour (no legend)
    view = "Contact force per rail, all runs [kN] against wheel x [mm] (runs: see the table)"
    assert view in blueprint_view_names(rrd)
    assert properties(rrd)["trackviz"]["kind"] == "study"


def test_study_prints_table_and_progress(tmp_path, capsys):
    toml = tiny_toml(tmp_path / "tiny.toml")
    assert main(["study", str(toml), "--speeds", "150", "--gaps", "6", "--workers", "1", "--out-dir",
                 str(tmp_path), "--name", "one", "--no-recording"]) == 0
    cap = capsys.readouterr()
    assert "peak lower" in cap.out and "150.0" in cap.out and "wall time" in cap.out
    assert "[1/1] v150-g6" in cap.err
    assert "solver" not in cap.err.split("[1/1]")[1].splitlines()[0]  # no per-case share of a batch's time
    assert (tmp_path / "one.csv").exists() and (tmp_path / "one.png").exists()
    assert not (tmp_path / "one.rrd").exists()


def _extrapolate(f0: float, f1: float, f2: float) -> tuple[float, float]:
    """(observed order, limit − f0) of three values at h, h/2, h/4 (written out here, not the solver's)."""
    q = (f1 - f0) / (f2 - f1)
    if not q > 1:
        return math.nan, math.nan
    return math.log2(q), f2 + (f2 - f1) / (q - 1) - f0


def test_study_convergence_check_writes_the_error_columns_and_bars(tmp_path, capsys):
    toml = tiny_toml(tmp_path / "tiny.toml")
    assert main(["study", str(toml), "--speeds", "100", "--gaps", "6", "--workers", "1", "--out-dir",
                 str(tmp_path), "--name", "chk", "--check-convergence"]) == 0
    cap = capsys.readouterr()
    assert "dt err" in cap.out and "[3/5] v100-g6 dt/4" in cap.err and "[5/5] v100-g6 mesh x4" in cap.err
    (row,) = _rows(tmp_path / "chk.csv")
    assert row["mesh_elements_per_span"] == "3" and float(row["dt_s"]) == pytest.approx(1 / 16000)
    # the refined peaks are those of independent runs of the refined scenario (the solver's own API)
    (sc,) = expected_scenarios()[1:2]  # 100 km/h, 6 mm
    d = sc.base.discretisation
    for col, (dt, n) in {"peak_dt2_kN": (d.dt / 2, 3), "peak_dt4_kN": (d.dt / 4, 3),
                         "peak_mesh2_kN": (d.dt, 6), "peak_mesh4_kN": (d.dt, 12)}.items():
        fine = sc.replace(base=sc.base.replace(discretisation=dataclasses.replace(d, dt=dt, elements_per_span=n)))
        assert float(row[col]) == pytest.approx(run_case(fine)[0].peak_force_lower_kN, rel=1e-9), col
    f0 = float(row["peak_force_lower_kN"])
    bar = 0.0
    for kind in ("dt", "mesh"):
        order, err = _extrapolate(f0, float(row[f"peak_{kind}2_kN"]), float(row[f"peak_{kind}4_kN"]))
        got_order, got_err = float(row[f"{kind}_order"]), float(row[f"{kind}_error_kN"])
        assert (math.isnan(order) and math.isnan(got_order)) or got_order == pytest.approx(order), kind
        assert (math.isnan(err) and math.isnan(got_err)) or got_err == pytest.approx(err), kind
        f1, f2 = float(row[f"peak_{kind}2_kN"]), float(row[f"peak_{kind}4_kN"])
        # Roache: 1.25 × |error| with an observed order, else 3 × the larger change (a bound)
        bar += 1.25 * abs(err) if math.isfinite(err) else 3.0 * max(abs(f1 - f0), abs(f2 - f1))
    got_bar = float(row["error_bar_kN"])
    assert got_bar == pytest.approx(bar)
    # the recording draws the bar
    paths = set(entity_paths(tmp_path / "chk.rrd"))
    assert "/study/peaks/points" in paths
    assert "/study/peaks/error_bars" in paths
    assert (tmp_path / "chk.png").stat().st_size > 20_000


def test_run_check_convergence_prints_the_peak_errors(tmp_path, capsys):
    toml = tiny_toml(tmp_path / "tiny.toml")
    assert main(["run", str(toml), "--speed", "100", "--gap", "6", "-o", str(tmp_path / "r.rrd"), "-q",
                 "--check-convergence"]) == 0
    out = capsys.readouterr().out
    (sc,) = expected_scenarios()[1:2]  # 100 km/h, 6 mm
    d = sc.base.discretisation
    # `run` prints (and checks) the largest sample of the lower rail's force, not the study's interpolated peak
    peaks = [float(np.max(run_case(sc.replace(base=sc.base.replace(discretisation=dataclasses.replace(d, dt=d.dt / k))))
                          [1].rail_contact_force[:, 0, LOWER])) / 1e3 for k in (1, 2, 4)]
    order, err = _extrapolate(*peaks)
    line = next(x for x in out.splitlines() if x.startswith("error of lower rail"))
    if math.isfinite(err):
        assert f"Δt error {err:+.3g} kN (order {order:.2f})" in line
    else:
        assert "Δt error: none" in line


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--speeds", "fast"], "--speeds"),
        (["--speeds", "0"], "speeds must be > 0"),
        (["--gaps", "-1"], "gaps must be >= 0"),
        (["--gaps", "60"], "gap"),
        (["--speeds", "50,50"], "repeated"),
        (["--workers", "0"], "--workers"),
        (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "not both"),
        (["no-such-preset"], "unknown preset"),
        (["--element", "cubic"], "--element"),
        (["--name", "a/b"], "--name"),
        (["--set", "joint.bar.nope=1"], "nope"),
        (["--scheduler", "foo"], "study.scheduler"),
        (["--scheduler", "http://x:1"], "unknown address scheme"),
    ],
)
def test_bad_study_arguments_exit_2_with_one_line(args, words, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["study", *args]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert words in err and "Traceback" not in err
    assert not (tmp_path / "recordings").exists()


def test_study_on_a_dask_cluster_gives_the_same_rows(tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    toml = tiny_toml(tmp_path / "tiny.toml")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cl:
        code = main(["study", str(toml), "--speeds", "150", "--gaps", "6", "--scheduler", cl.scheduler_address,
                     "--out-dir", str(tmp_path), "--no-recording", "-q"])
    assert code == 0
    assert "dask" in capsys.readouterr().out
    exp = run_study(expected_scenarios()[-1:], workers=1).rows[0]
    got = _rows(tmp_path / "study.csv")[0]
    assert float(got["peak_force_lower_kN"]) == exp.peak_force_lower_kN


def test_study_plots_against_x_name_their_units(study_run):
    from conftest import assert_position_axes_have_units

    assert_position_axes_have_units(study_run[1] / "study.rrd", "/study/table")


def test_study_3d_tabs_follow_their_own_wheel(study_run):
    from trackviz.readback import blueprint_view_property

    tracked = blueprint_view_property(study_run[1] / "study.rrd", "EyeControls3D:tracking_entity")
    labels = [f"v{v:g}-g{g:g}" for v in SPEEDS for g in GAPS]
    assert {n: t for n, t in tracked.items() if n.startswith("3D ")} == {
        f"3D {lab}": f"/runs/{lab}/wheels/0/body/camera_frame" for lab in labels}
