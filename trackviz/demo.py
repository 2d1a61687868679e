"""``trackviz demo``: regenerate the teaching set of recordings.

Continuous track (available now):

* ``demo-fictitious-response.rrd`` — koro-table1 (paper §3): ``tim7-hat``, ``tim7-hat-static``, ``tim7``, ``hermite``
  at 3 elements per span against ``tim7-hat`` at 12; the main teaching view, with the lesson
  (:mod:`trackviz.lesson`: ΔP against x over three spans, the markers, the RMS table, the text).
* ``demo-mesh-convergence.rrd`` — koro-table1: ``tim7`` at 1, 2, 4, 8 elements per span against
  ``tim7-hat`` at 12: the fictitious fluctuation shrinks and speeds up as the mesh is refined.
* ``demo-speeds.rrd`` — koro-table2 (paper §4 continuous track), ``tim7-hat`` at 50, 100, 150 km/h.
* ``demo-koro-table2.rrd`` — the default scenario as a single run (3D scene, profile, events).

Jointed track (paper §4, :mod:`trackviz.joint`):

* ``demo-joint-impact.rrd`` — the impact study at 50, 100, 150 km/h × 3, 6, 14 mm gaps (every run
  under ``/runs/v<speed>-g<gap>``, per-rail forces overlaid against the wheel position; see
  :mod:`trackviz.study`), run in parallel on the local cores.
* ``demo-joint-150kmh-14mm.rrd`` — one jointed run (150 km/h, 14 mm): the two rails, joint bar and
  bolts in 3D, the force on each rail, the gap / two-point-contact events.

Vehicles and excitations (docs/model.md §15–16):

* ``demo-car-roughness-flat.rrd`` — a whole Manchester benchmark car (``koro-table2-car``) at 60 km/h
  over ISO 3095 limit roughness (seed 1), its first wheel with a 1 mm rounded flat: the frames and
  body riding smoothly while the flatted wheel hammers and leaves the rail.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from solver import RunControl, Scenario, koro_table1, koro_table2
from solver.joint import JointScenario
from solver.model.params import ELEMENT_CHOICES, Excitation
from solver.model.presets import koro_joint, koro_table2_car
from solver.model.roughness import Roughness
from solver.model.scenario import ScenarioLike
from solver.model.wheel_flat import WheelFlat

from .compare import CompareRun, plan
from .study import grid_case
from .study import plan as study_plan


@dataclass(frozen=True)
class StudyPlan:
    """A rail-joint study (speeds × gaps) recorded into one file with :func:`trackviz.study.record_study`."""

    runs: list[tuple[str, JointScenario]]


@dataclass(frozen=True)
class DemoCase:
    name: str
    description: str
    build: Callable[[], list[CompareRun] | Scenario | JointScenario | StudyPlan]  #: comparison, run or study


CASES: tuple[DemoCase, ...] = (
    DemoCase("fictitious-response", "koro-table1: tim7-hat / tim7-hat-static / tim7 / hermite at 3 per span vs "
             "tim7-hat at 12", lambda: plan(koro_table1(), ELEMENT_CHOICES, (3,), None, 12)),
    DemoCase("mesh-convergence", "koro-table1: tim7 at 1, 2, 4, 8 per span vs tim7-hat at 12",
             lambda: plan(koro_table1(), ("tim7",), (1, 2, 4, 8), None, 12)),
    DemoCase("speeds", "koro-table2: tim7-hat at 50, 100, 150 km/h",
             lambda: plan(koro_table2(), ("tim7-hat",), (3,), (50, 100, 150), None)),
    DemoCase("koro-table2", "koro-table2 default scenario, single run", koro_table2),
    DemoCase("joint-impact", "koro-joint: impact study at 50, 100, 150 km/h x 3, 6, 14 mm gaps",
             lambda: StudyPlan(study_plan(koro_joint(), (50.0, 100.0, 150.0), (3.0, 6.0, 14.0)))),
    DemoCase("joint-150kmh-14mm", "koro-joint at 150 km/h, 14 mm gap, single run (rails, joint bar, bolts)",
             lambda: grid_case(koro_joint(), 150.0, 14.0)),
)

def car_roughness_flat() -> Scenario:
    """``koro-table2-car`` at 60 km/h over roughness (seed 1), a 1 mm rounded flat on wheel 0."""
    sc = koro_table2_car(speed_kmh=60.0)
    ex = Excitation(roughness=Roughness(seed=1), flats=(WheelFlat(depth=1e-3, kind="rounded", position=1.0),))
    return sc.replace(excitation=ex, name="car-roughness-flat")


CASES = (*CASES, DemoCase("car-roughness-flat", "koro-table2-car at 60 km/h over ISO 3095 roughness, 1 mm flat",
                          car_roughness_flat))

#: cases that cannot be generated yet (listed so the user sees what is missing)
PENDING: tuple[str, ...] = ()


def shorten(item, duration: float):
    """The same case with every run cut to ``duration`` seconds (for tests and quick looks); a run
    already shorter keeps its own length (a fast run's track ends where its run ends)."""

    def cut(sc):
        if sc.joint is not None:
            return sc.with_base(cut(sc.base))
        if sc.duration <= duration:
            return sc
        return sc.replace(run=RunControl(**{**sc.run.__dict__, "duration": duration, "end_position": None}))

    if isinstance(item, ScenarioLike):
        return cut(item)
    if isinstance(item, StudyPlan):
        return StudyPlan([(lab, cut(sc)) for lab, sc in item.runs])
    return [CompareRun(r.label, cut(r.scenario), r.reference) for r in item]


def output_path(out_dir: str | Path, case: DemoCase) -> Path:
    return Path(out_dir) / f"demo-{case.name}.rrd"
