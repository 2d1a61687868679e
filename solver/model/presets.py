"""Every preset by name, in one registry (:data:`PRESETS`): the paper's continuous tracks
(:mod:`solver.model.paper_tracks`, where their values and the reasons for them are) and its jointed track.

Each preset is a function of ``elements_per_span``, ``element`` and ``speed_kmh`` (a preset sizes its
track for its speed) that returns a scenario (:class:`solver.model.scenario.ScenarioLike`): the CLI, a TOML
file's ``preset = ...``, the panel and the Python API all take them from here.
"""

from __future__ import annotations

from collections.abc import Callable

from ..joint.params import JointScenario, jointed_table2
from .paper_tracks import (
    HERTZ_K_JENKINS,
    HERTZ_K_TABLE2,
    SPAN,
    koro_table1,
    koro_table2,
    koro_table2_bogie,
    koro_table2_car,
    on_vehicle,
)
from .scenario import ScenarioLike

__all__ = ["HERTZ_K_JENKINS", "HERTZ_K_TABLE2", "PRESETS", "SPAN", "koro_joint", "koro_table1", "koro_table2",
           "koro_table2_bogie", "koro_table2_car", "on_vehicle"]


def koro_joint(elements_per_span: int = 3, element: str = "tim7-hat", speed_kmh: float = 50.0) -> JointScenario:
    """Paper §4 jointed track: :func:`solver.joint.jointed_table2` (50 km/h, 6 mm gap), named ``koro-joint``."""
    sc = jointed_table2(speed_kmh=speed_kmh, elements_per_span=elements_per_span, element=element)
    return sc.with_base(sc.base.replace(name="koro-joint"))


#: every preset by name
PRESETS: dict[str, Callable[..., ScenarioLike]] = {
    "koro-table1": koro_table1,
    "koro-table2": koro_table2,
    "koro-table2-bogie": koro_table2_bogie,
    "koro-table2-car": koro_table2_car,
    "koro-joint": koro_joint,
}
