"""Panel responsiveness: slider change → first data in the viewer, and → the run finished.

(Since trackviz.panel.feed, the panel sends the viewer a run once it is done: "first data" is the first chunk
flushed to the run's file.)

    .venv/bin/python benchmarks/bench_panel.py [--repeat 5] [--no-viewer] [--jointed]

Starts the panel (``trackviz.panel.Panel``) and, unless ``--no-viewer``, the Rerun web viewer
(the ``rerun`` CLI on 127.0.0.1), then changes the speed slider from Python: setting a handle's
value runs the same ``on_update`` callbacks a browser change does (minus the websocket hop, a few
ms on loopback). Times are measured from the change:

* first data: the first chunk of the new run logged and ``flush()``-ed to the viewer's gRPC
  server (so it includes the 0.2 s debounce, building the model and the first chunk);
* finished: the run's recording complete (footer written) with the peak known;
* run time: the run alone (model, solver, logging, closing the file).

Also the Run button (no debounce). Issue 4's targets: first data < 1 s, default scenario < 2 s;
issue 16's: the default run finished < 0.3 s after the Run button.

Between the panel's runs the same scenario is also stepped alone in the same process
(``Simulation.run`` with the panel's chunks and geometry rate, nothing logged), so that the
machine's speed at the time is known: ``stepping`` in the table, and ``run / stepping`` the cost
of everything that is not the solver (model build, logging, the viewer, the file) as a ratio.

:func:`measure_latency` returns the medians (``benchmarks/bench.py`` prints them).
"""

from __future__ import annotations

import argparse
import socket
import statistics
import tempfile
import time
from collections.abc import Callable

from solver import Simulation
from trackviz.panel import Panel
from trackviz.panel.params import build_scenario
from trackviz.panel.run import CHUNK_ROWS, RunRecord
from trackviz.recorder import DEFAULT_GEOMETRY_EVERY
from trackviz.viewer import Viewer

SPEEDS = (55.0, 50.0)  #: the slider alternates between these [km/h]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stepping_alone(panel: Panel) -> float:
    """Seconds to step the panel's current scenario with nothing logged (model built beforehand)."""
    params = panel.params()
    sim = Simulation(build_scenario(params))
    t0 = time.perf_counter()
    sim.run(on_chunk=lambda chunk: None, chunk_rows=CHUNK_ROWS[params.scenario], keep="wheels",
            profile_every=DEFAULT_GEOMETRY_EVERY)
    return time.perf_counter() - t0


CASES = ("slider", "button", "jointed")
METRICS = ("n", "first_s", "first_max_s", "finished_s", "finished_max_s", "run_s", "stepping_s", "steps")


def _medians(case: str, runs: list[RunRecord], stepping: list[float]) -> dict[str, float | int]:
    first = [r.first_data_latency for r in runs if r.first_data_latency is not None]
    m = {
        "n": len(runs),
        "first_s": statistics.median(first) if first else float("nan"),
        "first_max_s": max(first) if first else float("nan"),
        "finished_s": statistics.median(r.total_latency for r in runs),
        "finished_max_s": max(r.total_latency for r in runs),
        "run_s": statistics.median(r.run_time for r in runs),
        "stepping_s": statistics.median(stepping),
        "steps": runs[0].n_steps,
    }
    return {f"{case}_{k}": v for k, v in m.items()}


def measure_latency(repeat: int = 5, viewer: bool = True, jointed: bool = False) -> dict[str, float | int]:
    """Medians over ``repeat`` default continuous re-runs, keys ``<case>_<metric>``: cases ``slider``, ``button``
    (and ``jointed``: the jointed track from the Run button), metrics ``first_s`` (first data in the viewer) and
    ``finished_s`` (recording complete), both from the input, ``run_s`` (the run alone), ``stepping_s`` (the same
    scenario stepped alone, nothing logged, measured between the runs), the maxima ``first_max_s`` and
    ``finished_max_s``, ``n`` and ``steps``. ``viewer``: tee the runs to a live Rerun web viewer (as
    ``trackviz serve``)."""
    v = Viewer.serve(web_port=_free_port(), grpc_port=_free_port()) if viewer else None
    try:
        with tempfile.TemporaryDirectory() as tmp, Panel(port=0, viewer=v, out_dir=tmp) as panel:
            assert panel.wait_idle(60)  # the start-up run (warm-up)

            def measure(case: str, change: Callable[[int], object], n: int) -> dict:
                runs, stepping = [], []
                for k in range(n):
                    change(k)
                    assert panel.wait_idle(120)
                    r = panel.runs[-1]
                    assert r.status == "finished", (r.status, r.message)
                    runs.append(r)
                    stepping.append(_stepping_alone(panel))
                return _medians(case, runs, stepping)

            out = measure("slider", lambda k: setattr(panel.gui_speed, "value", SPEEDS[k % 2]), repeat)
            out |= measure("button", lambda k: setattr(panel.gui_run, "value", True), repeat)
            if jointed:
                panel.gui_speed.value = 50.0
                panel.gui_scenario.value = "jointed"
                assert panel.wait_idle(120)
                out |= measure("jointed", lambda k: setattr(panel.gui_run, "value", True), max(1, repeat // 2))
            return out
    finally:
        if v is not None:
            v.stop()


LABELS = {"slider": "continuous 50/55 km/h, slider", "button": "continuous 50/55 km/h, Run button",
          "jointed": "jointed 50 km/h 6 mm, Run button"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--no-viewer", action="store_true", help="no live viewer (file sink only)")
    ap.add_argument("--jointed", action="store_true", help="also the jointed track")
    a = ap.parse_args()
    res = measure_latency(a.repeat, viewer=not a.no_viewer, jointed=a.jointed)
    print("live viewer" if not a.no_viewer else "no viewer", "(medians [s], max in brackets)")
    print(f"{'case':<34} {'n':>3}  {'first data':<16}  {'finished':<16}  {'run':>6}  {'stepping':>8}  run/stepping")
    for case in CASES:
        if f"{case}_n" not in res:
            continue
        m = {k: res[f"{case}_{k}"] for k in METRICS}
        print(f"{LABELS[case]:<34} {m['n']:>3}  {m['first_s']:6.3f} ({m['first_max_s']:.3f})  "
              f"{m['finished_s']:6.3f} ({m['finished_max_s']:.3f})  {m['run_s']:6.3f}  {m['stepping_s']:8.3f}  "
              f"{m['run_s'] / m['stepping_s']:.2f}")
    print(f"steps per default run: {res['button_steps']}")


if __name__ == "__main__":
    main()
