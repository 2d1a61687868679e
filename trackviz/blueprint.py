"""Default viewer layouts stored in every recording (``RecordingFile(..., blueprint=...)``).

* :func:`run_blueprint`: one run — 3D track on the left; contact force, displacements under the
  wheel and railpad forces on the right; the deflection profile and the event log below.
* :func:`compare_blueprint`: several runs under ``/runs/<label>`` — every run's contact force on one
  plot, each run's difference to the finest run on a second, all profiles overlaid, one 3D tab per run.
"""

from __future__ import annotations

from collections.abc import Sequence

import rerun as rr
import rerun.blueprint as rrb

from solver import Scenario
from solver.model.scenario import ScenarioLike
from solver.units import to_mm

from .entities import Paths, profile_m_per_mm

#: a recording opens playing and loops its most informative stretch; it plays from the start, so the speed is
#: set to reach that stretch after at most REACH_SECONDS, and to take at least LOOP_SECONDS per loop [wall s]
LOOP_SECONDS = 8.0
REACH_SECONDS = 4.0
#: around a joint: from this far before the joint centre to this far past it [m] (the impact is just past the gap)
JOINT_WINDOW = (-0.10, 0.30)
#: how a displacement plot's title says which way is down: rerun 0.41 cannot turn a plot's y axis over, so the
#: solver's u (down +) is plotted as −u, and a deflection is drawn downward as in the 3D scene and the profile
DISPLACEMENT_NOTE = "(−u: down is drawn down)"
#: said once in a recording whose plots run against the wheel position (the comparison's lesson, the study table):
#: rerun 0.41's sequence timeline carries no unit, so its axis reads "#12 190"; every such plot's title says
#: "against wheel x [mm]"
POSITION_NOTE = ("**Plots against x**: the x axis is the wheel position on rerun's timeline `wheel_x_mm`, which "
                 "carries no unit of its own: a label **#12 190** is x = 12 190 mm = 12.19 m.")
AGAINST_X = "against wheel x [mm]"  #: the title's unit of a plot on the wheel_x_mm timeline


def focus_x(scenario: ScenarioLike) -> float:
    """Where a run is most worth looking at: a joint's centre, else the middle of the first wheel's path."""
    if scenario.joint is not None:
        return float(scenario.joint_centre)
    sc = scenario.base
    x = sc.wheels.positions[0] + 0.5 * sc.wheels.speed * sc.duration
    return min(max(x, 0.0), sc.track.length)


def informative_window(scenario: ScenarioLike) -> tuple[float, float] | None:
    """The stretch of ``sim_time`` [s] a recording opens on: the wheel from 0.1 m before to 0.3 m past a
    joint's centre (the impact), else one sleeper span around the middle of its path; None for a wheel
    that does not move."""
    sc = scenario.base
    c, x0, T = sc.wheels.speed, sc.wheels.positions[0], sc.duration
    if c <= 0 or T <= 0:
        return None
    xf = focus_x(scenario)
    lo, hi = (xf + JOINT_WINDOW[0], xf + JOINT_WINDOW[1]) if scenario.joint is not None else (
        xf - sc.track.span / 2, xf + sc.track.span / 2)
    t0, t1 = max((lo - x0) / c, 0.0), min((hi - x0) / c, T)
    return (t0, t1) if t1 > t0 else None


def time_panel(timeline: str, window: tuple[float, float] | None, *, sequence: bool = False) -> rrb.TimePanel:
    """The time panel on ``timeline``, playing ``window`` in a loop. Checked in the web viewer (rerun 0.41): a
    blueprint cannot place the time cursor, a paused recording opens at its start, and a playing one plays
    from the start until it enters the loop, so the speed is chosen to get there within REACH_SECONDS.
    ``sequence``: the window is in sequence units (``wheel_x_mm``), else seconds."""
    if window is None:
        return rrb.TimePanel(timeline=timeline, state="collapsed", play_state="paused")
    T = rr.encodings.TimeInt
    lo, hi = ((T(seq=int(window[0])), T(seq=int(window[1]))) if sequence
              else (T(seconds=window[0]), T(seconds=window[1])))
    speed = 1.0 if sequence else max((window[1] - window[0]) / LOOP_SECONDS, window[0] / REACH_SECONDS, 1e-6)
    return rrb.TimePanel(timeline=timeline, state="collapsed", play_state="playing", loop_mode="selection",
                         time_selection=rrb.components.AbsoluteTimeRange(min=lo, max=hi), playback_speed=speed)


