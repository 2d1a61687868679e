"""``trackviz study``: the rail-joint impact study (paper §4) — speeds × gaps, in parallel.

The grid runs with :func:`trackviz.sweep.run_study` (local process pool, or a Dask cluster at
``--scheduler``), the speeds of one gap stepped together as one batch (they share the track, mesh
and time step: :mod:`solver.run.batch`); then it writes, into ``--out-dir`` (default ``recordings/``):

* ``<name>.csv`` — one row per case (:class:`solver.joint.StudyRow`): peak contact force on the
  lower rail, its ratio to the static wheel load, its time and wheel position relative to the joint
  centre, the upper rail's unloading time and position, status, solver time;
* ``<name>.png`` — peak force on the lower rail vs speed (one line per gap), and the contact force on
  each rail around the joint vs the wheel position relative to the joint (one panel per speed);
* ``<name>.rrd`` — every run under ``/runs/<label>/…`` (label ``v150-g14``: speed km/h, gap mm;
  the tree of :mod:`trackviz.entities` and :mod:`trackviz.joint`), the table as a text document at
  ``/study/table``, and a blueprint that overlays all runs' per-rail forces against the wheel
  position (timeline ``wheel_x_mm``: every run has the same track, so the curves line up at the joint).

The table goes to stdout; progress (one line per finished case) to stderr.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from solver import Result, kmh
from solver.analysis.convergence import refinements
from solver.joint import PAPER_GAPS_MM, PAPER_SPEEDS_KMH, JointScenario, RailJoint, study_cases
from solver.model.params import ELEMENT_CHOICES
from solver.units import mm, to_kn, to_mm

from . import palette as C
from . import scenarios as S
from .argtypes import exaggeration, positive_float, positive_int
from .atomic import Pending, check_writable_folder, commit_all, discard_all
from .blueprint import DISPLACEMENT_NOTE, POSITION_NOTE, _series, _view3d
from .entities import Paths, palette
from .joint import LOWER, UPPER, JointRunLogger, send_joint_properties
from .palette import run_colour_name
from .recorder import (
    DEFAULT_EXAGGERATION,
    OVERLAY_GEOMETRY_EVERY,
    OVERLAY_OPTIONS,
    LogOptions,
    Overlay,
    RecordingFile,
    result_summary,
    send_properties,
    send_scenario_properties,
)
from .sweep import CHECK_LEGEND, StudyResult, check_scheduler, run_study
from .viewer import view_hint

DEFAULT_BASE = "koro-joint"
WINDOW_MM = (-400.0, 800.0)  #: wheel position from the joint centre shown in the force histories


def label(speed_kmh: float, gap_mm: float) -> str:
    """``v150-g14``: the run's name in the recording (``/runs/<label>``)."""
    return f"v{speed_kmh:g}-g{gap_mm:g}"


# --- planning ---------------------------------------------------------------------------------------------
def as_jointed(sc) -> JointScenario:
    """A jointed scenario as is; a continuous one with the default joint in its middle."""
    if sc.joint is not None:
        return sc
    try:
        return JointScenario(base=sc, joint=RailJoint())
    except ValueError as err:
        raise S.ScenarioError(str(err).splitlines()[0]) from None


def grid_case(base: JointScenario, speed_kmh: float, gap_mm: float) -> JointScenario:
    """``base`` at this speed and gap (everything else, joint included, unchanged)."""
    b = base.base
    return base.replace(
        base=b.replace(wheels=dataclasses.replace(b.wheels, speed=kmh(speed_kmh)),
                       name=f"{b.name}:{label(speed_kmh, gap_mm)}"),
        joint=dataclasses.replace(base.joint, gap=mm(gap_mm)),  # as solver.joint.study_cases
    )


def plan(base: JointScenario, speeds_kmh: Sequence[float], gaps_mm: Sequence[float]) -> list[tuple[str, JointScenario]]:
    """``(label, scenario)`` of every case, speed-major (the order of :func:`solver.joint.study_cases`)."""
    for name, vals in (("--speeds", speeds_kmh), ("--gaps", gaps_mm)):
        if len({f"{v:g}" for v in vals}) != len(vals):
            raise S.ScenarioError(f"trackviz study: {name}: repeated value in {','.join(f'{v:g}' for v in vals)}")
    try:
        cases = study_cases(speeds_kmh, gaps_mm, make=lambda v, g: grid_case(base, v, g))
    except ValueError as err:
        raise S.ScenarioError(f"trackviz study: {str(err).splitlines()[0]}") from None
    labels = [label(v, g) for v in speeds_kmh for g in gaps_mm]
    return list(zip(labels, cases, strict=True))


