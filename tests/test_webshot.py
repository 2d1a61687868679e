"""When the browser tests and the screenshots decide that the viewer has drawn a recording
(:func:`trackviz.webshot.drawn`), on synthetic 1600x1000 pages: the time bar, no latency notice, the
plots' lines there, the drawing no longer growing."""

from __future__ import annotations

import numpy as np

from trackviz import palette as C
from trackviz.webshot import LATENCY_BOX, TIME_BAR_Y, drawn


def page(line_px: int = 0, latency: bool = False, bar: bool = True, extra_ink: int = 0) -> np.ndarray:
    img = np.full((1000, 1600, 3), 250, dtype=int)
    if bar:
        img[TIME_BAR_Y, 300:1400] = 40  # the dark time bar
    if latency:
        img[LATENCY_BOX][8:14, 10:60] = 30  # "54.4 s latency"
    img[500, 100:100 + line_px] = C.CONTACT_FORCE  # a plotted line
    img[700, 100:100 + extra_ink] = (20, 20, 20)
    return img


def test_drawn_only_once_the_lines_are_there_and_steady():
    steady = [page(800), page(800), page(800)]
    assert drawn(steady)
    assert not drawn(steady[:2])  # too few looks
    assert not drawn([page(800), page(800), page(800, latency=True)])  # data still coming in
    assert not drawn([page(100)] * 3)  # the empty layout: no plotted lines yet
    assert not drawn([page(800, bar=False)] * 3)  # the viewer has not started
    assert not drawn([page(500), page(650), page(800)])  # still growing
    # an animated 3D view changes the ink, the plotted lines stay: drawn
    assert drawn([page(800, extra_ink=0), page(800, extra_ink=900), page(800, extra_ink=300)])
