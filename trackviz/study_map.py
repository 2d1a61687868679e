"""``trackviz study-map``: the peak contact force on the lower rail over a speed × gap grid, as a heat map.

Every case is the base scenario (``koro-joint`` by default: the paper's Table 2 track with a
suspended joint, the wheel from 4 spans before the joint to 3 spans past it) at one speed and gap,
as in ``trackviz study``. The cases of one gap share the track, the mesh and the time step, so they
run as one batch (:func:`trackviz.sweep.run_study`, :func:`solver.run.batch.run_batch`), the gaps'
batches in parallel. The default grid is :data:`DEFAULT_SPEEDS_KMH` × :data:`DEFAULT_GAPS_MM` (20 × 10).
Outputs, into ``--out-dir`` (default ``recordings/``), written under temporary names and put in place
together once all are complete (:mod:`trackviz.atomic`):

* ``<name>.csv`` — one row per case, speed-major (the columns of ``trackviz study``'s CSV); a case
  whose run failed has its status and no values (NaN): its partial run's peak is not a result;
* ``<name>.png`` — the heat map (:func:`heat_map`): speed [km/h] across, gap [mm] up, colour the peak
  force [kN], the value written in each cell; failed cases hatched grey (no colour), cases with a
  warning marked with a triangle;
* ``<name>.rrd`` — the heat map as an image, the grid as a tensor (dims ``gap`` × ``speed``, NaN
  where a case failed; shown with the gap upwards, as in the PNG) on the same colour scale, its colour
  bar (a tensor of the scale's values, low left, high right, both ends in its view's name), and the
  grid as a table, a row per speed (:func:`record_map`).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from solver.joint import JointScenario, StudyRow
from solver.limits import MAX_GAP_MM, MAX_SPEED_KMH

from . import palette as C
from .atomic import Pending
from .recorder import DEFAULT_EXAGGERATION, DEFAULT_GEOMETRY_EVERY, RecordingFile, send_properties
from .study import (
    add_base_argument,
    add_case_arguments,
    add_where_arguments,
    base_case,
    batch_note,
    check_outputs,
    check_where,
    plan,
    run_grid,
    write_set,
)
from .sweep import StudyResult

PROG = "trackviz study-map"
#: 10 to 200 km/h every 10 km/h: from a nearly quasi-static passage to beyond the paper's 50–150 km/h
#: (the jointed track of conventional lines); 50 and 150 are the paper's speeds
DEFAULT_SPEEDS_KMH = tuple(float(v) for v in range(10, 201, 10))
#: 0 (rail ends touching) to 20 mm (a 25 m rail opens its gap by α L = 0.29 mm per kelvin of cooling):
#: the paper's 3, 6, 14 mm among them. None between 0 and 3 mm: the wheel must not step over the gap
#: (solver.analysis.resolution), and at the default Δt = 62.5 µs it moves 3.5 mm per step at 200 km/h
DEFAULT_GAPS_MM = (0.0, 3.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 17.0, 20.0)
QUICK_SPEEDS_KMH = (50.0, 100.0, 150.0, 200.0)  #: ``--quick``
QUICK_GAPS_MM = (3.0, 6.0, 14.0)
MAX_VALUES = 100  #: values per axis
CMAP = "viridis"  #: sequential: a magnitude (rerun's Viridis in the recording)
FIELD = "peak_force_lower_kN"
#: a failed case's fields that are results of its (partial) run: absent in the map and its CSV
RESULT_FIELDS = ("peak_force_lower_kN", "peak_ratio", "peak_time_s", "peak_position_mm",
                 "upper_unloading_time_s", "upper_unloading_position_mm")


@dataclass(frozen=True)
class MapGrid:
    """The map's values: ``peak_kN[j, i]`` at gap j and speed i (NaN where the case failed)."""

    speeds_kmh: np.ndarray  #: (n_speeds,), ascending
    gaps_mm: np.ndarray  #: (n_gaps,), ascending
    peak_kN: np.ndarray  #: (n_gaps, n_speeds)
    failed: np.ndarray  #: (n_gaps, n_speeds) bool
    warned: np.ndarray  #: (n_gaps, n_speeds) bool: the case's run gave a warning
    static_kN: float  #: the static wheel load (NaN if no case finished)

    def value_range(self) -> tuple[float, float]:
        """The colour scale: the finished cases' least and greatest peak (a unit wide if they agree)."""
        ok = self.peak_kN[~self.failed]
        if ok.size == 0:
            return 0.0, 1.0
        lo, hi = float(ok.min()), float(ok.max())
        return (lo - 0.5, hi + 0.5) if hi - lo < 1e-9 else (lo, hi)


