"""The viewer layout stored in each panel run: :func:`trackviz.blueprint.run_blueprint`'s views, with
the kept runs' contact forces (``/compare/<label>/contact_force``) drawn on the contact-force plot."""

from __future__ import annotations

import rerun.blueprint as rrb

from solver.model.scenario import ScenarioLike

from ..blueprint import run_blueprint

COMPARE = "/compare"


def compare_path(label: str) -> str:
    safe = "".join(c if c.isalnum() or c in "-_." else "-" for c in label)
    return f"{COMPARE}/{safe}/contact_force"


def panel_blueprint(scenario: ScenarioLike, exaggeration: float, compare: bool, jointed: bool = False) -> rrb.Blueprint:
    """The run layout (``scenario`` continuous or jointed), with the kept runs' contact forces in the force plot
    when comparing."""
    return run_blueprint(scenario, exaggeration, jointed=jointed, extra_force=[f"{COMPARE}/**"] if compare else [],
                         force_note=" (this run and kept runs)" if compare else "")
