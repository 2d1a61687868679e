"""How long a recording takes to open in the real Rerun web viewer (headless Chromium, software WebGL).

    .venv/bin/python scripts/open_time.py FILE.rrd [FILE.rrd ...] [--timeout 900]

For each file: its size, its entities and chunks, and the wall time from opening the page until

* ``started``: the viewer's time bar is drawn (the wasm viewer runs and knows the recording);
* ``loaded``: the viewer has taken in all the data: the top bar no longer shows its "… s latency" notice
  (drawn while the data it is given lags behind), on two looks in a row, 2 s apart.

The machine's load average is printed with each time: on a shared machine the viewer's CPU share, not the
file alone, sets the time, so compare files measured one after the other in one sitting.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from trackviz.webshot import ARGS, CHROMIUM, VIEWPORT, free_port, png_array, time_bar_extent  # noqa: E402

#: where the top bar shows "NN s latency" while data lags behind (1600 px wide page), right of the
#: "Software rasterizer" notice
LATENCY_BOX = (slice(6, 30), slice(215, 520))


def latency_shown(img) -> bool:
    """Dark text in the latency notice's place (the bar is light grey)."""
    patch = img[LATENCY_BOX]
    return int(((patch.sum(axis=2)) < 400).sum()) > 15


def measure(rrd: Path, timeout: float, poll: float = 2.0, frames: Path | None = None) -> dict[str, float | None]:
    from playwright.sync_api import TimeoutError as PlaywrightTimeout
    from playwright.sync_api import sync_playwright

    from trackviz.viewer import Viewer

    viewer = Viewer.serve_file(rrd, web_port=free_port(), grpc_port=free_port())
    profile = tempfile.mkdtemp(prefix="trackviz-chromium-")
    out: dict[str, float | None] = {"started": None, "loaded": None}
    try:
        with sync_playwright() as pw:
            ctx = pw.chromium.launch_persistent_context(profile, executable_path=CHROMIUM, headless=True, args=ARGS,
                                                        viewport={"width": VIEWPORT[0], "height": VIEWPORT[1]})
            try:
                page = ctx.new_page()
                t0 = time.monotonic()
                page.goto(viewer.web_url, wait_until="load")
                clear = 0
                while time.monotonic() - t0 < timeout:
                    try:  # a busy page can take long to paint a screenshot
                        png = page.screenshot(timeout=max(timeout - (time.monotonic() - t0), 1.0) * 1e3)
                    except PlaywrightTimeout:
                        continue
                    t = time.monotonic() - t0
                    img = png_array(png)
                    if out["started"] is None:
                        try:
                            time_bar_extent(img)
                            out["started"] = t
                        except RuntimeError:
                            pass
                    if out["started"] is not None:
                        clear = 0 if latency_shown(img) else clear + 1
                        if clear >= 2:
                            out["loaded"] = t
                            if frames is not None:
                                frames.write_bytes(png)
                            break
                    time.sleep(poll)
            finally:
                ctx.close()
    finally:
        shutil.rmtree(profile, ignore_errors=True)
        viewer.stop()
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rrd", nargs="+", type=Path)
    ap.add_argument("--timeout", type=float, default=900.0, help="give up after this many seconds (default 900)")
    ap.add_argument("--shot-dir", type=Path, default=None, help="save the page as loaded here (<stem>.png)")
    a = ap.parse_args()
    if not Path(CHROMIUM).exists():
        print(f"{CHROMIUM} not found: install Debian's chromium (scripts/setup.sh)", file=sys.stderr)
        return 2
    from trackviz.readback import _stream

    for p in a.rrd:
        chunks = _stream(p).to_chunks()
        n_ent = len({c.entity_path for c in chunks})
        shot = a.shot_dir / f"{p.stem}.png" if a.shot_dir else None
        if shot:
            shot.parent.mkdir(parents=True, exist_ok=True)
        r = measure(p, a.timeout, frames=shot)
        fmt = lambda v: f"{v:6.1f} s" if v is not None else f"> {a.timeout:g} s"  # noqa: E731
        print(f"{p.name:<28} {p.stat().st_size / 1e6:6.2f} MB {n_ent:4d} entities {len(chunks):5d} chunks  "
              f"started {fmt(r['started'])}  loaded {fmt(r['loaded'])}  (load average {os.getloadavg()[0]:.1f})",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
