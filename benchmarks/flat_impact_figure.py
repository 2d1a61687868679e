"""The README figure of wheel-flat impact force against speed (issue 15): run by hand.

    .venv/bin/python benchmarks/flat_impact_figure.py [docs/img/flat_impact.png]

Table 2's wheel and track (``koro-table2``) with a rounded flat of 0.5, 1 and 2 mm, 10 to 150 km/h,
through :mod:`trackviz.flat_study` (the same as ``trackviz flat-study``): the largest contact force
while the flat passes, hollow where the wheel left the rail; dashed: the rigid-track loss-of-contact
speed v_c (the same for every depth with the default length L ∝ √d; docs/model.md §16).
"""

from __future__ import annotations

import sys
from pathlib import Path

from solver import koro_table2
from solver.model.track_model import TrackModel
from trackviz import flat_study
from trackviz.atomic import write_atomic


def main() -> None:
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "docs/img/flat_impact.png")
    base = koro_table2()
    rows = flat_study.sweep(base, flat_study.DEFAULT_SPEEDS, flat_study.DEFAULT_DEPTHS)
    for r in rows:
        print(r)
    static = TrackModel(base).static_wheel_load[0] / 1e3
    write_atomic(out, lambda tmp: flat_study.figure(rows, tmp, "Rounded wheel flat, Table 2 wheel and track", static))
    print(out)


if __name__ == "__main__":
    main()