# --- outputs ------------------------------------------------------------------------------------------
def study_blueprint(runs: Sequence[tuple[str, JointScenario]], exaggeration: float) -> rrb.Blueprint:
    paths = {lab: Paths(f"/runs/{lab}") for lab, _ in runs}
    xj = runs[0][1].joint_centre if runs else 0.0
    around = rrb.TimeAxis(view_range=rrb.TimeRange(
        start=rrb.TimeRangeBoundary.absolute(seq=round(to_mm(xj) + WINDOW_MM[0])),
        end=rrb.TimeRangeBoundary.absolute(seq=round(to_mm(xj) + WINDOW_MM[1]))))
    # no legends: with a line or two per run a legend covers any corner of these plots (18 entries for 9 runs);
    # the study table names each run's colour (hovering names a line)
    per_rail = _series("Contact force per rail, all runs [kN] against wheel x [mm] (runs: see the table)",
                       [p.series("contact_by_rail") for p in paths.values()], axis_x=around, legend=False)
    total = _series("Total contact force, all runs [kN] against wheel x [mm]",
                    [p.series("contact_force") for p in paths.values()], axis_x=around, legend=False)
    rest = [next(iter(paths.values())).at_rest] if paths else []  # the 0 mm line, once
    wheel = _series(f"Wheel displacement, all runs [mm] {DISPLACEMENT_NOTE} against wheel x [mm]",
                    [*(p.series("wheel_u") for p in paths.values()), *rest], axis_x=around, legend=False)
    table = rrb.TextDocumentView(name="Study table", origin="/study/table")
    events = rrb.TextLogView(name="Events, all runs", origin="/runs", contents=[p.events for p in paths.values()])
    tabs = rrb.Tabs(*[_view3d(paths[lab], sc.base, exaggeration, name=f"3D {lab}", follow=True, near=True)
                      for lab, sc in runs])  # on its wheel, near
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(per_rail, rrb.Vertical(table, events, row_shares=[2, 3]), column_shares=[3, 2]),
            rrb.Horizontal(total, wheel, column_shares=[1, 1]),
            tabs,
            row_shares=[4, 2, 3],
        ),
        rrb.TimePanel(timeline="wheel_x_mm", state="collapsed", play_state="paused"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        collapse_panels=False,
    )


def markdown_table(study: StudyResult, labels: Sequence[str]) -> str:
    check = study.checked
    head = ("| run | colour | speed [km/h] | gap [mm] | peak lower [kN] | ratio | t peak [s] | x peak [mm] "
            "| upper off [s] | x off [mm] |" + (" Δt error [kN] (order) | mesh error [kN] (order) | limit [kN] "
                                                "| ± bar [kN] |" if check else "") + " status |")
    lines = [head, "|" + "---|" * (15 if check else 11)]
    for k, (lab, r) in enumerate(zip(labels, study.rows, strict=True)):
        extra = (f" {r.dt_error_kN:+.2f} ({r.dt_order:.2f}) | {r.mesh_error_kN:+.2f} ({r.mesh_order:.2f}) "
                 f"| {r.peak_limit_kN:.2f} | {r.error_bar_kN:.2f} |" if check else "")
        lines.append(f"| {lab} | {run_colour_name(k)} | {r.speed_kmh:g} | {r.gap_mm:g} | {r.peak_force_lower_kN:.2f} "
                     f"| {r.peak_ratio:.3f} "
                     f"| {r.peak_time_s:.4f} | {r.peak_position_mm:.1f} | {r.upper_unloading_time_s:.4f} "
                     f"| {r.upper_unloading_position_mm:.1f} |{extra} {r.status} |")
    lines.append("")
    lines.append("Colour: the run's in every plot and its wheel in 3D (the upper rail's force lighter). "
                 "x: wheel position from the joint centre. Ratio: peak / static wheel load. "
                 + (f"{CHECK_LEGEND}. " if check else "")
                 + f"Engine: {study.engine}; wall time {study.wall_time_s:.1f} s.")
    lines += ["", POSITION_NOTE]
    return "\n".join(lines)


