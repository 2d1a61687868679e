"""``trackviz demo``: regenerate the teaching set of recordings.

Continuous track (available now):

* ``demo-fictitious-response.rrd`` — koro-table1 (paper §3): ``tim7-hat``, ``tim7``, ``hermite``
  at 3 elements per span against ``tim7-hat`` at 12; the main teaching view.
* ``demo-mesh-convergence.rrd`` — koro-table1: ``tim7`` at 1, 2, 4, 8 elements per span against
  ``tim7-hat`` at 12: the fictitious fluctuation shrinks and speeds up as the mesh is refined.
* ``demo-speeds.rrd`` — koro-table2 (paper §4 continuous track), ``tim7-hat`` at 50, 100, 150 km/h.
* ``demo-koro-table2.rrd`` — the default scenario as a single run (3D scene, profile, events).

Joint impact at several speeds and gaps comes with the jointed track (not in the solver yet).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from solver import RunControl, Scenario, koro_table1, koro_table2

from .compare import CompareRun, plan


@dataclass(frozen=True)
class DemoCase:
    name: str
    description: str
    build: Callable[[], list[CompareRun] | Scenario]  #: a comparison plan, or one scenario


CASES: tuple[DemoCase, ...] = (
    DemoCase("fictitious-response", "koro-table1: tim7-hat / tim7 / hermite at 3 per span vs tim7-hat at 12",
             lambda: plan(koro_table1(), ("tim7-hat", "tim7", "hermite"), (3,), None, 12)),
    DemoCase("mesh-convergence", "koro-table1: tim7 at 1, 2, 4, 8 per span vs tim7-hat at 12",
             lambda: plan(koro_table1(), ("tim7",), (1, 2, 4, 8), None, 12)),
    DemoCase("speeds", "koro-table2: tim7-hat at 50, 100, 150 km/h",
             lambda: plan(koro_table2(), ("tim7-hat",), (3,), (50, 100, 150), None)),
    DemoCase("koro-table2", "koro-table2 default scenario, single run", koro_table2),
)

#: cases that need the jointed track (listed so the user sees what is missing)
PENDING = ("joint impact at several speeds and gaps (needs the jointed-track solver)",)


def shorten(item: list[CompareRun] | Scenario, duration: float) -> list[CompareRun] | Scenario:
    """The same case with every run cut to ``duration`` seconds (for tests and quick looks)."""

    def cut(sc: Scenario) -> Scenario:
        return sc.replace(run=RunControl(**{**sc.run.__dict__, "duration": duration, "end_position": None}))

    if isinstance(item, Scenario):
        return cut(item)
    return [CompareRun(r.label, cut(r.scenario), r.reference) for r in item]


def output_path(out_dir: str | Path, case: DemoCase) -> Path:
    return Path(out_dir) / f"demo-{case.name}.rrd"
