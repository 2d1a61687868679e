"""The viewer layout stored in each panel run: :func:`trackviz.blueprint.run_blueprint`'s views, with
the kept runs' contact forces (``/compare/<label>/contact_force``) drawn on the contact-force plot."""

from __future__ import annotations

import rerun.blueprint as rrb

from solver import Scenario

from ..blueprint import _profile_bounds, _profile_name, _series, _view3d
from ..entities import Paths

COMPARE = "/compare"


def compare_path(label: str) -> str:
    safe = "".join(c if c.isalnum() or c in "-_." else "-" for c in label)
    return f"{COMPARE}/{safe}/contact_force"


def panel_blueprint(scenario: Scenario, exaggeration: float, compare: bool) -> rrb.Blueprint:
    P = Paths()
    force = [P.series("contact_force"), *([f"{COMPARE}/**"] if compare else [])]
    right = rrb.Vertical(
        _series("Contact force [kN]" + (" (this run and kept runs)" if compare else ""), force),
        _series("Wheel and rail under the wheel [mm, down +]", [P.series("wheel_u"), P.series("rail_u_under_wheel")]),
        _series("Railpad forces [kN]", P.series("pad_force"), legend=False),
        row_shares=[3, 2, 2],
    )
    bottom = rrb.Horizontal(
        rrb.Spatial2DView(name=_profile_name(scenario, "Rail deflection profile"), origin=P.profile,
                          visual_bounds=_profile_bounds(scenario)),
        rrb.TextLogView(name="Events", origin=P.events),
        column_shares=[3, 2],
    )
    return rrb.Blueprint(
        rrb.Vertical(rrb.Horizontal(_view3d(P, scenario, exaggeration), right, column_shares=[3, 2]), bottom,
                     row_shares=[3, 1]),
        rrb.TimePanel(timeline="sim_time", state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        collapse_panels=False,
    )