def log_error_bars(rec: rr.RecordingStream, study: StudyResult, labels: Sequence[str]) -> None:
    """The peaks against speed with their error bars, as a 2D plot at ``/study/peaks`` (x: speed
    [km/h], y: peak lower-rail force [kN]): a point per case in its run's colour, and a bar from
    peak − bar to peak + bar where the estimate exists (an absent bar is not drawn)."""
    rows = study.rows
    pts = np.array([[r.speed_kmh, r.peak_force_lower_kN] for r in rows])
    cols = [palette(k) for k in range(len(rows))]
    rec.log("/study/peaks/points", rr.Points2D(pts, colors=cols, radii=rr.Radius.ui_points(5.0), labels=list(labels)),
            static=True)
    bars = [(k, r) for k, r in enumerate(rows) if math.isfinite(r.error_bar_kN)]
    if bars:
        strips = [[[r.speed_kmh, r.peak_force_lower_kN - r.error_bar_kN],
                   [r.speed_kmh, r.peak_force_lower_kN + r.error_bar_kN]] for _, r in bars]
        rec.log("/study/peaks/error_bars", rr.LineStrips2D(strips, colors=[cols[k] for k, _ in bars],
                                                           radii=rr.Radius.ui_points(2.0),
                                                           labels=[f"{labels[k]} ± {r.error_bar_kN:.2f} kN"
                                                                   for k, r in bars]), static=True)
        lim = np.array([[r.speed_kmh, r.peak_limit_kN] for _, r in bars])
        rec.log("/study/peaks/limits", rr.Points2D(lim, colors=[cols[k] for k, _ in bars],
                                                   radii=rr.Radius.ui_points(2.5)), static=True)


def record_study(
    study: StudyResult,
    labels: Sequence[str],
    path: str | Path,
    *,
    name: str = "study",
    options: LogOptions = OVERLAY_OPTIONS,
    command: str | None = None,
    deferred: list[Pending] | None = None,
) -> Path:
    """Log every run of ``study`` under ``/runs/<label>`` into one ``.rrd``. With ``deferred``,
    the complete file stays under its temporary name and its :class:`~trackviz.atomic.Pending`
    is appended there, for the caller to put in place together with other files. Logged as ``options`` says."""
    from .runner import tool_properties

    exaggeration, geometry_every = options.exaggeration, options.geometry_every
    runs = list(zip(labels, study.scenarios, strict=True))
    with RecordingFile(path, name=name, blueprint=study_blueprint(runs, exaggeration),
                       deferred=deferred) as rf:
        props = tool_properties("study", exaggeration, geometry_every, command)
        props.update(runs=list(labels), engine=study.engine, wall_time_s=study.wall_time_s)
        send_properties(rf.rec, "trackviz", props)
        rf.rec.log("/study/table", rr.TextDocument(markdown_table(study, labels), media_type=rr.MediaType.MARKDOWN),
                   static=True)
        if study.checked:
            log_error_bars(rf.rec, study, labels)
        for k, (lab, sc, res, row) in enumerate(zip(labels, study.scenarios, study.results, study.row_dicts(),
                                                    strict=True)):
            send_scenario_properties(rf.rec, sc.base, base=f"runs/{lab}")
            send_joint_properties(rf.rec, sc, base=f"runs/{lab}/joint")
            send_properties(rf.rec, f"runs/{lab}/result", result_summary(res) | row)
            log_result(rf.rec, sc, res, Paths(f"/runs/{lab}"), options=options, overlay=Overlay(palette(k), lab))
        rf.status = "finished"
    return rf.path


def log_result(rec: rr.RecordingStream, sc: JointScenario, res: Result, paths: Paths, *, options: LogOptions,
               overlay: Overlay) -> JointRunLogger:
    """Log a finished jointed run (in chunks of ``options.chunk_rows``, as if streamed) under ``paths``."""
    logger = JointRunLogger(rec, sc, paths, options=options, overlay=overlay)
    logger.start()
    chunk_rows = options.chunk_rows
    for a in range(0, res.n_rows, chunk_rows):
        logger.on_chunk(res.rows(a, min(a + chunk_rows, res.n_rows)))
    logger.finish(res)
    return logger


