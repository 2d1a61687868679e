"""How long a recording takes to open in the real Rerun web viewer (headless Chromium, software WebGL).

    .venv/bin/python scripts/open_time.py FILE.rrd [FILE.rrd ...] [--rounds 2] [--warm] [--debug-console]

For each file: its size, its entities and chunks, and the wall time from opening the page until

* ``started``: the viewer's time bar is drawn (the wasm viewer runs and knows the recording);
* ``loaded``: the viewer has taken in the data and drawn it: a playing recording is paused once it has
  started (the play toggle clicked, as ``scripts/screenshot.py`` does: a playing view moves with its time
  cursor and its 3D eye with the wheel, so it is never still), the plots' line colours (contact force, the
  forces per rail, the run colours) cover at least 400 pixels, no "… s latency" notice shows (the viewer's
  sign that the data it is given lag behind), and the page below the top bar is the same picture in two looks
  3 s apart (the first of them is the time given). ``--trace`` prints every look; ``--shot-dir`` keeps the
  page as it was then, to check by eye. (Until 2026-12-24 07:00 UTC ``loaded`` was three looks within 2 % of
  ink, the recording playing: the eye following the wheel kept a drawn page changing, so it was late.)

``--rounds N`` opens the files in turn N times (A B A B …), so that two files are compared under the same
load, and ends with each file's median. The viewer's debug messages are dropped in the page
(:data:`trackviz.webshot.QUIET_DEBUG_CONSOLE`: with Playwright's DevTools session attached they cost the
page about 25 s); ``--debug-console`` keeps them, as the measurements before 2026-12-24 07:00 UTC did.
``--via grpc`` serves the file as ``rerun --serve-web FILE`` does, through its gRPC proxy (the measurements
before 07:00 UTC), whose server keeps a core busy in rerun 0.41 (:mod:`trackviz.viewer`); by default the page
reads the file over HTTP. ``--warm`` opens each file twice in one browser profile on the same ports (so the
same origin): the first open is cold, the second finds what the browser keeps between opens (its HTTP cache,
its GPU shader cache), as a user's second open does (``cold`` and ``warm`` rows).

The machine's load average is printed with each time: on a shared machine the viewer's CPU share, not the
file alone, sets the time, so compare files measured one after the other in one sitting. The CPU time the
browser's processes and the viewer's server had used by then is printed too: it moves much less with the
other jobs than the wall time does.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from trackviz.webshot import (  # noqa: E402
    CHROMIUM,
    PARK,
    PLAY_BUTTON,
    PLOT_PIXELS,
    TOP_BAR,
    free_port,
    has_time_bar,
    ink,
    is_playing,
    latency_shown,
    plotted,
    png_array,
    viewer_page,
)


def _stat(pid: int | str) -> tuple[str, list[str]] | None:
    """A process's name and its /proc stat fields after the name (None: it is gone)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            text = f.read()
    except OSError:
        return None
    head, _, rest = text.rpartition(")")
    return head.split("(", 1)[-1], rest.split()


def cpu_seconds() -> dict[str, float]:
    """CPU time [s] (user + system, with reaped children) of this process's descendants so far: the browser's
    processes (``chromium``) and the viewer's server (``rerun``). On a shared machine a file's CPU time moves
    much less with the other jobs than its wall time does."""
    kids: dict[int, list[int]] = {}
    stats = {}
    for d in os.listdir("/proc"):
        if d.isdigit() and (st := _stat(d)) is not None:
            stats[int(d)] = st
            kids.setdefault(int(st[1][1]), []).append(int(d))
    out, tick = {"chromium": 0.0, "rerun": 0.0}, os.sysconf("SC_CLK_TCK")
    todo = list(kids.get(os.getpid(), []))
    while todo:
        pid = todo.pop()
        todo.extend(kids.get(pid, []))
        name, fields = stats[pid]
        key = next((k for k in out if k in name), None)
        if key is not None:
            out[key] += sum(int(v) for v in fields[11:15]) / tick  # utime stime cutime cstime
    return out


