"""A jointed recording in the real Rerun web viewer (Debian's headless Chromium, Playwright): the impact
peak survives the fully zoomed-out force plot, and the total is drawn over the per-rail lines at the joint.

The viewer draws on a canvas, so the check reads the screenshot. The force plot's scale comes from its
own two grey reference lines, the static wheel load W = m g + P (an independent closed form) at one
height and 0 kN at another; the plotted peak is where the peak marker (red diamond) sits and how high
the total's red line reaches. Averaging many steps into one pixel (the viewer's default before
min/max aggregation was set) drew this 6-step spike at about 91 % of its value.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("playwright.sync_api", reason="pip install playwright (the 'test' extra)")

from solver import RunControl
from solver.joint import jointed_table2
from trackviz import palette as C
from trackviz.runner import record_run
from trackviz.webshot import CHROMIUM, shoot, time_bar_extent

ARTIFACTS = Path(__file__).resolve().parents[1] / "test-artifacts"
pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not Path(CHROMIUM).exists(), reason=f"{CHROMIUM} missing: scripts/setup.sh --test")]
FORCE_PLOT = (slice(55, 335), slice(975, 1595))  #: rows, columns of the force plot in the 1600x1000 layout


def grey_lines(img: np.ndarray, frac: float = 0.3) -> tuple[float, float]:
    """The (sub-pixel) rows of the two horizontal neutral-grey lines that cross at least ``frac`` of the
    plot's width, upper then lower: the static wheel load and 0 kN (the light gridlines are left out).
    Antialiasing spreads a line over one or two rows, by how much depends on where it falls between
    pixel rows; its darkness (255 − level) weights its position."""
    grey = (np.ptp(img, axis=-1) <= 6) & (img.mean(axis=-1) < 225)  # neutral greys, not the light gridlines
    rows = np.nonzero(grey.mean(axis=1) > frac)[0]
    runs = np.split(rows, np.nonzero(np.diff(rows) > 1)[0] + 1) if rows.size else []
    found = []
    for run in runs:
        dark = np.array([255.0 - np.median(img[r][grey[r]].mean(axis=-1)) for r in run])
        found.append(float(np.sum(run * dark) / dark.sum()))
    assert len(found) == 2, f"expected the static-load and the 0 kN lines, found grey lines at rows {found}"
    return found[0], found[1]


def test_impact_peak_is_drawn_at_full_zoom_out(tmp_path):
    sc = jointed_table2(speed_kmh=150, gap_mm=14)
    sc = sc.replace(base=sc.base.replace(run=RunControl(end_position=sc.joint_centre + 1.0)))
    path = tmp_path / "joint.rrd"
    res = record_run(sc, path).result
    peak = float(np.max(res.contact_force[:, 0]))
    W = 697.5 * 9.81 + 56_050.0  # m g + P of the paper's Table 2 wheel
    assert peak > 1.6 * W  # the impact

    shot = shoot(path, tmp_path / "joint.png", at=0.0, time_range=(0.0, float(res.time[-1])))  # cursor off the peak
    ARTIFACTS.mkdir(exist_ok=True)
    (ARTIFACTS / "joint_force_plot.png").write_bytes(shot.path.read_bytes())
    time_bar_extent(shot.image)  # the viewer is up
    plot = shot.image[FORCE_PLOT]
    y_w, y_0 = grey_lines(plot)  # the static load W (C.REFERENCE) above 0 kN (C.UNDEFORMED)

    def kn(y: float) -> float:
        return W / 1e3 * (y_0 - y) / (y_0 - y_w)

    red = np.all(np.abs(plot - np.array(C.CONTACT_FORCE)) <= 30, axis=-1)
    ys, xs = np.nonzero(red)
    top = ys.min()
    marker = (ys <= top + 12) & (np.abs(xs - xs[ys.argmin()]) <= 8)  # the diamond: the topmost red blob
    y_marker = ys[marker].mean()
    assert kn(y_marker) == pytest.approx(peak / 1e3, rel=0.03)
    # the total's line (drawn over the per-rail lines) runs up into the marker without a gap
    x_marker = xs[marker].mean()
    rows = np.unique(ys[np.abs(xs - x_marker) <= 3])
    below = rows[rows >= ys[marker].max()]
    assert below.size and below.min() <= ys[marker].max() + 2, "the line does not reach the peak marker"
    run_end = below[np.nonzero(np.diff(below) > 2)[0][0]] if np.any(np.diff(below) > 2) else below.max()
    assert kn(run_end) <= 0.8 * peak / 1e3, "no line under the marker"
    # at the joint the per-rail lines fall to 0 (the wheel leaves one rail, then loads the other), the total
    # never below 25 kN: in the columns where a per-rail line dips under 10 kN, the total's red shows above
    # 20 kN (it is drawn on top). Right of the legend (lower left corner), which also has the colours.
    r, g, b = plot[..., 0], plot[..., 1], plot[..., 2]
    purple = ((b - g) > 60) & ((r - g) > 30) & (b > r)  # the lower rail's line, also blended with white
    orange = np.all(np.abs(plot - np.array(C.FORCE_UPPER)) <= 40, axis=-1)
    y_kn = kn(np.arange(plot.shape[0]))[:, None]
    dip = np.any((purple | orange) & (y_kn < 10.0), axis=0)
    dip[:320] = False
    cols = np.nonzero(dip)[0]
    assert cols.size >= 1, "no per-rail dip found near the joint"
    total_there = np.any(red[:, cols] & (y_kn > 20.0), axis=0)
    assert total_there.mean() >= 0.8, f"the total is hidden in {np.sum(~total_there)} of {cols.size} columns"
