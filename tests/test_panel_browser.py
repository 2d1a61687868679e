"""The panel in a real browser: Debian's headless Chromium driven by Playwright (no browser download;
``scripts/setup.sh --test`` installs the ``chromium`` package). Everything stays on 127.0.0.1.

Loads the panel (a live Rerun web viewer runs behind its iframe), turns "Re-run on change" off,
moves the speed slider with the keyboard, clicks Run, and checks that a new recording with that
speed was made; the screenshot is kept as ``test-artifacts/panel.png``.

The viewer's page itself is replaced by a stub in the browser: its 43 MB wasm takes 10–25 s to
compile under software rendering and blocks the panel's page meanwhile (a click then waited 17 s).
``test_panel.py`` checks that the viewer answers on 127.0.0.1. ``TRACKVIZ_TEST_VIEWER=1`` loads the
real viewer and waits for the page to stop changing before the screenshot (about 20 s more).
"""

from __future__ import annotations

import os
import shutil
import socket
import tempfile
import time
from pathlib import Path

import pytest

playwright_sync = pytest.importorskip("playwright.sync_api", reason="pip install playwright (the 'test' extra)")

from trackviz.panel import Panel  # noqa: E402
from trackviz.readback import properties  # noqa: E402
from trackviz.viewer import Viewer  # noqa: E402

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
ARTIFACTS = Path(__file__).resolve().parents[1] / "test-artifacts"
REAL_VIEWER = os.environ.get("TRACKVIZ_TEST_VIEWER", "") not in ("", "0")
STUB = "<html><body style='font:14px sans-serif;padding:2em'>Rerun web viewer (not loaded in this test)</body></html>"

pytestmark = pytest.mark.skipif(not Path(CHROMIUM).exists(), reason=f"{CHROMIUM} missing: bash scripts/setup.sh --test")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _until(cond, timeout: float, what: str) -> None:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if cond():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")


def _steady_screenshot(page, path: Path, timeout: float) -> None:
    """Save the first screenshot that equals the one before it: the chart (and the viewer) have drawn."""
    t_end = time.monotonic() + timeout
    prev = None
    while True:
        png = page.screenshot()
        if png == prev:
            path.write_bytes(png)
            return
        assert time.monotonic() < t_end, f"timed out after {timeout:g} s waiting for the page to stop changing"
        prev = png
        time.sleep(0.25)


@pytest.fixture
def served(tmp_path):
    viewer = Viewer.serve(web_port=_free_port(), grpc_port=_free_port())
    panel = None
    try:
        panel = Panel(port=0, viewer=viewer, out_dir=tmp_path / "recordings")
        assert panel.wait_idle(240)  # the start-up run (compiles the step loop on a cold cache)
        yield panel
    finally:
        if panel is not None:
            panel.close()
        viewer.stop()


def test_browser_slider_and_run_button_make_a_new_recording(served):
    panel = served
    ARTIFACTS.mkdir(exist_ok=True)
    profile = tempfile.mkdtemp(prefix="trackviz-chromium-")
    try:
        with playwright_sync.sync_playwright() as pw:
            ctx = pw.chromium.launch_persistent_context(profile, executable_path=CHROMIUM, headless=True, args=ARGS,
                                                        viewport={"width": 1600, "height": 1000})
            try:
                page = ctx.new_page()
                if not REAL_VIEWER:
                    page.route(f"{panel.viewer.web_url.split('/?')[0]}/**",
                               lambda route: route.fulfill(status=200, content_type="text/html", body=STUB))
                page.goto(panel.url, wait_until="load")
                run_button = page.get_by_role("button", name="Run", exact=True)
                run_button.wait_for(timeout=120_000)

                frame_src = page.locator("iframe[title='Rerun viewer']").get_attribute("src", timeout=60_000)
                assert frame_src.startswith(panel.viewer.web_url)
                assert page.get_by_role("link", name="Open the Rerun viewer").get_attribute("href") == \
                    panel.viewer.web_url

                page.get_by_role("checkbox", name="Re-run on change").click()
                _until(lambda: panel.gui_auto.value is False, 60, "the checkbox to reach the server")

                slider = page.get_by_role("slider").first
                assert slider.get_attribute("aria-valuenow") == "50"
                slider.focus()
                page.keyboard.press("ArrowRight")
                page.keyboard.press("ArrowRight")
                _until(lambda: panel.gui_speed.value == 60.0, 60, "the slider value to reach the server")
                n_before = len(panel.runs)
                _until(lambda: panel.receptance.requested == panel.params(), 60,
                       "the slider's callback to run")  # it would have asked for a run first, were auto re-run on
                assert panel.wait_idle(60)  # a debounced run (there should be none) would have started and ended
                assert len(panel.runs) == n_before

                run_button.click()
                _until(lambda: len(panel.runs) > n_before and panel.runs[-1].done, 240, "the run to finish")
                r = panel.runs[-1]
                assert r.status == "finished" and r.extra["source"] == "button", (r.status, r.message)
                assert r.params.speed_kmh == 60.0 and len(panel.runs) == n_before + 1
                props = properties(r.path)
                assert props["panel"]["speed_kmh"] == 60.0
                assert props["recording"]["name"] == f"#{r.number} continuous_v60_tim7-hat_e3_hertz_dt62.5us"

                status = page.locator("p", has_text="Status:").first
                _until(lambda: "finished" in status.inner_text() and "v60" in status.inner_text(), 60,
                       "the status line in the page")
                page.locator(".uplot canvas").first.wait_for(state="visible", timeout=60_000)
                _steady_screenshot(page, ARTIFACTS / "panel.png", 240 if REAL_VIEWER else 60)
            finally:
                ctx.close()
    finally:
        shutil.rmtree(profile, ignore_errors=True)
    assert (ARTIFACTS / "panel.png").stat().st_size > 10_000
