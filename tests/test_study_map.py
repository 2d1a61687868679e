"""``trackviz study-map`` on a tiny grid: the CSV has each case's row as run alone, the PNG's cells
and the recording's tensor and image hold the CSV's values, the files are replaced as a set, and bad
arguments exit 2 naming the option and its range.

The expected rows come from :func:`solver.joint.run_case` on scenarios built here with the solver's
API (``jointed_table2`` with a short wheel path), not from trackviz's planning or batching.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import matplotlib
import numpy as np
import pytest
import rerun as rr
from conftest import interrupted, old_output_set
from test_study_cli import AFTER, BEFORE, tiny_toml  # the same tiny case around the joint

from solver import RunControl
from solver.joint import StudyRow, jointed_table2, run_case
from trackviz import study_map
from trackviz.cli import main
from trackviz.readback import blueprint_view_names, properties, read_component

SPEEDS, GAPS = (80.0, 160.0), (0.0, 10.0)


def expected_rows() -> list[StudyRow]:
    out = []
    for v in SPEEDS:
        for g in GAPS:
            sc = jointed_table2(speed_kmh=v, gap_mm=g)
            xj, b = sc.joint_centre, sc.base
            sc = sc.replace(base=b.replace(wheels=dataclasses.replace(b.wheels, positions=(xj - BEFORE,)),
                                           run=RunControl(end_position=xj + AFTER)))
            out.append(run_case(sc)[0])
    return out


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        return list(csv.DictReader(fh))


def _args(toml: Path, out: Path, *extra: str) -> list[str]:
    return ["study-map", str(toml), "--speeds", ",".join(f"{v:g}" for v in SPEEDS), "--gaps",
            ",".join(f"{g:g}" for g in GAPS), "--workers", "1", "--out-dir", str(out), *extra]


@pytest.fixture(scope="module")
def map_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("map")
    rr.set_strict_mode(True)
    try:
        code = main(_args(tiny_toml(d / "tiny.toml"), d / "out"))
    finally:
        rr.set_strict_mode(False)
    return code, d / "out"


def csv_grid(rows: list[dict[str, str]]) -> np.ndarray:
    """(gaps, speeds) peak force [kN] from the CSV rows."""
    grid = np.full((len(GAPS), len(SPEEDS)), np.nan)
    for r in rows:
        grid[GAPS.index(float(r["gap_mm"])), SPEEDS.index(float(r["speed_kmh"]))] = float(r["peak_force_lower_kN"])
    return grid


def test_map_csv_has_each_case_as_run_alone(map_run):
    code, out = map_run
    assert code == 0
    assert sorted(p.name for p in out.iterdir()) == ["study-map.csv", "study-map.png", "study-map.rrd"]  # no partials
    rows = _rows(out / "study-map.csv")
    exp = expected_rows()
    assert len(rows) == len(exp) == 4
    for got, e in zip(rows, exp, strict=True):
        assert float(got["speed_kmh"]) == pytest.approx(e.speed_kmh) and float(got["gap_mm"]) == pytest.approx(e.gap_mm)
        assert got["status"] == "finished"
        assert float(got["peak_force_lower_kN"]) == pytest.approx(e.peak_force_lower_kN, rel=1e-9)
        assert float(got["peak_position_mm"]) == pytest.approx(e.peak_position_mm, rel=1e-9, abs=1e-9)


def test_heat_map_png_cells_have_the_csv_values(map_run, tmp_path):
    _, out = map_run
    table = _rows(out / "study-map.csv")
    grid = csv_grid(table)
    # draw the CSV's rows again to learn where the cells are (the same grid, the same layout)
    types = {f.name: f.type for f in dataclasses.fields(StudyRow)}
    rows = [StudyRow(**{k: {"float": float, "int": int}.get(types[k], str)(x) for k, x in r.items()}) for r in table]
    layout = study_map.heat_map(study_map.grid_of(rows, SPEEDS, GAPS), tmp_path / "again.png")
    img = matplotlib.image.imread(out / "study-map.png")[..., :3]
    assert img.shape[:2] == layout.size_px
    assert layout.vmin == pytest.approx(np.nanmin(grid)) and layout.vmax == pytest.approx(np.nanmax(grid))
    lut = matplotlib.colormaps[study_map.CMAP](np.linspace(0, 1, 256))[:, :3]
    for j in range(len(GAPS)):
        for i in range(len(SPEEDS)):
            r, c = layout.sample_px[j, i]
            k = np.argmin(np.sum((lut - img[r, c]) ** 2, axis=1))
            assert np.sum((lut[k] - img[r, c]) ** 2) < 1e-4  # a colour of the scale
            value = layout.vmin + k / 255 * (layout.vmax - layout.vmin)
            assert value == pytest.approx(grid[j, i], abs=1.5 * (layout.vmax - layout.vmin) / 255)


def test_map_recording_holds_the_heat_map_and_the_grid(map_run, capsys):
    _, out = map_run
    rrd, png = out / "study-map.rrd", out / "study-map.png"
    grid = csv_grid(_rows(out / "study-map.csv"))
    _, tensor = read_component(rrd, "/map/peak_force_lower", "Tensor:data", index=None)
    t = tensor.to_pylist()[-1][0]
    assert t["shape"] == [len(GAPS), len(SPEEDS)]
    np.testing.assert_array_equal(np.asarray(t["buffer"]).reshape(t["shape"]), grid)
    _, blob = read_component(rrd, "/map/heat_map", "EncodedImage:blob", index=None)
    assert bytes(blob.to_pylist()[-1][0]) == png.read_bytes()
    _, doc = read_component(rrd, "/map/table", "TextDocument:text", index=None)
    assert f"{grid[1, 1]:.2f}" in doc.to_pylist()[-1][0]
    assert "Peak lower-rail force [kN] over speed [km/h] × gap [mm]" in blueprint_view_names(rrd)
    # the tensor view's colour bar: the cells' range, low to high, on the cells' value range, ends named in kN
    lo, hi = float(np.nanmin(grid)), float(np.nanmax(grid))
    _, bar = read_component(rrd, "/map/colour_scale", "Tensor:data", index=None)
    b = bar.to_pylist()[-1][0]
    row = np.asarray(b["buffer"]).reshape(b["shape"])[0]
    assert row[0] == pytest.approx(lo) and row[-1] == pytest.approx(hi) and np.all(np.diff(row) > 0)
    for e in ("/map/colour_scale", "/map/peak_force_lower"):
        _, vr = read_component(rrd, e, "Tensor:value_range", index=None)
        assert vr.to_pylist()[-1][0] == pytest.approx([lo, hi])
    assert f"Colour scale of the cells [kN]: {lo:.1f} (left) … {hi:.1f} (right)" in blueprint_view_names(rrd)
    props = properties(rrd)
    assert props["trackviz"]["kind"] == "study-map" and props["map"]["speeds_kmh"] == "80,160"
    capsys.readouterr()
    assert main(["info", str(rrd)]) == 0
    info = capsys.readouterr().out
    assert "study-map: 4 cases" in info and f"{np.nanmax(grid):.2f} kN" in info


def test_a_failed_case_is_absent_and_marked():
    ok = [StudyRow(v, g, 70.0 + v / 10 + g, 1.1, 0, 0, 0, 0, "finished", 0) for v in SPEEDS for g in GAPS]
    rows = [study_map.absent_if_failed(dataclasses.replace(r, status="failed")) if k == 1 else r
            for k, r in enumerate(ok)]
    assert math.isnan(rows[1].peak_force_lower_kN) and rows[1].status == "failed"
    grid = study_map.grid_of(rows, SPEEDS, GAPS)
    assert grid.failed.sum() == 1 and grid.failed[1, 0]  # case 1: 80 km/h, 10 mm
    assert grid.value_range() == (pytest.approx(78.0), pytest.approx(96.0))  # without the failed case
    assert "—" in study_map.markdown_grid(grid)


def test_map_replaces_an_earlier_set_only_when_complete(tmp_path, monkeypatch, capsys):
    out = tmp_path / "out"
    out.mkdir()
    old = old_output_set(out, "study-map")
    monkeypatch.setattr(study_map, "record_map", interrupted)
    assert main(_args(tiny_toml(tmp_path / "tiny.toml"), out, "--speeds", "100", "--gaps", "6")) == 130
    assert all(p.read_text() == f"old {n}" for n, p in old.items())
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in old.values())  # no partial left


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--speeds", "500"], ["--speeds", "500 km/h is out of range", "(0, 400] km/h"]),
        (["--speeds", "0"], ["--speeds", "(0, 400] km/h"]),
        (["--gaps", "60"], ["--gaps", "[0, 50] mm"]),
        (["--gaps", "-1"], ["--gaps", "[0, 50] mm"]),
        (["--speeds", "10:200:1"], ["--speeds", "N in 2..100"]),
        (["--speeds", "50:20:5"], ["--speeds", "LO < HI"]),
        (["--speeds", "50,50"], ["--speeds", "repeated"]),
        (["--speeds", "fast"], ["--speeds", "not a number"]),
        (["--workers", "0"], ["--workers"]),
        (["--name", "a/b"], ["--name"]),
    ],
)
def test_bad_map_arguments_exit_2_with_one_line(args, words, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["study-map", *args]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert all(w in err for w in words) and "Traceback" not in err, err
    assert not (tmp_path / "recordings").exists()


def test_grid_ranges_give_evenly_spaced_values():
    parse = study_map.grid_values("--speeds", "km/h", 0.0, 400.0, True)
    assert parse("20:200:10") == pytest.approx(np.linspace(20, 200, 10))
    assert parse("50, 150") == [50.0, 150.0]
    assert len(study_map.DEFAULT_SPEEDS_KMH) == 20 and len(study_map.DEFAULT_GAPS_MM) == 10