def progress_line(row, k: int, n: int, which: str, t0: float) -> str:
    """``[k/n] v150-g6: peak on the lower rail … kN, finished (12.3 s elapsed)``. No solver time per case: the
    cases of a batch step together, and a case's share of the batch's time (``solver_time_s``) is not the time
    it took (on a fast batch it printed as "solver 0.0 s"); the sum over the cases ends the study."""
    return (f"[{k}/{n}] {label(row.speed_kmh, row.gap_mm)}{which}: peak on the lower rail "
            f"{row.peak_force_lower_kN:.2f} kN, {row.status} ({time.perf_counter() - t0:.1f} s elapsed)")


def run_and_record(runs: Sequence[tuple[str, JointScenario]], path: str | Path, *, name: str = "study",
                   workers: int | None = None, scheduler: str | None = None, quiet: bool = False,
                   command: str | None = None, **kwargs: object) -> StudyResult:
    """Run a planned study (progress on stderr), print its table (not if ``quiet``), and record it into ``path``."""
    t0 = time.perf_counter()
    labels = [lab for lab, _ in runs]
    done: list[float] = []  #: solver time of every finished run

    def on_done(row) -> None:
        done.append(row.solver_time_s)
        if not quiet:
            print(progress_line(row, len(done), len(runs), "", t0), file=sys.stderr, flush=True)

    study = run_study([sc for _, sc in runs], workers=workers, scheduler=scheduler, on_done=on_done)
    if not quiet:
        print(study.table())
        print(f"wall time   {study.wall_time_s:.1f} s on {study.engine}, {batch_note(study)} "
              f"(sum of solver times {sum(done):.1f} s)")
    record_study(study, labels, path, name=name, command=command, **kwargs)  # type: ignore[arg-type]
    return study


