"""``trackviz edge-table`` on two wheel positions: the CSV is the solver's table and loads as an edge
table, the PNG and the .rrd (one pressure image per s on the timeline ``s_mm``) are written and
complete, and bad inputs give one line naming the option, exit code 2.

The expected κ, α come from :func:`solver.analysis.rail_end_contact.compute_table` called directly.
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from solver.analysis.rail_end_contact import EdgeGeometry, GridSpec, compute_table
from solver.joint import EdgeContactTable
from trackviz.cli import main
from trackviz.readback import blueprint_view_names, entity_paths, has_footer, read_component, read_scalars

S_MM = (-5.0, 10.0)


@pytest.fixture(scope="module")
def edge_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("edge")
    rr.set_strict_mode(True)
    printed = io.StringIO()
    try:
        with contextlib.redirect_stdout(printed):
            code = main(["edge-table", "--s-mm=" + ",".join(f"{s:g}" for s in S_MM), "--n-delta", "3",
                         "--grid", "coarse", "--out-dir", str(out), "-q"])
    finally:
        rr.set_strict_mode(False)
    return code, out, printed.getvalue()


def test_edge_table_says_how_to_open_the_recording_from_any_shell(edge_run):
    """Not `rerun FILE` (the venv's rerun is not on PATH outside it): `trackviz view` by its full path."""
    _, out, printed = edge_run
    line = next(ln for ln in printed.splitlines() if ln.startswith("recording"))
    assert "open with: rerun" not in line
    cmd = line.split("look at it: ", 1)[1].split()
    assert Path(cmd[0]).is_absolute() and Path(cmd[0]).exists() and "view" in cmd
    assert Path(cmd[-1]) == (out / "edge-table.rrd").absolute()


def test_edge_table_writes_the_solvers_table(edge_run):
    code, out, _ = edge_run
    assert code == 0
    table = EdgeContactTable.from_file(out / "edge-table.csv")
    expected = compute_table(EdgeGeometry(), S_MM, GridSpec(24, 10), n_delta=3)
    np.testing.assert_allclose(np.array(table.s) * 1e3, S_MM)
    np.testing.assert_allclose(table.kappa, [f.kappa for f in expected.fits], atol=1e-4)
    np.testing.assert_allclose(table.alpha, [f.alpha for f in expected.fits], atol=1e-4)
    text = (out / "edge-table.csv").read_text()
    assert "hetenyi" in text and "k_c = 9.06886e+10" in text and "H = 0.08 m" in text
    png = out / "edge-table.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(out.glob(".*partial*"))  # every file renamed into place


def test_edge_table_recording_has_a_pressure_image_per_position(edge_run):
    _, out, _ = edge_run
    rrd = out / "edge-table.rrd"
    assert has_footer(rrd)
    assert {"/edge/pressure", "/edge/kappa", "/edge/alpha", "/edge/load", "/edge/table"} <= set(entity_paths(rrd))
    s, kappa = read_scalars(rrd, "/edge/kappa", index="s_mm")
    np.testing.assert_array_equal(s, S_MM)
    table = EdgeContactTable.from_file(out / "edge-table.csv")
    np.testing.assert_allclose(kappa[:, 0], table.kappa, atol=1e-4)
    s_img, _ = read_component(rrd, "/edge/pressure", "Image:buffer", index="s_mm")
    np.testing.assert_array_equal(s_img, S_MM)
    names = blueprint_view_names(rrd)
    assert "Pressure patch at δ_ref [MPa] (x as s [mm])" in names
    assert all("against s [mm]" in n for n in names if n.startswith(("κ", "α", "load")))


@pytest.mark.parametrize(("args", "needle"), [
    (["--wheel-radius", "-1"], "--wheel-radius"),
    (["--crown-radius", "50"], "--crown-radius"),
    (["--nu", "0.6"], "--nu"),
    (["--s-mm=200"], "--s-mm"),
    (["--s-mm=1,1"], "--s-mm"),
    (["--grid", "huge"], "--grid"),
    (["--name", "a/b"], "--name"),
])
def test_bad_edge_table_input_is_one_line_naming_the_option(args, needle, tmp_path, capsys):
    assert main(["edge-table", *args, "--out-dir", str(tmp_path), "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err and "Traceback" not in err


def test_pressure_scale_is_set_by_the_hertz_patches_not_the_edge_singularity():
    """A patch at the rail end with a 20 000 MPa singularity and one 80 mm onto the rail peaking at 1 100 MPa:
    the scale's top is 1.5 × 1 100 MPa, so the Hertz patch fills two thirds of it instead of 5 %."""
    from solver.analysis.rail_end_contact import Patch
    from trackviz.edge_table import pressure_scale

    hertz = np.full((12, 12), np.nan)
    hertz[1:11, 1:11] = np.linspace(300e6, 1100e6, 100).reshape(10, 10)  # a patch of 100 cells, as the solver's
    edge = hertz.copy()
    edge[1, 1] = 20_000e6
    patches = [Patch(1.0, 0.0, 0.0, edge, None), Patch(1.0, 0.0, 0.0, hertz, None)]
    assert pressure_scale([0.0, 0.08], patches) == pytest.approx(1650.0)
    # none clear of the edge: the 98th percentile, so one cell's singularity does not set it
    assert pressure_scale([0.0], patches[:1]) < 1100.0 * 1.01


def test_patch_image_axis_is_s_so_a_hertz_patch_centres_on_the_wheel():
    """Clear of the rail end the patch is Hertz's ellipse, symmetric about the point under the wheel centre:
    on the image's x axis (the timeline's s, distance onto the rail) its pressure-weighted centre is at x = s,
    not at −s; the gap (no rail) lies below 0."""
    from trackviz.edge_table import PATCH_X_LABEL, _unfold

    s_mm = 30.0
    table = compute_table(EdgeGeometry(), [s_mm], GridSpec(24, 10), n_delta=3)
    x, y, p = _unfold(table.patches[0])
    assert np.all(np.diff(x) > 0) and x[0] >= 0.0  # the rail only: from its end onto it
    xc = 0.5 * (x[1:] + x[:-1])
    area = np.outer(np.diff(x), np.diff(y))
    centre = float(np.sum(xc[:, None] * p * area) / np.sum(p * area))
    assert centre == pytest.approx(s_mm, abs=0.5)  # cells here are ~1 mm
    assert "as s" in PATCH_X_LABEL and "[mm]" in PATCH_X_LABEL
