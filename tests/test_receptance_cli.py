"""``trackviz receptance``: CSV, PNG and .rrd of a receptance run; bad arguments exit 2 with one line.

The expected numbers come from the solver's API (solver.analysis.frequency, solver.analysis.exact) on scenarios built
here, and from the static limit (the receptance at 10 Hz is within 2 % of the static compliance).
"""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from solver import koro_table2
from solver.analysis.exact import exact_receptance
from solver.analysis.frequency import operating_shape
from solver.model.track_model import TrackModel
from trackviz.cli import main
from trackviz.readback import blueprint_view_names, entity_paths, properties, read_component


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("receptance")
    rr.set_strict_mode(True)
    try:
        code = main(["receptance", "--element", "tim7", "--points", "60", "--exact", "--out-dir", str(d),
                     "--name", "r"])
    finally:
        rr.set_strict_mode(False)
    assert code == 0
    return d


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


def test_csv_has_fe_and_exact_per_position(outputs):
    names, data = read_csv(outputs / "r.csv")
    sc = koro_table2()
    a = sc.track.sleeper_positions
    xs, xm = a[10], a[10] + 0.29
    assert names[0] == "frequency_Hz"
    f = data[:, 0]
    assert f[0] == pytest.approx(10.0) and f[-1] == pytest.approx(3000.0) and len(f) == 60
    col = {n: data[:, i] for i, n in enumerate(names)}
    ex = exact_receptance(sc.track, sc.rail, [xs, xm], f)
    for i, x in enumerate((xs, xm)):
        np.testing.assert_allclose(col[f"exact_x{x:.3f}m_abs_m_per_N"], ex.magnitude[:, i], rtol=1e-8)
        fe = col[f"tim7_e3_x{x:.3f}m_abs_m_per_N"]
        assert fe[0] == pytest.approx(ex.magnitude[0, i], rel=0.01)  # 10 Hz: the static limit
        assert abs(col[f"tim7_e3_x{x:.3f}m_phase_deg"][0]) < 5.0