def absent_if_failed(row: StudyRow) -> StudyRow:
    """``row`` as the map reports it: a failed case without values (NaN), not its partial run's."""
    if row.status == "finished":
        return row
    return dataclasses.replace(row, **{f: math.nan for f in RESULT_FIELDS})


def grid_of(rows: Sequence[StudyRow], speeds_kmh: Sequence[float], gaps_mm: Sequence[float]) -> MapGrid:
    """The grid of ``rows`` (speed-major, as :func:`trackviz.study.plan` orders the cases), axes ascending."""
    nv, ng = len(speeds_kmh), len(gaps_mm)
    if len(rows) != nv * ng:
        raise ValueError(f"{len(rows)} rows for {nv} speeds × {ng} gaps")
    iv, ig = np.argsort(speeds_kmh), np.argsort(gaps_mm)
    by = np.array(rows, dtype=object).reshape(nv, ng)[np.ix_(iv, ig)].T  # (gaps, speeds)
    failed = np.array([[r.status != "finished" for r in line] for line in by], dtype=bool).reshape(ng, nv)
    peak = np.array([[r.peak_force_lower_kN for r in line] for line in by], dtype=float).reshape(ng, nv)
    warned = np.array([[bool(r.warning) for r in line] for line in by], dtype=bool).reshape(ng, nv)
    ok = [r for r in rows if r.status == "finished" and r.peak_ratio > 0]
    static = ok[0].peak_force_lower_kN / ok[0].peak_ratio if ok else math.nan
    return MapGrid(np.asarray(speeds_kmh, float)[iv], np.asarray(gaps_mm, float)[ig], np.where(failed, np.nan, peak),
                   failed, warned & ~failed, static)


def cell_edges(values: np.ndarray) -> np.ndarray:
    """Cell boundaries around sorted ``values``: half-way between neighbours, half a step beyond the ends."""
    v = np.asarray(values, float)
    if v.size == 1:
        half = max(abs(v[0]) * 0.05, 0.5)
        return np.array([v[0] - half, v[0] + half])
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


@dataclass(frozen=True)
class HeatMapLayout:
    """Where the heat map's cells are in the PNG: ``sample_px[j, i]`` = (row, column) of a pixel of
    cell (gap j, speed i) clear of its text and marks, whose colour is ``CMAP`` at the cell's value
    on the scale ``vmin``..``vmax``."""

    sample_px: np.ndarray  #: (n_gaps, n_speeds, 2) int
    vmin: float
    vmax: float
    size_px: tuple[int, int]  #: (height, width)


