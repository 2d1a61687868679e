"""Default viewer layouts stored in every recording (``RecordingFile(..., blueprint=...)``).

* :func:`run_blueprint`: one run — 3D track on the left; contact force, displacements under the
  wheel and railpad forces on the right; the deflection profile and the event log below.
* :func:`compare_blueprint`: several runs under ``/runs/<label>`` — every run's contact force on one
  plot, each run's difference to the finest run on a second, all profiles overlaid, one 3D tab per run.
"""

from __future__ import annotations

from collections.abc import Sequence

import rerun.blueprint as rrb

from solver import Scenario

from .entities import Paths, profile_m_per_mm


def _eye(scenario: Scenario) -> rrb.EyeControls3D:
    """Looking at the middle of the wheel's path from the side, a few metres away."""
    L = scenario.track.length
    xc = scenario.wheels.positions[0] + 0.5 * scenario.wheels.speed * scenario.duration
    xc = min(max(xc, 0.0), L)
    return rrb.EyeControls3D(position=[xc - 2.5, -5.5, 1.6], look_target=[xc, 0, -0.25], eye_up=[0, 0, 1])


def _view3d(paths: Paths, scenario: Scenario, exaggeration: float, name: str | None = None) -> rrb.Spatial3DView:
    return rrb.Spatial3DView(
        name=name or f"Track 3D (vertical × {exaggeration:g})",
        origin=paths.root,
        contents=[f"{paths.track}/**", f"{paths.wheels}/**"],
        eye_controls=_eye(scenario),
        line_grid=rrb.LineGrid3D(visible=False),
    )


def _profile_bounds(scenario: Scenario) -> rrb.VisualBounds2D:
    L, k = scenario.track.length, profile_m_per_mm(scenario.track.length)
    return rrb.VisualBounds2D(x_range=[-0.2, L + 0.2], y_range=[-0.4 * k, 1.6 * k])


def _profile_name(scenario: Scenario, what: str) -> str:
    return f"{what} (x [m]; u down, 1 mm = {profile_m_per_mm(scenario.track.length):g} m)"


def _series(name: str, contents: Sequence[str] | str, legend: bool = True) -> rrb.TimeSeriesView:
    return rrb.TimeSeriesView(
        name=name,
        contents=list(contents) if not isinstance(contents, str) else contents,
        axis_y=rrb.ScalarAxis(zoom_lock=False),
        plot_legend=rrb.PlotLegend(visible=legend),
    )


def run_blueprint(scenario: Scenario, exaggeration: float, paths: Paths | None = None,
                  jointed: bool = False, extra_force: Sequence[str] = (), force_note: str = "") -> rrb.Blueprint:
    """``jointed``: the force plot also shows the contact force on each rail (``contact_force_per_rail``);
    ``extra_force``: more entity paths in the force plot (the panel's kept runs), ``force_note`` its title suffix."""
    P = paths or Paths()
    if jointed:
        force = _series("Contact force: total and per rail [kN]" + force_note,
                        [P.series("contact_force"), P.series("contact_force_per_rail"), *extra_force])
    else:
        force = _series("Contact force [kN]" + force_note, [P.series("contact_force"), *extra_force])
    right = rrb.Vertical(
        force,
        _series("Wheel and rail under the wheel [mm, down +]",
                [P.series("wheel_u"), P.series("rail_u_under_wheel")]),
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
        rrb.Vertical(
            rrb.Horizontal(_view3d(P, scenario, exaggeration), right, column_shares=[3, 2]),
            bottom,
            row_shares=[3, 1],
        ),
        rrb.TimePanel(timeline="sim_time", state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        collapse_panels=False,
    )


def compare_blueprint(
    runs: Sequence[tuple[str, Scenario]], reference: str | None, exaggeration: float
) -> rrb.Blueprint:
    """``runs``: ``(label, scenario)`` in logging order; ``reference``: label of the finest run."""
    paths = {label: Paths(f"/runs/{label}") for label, _ in runs}
    forces = _series("Contact force, all runs [kN]", [p.series("contact_force") for p in paths.values()])
    views: list = [forces]
    if reference is not None:
        diffs = [p.diff_contact_force for label, p in paths.items() if label != reference]
        if diffs:
            views.append(_series(f"Contact force minus the finest run ({reference}) [kN]", diffs))
    sc0 = runs[0][1]
    profile = rrb.Spatial2DView(name=_profile_name(sc0, "Rail deflection, all runs"), origin="/runs",
                                contents=[f"{p.profile}/**" for p in paths.values()],
                                visual_bounds=_profile_bounds(sc0))
    tabs = rrb.Tabs(*[_view3d(paths[label], sc, exaggeration, name=f"3D {label}") for label, sc in runs])
    below = rrb.Horizontal(profile, tabs, column_shares=[1, 1])
    displ = _series("Rail under the wheel, all runs [mm]", [p.series("rail_u_under_wheel") for p in paths.values()])
    return rrb.Blueprint(
        rrb.Vertical(*views, displ, below, row_shares=[*[3, 3, 2, 3][:len(views)], 2, 3]),
        rrb.TimePanel(timeline="sim_time", state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        collapse_panels=False,
    )