def test_png_and_recording(outputs):
    assert (outputs / "r.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rrd = outputs / "r.rrd"
    paths = entity_paths(rrd)
    for slug in ("full-track", "pinned-pinned"):
        assert f"/shapes/{slug}/track/rail" in paths
        assert f"/shapes/{slug}/track/sleepers" in paths
    assert any(p.startswith("/receptance/magnitude/curves/") for p in paths)
    views = blueprint_view_names(rrd)
    assert any("Receptance" in v for v in views) and any("pinned–pinned" in v for v in views)
    props = properties(rrd)
    f_pp = float(props["receptance"]["pinned-pinned_Hz"])
    assert 900 < f_pp < 1100
    phase, strips = read_component(rrd, "/shapes/pinned-pinned/track/rail", "LineStrips3D:strips", "phase_deg")
    assert list(phase) == list(range(0, 360, 10))
    z0 = np.array([p[2] for p in strips[0].as_py()[0]])
    z180 = np.array([p[2] for p in strips[18].as_py()[0]])
    np.testing.assert_allclose(z180, -z0, atol=1e-6)  # half a period later the shape is mirrored
    sc = koro_table2().replace(discretisation=koro_table2().discretisation.__class__("tim7", 3, 1 / 16000))
    a = sc.track.sleeper_positions
    ods = operating_shape(TrackModel(sc), float(a[10] + 0.29), f_pp)
    want = -ods.rail.real / np.abs(ods.rail).max() * 0.15  # peak drawn 0.15 m, u down -> z up
    np.testing.assert_allclose(z0, want, atol=2e-6)


def _static(rrd: Path, entity: str, component: str) -> list:
    _, v = read_component(rrd, entity, component, index=None)
    return v.to_pylist()[-1]


def _vertices(rrd: Path, entity: str) -> np.ndarray:
    return np.concatenate([np.array(s) for s in _static(rrd, entity, "LineStrips2D:strips")])


def test_recording_names_fe_and_exact_in_a_legend_and_draws_them_differently(outputs):
    """FE solid in the run colours, exact dashed in black, each named once in a legend off the curves."""
    rrd = outputs / "r.rrd"
    paths = entity_paths(rrd)
    entries = sorted(p for p in paths if re.fullmatch(r"/receptance/magnitude/legend/\d+", p))
    names = [_static(rrd, f"{p}/name", "Points2D:labels")[0] for p in entries]
    assert len(names) == 4 and len(set(names)) == 4
    assert sum(n.startswith("FE tim7 e3") for n in names) == 2 and sum(n.startswith("exact") for n in names) == 2
    assert sum("mid-span" in n for n in names) == 2 and sum("over a sleeper" in n for n in names) == 2
    colour = {n: _static(rrd, p, "LineStrips2D:colors")[0] for n, p in zip(names, entries, strict=True)}
    fe = [colour[n] for n in names if n.startswith("FE")]
    exact = [colour[n] for n in names if n.startswith("exact")]
    assert len(set(fe)) == 2 and len(set(exact)) == 1 and not set(fe) & set(exact)
    for i in (0, 1):
        fe_strips = _static(rrd, f"/receptance/magnitude/curves/tim7_e3/x{i}", "LineStrips2D:strips")
        ex_strips = _static(rrd, f"/receptance/magnitude/curves/exact/x{i}", "LineStrips2D:strips")
        assert len(fe_strips) == 1 and len(ex_strips) > 20  # solid; dashed
        assert _static(rrd, f"/receptance/magnitude/curves/exact/x{i}", "LineStrips2D:colors")[0] == exact[0]
        assert _static(rrd, f"/receptance/magnitude/curves/tim7_e3/x{i}", "LineStrips2D:colors")[0] in fe
    # the legend (samples and the room their names take) holds no curve point
    samples = np.concatenate([_vertices(rrd, p) for p in entries])
    curves = np.concatenate([_vertices(rrd, p) for p in paths if p.startswith("/receptance/magnitude/curves/")])
    x0, x1 = samples[:, 0].min() - 0.6, samples[:, 0].max() + 0.6
    y0, y1 = samples[:, 1].min() - 0.02, samples[:, 1].max() + 0.1
    inside = (curves[:, 0] > x0) & (curves[:, 0] < x1) & (curves[:, 1] > y0) & (curves[:, 1] < y1)
    assert not np.any(inside)


def test_characteristic_frequencies_are_marked_on_the_exact_curve(outputs):
    """The pinned–pinned mark sits on the exact mid-span curve at the exact curve's own peak (not at the FE
    model's frequency), the full-track one on the exact curve over the sleeper; the labels are on rows of
    their own above every curve, so none overlaps another."""
    rrd = outputs / "r.rrd"
    sc = koro_table2()
    xm = float(sc.track.sleeper_positions[10] + 0.29)
    f = np.linspace(850.0, 1150.0, 3001)
    f_peak = f[np.argmax(exact_receptance(sc.track, sc.rail, [xm], f).magnitude[:, 0])]
    pos = np.array(_static(rrd, "/receptance/magnitude/marks/pinned-pinned", "Points2D:positions")[0])
    assert 10 ** pos[0] == pytest.approx(f_peak, rel=1e-3)
    label = _static(rrd, "/receptance/magnitude/marks/pinned-pinned/label", "Points2D:labels")[0]
    assert f"{f_peak:.0f} Hz exact" in label
    for slug, curve in (("pinned-pinned", "exact/x1"), ("full-track", "exact/x0")):
        p = np.array(_static(rrd, f"/receptance/magnitude/marks/{slug}", "Points2D:positions")[0])
        v = _vertices(rrd, f"/receptance/magnitude/curves/{curve}")
        assert np.min(np.hypot(*(v - p).T)) < 1e-6, slug  # a vertex of the drawn curve
    marks = sorted({p.split("/")[4] for p in entity_paths(rrd) if p.startswith("/receptance/magnitude/marks/")})
    assert len(marks) >= 3
    rows = [_static(rrd, f"/receptance/magnitude/marks/{m}/label", "Points2D:positions")[0][1] for m in marks]
    curves = np.concatenate([_vertices(rrd, p) for p in entity_paths(rrd)
                             if p.startswith("/receptance/magnitude/curves/")])
    assert np.min(np.diff(sorted(rows))) > 0.1 and max(rows) < curves[:, 1].min()  # (the view's y points down)


def test_compared_meshes_are_told_apart_by_their_dashes(tmp_path):
    """One element at two meshes: one colour, solid and dashed, in the recording as in the PNG."""
    assert main(["receptance", "--compare-meshes", "1,2", "--element", "tim7", "--points", "30", "--out-dir",
                 str(tmp_path), "--name", "m"]) == 0
    rrd = tmp_path / "m.rrd"
    one = _static(rrd, "/receptance/magnitude/curves/tim7_e1/x0", "LineStrips2D:strips")
    two = _static(rrd, "/receptance/magnitude/curves/tim7_e2/x0", "LineStrips2D:strips")
    assert len(one) == 1 and len(two) > 10
    colours = {_static(rrd, f"/receptance/magnitude/curves/tim7_e{n}/x0", "LineStrips2D:colors")[0] for n in (1, 2)}
    assert len(colours) == 1
    names = [_static(rrd, f"{p}/name", "Points2D:labels")[0] for p in entity_paths(rrd)
             if re.fullmatch(r"/receptance/magnitude/legend/\d+", p)]
    assert sorted(n.split(",")[0] for n in names) == ["FE tim7 e1", "FE tim7 e2"]


def test_compare_and_jointed(tmp_path, capsys):
    code = main(["receptance", "--compare-elements", "tim7,hermite", "--compare-meshes", "1,2", "--points", "20",
                 "--out-dir", str(tmp_path), "--name", "c", "--no-recording"])
    assert code == 0
    names, _ = read_csv(tmp_path / "c.csv")
    stems = {n.split("_x")[0] for n in names[1:]}
    assert stems == {"tim7_e1", "tim7_e2", "hermite_e1", "hermite_e2"}
    assert not (tmp_path / "c.rrd").exists()
    code = main(["receptance", "koro-joint", "--points", "20", "--out-dir", str(tmp_path), "--name", "j",
                 "--decay-rate"])
    assert code == 0
    assert (tmp_path / "j.rrd").exists() and (tmp_path / "j-decay.csv").exists()
    assert "/shapes/full-track/track/joint_bar" in entity_paths(tmp_path / "j.rrd")
    out = capsys.readouterr().out
    assert "full-track resonance" in out and "decay rate" in out


@pytest.mark.parametrize("argv,words", [
    (["--f-min", "100", "--f-max", "50"], "--f-max"),
    (["--x", "-3"], "--x"),
    (["--x", "100"], "--x"),
    (["--points", "1"], "--points"),
    (["--compare-elements", "beam"], "--compare-elements"),
    (["koro-joint", "--exact"], "--exact"),
    (["--f-min", "-1"], "--f-min"),
    (["--compare-meshes", "64"], "elements_per_span"),
    (["--name", "a/b"], "--name"),
    (["nope"], "unknown preset"),
])
def test_bad_arguments_exit_2_with_one_line(argv, words, capsys, tmp_path):
    code = main(["receptance", *argv, "--points", "5", "--out-dir", str(tmp_path)] if "--points" not in argv
                else ["receptance", *argv, "--out-dir", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2
    assert words in err and len(err.strip().splitlines()) == 1, err
    assert not list(tmp_path.glob("*.partial*"))