def heat_map(grid: MapGrid, path: str | Path, title: str = "") -> HeatMapLayout:
    """PNG: the peak force on the lower rail [kN] over speed [km/h] × gap [mm] (module docstring)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch, Rectangle

    dpi = 110
    xe, ye = cell_edges(grid.speeds_kmh), cell_edges(grid.gaps_mm)
    vmin, vmax = grid.value_range()
    cmap = matplotlib.colormaps[CMAP]
    fig, ax = plt.subplots(figsize=(max(7.0, 0.5 * len(xe) + 2.5), max(4.5, 0.45 * len(ye) + 2.0)), dpi=dpi,
                           layout="constrained")
    absent = dict(facecolor="0.92", edgecolor="0.6", hatch="///", lw=0.0)
    ax.add_patch(Rectangle((xe[0], ye[0]), xe[-1] - xe[0], ye[-1] - ye[0], zorder=0, **absent))
    mesh = ax.pcolormesh(xe, ye, np.ma.masked_invalid(grid.peak_kN), cmap=cmap, vmin=vmin, vmax=vmax,
                         shading="flat", zorder=1)
    ax.set_xlim(xe[0], xe[-1])
    ax.set_ylim(ye[0], ye[-1])
    small = 6 if len(xe) > 12 else 8
    for j, g in enumerate(grid.gaps_mm):
        for i, v in enumerate(grid.speeds_kmh):
            p = grid.peak_kN[j, i]
            if grid.failed[j, i]:
                ax.text(v, g, "failed", ha="center", va="center", fontsize=small, color="0.25", zorder=3)
                continue
            light = (p - vmin) / (vmax - vmin) > 0.6
            ax.text(v, g, f"{p:.1f}", ha="center", va="center", fontsize=small, color="k" if light else "w", zorder=3)
    wj, wi = np.nonzero(grid.warned)
    if wj.size:  # a triangle right of the value (clear of its text and of the sample pixel)
        wx = xe[wi + 1] - 0.1 * (xe[wi + 1] - xe[wi])
        wy = grid.gaps_mm[wj]
        ax.plot(wx, wy, "^", ms=5, mfc="w", mec="k", mew=0.7, ls="none", zorder=4)
    ax.set_xticks(grid.speeds_kmh, [f"{v:g}" for v in grid.speeds_kmh], fontsize=7,
                  rotation=90 if len(xe) > 30 else 0)
    ax.set_yticks(grid.gaps_mm, [f"{g:g}" for g in grid.gaps_mm], fontsize=7)
    ax.set_xlabel("speed [km/h]")
    ax.set_ylabel("gap [mm]")
    cb = fig.colorbar(mesh, ax=ax, shrink=0.95)
    cb.set_label("peak lower-rail force [kN]")
    if vmin <= grid.static_kN <= vmax:
        cb.ax.axhline(grid.static_kN, color=C.mpl(C.REFERENCE), lw=2)
        cb.ax.text(1.6, grid.static_kN, "static\nload", transform=cb.ax.get_yaxis_transform(), fontsize=6,
                   va="center", color=C.mpl(C.REFERENCE))
    keys = [Patch(label="failed: no value", **absent)] if grid.failed.any() else []
    if wj.size:
        keys.append(Line2D([], [], marker="^", ms=5, mfc="w", mec="k", ls="none",
                           label="the run gave a warning (the CSV's warning column)"))
    if keys:
        ax.legend(handles=keys, fontsize=7, loc="upper right", bbox_to_anchor=(1.0, -0.08), ncol=2, frameon=False)
    ax.set_title(title or "Rail joint: peak contact force on the lower rail", fontsize=9)
    fig.canvas.draw()  # the final layout: the cells' pixels below are those of the saved file
    sx = xe[:-1] + 0.15 * np.diff(xe)
    sy = ye[:-1] + 0.2 * np.diff(ye)
    X, Y = np.meshgrid(sx, sy)
    disp = ax.transData.transform(np.c_[X.ravel(), Y.ravel()])
    w, h = fig.canvas.get_width_height()
    cols = np.floor(disp[:, 0]).astype(int)
    rows = np.floor(h - disp[:, 1]).astype(int)
    fig.savefig(path, dpi=dpi, format="png")
    plt.close(fig)
    return HeatMapLayout(np.stack([rows, cols], axis=1).reshape(len(ye) - 1, len(xe) - 1, 2), vmin, vmax, (h, w))


def markdown_grid(grid: MapGrid) -> str:
    """The grid as a Markdown table: a row per speed, a column per gap; failed ``—``, warned ``*``."""
    head = "| speed [km/h] \\ gap [mm] | " + " | ".join(f"{g:g}" for g in grid.gaps_mm) + " |"
    lines = [head, "|" + "---|" * (len(grid.gaps_mm) + 1)]
    for i, v in enumerate(grid.speeds_kmh):
        cells = ["—" if grid.failed[j, i] else f"{grid.peak_kN[j, i]:.2f}" + ("*" if grid.warned[j, i] else "")
                 for j in range(len(grid.gaps_mm))]
        lines.append(f"| {v:g} | " + " | ".join(cells) + " |")
    lines += ["", "Peak contact force on the lower rail [kN]. — : the run failed (no value); "
              "* : the run gave a warning (the CSV's warning column)."]
    if math.isfinite(grid.static_kN):
        lines.append(f"Static wheel load {grid.static_kN:.2f} kN.")
    return "\n".join(lines)


#: the tensor view's colour bar (rerun's TensorView has none): the scale's values left to right, on the same range
COLOUR_SCALE = "/map/colour_scale"
COLOUR_SCALE_STEPS = 64


def colour_scale_values(grid: MapGrid) -> np.ndarray:
    """The colour bar as a tensor (8, COLOUR_SCALE_STEPS): from the scale's low end (left) to its top (right)."""
    lo, hi = grid.value_range()
    return np.tile(np.linspace(lo, hi, COLOUR_SCALE_STEPS), (8, 1))


