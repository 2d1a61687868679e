"""Screenshots of a recording in the real Rerun web viewer: headless Chromium driven by Playwright.

Used by ``scripts/screenshot.py`` (the README picture) and the browser tests. The viewer and the
file are served on 127.0.0.1 (:meth:`trackviz.viewer.Viewer.serve_file`: the page reads the file over HTTP);
Chromium is Debian's (``/usr/bin/chromium``, ``scripts/setup.sh --test`` installs it; ``TRACKVIZ_CHROMIUM``
points elsewhere), rendering WebGL in software.
Playwright is a test dependency, imported only here.

The viewer is an egui canvas, not a DOM: the time cursor is moved by clicking the time bar at the
bottom of the page. Its ends are found in a screenshot (the dark bar on :data:`TIME_BAR_Y`), and the
bar spans the timeline's range linearly (checked against the viewer's own time display).

Nothing here waits a fixed time: the page is screenshot repeatedly until the time bar is drawn, the
recording is paused (the play toggle is clicked while it shows playing) and two screenshots in a row are
the same picture below the top bar (the file is loaded and drawn), all within one overall ``timeout``
(:data:`READY_TIMEOUT`); a :class:`ViewerTimeout` names the condition that was not met.
"""

from __future__ import annotations

import contextlib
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
READY_TIMEOUT = 300.0  #: s, the most the viewer may take to start and draw (about 30 s on 2 idle cores;
#: 90 s with a dozen busy processes, when one screenshot takes about 10 s)
POLL_SECONDS = 0.5  #: s between two screenshots while waiting
PARK = (1000, 15)  #: where the mouse rests after a click on the play toggle (the top bar's empty middle)
TOP_BAR = 40  #: px: the viewer's top bar (its latency display changes while a file is served), left out of "steady"
CLICK_SECONDS = 20.0  #: s, the most a click on the time bar may take to show (then the page is taken as it is)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def png_array(png: bytes) -> np.ndarray:
    """RGB pixels (h, w, 3) of a PNG."""
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


def time_bar_extent(img: np.ndarray, y: int = TIME_BAR_Y) -> tuple[int, int]:
    """First and last pixel columns of the time bar: the longest dark run on row ``y``. A run across the
    whole row is the dark page the viewer shows while it loads, not a time bar."""
    dark = img[y].sum(axis=1) < 450
    best, start = (0, 0), None
    for x, d in enumerate([*dark, False]):
        if d and start is None:
            start = x
        elif not d and start is not None:
            if x - start > best[1] - best[0]:
                best = (start, x - 1)
            start = None
    if best[1] - best[0] < 200 or best[1] - best[0] > 0.95 * img.shape[1]:
        raise RuntimeError("no time bar found in the screenshot (the viewer has not started?)")
    return best


def has_time_bar(img: np.ndarray) -> bool:
    """The viewer has started: its time bar is drawn."""
    try:
        time_bar_extent(img)
    except RuntimeError:
        return False
    return True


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


class ViewerTimeout(RuntimeError):
    """The web viewer did not reach a condition within the timeout."""


@dataclass
class Shot:
    path: Path
    image: np.ndarray  #: RGB pixels


class _Waiter:
    """Screenshots of ``page`` until a condition holds, all against one deadline."""

    def __init__(self, page, timeout: float) -> None:
        self.page, self.timeout = page, timeout
        self.deadline = time.monotonic() + timeout
        self.shots = 0

    def shot(self) -> tuple[bytes, np.ndarray]:
        png = self.page.screenshot()
        self.shots += 1
        return png, png_array(png)

    def until(self, cond, what: str) -> tuple[bytes, np.ndarray]:
        """The first screenshot whose pixels satisfy ``cond``."""
        while True:
            png, img = self.shot()
            if cond(img):
                return png, img
            if time.monotonic() > self.deadline:
                raise ViewerTimeout(f"the Rerun web viewer: timed out after {self.timeout:g} s waiting for {what} "
                                    f"({self.shots} screenshots; time bar drawn: {has_time_bar(img)}, "
                                    f"playing: {is_playing(img)})")
            time.sleep(POLL_SECONDS)

    def steady(self, what: str) -> tuple[bytes, np.ndarray]:
        """The first screenshot whose page (below the top bar) equals the one before it, with the time bar
        drawn and the recording paused: nothing is left to load or draw. A playing recording is paused."""
        prev: list[np.ndarray] = []

        def same(img: np.ndarray) -> bool:
            if has_time_bar(img) and is_playing(img):
                self.pause()
                prev.clear()
                return False
            ok = bool(prev) and np.array_equal(prev[0][TOP_BAR:], img[TOP_BAR:]) and has_time_bar(img)
            prev[:] = [img]
            return ok

        return self.until(same, what)

    def pause(self) -> None:
        self.page.mouse.move(*PLAY_BUTTON)
        self.page.mouse.click(*PLAY_BUTTON)
        self.page.mouse.move(*PARK)  # off the toggle: its hover highlight is no state

    def changed_from(self, before: np.ndarray, within: float) -> bool:
        """Whether the page's pixels leave ``before`` within ``within`` seconds (a click has been drawn);
        a cursor already at its place changes nothing, so this bounds the wait and is no error."""
        end = min(self.deadline, time.monotonic() + within)
        while time.monotonic() < end:
            if not np.array_equal(self.shot()[1], before):
                return True
            time.sleep(POLL_SECONDS)
        return False


