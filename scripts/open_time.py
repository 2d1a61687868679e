"""How long a recording takes to open in the real Rerun web viewer (headless Chromium, software WebGL).

    .venv/bin/python scripts/open_time.py FILE.rrd [FILE.rrd ...] [--timeout 900]

For each file: its size, its entities and chunks, and the wall time from opening the page until

* ``started``: the viewer's time bar is drawn (the wasm viewer runs and knows the recording);
* ``loaded``: the viewer has taken in the data and drawn it: the plots' line colours (contact force, the
  forces per rail, the run colours) cover at least 400 pixels, no "… s latency" notice shows (the viewer's
  sign that the data it is given lags behind), and what the views draw has stopped growing (three looks,
  3 s apart, within 2 %; the first of them is the time given). ``--trace`` prints every look; ``--shot-dir``
  keeps the page as it was then, to check by eye.

The machine's load average is printed with each time: on a shared machine the viewer's CPU share, not the
file alone, sets the time, so compare files measured one after the other in one sitting.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from trackviz.webshot import (  # noqa: E402
    CHROMIUM,
    PLOT_PIXELS,
    ink,
    latency_shown,
    plotted,
    png_array,
    time_bar_extent,
    viewer_page,
)

STABLE_LOOKS = 3  #: looks in a row with the drawing's ink within STABLE_FRACTION of each other
STABLE_FRACTION = 0.02


def measure(rrd: Path, timeout: float, poll: float = 3.0, frames: Path | None = None,
            trace: list | None = None) -> dict[str, float | None]:
    """``started``: the time bar is drawn; ``loaded``: PLOT_PIXELS of plotted colours, no latency notice, and the
    views' ink has stopped growing (STABLE_LOOKS looks within STABLE_FRACTION; the first of them is the time
    given)."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    out: dict[str, float | None] = {"started": None, "loaded": None}
    looks: list[tuple[float, int, bool, int]] = []
    with viewer_page(rrd, timeout) as page:
        t0 = time.monotonic()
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
            lat = out["started"] is not None and latency_shown(img)  # (the loading screen is dark too)
            looks.append((t, ink(img), lat, plotted(img)))
            if trace is not None:
                trace.append(looks[-1])
                print(f"  {t:.0f}s ink {looks[-1][1]} plotted {looks[-1][3]}{' latency' if lat else ''}",
                      file=sys.stderr, flush=True)
            last = looks[-STABLE_LOOKS:]
            if (out["started"] is not None and last[0][3] >= PLOT_PIXELS and len(last) == STABLE_LOOKS
                    and not any(v[2] for v in last)
                    and max(v[1] for v in last) <= (1 + STABLE_FRACTION) * min(v[1] for v in last)):
                out["loaded"] = last[0][0]
                if frames is not None:
                    frames.write_bytes(png)
                break
            time.sleep(poll)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rrd", nargs="+", type=Path)
    ap.add_argument("--timeout", type=float, default=900.0, help="give up after this many seconds (default 900)")
    ap.add_argument("--trace", action="store_true",
                    help="print each look: time, ink / plotted-colour pixels, L = latency shown")
    ap.add_argument("--shot-dir", type=Path, default=None, help="save the page as loaded here (<stem>.png)")
    a = ap.parse_args()
    if not Path(CHROMIUM).exists():
        print(f"{CHROMIUM} not found: install Debian's chromium (scripts/setup.sh)", file=sys.stderr)
        return 2
    from trackviz.readback import _stream

    for p in a.rrd:
        chunks = _stream(p).to_chunks()
        n_ent = len({c.entity_path for c in chunks})
        shot = a.shot_dir / f"{p.parent.name}-{p.stem}.png" if a.shot_dir else None
        if shot:
            shot.parent.mkdir(parents=True, exist_ok=True)
        trace: list = []
        r = measure(p, a.timeout, frames=shot, trace=trace)
        if a.trace:
            print("  " + " ".join(f"{t:.0f}s:{n}/{k}{'L' if lat else ''}" for t, n, lat, k in trace), flush=True)
        fmt = lambda v: f"{v:6.1f} s" if v is not None else f"> {a.timeout:g} s"  # noqa: E731
        print(f"{p.name:<28} {p.stat().st_size / 1e6:6.2f} MB {n_ent:4d} entities {len(chunks):5d} chunks  "
              f"started {fmt(r['started'])}  loaded {fmt(r['loaded'])}  (load average {os.getloadavg()[0]:.1f})",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
