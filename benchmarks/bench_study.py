"""The paper's joint-impact grid (50, 150 km/h × 3, 6, 14 mm) end to end, on the local cores.

Run by hand: ``.venv/bin/python benchmarks/bench_study.py [--workers N]``. Prints the study
table, the wall time of the parallel run and, for the ratio, the sum of the cases' own solver
times (what one core would need).
"""

from __future__ import annotations

import argparse
import os

from solver.joint import study_cases
from trackviz.sweep import run_study


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = ap.parse_args()
    study = run_study(study_cases(), workers=args.workers)
    print(study.table())
    serial = sum(r.solver_time_s for r in study.rows)
    print(f"\n{len(study.rows)} cases on {study.engine}: wall {study.wall_time_s:.1f} s; "
          f"sum of solver times {serial:.1f} s (speed-up {serial / study.wall_time_s:.2f}x)")


if __name__ == "__main__":
    main()