def measure(rrd: Path, timeout: float, poll: float = 3.0, frames: Path | None = None,
            trace: list | None = None, **page_options) -> dict[str, float | None]:
    """``started``: the time bar is drawn; ``loaded``: the recording is paused (a playing one is paused once it has
    started, as :func:`trackviz.webshot.shoot` does: a playing view changes with its time cursor, and the 3D eye
    follows the wheel), PLOT_PIXELS of plotted colours show, no latency notice, and the page below the top bar
    is the same picture in two looks ``poll`` s apart: nothing is left to take in or draw. The first of the
    two is the time given; ``cpu``, ``server_cpu``: the CPU time the browser and the viewer's server had used
    by then (since they started)."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    out: dict[str, float | None] = {"started": None, "loaded": None, "cpu": None, "server_cpu": None}
    prev: np.ndarray | None = None
    prev_t, prev_cpu = 0.0, {}
    with viewer_page(rrd, timeout, **page_options) as page:
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            try:  # a busy page can take long to paint a screenshot
                png = page.screenshot(timeout=max(timeout - (time.monotonic() - t0), 1.0) * 1e3)
            except PlaywrightTimeout:
                continue
            t = time.monotonic() - t0
            img = png_array(png)
            bar = has_time_bar(img)
            if out["started"] is None and bar:
                out["started"] = t
            lat = bar and latency_shown(img)  # (the loading screen is dark too)
            playing = bar and is_playing(img)
            still = prev is not None and np.array_equal(prev[TOP_BAR:], img[TOP_BAR:])
            if trace is not None:
                trace.append((t, ink(img), lat, plotted(img)))
                print(f"  {t:.0f}s ink {trace[-1][1]} plotted {trace[-1][3]}{' latency' if lat else ''}"
                      f"{' playing' if playing else ''}{' still' if still else ''}", file=sys.stderr, flush=True)
            if playing:
                page.mouse.move(*PLAY_BUTTON)
                page.mouse.click(*PLAY_BUTTON)
                page.mouse.move(*PARK)
                prev = None
                continue
            if bar and still and not lat and plotted(img) >= PLOT_PIXELS:
                out["loaded"] = prev_t
                out["cpu"], out["server_cpu"] = prev_cpu["chromium"], prev_cpu["rerun"]
                if frames is not None:
                    frames.write_bytes(png)
                break
            prev, prev_t, prev_cpu = img, t, cpu_seconds()
            time.sleep(poll)
    return out


def _fmt(v: float | None, timeout: float) -> str:
    return f"{v:6.1f} s" if v is not None else f"> {timeout:g} s"


def _opens(p: Path, a: argparse.Namespace) -> list[tuple[str, dict[str, float | None], float]]:
    """One open of ``p`` (``-``), or with ``--warm`` a cold and a warm one in one profile on the same ports."""
    shot = a.shot_dir / f"{p.parent.name}-{p.stem}.png" if a.shot_dir else None
    if shot:
        shot.parent.mkdir(parents=True, exist_ok=True)
    options: dict = {"quiet_debug": not a.debug_console, "via": a.via}
    kinds = ["-"]
    profile = None
    if a.warm:
        profile = tempfile.mkdtemp(prefix="trackviz-open-time-")
        options.update(profile=profile, ports=(free_port(), free_port()))
        kinds = ["cold", "warm"]
    out = []
    try:
        for kind in kinds:
            trace: list = []
            r = measure(p, a.timeout, frames=shot, trace=trace if a.trace else None, **options)
            if a.trace:
                print("  " + " ".join(f"{t:.0f}s:{n}/{k}{'L' if lat else ''}" for t, n, lat, k in trace), flush=True)
            out.append((kind, r, os.getloadavg()[0]))
    finally:
        if profile is not None:
            shutil.rmtree(profile, ignore_errors=True)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rrd", nargs="+", type=Path)
    ap.add_argument("--timeout", type=float, default=900.0, help="give up after this many seconds (default 900)")
    ap.add_argument("--rounds", type=int, default=1, help="open the files in turn this many times (default 1)")
    ap.add_argument("--warm", action="store_true",
                    help="open each file twice in one browser profile (cold, then warm: cached viewer and shaders)")
    ap.add_argument("--debug-console", action="store_true",
                    help="keep the viewer's debug console messages (slow under Playwright's DevTools session)")
    ap.add_argument("--via", choices=("http", "grpc"), default="http",
                    help="how the file reaches the viewer: http (the page reads it; default) or grpc "
                         "(rerun --serve-web FILE, whose server keeps a core busy in rerun 0.41)")
    ap.add_argument("--trace", action="store_true",
                    help="print each look: time, ink / plotted-colour pixels, L = latency shown")
    ap.add_argument("--shot-dir", type=Path, default=None, help="save the page as loaded here (<stem>.png)")
    a = ap.parse_args()
    if not Path(CHROMIUM).exists():
        print(f"{CHROMIUM} not found: install Debian's chromium (scripts/setup.sh)", file=sys.stderr)
        return 2
    if a.rounds < 1:
        print(f"--rounds must be >= 1, got {a.rounds}", file=sys.stderr)
        return 2
    from trackviz.readback import _stream

    described = {}
    for p in a.rrd:
        chunks = _stream(p).to_chunks()
        described[p] = (p.stat().st_size / 1e6, len({c.entity_path for c in chunks}), len(chunks))
    runs: dict[tuple[Path, str], list[dict[str, float | None]]] = {}
    for _ in range(a.rounds):
        for p in a.rrd:
            mb, n_ent, n_chunks = described[p]
            for kind, r, load in _opens(p, a):
                runs.setdefault((p, kind), []).append(r)
                print(f"{p.name:<28} {mb:6.2f} MB {n_ent:4d} entities {n_chunks:5d} chunks  {a.via:>4} {kind:>4}  "
                      f"started {_fmt(r['started'], a.timeout)}  loaded {_fmt(r['loaded'], a.timeout)}  "
                      f"CPU {_fmt(r['cpu'], a.timeout)} browser, {_fmt(r['server_cpu'], a.timeout)} server  "
                      f"(load average {load:.1f})", flush=True)
    if a.rounds > 1:
        print("median over the rounds:")
        for (p, kind), rs in runs.items():
            med = {k: (statistics.median(v) if len(v := [r[k] for r in rs if r[k] is not None]) == len(rs) else None)
                   for k in ("started", "loaded", "cpu", "server_cpu")}
            print(f"{p.name:<28} {described[p][0]:6.2f} MB  {kind:>4}  started {_fmt(med['started'], a.timeout)}  "
                  f"loaded {_fmt(med['loaded'], a.timeout)}  CPU {_fmt(med['cpu'], a.timeout)} browser, "
                  f"{_fmt(med['server_cpu'], a.timeout)} server", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