def study_figure(study: StudyResult, path: str | Path, window_mm: tuple[float, float] = WINDOW_MM) -> Path:
    """PNG: (top) peak lower-rail force vs speed, one line per gap; (bottom) per-rail force
    histories vs wheel position relative to the joint, one panel per speed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = study.rows
    speeds = sorted({r.speed_kmh for r in rows})
    gaps = sorted({r.gap_mm for r in rows})
    colour = {g: C.mpl(C.run_colour(k)) for k, g in enumerate(gaps)}
    ncol = len(speeds)
    fig = plt.figure(figsize=(max(8.0, 4.2 * ncol), 8.5), layout="constrained")
    gs = fig.add_gridspec(2, ncol, height_ratios=[1, 1.2])
    ax = fig.add_subplot(gs[0, :])
    static = None
    for g in gaps:
        pts = sorted((r.speed_kmh, r.peak_force_lower_kN, r.peak_ratio) for r in rows if r.gap_mm == g)
        ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", color=colour[g], label=f"gap {g:g} mm")
        if study.checked:
            bars = sorted((r.speed_kmh, r.peak_force_lower_kN, r.error_bar_kN, r.peak_limit_kN) for r in rows
                          if r.gap_mm == g and math.isfinite(r.error_bar_kN))  # an absent bar is not drawn
            if bars:
                ax.errorbar([p[0] for p in bars], [p[1] for p in bars], yerr=[p[2] for p in bars], fmt="none",
                            ecolor=colour[g], elinewidth=1.2, capsize=4,
                            label=f"gap {g:g} mm: ± discretisation error (Δt + mesh)")
            limits = [p for p in bars if math.isfinite(p[3])]
            if limits:
                ax.plot([p[0] for p in limits], [p[3] for p in limits], "_", color=colour[g], ms=12, mew=1.5,
                        label=f"gap {g:g} mm: extrapolated limit")
        static = static or next((p[1] / p[2] for p in pts if p[2] > 0), None)
    if static:
        ax.axhline(static, color=C.mpl(C.REFERENCE), ls=":", lw=1, label=f"static wheel load {static:.1f} kN")
    ax.set_xlabel("speed [km/h]")
    ax.set_ylabel("peak contact force on the lower rail [kN]")
    missing = sum(1 for r in rows if not math.isfinite(r.error_bar_kN)) if study.checked else 0
    ax.set_title("Rail-joint impact: peak force on the lower rail"
                 + (f" (no error bar for {missing} case(s): no observed order, see the table)" if missing else ""))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    axes = []
    for c, v in enumerate(speeds):
        a = fig.add_subplot(gs[1, c], sharey=axes[0] if axes else None)
        axes.append(a)
        for r, sc, res in zip(rows, study.scenarios, study.results, strict=True):
            if r.speed_kmh != v or res.rail_contact_force is None:
                continue
            x = to_mm(res.wheel_x[:, 0] - sc.joint_centre)
            f = to_kn(res.rail_contact_force[:, 0])
            sel = (x >= window_mm[0]) & (x <= window_mm[1])
            # a rail's force is drawn where it can carry the wheel (hide the zeros far on the other side)
            f = np.where((f == 0) & (np.abs(x)[:, None] > 30.0), np.nan, f)
            a.plot(x[sel], f[sel, LOWER], color=colour[r.gap_mm], lw=1.2, label=f"{r.gap_mm:g} mm lower")
            a.plot(x[sel], f[sel, UPPER], color=colour[r.gap_mm], lw=1.0, ls="--", label=f"{r.gap_mm:g} mm upper")
        a.axvline(0.0, color="0.4", lw=0.8)
        a.set_xlim(*window_mm)
        a.set_title(f"{v:g} km/h")
        a.set_xlabel("wheel position from the joint centre [mm]")
        if c == 0:
            a.set_ylabel("contact force per rail [kN]\n(solid: lower rail, dashed: upper)")
            a.legend(fontsize=7, ncol=2)
        a.grid(alpha=0.3)
    fig.suptitle(f"Jointed track (Koro et al. 2004 §4): {len(rows)} cases, {study.engine}", fontsize=10)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# --- command line -----------------------------------------------------------------------------------------
def _float_list(low: float, low_open: bool, what: str) -> Callable[[str], list[float]]:
    def parse(s: str) -> list[float]:
        items = [x.strip() for x in s.split(",") if x.strip()]
        if not items:
            raise argparse.ArgumentTypeError("empty list")
        out = []
        for x in items:
            try:
                v = float(x)
            except ValueError:
                raise argparse.ArgumentTypeError(f"not a number: {x!r}") from None
            if not math.isfinite(v) or v < low or (low_open and v == low):
                raise argparse.ArgumentTypeError(f"{what} must be {'>' if low_open else '>='} {low:g}, got {x!r}")
            out.append(v)
        return out

    return parse


def configure_parser(p: argparse.ArgumentParser) -> None:
    add_base_argument(p)
    p.add_argument("--speeds", type=_float_list(0.0, True, "speeds"), default=list(PAPER_SPEEDS_KMH),
                   metavar="KMH,...", help="comma-separated speeds [km/h] (default: the paper's 50,150)")
    p.add_argument("--gaps", type=_float_list(0.0, False, "gaps"), default=list(PAPER_GAPS_MM),
                   metavar="MM,...", help="comma-separated gaps [mm] (default: the paper's 3,6,14)")
    add_where_arguments(p)
    add_case_arguments(p)
    p.add_argument("--out-dir", type=Path, default=Path("recordings"), help="output folder (default recordings/)")
    p.add_argument("--name", default="study", help="file stem of the outputs (default study)")
    p.add_argument("--no-recording", action="store_true", help="skip the .rrd (table, CSV and PNG only)")
    p.add_argument("--geometry-every", type=positive_int, default=OVERLAY_GEOMETRY_EVERY, metavar="K",
                   help=f"log 3D geometry every K-th recorded step (default {OVERLAY_GEOMETRY_EVERY})")
    p.add_argument("--exaggeration", type=exaggeration, default=DEFAULT_EXAGGERATION, metavar="X",
                   help=f"vertical exaggeration in 3D (default {DEFAULT_EXAGGERATION:g})")
    p.add_argument("--check-convergence", action="store_true",
                   help="also run every case at dt/2 and dt/4, and at 2x and 4x the elements per span, and report the "
                        "Richardson estimates of the dt and mesh errors of each peak with their observed orders, the "
                        "extrapolated limit and an error bar (about 13x the time of the study alone)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines on stderr")


def add_base_argument(p: argparse.ArgumentParser) -> None:
    """The base scenario of a grid (``study``, ``study-map``)."""
    p.add_argument("scenario", nargs="?", default=None,
                   help=f"base scenario: a jointed preset ({DEFAULT_BASE}, the default) or a .toml file; a continuous "
                        "one gets the default joint in its middle")


def add_where_arguments(p: argparse.ArgumentParser) -> None:
    """Where a grid runs: ``--workers`` or ``--scheduler`` (:func:`check_where`)."""
    p.add_argument("--workers", type=positive_int, default=None, metavar="N",
                   help="local worker processes (default: one per core; 1 runs in this process)")
    p.add_argument("--scheduler", default=None, metavar="ADDR",
                   help="run on a Dask cluster at this scheduler address (e.g. tcp://host:8786)")


def add_case_arguments(p: argparse.ArgumentParser) -> None:
    """What every case of a grid shares besides its speed and gap (:func:`base_case`)."""
    p.add_argument("--element", choices=ELEMENT_CHOICES, help="rail element formulation")
    p.add_argument("--elements-per-span", type=positive_int, metavar="N", help="elements per sleeper span")
    p.add_argument("--dt", type=positive_float, metavar="S", help="time step [s]")
    p.add_argument("--output-every", type=positive_int, metavar="K", help="record every K-th solver step")
    p.add_argument("--set", action="append", default=[], metavar="PART.FIELD=VALUE", dest="settings",
                   help="any scenario or joint field, e.g. --set joint.location=supported (repeatable)")


def base_case(a: argparse.Namespace) -> JointScenario:
    """The base scenario of :func:`add_base_argument` with :func:`add_case_arguments`' overrides."""
    ov = S.Overrides(element=a.element, elements_per_span=a.elements_per_span, dt=a.dt, output_every=a.output_every,
                     settings=tuple(a.settings))
    sc = S.load(a.scenario if a.scenario is not None else DEFAULT_BASE)
    sc = as_jointed(sc)
    return S.apply(sc, ov)  # type: ignore[return-value]