def colour_scale_name(grid: MapGrid) -> str:
    lo, hi = grid.value_range()
    return f"Colour scale of the cells [kN]: {lo:.1f} (left) … {hi:.1f} (right)"


def map_blueprint(grid: MapGrid) -> rrb.Blueprint:
    g, v = grid.gaps_mm, grid.speeds_kmh
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(name="Peak lower-rail force [kN] over speed [km/h] × gap [mm]", origin="/map/heat_map"),
            rrb.Vertical(
                rrb.TensorView(name=f"Peak lower-rail force [kN], a cell per case: gap {g[0]:g}…{g[-1]:g} mm up, "
                                    f"speed {v[0]:g}…{v[-1]:g} km/h across", origin="/map/peak_force_lower",
                               slice_selection=rrb.archetypes.TensorSliceSelection(
                                   width=rr.encodings.TensorDimensionSelection(1),
                                   height=rr.encodings.TensorDimensionSelection(0, invert=True)),
                               scalar_mapping=rrb.archetypes.TensorScalarMapping(colormap="viridis")),
                rrb.TensorView(name=colour_scale_name(grid), origin=COLOUR_SCALE,
                               slice_selection=rrb.archetypes.TensorSliceSelection(
                                   width=rr.encodings.TensorDimensionSelection(1),
                                   height=rr.encodings.TensorDimensionSelection(0)),
                               scalar_mapping=rrb.archetypes.TensorScalarMapping(colormap="viridis")),
                rrb.TextDocumentView(name="Peak lower-rail force [kN], speeds × gaps", origin="/map/table"),
                row_shares=[4, 1, 6],
            ),
            column_shares=[3, 2],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed"),
        collapse_panels=False,
    )


def record_map(grid: MapGrid, png: Path, path: str | Path, *, name: str, study: StudyResult,
               command: str | None = None, deferred: list[Pending] | None = None) -> Path:
    """The ``.rrd``: the heat map ``png`` as an image, the grid as a tensor and as a table (module
    docstring), and the grid's axes and the base scenario as properties. With ``deferred``, the
    file stays under its temporary name for the caller to commit (:func:`trackviz.study.record_study`)."""
    from .joint import send_joint_properties
    from .recorder import send_scenario_properties
    from .runner import tool_properties

    vmin, vmax = grid.value_range()
    with RecordingFile(path, name=name, blueprint=map_blueprint(grid), defer=deferred is not None) as rf:
        rec = rf.rec
        props = tool_properties("study-map", DEFAULT_EXAGGERATION, DEFAULT_GEOMETRY_EVERY, command)
        props.update(engine=study.engine, wall_time_s=float(study.wall_time_s), cases=int(grid.peak_kN.size),
                     failed=int(grid.failed.sum()), warned=int(grid.warned.sum()))
        send_properties(rec, "trackviz", props)
        send_properties(rec, "map", {"speeds_kmh": ",".join(f"{v:g}" for v in grid.speeds_kmh),
                                     "gaps_mm": ",".join(f"{g:g}" for g in grid.gaps_mm),
                                     "quantity": "peak contact force on the lower rail [kN]",
                                     "vmin_kN": float(vmin), "vmax_kN": float(vmax),
                                     "static_load_kN": float(grid.static_kN)})
        if study.scenarios:
            send_scenario_properties(rec, study.scenarios[0].base)
            send_joint_properties(rec, study.scenarios[0])
        rec.log("/map/heat_map", rr.EncodedImage(contents=Path(png).read_bytes(), media_type="image/png"), static=True)
        rec.log("/map/peak_force_lower", rr.Tensor(grid.peak_kN, dim_names=["gap", "speed"], value_range=(vmin, vmax)),
                static=True)
        rec.log(COLOUR_SCALE, rr.Tensor(colour_scale_values(grid), dim_names=["bar", "force"],
                                        value_range=(vmin, vmax)), static=True)
        rec.log("/map/table", rr.TextDocument(markdown_grid(grid), media_type=rr.MediaType.MARKDOWN), static=True)
        rf.status = "finished"
    if deferred is not None:
        deferred.append(rf.pending)
    return rf.path


