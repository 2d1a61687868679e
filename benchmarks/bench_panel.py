"""Panel responsiveness: slider change → first data in the viewer, and → the run finished.

    .venv/bin/python benchmarks/bench_panel.py [--repeat 5] [--no-viewer] [--jointed]

Starts the panel (``trackviz.panel.Panel``) and, unless ``--no-viewer``, the Rerun web viewer
(the ``rerun`` CLI on 127.0.0.1), then changes the speed slider from Python: setting a handle's
value runs the same ``on_update`` callbacks a browser change does (minus the websocket hop, a few
ms on loopback). Times are measured from the change:

* first data: the first chunk of the new run logged and ``flush()``-ed to the viewer's gRPC
  server (so it includes the 0.2 s debounce, building the model and the first chunk);
* finished: the run's recording complete (footer written) with the peak known;
* run time: the run alone (model, solver, logging, closing the file).

Also the Run button (no debounce). Issue 4's targets: first data < 1 s, default scenario < 2 s.
"""

from __future__ import annotations

import argparse
import socket
import statistics
import tempfile

from trackviz.panel import Panel
from trackviz.viewer import Viewer


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _row(label: str, runs) -> str:
    def med(xs):
        return f"{statistics.median(xs):6.3f}" if xs else "     -"

    first = [r.first_data_latency for r in runs if r.first_data_latency is not None]
    total = [r.total_latency for r in runs]
    run = [r.run_time for r in runs]
    return (f"{label:<34} {len(runs):>3}  {med(first)} (max {max(first):.3f})  {med(total)} (max {max(total):.3f})"
            f"  {med(run)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--no-viewer", action="store_true", help="no live viewer (file sink only)")
    ap.add_argument("--jointed", action="store_true", help="also the jointed track (slow: Python stepper)")
    a = ap.parse_args()
    viewer = None if a.no_viewer else Viewer.serve(web_port=_free_port(), grpc_port=_free_port())
    try:
        with tempfile.TemporaryDirectory() as tmp, Panel(port=0, viewer=viewer, out_dir=tmp) as panel:
            assert panel.wait_idle(60)  # the start-up run (warm-up)
            print(f"panel {panel.url}" + (f", viewer {viewer.web_url}" if viewer else ", no viewer"))

            def measure(change, n: int):
                out = []
                for k in range(n):
                    change(k)
                    assert panel.wait_idle(120)
                    r = panel.runs[-1]
                    assert r.status == "finished", (r.status, r.message)
                    out.append(r)
                return out

            speeds = [55.0, 50.0]
            slider = measure(lambda k: setattr(panel.gui_speed, "value", speeds[k % 2]), a.repeat)
            button = measure(lambda k: setattr(panel.gui_run, "value", True), a.repeat)
            rows = [("continuous 50/55 km/h, slider", slider), ("continuous 50/55 km/h, Run button", button)]
            if a.jointed:
                panel.gui_speed.value = 50.0
                panel.gui_scenario.value = "jointed"
                assert panel.wait_idle(120)
                rows.append(("jointed 50 km/h 6 mm, Run button",
                             measure(lambda k: setattr(panel.gui_run, "value", True), max(1, a.repeat // 2))))
            print(f"{'case':<34} {'n':>3}  {'first data [s] median':<22}  {'finished [s] median':<20}  run [s]")
            for label, runs in rows:
                print(_row(label, runs))
            print(f"steps per default run: {slider[0].n_steps}")
    finally:
        if viewer is not None:
            viewer.stop()


if __name__ == "__main__":
    main()