def check_outputs(a: argparse.Namespace, prog: str) -> None:
    """``--name`` a plain file stem and ``--out-dir`` writable, before any work."""
    S.check_stem(a.name, prog)
    try:
        check_writable_folder(a.out_dir, "--out-dir")
    except OSError as err:  # before the work, not after it
        raise S.ScenarioError(f"{prog}: {err}") from None


def check_where(a: argparse.Namespace, prog: str) -> str:
    """:func:`add_where_arguments`' options checked; where the grid will run, in words."""
    if a.scheduler is not None and a.workers is not None:
        raise S.ScenarioError(f"{prog}: give --workers or --scheduler, not both")
    if a.scheduler is not None and not a.scheduler.strip():
        raise S.ScenarioError(f"{prog}: --scheduler: empty address")
    if a.scheduler is not None:
        try:
            check_scheduler(a.scheduler)
        except RuntimeError as err:  # distributed is not installed
            raise S.ScenarioError(f"{prog}: {err}") from None
    return f"Dask scheduler {a.scheduler}" if a.scheduler else (
        "this process" if a.workers == 1 else
        f"a local process pool ({f'{a.workers} workers' if a.workers else 'one worker per core'})")


def run_grid(cases: Sequence[JointScenario], a: argparse.Namespace, prog: str, **kwargs: object) -> StudyResult:
    """:func:`trackviz.sweep.run_study` where :func:`add_where_arguments` says; an unreachable
    scheduler is a one-line error."""
    try:
        return run_study(cases, workers=a.workers, scheduler=a.scheduler, **kwargs)  # type: ignore[arg-type]
    except (OSError, TimeoutError) as err:  # Dask: scheduler unreachable
        raise S.ScenarioError(f"{prog}: cannot use the Dask scheduler {a.scheduler!r}: "
                              f"{str(err).splitlines()[0] if str(err) else type(err).__name__}") from None
    except RuntimeError as err:
        if a.scheduler is None:
            raise
        raise S.ScenarioError(f"{prog}: {str(err).splitlines()[0]}") from None


