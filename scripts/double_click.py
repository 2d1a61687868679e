"""Does a double-click bring a zoomed 3D view back? Checked in the real Rerun web viewer (headless Chromium).

    .venv/bin/python scripts/double_click.py FILE.rrd [--shot-dir DIR] [--at X Y]

Opens ``FILE.rrd`` (a trackviz run: its 3D view fills the upper left), waits until it is drawn and paused,
zooms the 3D view by six scroll-wheel steps, double-clicks at ``--at`` (default: the view's empty background),
and prints how much of the 3D view changed: by the zoom, and after the double-click against the start and
against the zoomed view (0 against the start: the view came back; 0 against the zoomed view: nothing
happened). Every wait is for a condition, at most ``--timeout`` s. Results: docs/usage.md, "Reading the views".
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from trackviz.webshot import _Waiter, has_time_bar, viewer_page  # noqa: E402

VIEW_3D = (slice(60, 730), slice(0, 950))  #: the 3D view's pixels (rows, columns) at 1600 x 1000
ZOOM_AT = (480, 420)  #: where the wheel zooms (the track)
BACKGROUND = (170, 170)  #: empty sky above the track
WHEEL_STEPS, WHEEL_DELTA = 6, -300


def changed(a: np.ndarray, b: np.ndarray) -> float:
    """The fraction of the 3D view's pixels that differ between ``a`` and ``b``."""
    return float(np.mean(np.any(a[VIEW_3D] != b[VIEW_3D], axis=-1)))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rrd", type=Path)
    ap.add_argument("--shot-dir", type=Path, help="keep the three pages here (start, zoomed, after)")
    ap.add_argument("--at", type=int, nargs=2, default=BACKGROUND, metavar=("X", "Y"), help="where to double-click")
    ap.add_argument("--timeout", type=float, default=600.0)
    a = ap.parse_args()
    with viewer_page(a.rrd, a.timeout) as page:
        wait = _Waiter(page, a.timeout)
        wait.until(has_time_bar, "its time bar (the viewer has not started)")
        shots = [wait.steady("the recording drawn, paused")]
        page.mouse.move(*ZOOM_AT)
        for _ in range(WHEEL_STEPS):
            page.mouse.wheel(0, WHEEL_DELTA)
            time.sleep(0.3)  # the wheel steps of a hand, not a wait for a condition
        wait.changed_from(shots[0][1], 30)
        shots.append(wait.steady("the zoomed view drawn"))
        page.mouse.move(*a.at)
        page.mouse.dblclick(*a.at)
        wait.changed_from(shots[1][1], 30)
        shots.append(wait.steady("the page after the double-click"))
    (start, zoomed, after) = (img for _, img in shots)
    print(f"zoom changed {changed(start, zoomed):.3f} of the 3D view; after the double-click: "
          f"{changed(start, after):.3f} against the start, {changed(zoomed, after):.3f} against the zoomed view")
    if a.shot_dir is not None:
        a.shot_dir.mkdir(parents=True, exist_ok=True)
        for name, (png, _) in zip(("start", "zoomed", "after"), shots, strict=True):
            (a.shot_dir / f"{a.rrd.stem}-{name}.png").write_bytes(png)
    return 0


if __name__ == "__main__":
    sys.exit(main())