#: where the camera sits relative to what it looks at [m]: beside the track, in front of the wheel, above it
EYE_OFFSET = (-2.5, -5.5, 1.85)
#: the comparison's and the study's 3D tabs are a wide, low strip of the page: the camera comes this much nearer,
#: so that the wheel is as large there as in a run's 3D view and its labels (force, joint) stand apart
NEAR = 0.45


def _eye(scenario: Scenario, follow: str | None = None, scale: float = 1.0) -> rrb.EyeControls3D:
    """Looking at the middle of the wheel's path (a joint) from the side, a few metres away (``scale`` × the
    offset); ``follow``: an entity the camera tracks (the wheel)."""
    xc, zt = focus_x(scenario), -0.25
    dx, dy, dz = (scale * v for v in EYE_OFFSET)
    return rrb.EyeControls3D(position=[xc + dx, dy, zt + dz], look_target=[xc, 0, zt], eye_up=[0, 0, 1],
                             tracking_entity=follow)


def _view3d(paths: Paths, scenario: Scenario, exaggeration: float, name: str | None = None,
            follow: bool = False, near: bool = False) -> rrb.Spatial3DView:
    return rrb.Spatial3DView(
        name=name or f"Track 3D (vertical × {exaggeration:g}; arrow: contact force, 1 m = 100 kN)",
        origin=paths.root,
        contents=[f"{paths.track}/**", f"{paths.wheels}/**"],
        eye_controls=_eye(scenario, paths.camera_frame(0) if follow else None, NEAR if near else 1.0),
        line_grid=rrb.LineGrid3D(visible=False),
    )


def _x_range_mm(lo_m: float, hi_m: float) -> rrb.TimeAxis:
    """The x axis of a plot against ``wheel_x_mm`` from ``lo_m`` to ``hi_m`` [m]. Needed: on a sequence timeline
    the viewer (rerun 0.41) otherwise shows ±1000 around the time cursor, not the data."""
    B = rrb.TimeRangeBoundary
    return rrb.TimeAxis(view_range=rrb.TimeRange(start=B.absolute(seq=round(to_mm(lo_m))),
                                                 end=B.absolute(seq=round(to_mm(hi_m)))))


def bars_view(paths: Paths) -> rrb.BarChartView:
    """Railpad and support forces at the current moment, one bar pair per sleeper, against x [m]; the legend in
    the top-left corner (the bars are tallest under the wheel, which the camera follows to the middle)."""
    return rrb.BarChartView(name="Railpad and support forces now [kN] against sleeper x [m]",
                            origin=paths.bars_root, contents=[paths.bars("pad_force"), paths.bars("support_force")],
                            plot_legend=rrb.PlotLegend(visible=True, corner=rrb.Corner2D.LeftTop))


def _profile_bounds(scenario: Scenario) -> rrb.VisualBounds2D:
    L, k = scenario.track.length, profile_m_per_mm(scenario.track.length)
    return rrb.VisualBounds2D(x_range=[-0.2, L + 0.2], y_range=[-0.4 * k, 1.6 * k])


def _profile_name(scenario: Scenario, what: str) -> str:
    return f"{what} (x [m]; u down, 1 mm = {profile_m_per_mm(scenario.track.length):g} m)"


def _series(name: str, contents: Sequence[str] | str, legend: bool = True,
            axis_x: rrb.TimeAxis | None = None, corner: rrb.Corner2D = rrb.Corner2D.LeftBottom) -> rrb.TimeSeriesView:
    """A time series view; ``corner``: where its legend goes, the corner its data leave empty (a contact force
    sits around the static load, so the lower left, above the 0 line, is free)."""
    return rrb.TimeSeriesView(
        name=name,
        contents=list(contents) if not isinstance(contents, str) else contents,
        axis_y=rrb.ScalarAxis(zoom_lock=False),
        axis_x=axis_x,
        plot_legend=rrb.PlotLegend(visible=legend, corner=corner),
    )


