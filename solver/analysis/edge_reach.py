"""The joint's own warnings after a run: contact cut by the κ/α table's reach (docs/model.md §8).

It reads a jointed scenario through :class:`solver.model.scenario.ScenarioLike` and imports nothing from
:mod:`solver.joint`, so :mod:`solver.run.simulation` can call it without an import circle."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..model.static_load import static_wheel_loads
from ..model.track_model import LOWER, UPPER
from ..run.result import Result
from ..units import to_kn, to_mm

if TYPE_CHECKING:
    from ..joint.params import JointScenario

__all__ = ["edge_table_reach_warnings"]


def edge_table_reach_warnings(scenario: JointScenario, res: Result, share: float = 0.05) -> list[str]:
    """Warnings for contact cut by the κ/α table rather than closed or opened by the geometry.

    The table gives no force for a wheel centre farther than |s_min| beyond a rail edge. If a
    rail carries more than ``share`` of the static wheel load within one recorded step of that
    limit, the contact began (or ended) there abruptly: a sagging joint (soft or few tie springs)
    or a large step. The forces near the joint are then not trustworthy."""
    j, base = scenario.joint, scenario.base
    if res.n_rows == 0 or res.rail_contact_force is None:
        return []
    x_up, x_lo = scenario.joint_centre - j.gap / 2, scenario.joint_centre + j.gap / 2
    # one recorded step of travel, at most 1 mm (sparser output can miss a cut; it must not invent one)
    reach = min(base.wheels.speed * base.discretisation.dt * base.run.output_every, 1e-3) + 1e-9
    weight = static_wheel_loads(base)
    out = []
    for i in range(base.wheels.n):
        x = res.wheel_x[: res.n_rows, i]
        for rail, s in (("upper", x_up - x), ("lower", x - x_lo)):
            f = res.rail_contact_force[: res.n_rows, i, LOWER if rail == "lower" else UPPER]
            cut = (np.abs(s - j.edge_table.s_min) <= reach) & (f > share * weight[i])
            if np.any(cut):
                k = int(np.argmax(cut))
                out.append(f"wheel {i}: the {rail} rail carries {to_kn(f[k]):.1f} kN at the edge table's limit "
                           f"(s = {to_mm(j.edge_table.s_min):g} mm from its edge, t = {res.time[k]:.4f} s): the "
                           "contact is cut by the table, not by the geometry (a sagging joint or a large step); "
                           "extend joint.edge_table to more negative s or stiffen the joint")
    return out
