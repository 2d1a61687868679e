"""The panel's receptance chart (trackviz/panel/receptance_view.py): how long a refresh takes.

    .venv/bin/python benchmarks/bench_panel_receptance.py          # about half a minute

Prints, median of 5 (first call separately), one BLAS thread as in the panel:

1. ``compute`` for the default continuous and jointed panel scenarios (and at 12 elements per span),
   split into the model build, ``characteristic_frequencies`` (200 scan points) and the 200-frequency
   receptance at two points;
2. in a running :class:`~trackviz.panel.Panel` (no viewer): an elements-per-span change → the chart
   updated, and the run time of a default time-domain run alone and with a receptance refresh started
   with it (both threads share the interpreter).
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from solver.analysis.frequency import characteristic_frequencies, middle_points, receptance  # noqa: E402
from solver.model.track_model import TrackModel  # noqa: E402
from trackviz.panel import Panel, PanelParams, Waits, build_scenario  # noqa: E402
from trackviz.panel import receptance_view as rv  # noqa: E402
from trackviz.panel.blas import limit_blas_threads  # noqa: E402

REPEAT = 5


def _parts(params: PanelParams) -> tuple[float, float, float]:
    sc = build_scenario(params)
    t0 = time.perf_counter()
    model = TrackModel(sc)
    t1 = time.perf_counter()
    tf = characteristic_frequencies(model, n=rv.CHARACTERISTIC_SCAN)
    t2 = time.perf_counter()
    receptance(model, middle_points(model), rv.frequency_grid(tf))
    return t1 - t0, t2 - t1, time.perf_counter() - t2


def bench_compute() -> None:
    print("compute(): model build + characteristic frequencies + receptance [s]")
    for params in (PanelParams(), PanelParams(scenario="jointed"), PanelParams(elements_per_span=12),
                   PanelParams(scenario="jointed", elements_per_span=12)):
        sc = build_scenario(params)
        first = time.perf_counter()
        rv.compute(sc)
        first = time.perf_counter() - first
        parts = [_parts(params) for _ in range(REPEAT)]
        med = [statistics.median(p[i] for p in parts) for i in range(3)]
        print(f"  {rv.describe(sc):55s} n_dof {TrackModel(sc).n_dof:5d}: first {first:.3f}, median {sum(med):.3f} "
              f"(model {med[0]:.3f}, characteristic {med[1]:.3f}, receptance {med[2]:.3f})")


def bench_panel() -> None:
    with tempfile.TemporaryDirectory() as tmp, Panel(port=0, run_at_start=False, waits=Waits(debounce_s=0.05),
                                                     out_dir=tmp) as p:
        assert p.receptance.wait_idle(60)
        p.gui_auto.value = False
        lat = []
        for n in (4.0, 2.0, 5.0, 6.0, 7.0):  # each a new track (no cache hit)
            t0 = time.perf_counter()
            p.gui_elements.value = n
            assert p.receptance.wait_idle(60)
            lat.append(time.perf_counter() - t0)
        print(f"panel: elements-per-span change -> receptance chart updated: median {statistics.median(lat):.3f} s")
        p.gui_elements.value = 3.0
        assert p.wait_idle(60)
        alone, shared = [], []
        for n in (8, 9, 10, 11, 12):
            p.run_now()  # the default run (3 elements per span)
            assert p.wait_idle(60)
            alone.append(p.runs[-1].run_time)
            p.receptance.request(PanelParams(elements_per_span=n))  # a new track for the receptance thread
            p.run_now()  # and the same default run at once
            assert p.wait_idle(60)
            shared.append(p.runs[-1].run_time)
        print(f"panel: default time-domain run alone {statistics.median(alone):.3f} s, with a receptance refresh "
              f"(8-12 elements per span) started with it {statistics.median(shared):.3f} s (medians)")


def main() -> int:
    limit_blas_threads(1)
    bench_compute()
    bench_panel()
    return 0


if __name__ == "__main__":
    sys.exit(main())
