"""Recording overhead: the default scenario (koro-table2) solver-only vs recorded to an .rrd.

    .venv/bin/python benchmarks/bench_recording.py [--repeat 3] [--duration S] [--geometry-every K]

Both timings are wall clock and include building the model; the recorded run also includes the
static scene, every chunk's ``send_columns`` calls and closing the file (footer + rename). The
target in issue 6 is a ratio <= 1.5.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from solver import RunControl, Simulation, koro_table2
from trackviz.recorder import DEFAULT_GEOMETRY_EVERY, LogOptions
from trackviz.runner import record_run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--duration", type=float, default=None, help="simulated time [s] (default: the whole preset)")
    ap.add_argument("--geometry-every", type=int, default=DEFAULT_GEOMETRY_EVERY)
    a = ap.parse_args()
    sc = koro_table2()
    if a.duration is not None:
        sc = sc.replace(run=RunControl(duration=a.duration, end_position=None))
    solver_t, rec_t, sizes = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        Simulation(sc).run()  # warm-up (imports, caches)
        record_run(sc, Path(tmp) / "warmup.rrd", options=LogOptions(geometry_every=a.geometry_every))
        for k in range(a.repeat):  # alternate, so machine load affects both alike
            t0 = time.perf_counter()
            res = Simulation(sc).run()
            solver_t.append(time.perf_counter() - t0)
            assert res.status == "finished", res.message
            t0 = time.perf_counter()
            out = record_run(sc, Path(tmp) / f"bench{k}.rrd", options=LogOptions(geometry_every=a.geometry_every))
            rec_t.append(time.perf_counter() - t0)
            assert out.result.status == "finished", out.result.message
            sizes.append(out.path.stat().st_size)
    s, r = statistics.median(solver_t), statistics.median(rec_t)
    print(f"scenario         {sc.name}, {sc.n_steps} steps, geometry every {a.geometry_every} rows")
    print(f"solver only      {s:.2f} s  (runs: {', '.join(f'{t:.2f}' for t in solver_t)})")
    print(f"with recording   {r:.2f} s  (runs: {', '.join(f'{t:.2f}' for t in rec_t)})")
    print(f"ratio            {r / s:.2f}  (target <= 1.5)")
    print(f"file size        {sizes[0] / 1e6:.1f} MB")


if __name__ == "__main__":
    main()