# --- command line -----------------------------------------------------------------------------------------
def grid_values(option: str, unit: str, low: float, high: float, low_open: bool) -> Callable[[str], list[float]]:
    """An argparse type: ``a,b,c`` or a range ``LO:HI:N`` (N values, LO and HI included), each in the
    interval (or, with ``low_open``, above ``low``) up to ``high``; at most :data:`MAX_VALUES`, none repeated."""
    allowed = f"{'(' if low_open else '['}{low:g}, {high:g}] {unit}"

    def number(x: str) -> float:
        try:
            v = float(x)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {x!r}") from None
        if not math.isfinite(v) or v < low or (low_open and v == low) or v > high:
            raise argparse.ArgumentTypeError(f"{x} {unit} is out of range: allowed {allowed}")
        return v

    def parse(s: str) -> list[float]:
        if ":" in s:
            parts = s.split(":")
            if len(parts) != 3:
                raise argparse.ArgumentTypeError(f"a range is LO:HI:N, got {s!r}")
            lo, hi = number(parts[0]), number(parts[1])
            try:
                n = int(parts[2])
            except ValueError:
                raise argparse.ArgumentTypeError(f"the count of LO:HI:N must be an integer, got {parts[2]!r}") from None
            if not 2 <= n <= MAX_VALUES or hi <= lo:
                raise argparse.ArgumentTypeError(f"a range LO:HI:N needs LO < HI and N in 2..{MAX_VALUES}, got {s!r}")
            return [float(x) for x in np.round(np.linspace(lo, hi, n), 9)]
        items = [x.strip() for x in s.split(",") if x.strip()]
        if not items:
            raise argparse.ArgumentTypeError("empty list")
        out = [number(x) for x in items]
        if len(out) > MAX_VALUES:
            raise argparse.ArgumentTypeError(f"{len(out)} values: allowed at most {MAX_VALUES}")
        if len({f"{v:g}" for v in out}) != len(out):
            raise argparse.ArgumentTypeError(f"repeated value in {s!r}")
        return out

    return parse


def configure_parser(p: argparse.ArgumentParser) -> None:
    add_base_argument(p)
    p.add_argument("--speeds", type=grid_values("--speeds", "km/h", 0.0, MAX_SPEED_KMH, True), default=None,
                   metavar="KMH,...|LO:HI:N",
                   help="speeds [km/h]: a list, or LO:HI:N for N values from LO to HI (default 10:200:20; "
                        f"allowed (0, {MAX_SPEED_KMH:g}])")
    p.add_argument("--gaps", type=grid_values("--gaps", "mm", 0.0, MAX_GAP_MM, False), default=None,
                   metavar="MM,...|LO:HI:N",
                   help=f"gaps [mm]: a list or LO:HI:N (default {','.join(f'{g:g}' for g in DEFAULT_GAPS_MM)}; "
                        f"allowed [0, {MAX_GAP_MM:g}])")
    p.add_argument("--quick", action="store_true",
                   help="a small grid for a quick look: speeds 50,100,150,200 x gaps 3,6,14 (unless given)")
    add_where_arguments(p)
    add_case_arguments(p)
    p.add_argument("--out-dir", type=Path, default=Path("recordings"), help="output folder (default recordings/)")
    p.add_argument("--name", default="study-map", help="file stem of the outputs (default study-map)")
    p.add_argument("--no-recording", action="store_true", help="skip the .rrd (CSV and PNG only)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines on stderr")


