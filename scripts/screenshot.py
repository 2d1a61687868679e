"""The README picture: the default recording (koro-table2) in the real Rerun web viewer, headless.

    .venv/bin/python scripts/screenshot.py                 # -> docs/img/koro-table2.png
    .venv/bin/python scripts/screenshot.py FILE.rrd OUT.png [--at SECONDS]

Records ``recordings/koro-table2.rrd`` first if it is missing (``trackviz run``), serves it with the
rerun-sdk's viewer on 127.0.0.1, opens it in Debian's Chromium through Playwright, moves the time
cursor to the wheel in mid-track (the blueprint's informative window, or ``--at``), and saves the page.
Takes 1–4 min under software rendering on 2 shared cores; it waits for the viewer to draw, at most
``--timeout`` s.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from trackviz.blueprint import informative_window  # noqa: E402
from trackviz.readback import read_scalars, scenario_dict  # noqa: E402
from trackviz.webshot import shoot  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rrd", nargs="?", type=Path, default=ROOT / "recordings" / "koro-table2.rrd")
    ap.add_argument("out", nargs="?", type=Path, default=ROOT / "docs" / "img" / "koro-table2.png")
    ap.add_argument("--at", type=float, default=None, help="time cursor [s] (default: mid-window of the blueprint)")
    ap.add_argument("--timeout", type=float, default=240.0,
                    help="the most seconds the viewer may take to load and draw the file (default 240)")
    a = ap.parse_args()
    if not a.rrd.exists():
        subprocess.run([sys.executable, "-m", "trackviz", "run", "koro-table2", "-o", str(a.rrd), "-q"], check=True,
                       cwd=ROOT)
    from solver import Scenario

    t_ns, _ = read_scalars(a.rrd, "/series/contact_force", index="sim_time")
    t = t_ns.astype("int64") * 1e-9
    at = a.at
    if at is None:
        window = informative_window(Scenario.from_dict(scenario_dict(a.rrd)))
        at = 0.5 * (window[0] + window[1]) if window else float(t[len(t) // 2])
    shot = shoot(a.rrd, a.out, at=at, time_range=(float(t[0]), float(t[-1])), timeout=a.timeout)
    print(f"{shot.path} (time cursor at {at:.4f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