def batch_note(study: StudyResult) -> str:
    """``3 batches`` (of cases that share a model, stepped together)."""
    n = len(study.batches)
    return f"{n} batch{'es' if n != 1 else ''}"


def cmd_study(a: argparse.Namespace, command: str) -> int:
    check_outputs(a, "trackviz study")
    where = check_where(a, "trackviz study")
    runs = plan(base_case(a), a.speeds, a.gaps)
    labels = [lab for lab, _ in runs]
    n = sum(1 + (len(refinements(sc)) if a.check_convergence else 0) for _, sc in runs)
    done: list[float] = []  #: solver time of every finished run
    d0 = runs[0][1].base.discretisation if runs else None
    t0 = time.perf_counter()

    def on_done(row) -> None:
        done.append(row.solver_time_s)
        if not a.quiet:
            which = refinement_label(row, d0)
            print(progress_line(row, len(done), n, which, t0), file=sys.stderr, flush=True)

    if not a.quiet:
        check = ", each also at dt/2, dt/4, 2x and 4x the elements" if a.check_convergence else ""
        print(f"study: {len(runs)} case(s) ({len(a.speeds)} speed(s) × {len(a.gaps)} gap(s){check}) on {where}",
              file=sys.stderr, flush=True)
    study = run_grid([sc for _, sc in runs], a, "trackviz study", on_done=on_done,
                     check_convergence=a.check_convergence)
    print(study.table())
    print(f"wall time   {study.wall_time_s:.1f} s on {study.engine}, {batch_note(study)} "
          f"(sum of solver times {sum(done):.1f} s)")
    write_outputs(study, labels, a, command)
    return 0 if all(r.status == "finished" for r in study.rows) else 1


def refinement_label(row, base) -> str:
    """`` dt/2`` or `` mesh x4`` for a refined run's row (against the base ``Discretisation``), "" for a base run."""
    if base is None:
        return ""
    div, fac = round(base.dt / row.dt_s), row.mesh_elements_per_span // max(base.elements_per_span, 1)
    return (f" dt/{div}" if div > 1 else "") + (f" mesh x{fac}" if fac > 1 else "")


def write_outputs(study: StudyResult, labels: Sequence[str], a: argparse.Namespace, command: str) -> None:
    """The study's CSV, PNG and RRD (:func:`write_set`)."""
    write_set(study, a, lambda png: study_figure(study, png),
              lambda rrd, png, files: record_study(study, labels, rrd, name=a.name, command=command, deferred=files,
                                                   options=LogOptions(exaggeration=a.exaggeration,
                                                                      geometry_every=a.geometry_every)))


def write_set(study: StudyResult, a: argparse.Namespace, figure: Callable[[Path], object],
              record: Callable[[Path, Path, list], object], figure_name: str = "figure") -> None:
    """``a.name``.csv, .png (``figure(tmp)``) and, unless ``a.no_recording``, .rrd (``record(path, png,
    files)``, deferred into ``files``) in ``a.out_dir``, each written under a temporary name and all put
    in place together once all are complete: an interrupted run leaves the earlier set as it was."""
    files: list[Pending] = []
    recorded = 0.0
    try:
        csv = Pending.create(a.out_dir / f"{a.name}.csv", into=files)
        study.to_csv(csv.tmp)
        png = Pending.create(a.out_dir / f"{a.name}.png", into=files)
        figure(png.tmp)
        if not a.no_recording:
            t1 = time.perf_counter()
            record(a.out_dir / f"{a.name}.rrd", png.tmp, files)
            recorded = time.perf_counter() - t1
        commit_all(files)
    except BaseException:
        discard_all(files)
        raise
    for f, what in zip(files, ("csv", figure_name, "recording"), strict=False):
        note = f"; replaced the earlier {f.path.name}" if f.existed else ""
        if what == "recording":
            print(f"recording   {f.path} ({f.path.stat().st_size / 1e6:.1f} MB, {recorded:.1f} s){note}; "
                  f"look at it: {view_hint(f.path)}")
        else:
            print(f"{what:<11} {f.path}{note}")