def run_blueprint(scenario: ScenarioLike, exaggeration: float, paths: Paths | None = None,
                  jointed: bool = False, extra_force: Sequence[str] = (), force_note: str = "") -> rrb.Blueprint:
    """``scenario``: a continuous or a jointed scenario (a jointed one opens on its joint); ``jointed``: the
    force plot also shows the contact force on each rail (``contact_by_rail``; set by itself for a
    jointed scenario); ``extra_force``: more entity paths in the force plot (the panel's kept runs),
    ``force_note`` its title suffix."""
    P = paths or Paths()
    base = scenario.base
    jointed = jointed or scenario.joint is not None
    refs = [P.static_load, P.peak]
    if jointed:  # (the legend names the colours; a title never does)
        force = _series("Contact force, total and on each rail [kN]" + force_note,
                        [P.series("contact_force"), P.series("contact_by_rail"), *refs, *extra_force])
    else:
        force = _series("Contact force [kN]" + force_note, [P.series("contact_force"), *refs, *extra_force])
    right = rrb.Vertical(
        force,
        # no legend: the two lines fill the plot, any corner would cover them; they have the 3D scene's colours
        # beside it (the wheel dark, the rail blue), and hovering names them. Drawn as −u (DISPLACEMENT_NOTE)
        _series(f"Wheel and rail under the wheel [mm] {DISPLACEMENT_NOTE}",
                [P.series("wheel_u"), P.series("rail_u_under_wheel"), P.at_rest], legend=False),
        rrb.Tabs(bars_view(P), _series("Railpad forces [kN] (hover for the sleeper)", P.series("pad_force"),
                                       legend=False)),
        row_shares=[3, 2, 2],
    )
    bottom = rrb.Horizontal(
        rrb.Spatial2DView(name=_profile_name(base, "Rail deflection profile"), origin=P.profile,
                          visual_bounds=_profile_bounds(base)),
        rrb.TextLogView(name="Events", origin=P.events),
        column_shares=[3, 2],
    )
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(_view3d(P, scenario, exaggeration, follow=True), right, column_shares=[3, 2]),
            bottom,
            row_shares=[3, 1],
        ),
        time_panel("sim_time", informative_window(scenario)),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        collapse_panels=False,
    )


def compare_blueprint(
    runs: Sequence[tuple[str, Scenario]], reference: str | None, exaggeration: float,
    meshes: Sequence[int] = (),
) -> rrb.Blueprint:
    """``runs``: ``(label, scenario)`` in logging order; ``reference``: label of the finest run; ``meshes``: the
    compared runs' elements per span (their element boundaries are marked). Everything runs against the wheel
    position (``wheel_x_mm``), so runs at different speeds line up; the difference plot opens on three spans."""
    from .lesson import RMS, SLEEPERS, TEXT, elements_path, lesson_window

    paths = {label: Paths(f"/runs/{label}") for label, _ in runs}
    sc0 = runs[0][1]
    first = next(iter(paths.values()))
    whole = _x_range_mm(min(sc.wheels.positions[0] for _, sc in runs),
                        max(sc.wheels.positions[0] + sc.wheels.speed * sc.duration for _, sc in runs))
    forces = _series("Contact force [kN] against wheel x [mm]",
                     [*(p.series("contact_force") for p in paths.values()), first.static_load], axis_x=whole)
    top: list = []
    if reference is not None:
        diffs = [p.diff_contact_force for label, p in paths.items() if label != reference]
        if diffs:
            top.append(_series(f"ΔP = contact force minus {reference}'s [kN] against wheel x [mm], 3 spans "
                               "(zoom out for all; ▲ sleepers, ● element boundaries)",
                               [*diffs, SLEEPERS, *(elements_path(n) for n in meshes)],
                               axis_x=_x_range_mm(*lesson_window(sc0)), corner=rrb.Corner2D.RightTop))
    lesson = rrb.Vertical(rrb.TextDocumentView(name="What you see", origin=TEXT),
                          rrb.TextDocumentView(name="RMS of ΔP", origin=RMS), row_shares=[5, 3])
    profile = rrb.Spatial2DView(name=_profile_name(sc0, "Rail deflection, all runs"), origin="/runs",
                                contents=[f"{p.profile}/**" for p in paths.values()],
                                visual_bounds=_profile_bounds(sc0))
    # each tab's camera follows its run's wheel (paused at the start, the middle of the path shows no wheel)
    tabs = rrb.Tabs(*[_view3d(paths[label], sc, exaggeration, name=f"3D {label}", follow=True, near=True)
                      for label, sc in runs])
    displ = _series(f"Rail under the wheel [mm] {DISPLACEMENT_NOTE} against wheel x [mm] (runs as above)",
                    [*(p.series("rail_u_under_wheel") for p in paths.values()), first.at_rest], legend=False,
                    axis_x=whole)
    rows = [rrb.Horizontal(top[0] if top else forces, lesson, column_shares=[3, 2])]
    rows.append(rrb.Horizontal(forces, displ, column_shares=[1, 1]) if top else displ)
    rows.append(rrb.Horizontal(profile, tabs, column_shares=[1, 1]))
    return rrb.Blueprint(
        rrb.Vertical(*rows, row_shares=[5, 2, 2]),
        rrb.TimePanel(timeline="wheel_x_mm", state="collapsed", play_state="paused"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        collapse_panels=False,
    )
