"""Screenshots of a recording in the real Rerun web viewer: headless Chromium driven by Playwright.

Used by ``scripts/screenshot.py`` (the README picture) and the browser tests. The viewer serves the
file on 127.0.0.1 (:meth:`trackviz.viewer.Viewer.serve_file`); Chromium is Debian's (``/usr/bin/chromium``,
``scripts/setup.sh`` installs it; ``TRACKVIZ_CHROMIUM`` points elsewhere), rendering WebGL in software.
Playwright is a test dependency, imported only here.

The viewer is an egui canvas, not a DOM: the time cursor is moved by clicking the time bar at the
bottom of the page. Its ends are found in a screenshot (the dark bar on :data:`TIME_BAR_Y`), and the
bar spans the timeline's range linearly (checked against the viewer's own time display).
"""

from __future__ import annotations

import io
import os
import shutil
import socket
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .viewer import Viewer

CHROMIUM = os.environ.get("TRACKVIZ_CHROMIUM", "/usr/bin/chromium")
ARGS = ["--headless", "--no-sandbox", "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
        "--ignore-gpu-blocklist", "--disable-quic", "--no-first-run", "--disable-background-networking",
        "--disable-component-update", "--disable-sync"]
VIEWPORT = (1600, 1000)
TIME_BAR_Y = 985  #: the time bar's row in a 1000 px high page (collapsed time panel)
PLAY_BUTTON = (26, 985)  #: the play / pause toggle
START_SECONDS = 400.0  #: at most this long for the viewer to draw a recording (2 shared cores: 1–4 min)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def png_array(png: bytes) -> np.ndarray:
    """RGB pixels (h, w, 3) of a PNG."""
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


def time_bar_extent(img: np.ndarray, y: int = TIME_BAR_Y) -> tuple[int, int]:
    """First and last pixel columns of the time bar: the longest dark run on row ``y``."""
    dark = img[y].sum(axis=1) < 450
    best, start = (0, 0), None
    for x, d in enumerate([*dark, False]):
        if d and start is None:
            start = x
        elif not d and start is not None:
            if x - start > best[1] - best[0]:
                best = (start, x - 1)
            start = None
    if best[1] - best[0] < 200:
        raise RuntimeError("no time bar found in the screenshot (the viewer has not started?)")
    return best


def is_playing(img: np.ndarray) -> bool:
    """The play/pause toggle is highlighted (blue) while the recording plays."""
    x, y = PLAY_BUTTON
    patch = img[y - 6:y + 6, x - 8:x + 8]
    return bool(np.any((patch[..., 2] > 180) & (patch[..., 0] < 120)))


#: where the top bar shows "NN s latency" while the data the viewer is given lag behind (1600 px wide page)
LATENCY_BOX = (slice(6, 30), slice(215, 520))
PLOT_PIXELS = 400  #: a plot is drawn when this many pixels have a plotted line's colour


def latency_shown(img: np.ndarray) -> bool:
    """Dark text in the latency notice's place (the bar is light grey)."""
    return int((img[LATENCY_BOX].sum(axis=2) < 400).sum()) > 15


def ink(img: np.ndarray) -> int:
    """Pixels drawn in colour or dark below the top bar: what the views show."""
    body = img[40:960].astype(int)
    spread = body.max(axis=2) - body.min(axis=2)
    return int(((spread > 60) | (body.sum(axis=2) < 300)).sum())


def plotted(img: np.ndarray) -> int:
    """Pixels below the top bar in a plotted line's colour (a run's quantities, the runs of a comparison)."""
    from . import palette as C

    body = img[40:960].astype(int)
    hit = np.zeros(body.shape[:2], dtype=bool)
    for c in (C.CONTACT_FORCE, C.FORCE_UPPER, C.FORCE_LOWER, *C.RUNS):
        hit |= np.all(np.abs(body - np.array(c)) <= 25, axis=-1)
    return int(hit.sum())


def started(img: np.ndarray) -> bool:
    try:
        time_bar_extent(img)
    except RuntimeError:
        return False
    return True