def _progress(speeds: Sequence[float], gaps: Sequence[float], quiet: bool) -> Callable[[StudyRow], None]:
    """``on_done`` for the grid: a line on stderr as all the speeds of a gap are done."""
    t0 = time.perf_counter()
    by_gap: dict[str, list[StudyRow]] = {f"{g:g}": [] for g in gaps}
    n = len(speeds) * len(gaps)
    count = [0]

    def on_done(row: StudyRow) -> None:
        count[0] += 1
        rows = by_gap[f"{row.gap_mm:g}"]
        rows.append(row)
        if quiet or len(rows) < len(speeds):
            return
        ok = [r.peak_force_lower_kN for r in rows if r.status == "finished"]
        span = f"{min(ok):.1f} to {max(ok):.1f} kN" if ok else "no value"
        bad = len(rows) - len(ok)
        print(f"[{count[0]}/{n}] gap {row.gap_mm:g} mm, {len(rows)} speed(s): peak on the lower rail {span}"
              + (f", {bad} failed" if bad else "") + f" ({time.perf_counter() - t0:.1f} s elapsed)",
              file=sys.stderr, flush=True)

    return on_done


def cmd_study_map(a: argparse.Namespace, command: str) -> int:
    check_outputs(a, PROG)
    where = check_where(a, PROG)
    speeds = a.speeds or list(QUICK_SPEEDS_KMH if a.quick else DEFAULT_SPEEDS_KMH)
    gaps = a.gaps or list(QUICK_GAPS_MM if a.quick else DEFAULT_GAPS_MM)
    runs = plan(base_case(a), speeds, gaps)
    cases: list[JointScenario] = [sc for _, sc in runs]
    if not a.quiet:
        print(f"study-map: {len(cases)} cases ({len(speeds)} speeds × {len(gaps)} gaps) on {where}",
              file=sys.stderr, flush=True)
    study = run_grid(cases, a, PROG, on_done=_progress(speeds, gaps, a.quiet), keep="wheels")
    study.rows = [absent_if_failed(r) for r in study.rows]
    grid = grid_of(study.rows, speeds, gaps)
    print(f"wall time   {study.wall_time_s:.1f} s on {study.engine}, {batch_note(study)} "
          f"(sum of solver times {sum(r.solver_time_s for r in study.rows):.1f} s)")
    ok = grid.peak_kN[~grid.failed]
    if ok.size:
        j, i = np.unravel_index(np.nanargmax(grid.peak_kN), grid.peak_kN.shape)
        print(f"peak        {ok.min():.1f} to {ok.max():.1f} kN on the lower rail (greatest at "
              f"{grid.speeds_kmh[i]:g} km/h, {grid.gaps_mm[j]:g} mm); static wheel load {grid.static_kN:.1f} kN")
    for r in study.rows:
        if r.status != "finished":
            print(f"failed      {r.speed_kmh:g} km/h, {r.gap_mm:g} mm: {r.status}")
    print(f"warnings    {int(grid.warned.sum())} case(s)" if grid.warned.any() else "warnings    none")
    sc = cases[0].base
    d = sc.discretisation
    title = (f"Rail joint: peak contact force on the lower rail [kN]\n{sc.name.split(':')[0]}, {d.element} "
             f"{d.elements_per_span}/span, Δt = {d.dt * 1e6:.3g} µs, {len(cases)} cases")
    _write(study, grid, a, command, title)
    return 0 if not grid.failed.any() else 1


def _write(study: StudyResult, grid: MapGrid, a: argparse.Namespace, command: str, title: str) -> None:
    """The map's CSV, PNG and RRD, put in place together (``study.write_set``)."""
    write_set(study, a, lambda png: heat_map(grid, png, title),
              lambda rrd, png, files: record_map(grid, png, rrd, name=a.name, study=study, command=command,
                                                 deferred=files), figure_name="heat map")
