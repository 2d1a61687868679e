"""A picture of the panel (``trackviz serve``) with its live Rerun viewer, in headless Chromium.

    .venv/bin/python scripts/panel_screenshot.py OUT.png [--timeout 600] [--set NAME=VALUE ...]

Starts the panel and a Rerun web viewer on 127.0.0.1 (free ports), sets the controls given by ``--set``
(``PanelParams`` fields, e.g. ``--set roughness_seed=3 --set corrugation_mm=50``), waits for that run to finish
and reach the viewer, then saves the page once the viewer (left) has drawn its plots and the controls (right)
have stopped changing (the viewer plays the run, so its side never stops). Every wait is for a condition, at
most ``--timeout`` s in all.
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.append(str(ROOT))

from trackviz.panel import Panel, PanelParams  # noqa: E402
from trackviz.panel.app import LEFT_PANEL_PX  # noqa: E402
from trackviz.viewer import Viewer  # noqa: E402
from trackviz.webshot import ARGS, CHROMIUM, PLOT_PIXELS, VIEWPORT, free_port, plotted, png_array  # noqa: E402


def _value(field: dataclasses.Field, text: str) -> object:
    return text if field.type in ("str", str) else float(text)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--timeout", type=float, default=600.0)
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    a = ap.parse_args()
    fields = {f.name: f for f in dataclasses.fields(PanelParams)}
    changes = {k: _value(fields[k], v) for k, v in (s.split("=", 1) for s in a.set)}
    from playwright.sync_api import sync_playwright

    t_end = time.monotonic() + a.timeout
    viewer = Viewer.serve(web_port=free_port(), grpc_port=free_port())
    profile = tempfile.mkdtemp(prefix="trackviz-chromium-")
    try:
        with Panel(port=0, viewer=viewer, out_dir=Path(profile) / "recordings", run_at_start=False) as panel, \
                sync_playwright() as pw:
            handles = {"roughness_seed": panel.gui_rough_seed, "flat_mm": panel.gui_flat,
                       "corrugation_mm": panel.gui_corr, "corrugation_um": panel.gui_corr_um,
                       "vehicle": panel.gui_vehicle, "speed_kmh": panel.gui_speed, "scenario": panel.gui_scenario,
                       "gap_mm": panel.gui_gap}
            if "roughness_seed" in changes:
                panel.gui_rough.value = True
            for k, v in changes.items():
                handles[k].value = v
            panel.run_now("api")
            ctx = pw.chromium.launch_persistent_context(profile, executable_path=CHROMIUM, headless=True, args=ARGS,
                                                        viewport={"width": VIEWPORT[0], "height": VIEWPORT[1]})
            page = ctx.new_page()
            page.goto(panel.url, wait_until="load")
            assert panel.wait_idle(max(1.0, t_end - time.monotonic())), "the run did not finish in time"
            assert "sent" in (panel.gui_viewer_state.content or ""), panel.gui_viewer_state.content
            prev = None
            while True:
                png = page.screenshot()
                img = png_array(png)
                right = img[:, LEFT_PANEL_PX + 20:]
                if prev is not None and (right == prev).all() and plotted(img[:, :LEFT_PANEL_PX]) >= PLOT_PIXELS:
                    break
                if time.monotonic() > t_end:
                    raise SystemExit(f"timed out after {a.timeout:g} s waiting for the page to stop changing")
                prev = right
                time.sleep(3.0)  # poll interval of the steadiness check
            ctx.close()
    finally:
        shutil.rmtree(profile, ignore_errors=True)
        viewer.stop()
    a.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = a.out.with_name(f".{a.out.name}.partial")
    tmp.write_bytes(png)
    tmp.replace(a.out)
    print(a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