def drawn(looks: list[np.ndarray], n: int = 3, fraction: float = 0.02, time_bar: bool = True) -> bool:
    """The viewer has taken in the data and drawn it, judged from the last ``n`` screenshots: its time bar is
    there (``time_bar``: a layout with the time panel collapsed), no latency notice, the plots show their lines,
    and the views' ink or the lines have stopped growing."""
    last = looks[-n:]
    if len(last) < n or (time_bar and not all(started(i) for i in last)) or any(latency_shown(i) for i in last):
        return False
    inks, lines = [ink(i) for i in last], [plotted(i) for i in last]

    def steady(v: list[int]) -> bool:
        return max(v) <= (1 + fraction) * min(v)

    # (the lines alone for an animated 3D view: the receptance's operating shapes move all the time)
    return lines[0] >= PLOT_PIXELS and (steady(inks) or steady(lines))


@dataclass
class Shot:
    path: Path
    image: np.ndarray  #: RGB pixels


def wait_until_drawn(page, timeout: float, poll: float = 2.0, time_bar: bool = True) -> None:
    """Look at the page every ``poll`` s until :func:`drawn` (``TimeoutError`` after ``timeout`` s)."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    t_end = time.monotonic() + timeout
    looks: list[np.ndarray] = []
    while time.monotonic() < t_end:
        try:  # a busy page can take long to paint a screenshot
            looks.append(png_array(page.screenshot(timeout=max(t_end - time.monotonic(), 1.0) * 1e3)))
        except PlaywrightTimeout:
            continue
        if drawn(looks, time_bar=time_bar):
            return
        time.sleep(poll)
    raise TimeoutError(f"the web viewer had not drawn the recording after {timeout:g} s")


def shoot(rrd: str | Path, out: str | Path, *, at: float | None = None, time_range: tuple[float, float] | None = None,
          wait: float = START_SECONDS, settle: float = 6.0, time_bar: bool = True) -> Shot:
    """Open ``rrd`` in the web viewer, wait until it is drawn (:func:`wait_until_drawn`, at most ``wait`` s),
    optionally move the time cursor to ``at`` (seconds on the active timeline, whose data spans
    ``time_range``), and save a screenshot to ``out``."""
    if not Path(CHROMIUM).exists():
        raise RuntimeError(f"{CHROMIUM} not found: install Debian's chromium (scripts/setup.sh) "
                           "or set TRACKVIZ_CHROMIUM")
    from playwright.sync_api import sync_playwright

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    viewer = Viewer.serve_file(rrd, web_port=free_port(), grpc_port=free_port())
    profile = tempfile.mkdtemp(prefix="trackviz-chromium-")
    try:
        with sync_playwright() as pw:
            ctx = pw.chromium.launch_persistent_context(profile, executable_path=CHROMIUM, headless=True, args=ARGS,
                                                        viewport={"width": VIEWPORT[0], "height": VIEWPORT[1]})
            try:
                page = ctx.new_page()
                page.goto(viewer.web_url, wait_until="load")
                wait_until_drawn(page, wait, time_bar=time_bar or at is not None)
                if at is not None:
                    img = png_array(page.screenshot(timeout=120_000))
                    if is_playing(img):
                        page.mouse.move(*PLAY_BUTTON)
                        page.mouse.click(*PLAY_BUTTON)
                        time.sleep(1.0)
                    x0, x1 = time_bar_extent(img)
                    t0, t1 = time_range if time_range is not None else (0.0, 1.0)
                    x = x0 + (x1 - x0) * (at - t0) / (t1 - t0)
                    page.mouse.move(x, TIME_BAR_Y)
                    page.mouse.down()
                    page.mouse.up()
                time.sleep(settle)
                png = page.screenshot()
            finally:
                ctx.close()
    finally:
        shutil.rmtree(profile, ignore_errors=True)
        viewer.stop()
    out.write_bytes(png)
    return Shot(out, png_array(png))