#: run in the page before the viewer's own scripts: its ``console.debug`` does nothing. The web viewer logs at
#: debug level (its shader compiler alone, about 9 000 messages on opening), and with Playwright's DevTools
#: session attached each message is captured and sent to the driver: about 25 s of the page's main thread on
#: this machine, more than the viewer's start without it (a browser without DevTools open does not pay this).
#: Warnings and errors are kept.
QUIET_DEBUG_CONSOLE = "console.debug = function () {};"


@contextlib.contextmanager
def viewer_page(rrd: str | Path, timeout: float, *, quiet_debug: bool = True, profile: str | Path | None = None,
                ports: tuple[int, int] | None = None, via: str = "http"):
    """A headless Chromium page (Debian's, :data:`CHROMIUM`) on the Rerun web viewer serving ``rrd``, loaded;
    the viewer and the browser are gone on exit. ``quiet_debug``: the viewer's debug messages are dropped in the
    page (:data:`QUIET_DEBUG_CONSOLE`). ``profile``: a browser profile folder kept after exit (its HTTP and GPU
    shader caches make a second open warm; with the same ``ports`` (web, gRPC) the page has the same origin),
    else a temporary one, removed on exit. ``via``: how the file reaches the viewer (:meth:`Viewer.serve_file`)."""
    from playwright.sync_api import sync_playwright

    web_port, grpc_port = ports if ports is not None else (free_port(), free_port())
    viewer = Viewer.serve_file(rrd, web_port=web_port, grpc_port=grpc_port, via=via)
    folder = str(profile) if profile is not None else tempfile.mkdtemp(prefix="trackviz-chromium-")
    try:
        with sync_playwright() as pw:
            ctx = pw.chromium.launch_persistent_context(folder, executable_path=CHROMIUM, headless=True, args=ARGS,
                                                        viewport={"width": VIEWPORT[0], "height": VIEWPORT[1]})
            try:
                page = ctx.new_page()
                if quiet_debug:
                    page.add_init_script(QUIET_DEBUG_CONSOLE)
                page.set_default_timeout(timeout * 1e3)
                page.goto(viewer.web_url, wait_until="load")
                yield page
            finally:
                ctx.close()
    finally:
        if profile is None:
            shutil.rmtree(folder, ignore_errors=True)
        viewer.stop()


def shoot(rrd: str | Path, out: str | Path, *, at: float | None = None, time_range: tuple[float, float] | None = None,
          timeout: float = READY_TIMEOUT) -> Shot:
    """Open ``rrd`` in the web viewer, pause it once it has loaded and drawn, optionally move the time
    cursor to ``at`` (seconds on the active timeline, whose data spans ``time_range``), and save a
    screenshot to ``out`` once the page is steady. Waits for each of these conditions (never a fixed
    time), at most ``timeout`` seconds in all; :class:`ViewerTimeout` names the one not met."""
    if not Path(CHROMIUM).exists():
        raise RuntimeError(f"{CHROMIUM} not found: install Debian's chromium (bash scripts/setup.sh --test) "
                           "or set TRACKVIZ_CHROMIUM")
    if not timeout > 0:
        raise ValueError(f"shoot: timeout must be > 0 s, got {timeout!r}")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with viewer_page(rrd, timeout) as page:
        wait = _Waiter(page, timeout)
        wait.until(has_time_bar, "its time bar (the viewer has not started)")
        _, img = wait.steady("the loaded recording to be drawn, paused")
        if at is not None:
            x0, x1 = time_bar_extent(img)
            t0, t1 = time_range if time_range is not None else (0.0, 1.0)
            x = x0 + (x1 - x0) * (at - t0) / (t1 - t0)
            page.mouse.move(x, TIME_BAR_Y)
            page.mouse.down()
            page.mouse.up()
            wait.changed_from(img, CLICK_SECONDS)
            png, _ = wait.steady("the page to be drawn at the time cursor")
        else:
            png = wait.shot()[0]
    tmp = out.with_name(f".{out.name}.{os.getpid()}.partial")
    tmp.write_bytes(png)
    os.replace(tmp, out)
    return Shot(out, png_array(png))
