"""``trackviz joint-sensitivity``: what the paper's joint-impact trends hinge on (:mod:`solver.joint.sensitivity`).

Every non-default level of every parameter is run on the paper's six cases (50, 150 km/h × 3, 6,
14 mm; the speeds of one model stepped together: :func:`trackviz.sweep.run_study`), then the
combinations of the levels that moved the trends toward the paper's (one per trend, and one for
all three). Written into ``--out-dir`` together (:class:`~trackviz.atomic.OutputSet`):

* ``<name>.csv`` — one row per variant: its parameter and level, the six lower-rail peaks and their
  change from the baseline, the three trends and which of them reach the paper's;
* ``<name>.png`` — a tornado chart per case (the change of the peak from the baseline, each parameter's
  levels), and one per trend;
* ``<name>.rrd`` — the lower-rail force of every variant against the wheel's position from the joint
  centre, one plot per case side by side (scrub the ``wheel_from_joint_um`` timeline), and the table.

``--quick``: three parameters, one level each, on a short wheel path (a test runs it in seconds).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from solver import Result, RunControl
from solver.joint import JointScenario, StudyRow, jointed_table2
from solver.joint import sensitivity as SN
from solver.model.track_model import LOWER
from solver.units import to_kn, to_mm

from . import palette as C
from . import scenarios as S
from .argtypes import positive_int
from .atomic import OutputSet
from .recorder import RecordingFile, send_properties
from .study import check_outputs, check_where, run_grid
from .viewer import view_hint

QUICK_PATH_M = (0.35, 0.30)  #: ``--quick``: the wheel from this far before the joint centre to this far past it
WINDOW_MM = (-300.0, 300.0)  #: the wheel's positions from the joint centre that the recording keeps


def case_label(speed_kmh: float, gap_mm: float) -> str:
    return f"v{speed_kmh:g}-g{gap_mm:g}"


def paper_case(speed_kmh: float, gap_mm: float, quick: bool = False) -> JointScenario:
    """The paper's case (``jointed_table2``, the study's); ``quick``: the short wheel path."""
    sc = jointed_table2(speed_kmh=speed_kmh, gap_mm=gap_mm)  # (its joint: the default one, at this gap)
    if not quick:
        return sc
    xj, b = sc.joint_centre, sc.base
    return sc.with_base(b.replace(wheels=dataclasses.replace(b.wheels, positions=(xj - QUICK_PATH_M[0],)),
                                     run=RunControl(end_position=xj + QUICK_PATH_M[1])))


@dataclass
class Outcome:
    """The runs of one variant on the six cases."""

    variant: SN.Variant
    rows: dict[tuple[float, float], StudyRow] = field(default_factory=dict)
    results: dict[tuple[float, float], Result] = field(default_factory=dict, repr=False)
    centres: dict[tuple[float, float], float] = field(default_factory=dict, repr=False)

    def peaks(self) -> dict[tuple[float, float], float]:
        return {k: (r.peak_force_lower_kN if r.status == "finished" else math.nan) for k, r in self.rows.items()}

    @property
    def trends(self) -> dict[str, float]:
        return SN.trends(self.peaks())


@dataclass
class Sensitivity:
    params: tuple[SN.Parameter, ...]
    outcomes: list[Outcome]
    wall_time_s: float = 0.0
    runs: int = 0

    def by_key(self) -> dict[str, Outcome]:
        return {o.variant.key: o for o in self.outcomes}


def run_variants(variants: Sequence[SN.Variant], params: Sequence[SN.Parameter], a: argparse.Namespace,
                 progress: _Progress) -> list[Outcome]:
    """Every variant on the six cases (:func:`trackviz.study.run_grid`: batched, in parallel)."""
    planned = SN.plan(variants, params, lambda v, g: paper_case(v, g, a.quick))
    progress.total += len(planned)
    study = run_grid([sc for *_, sc in planned], a, "trackviz joint-sensitivity", on_done=progress.done, keep="wheels")
    out = {var.key: Outcome(var) for var in variants}
    for (var, v, g, sc), row, res in zip(planned, study.rows, study.results, strict=True):
        o = out[var.key]
        o.rows[(v, g)], o.results[(v, g)], o.centres[(v, g)] = row, res, sc.joint_centre
    return list(out.values())


class _Progress:
    def __init__(self, quiet: bool) -> None:
        self.quiet, self.total, self.n, self.t0 = quiet, 0, 0, time.perf_counter()

    def done(self, row: StudyRow) -> None:
        self.n += 1
        if self.quiet:
            return
        el = time.perf_counter() - self.t0
        left = el / self.n * (self.total - self.n)
        print(f"[{self.n}/{self.total}] {case_label(row.speed_kmh, row.gap_mm)}: {row.peak_force_lower_kN:.2f} kN, "
              f"{row.status} ({el:.0f} s elapsed, about {left:.0f} s to go)", file=sys.stderr, flush=True)


def combinations(outcomes: Sequence[Outcome], params: Sequence[SN.Parameter]) -> list[SN.Variant]:
    """The combined variants: for each trend the levels that moved it toward the paper's, and for all three
    the levels that brought the trends nearer it together (:func:`solver.joint.sensitivity.best_levels`)."""
    trend_of = {o.variant.key: o.trends for o in outcomes}
    picks = []
    for name, paper, _t, how in SN.TREND_TARGETS:
        def score(t, name=name, paper=paper, how=how):
            return -t[name] if how == "above" else abs(t[name] - paper)
        picks.append(SN.best_levels(trend_of, params, score))
    picks.append(SN.best_levels(trend_of, params, SN.distance))
    seen, out = set(trend_of), []
    for levels in picks:
        if len(levels) < 2:  # one level is a one-at-a-time variant already run (or none at all)
            continue
        var = SN.combined(levels)
        if var.key not in seen:
            seen.add(var.key)
            out.append(var)
    return out


# --- outputs ------------------------------------------------------------------------------------------
def table_rows(sens: Sensitivity) -> list[dict[str, object]]:
    base = sens.by_key()["baseline"].peaks()
    rows = []
    for o in sens.outcomes:
        peaks, tr = o.peaks(), o.trends
        ok = SN.reproduced(tr)
        parts = o.variant.levels
        row: dict[str, object] = {
            "variant": o.variant.key,
            "parameter": parts[0][0] if len(parts) == 1 else ("baseline" if not parts else "combination"),
            "level": parts[0][1] if len(parts) == 1 else "",
        }
        for v, g in SN.CASES:
            row[f"peak_{case_label(v, g)}_kN"] = peaks.get((v, g), math.nan)
        for v, g in SN.CASES:
            row[f"change_{case_label(v, g)}_pct"] = 100.0 * (peaks.get((v, g), math.nan) / base[(v, g)] - 1.0)
        row.update(tr)
        row["trends_reproduced"] = ",".join(k for k, hit in ok.items() if hit)
        row["status"] = "finished" if all(r.status == "finished" for r in o.rows.values()) else "failed"
        rows.append(row)
    return rows


def write_csv(rows: Sequence[dict[str, object]], path: Path) -> None:
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def print_table(sens: Sensitivity) -> None:
    rows = table_rows(sens)
    head = f"{'variant':<48}" + "".join(f"{case_label(v, g):>10}" for v, g in SN.CASES) + \
        f"{'gap 50':>8}{'v@3':>7}{'v@14':>7}  reproduced"
    print(head)
    print(f"{'':<48}" + "".join(f"{'kN':>10}" for _ in SN.CASES) + f"{'ratio':>8}{'ratio':>7}{'ratio':>7}")
    paper = [t[1] for t in SN.TREND_TARGETS]
    print(f"{'paper (approx.)':<48}" + "".join(f"{'':>10}" for _ in SN.CASES)
          + f"{paper[0]:8.2f}{paper[1]:7.2f}{paper[2]:7.2f}")
    long_names = []
    for r in rows:
        peaks = "".join(f"{r[f'peak_{case_label(v, g)}_kN']:10.2f}" for v, g in SN.CASES)
        shown = str(r["variant"])
        if len(shown) > 46:
            long_names.append(shown)
            shown = f"combination {len(long_names)}"
        print(f"{shown:<48}" + peaks
              + f"{r['gap_rise_50']:8.3f}{r['speed_rise_3']:7.3f}{r['speed_ratio_14']:7.3f}  "
              + (str(r["trends_reproduced"]) or "-") + ("" if r["status"] == "finished" else "  (a run failed)"))
    for k, name in enumerate(long_names, start=1):
        print(f"combination {k}: {name}")
    print("trends: gap 50 = P(50 km/h, 14 mm)/P(50, 3 mm) (reproduced from "
          f"{SN.TREND_TARGETS[0][2]:g}); v@3 = P(150, 3)/P(50, 3) (from {SN.TREND_TARGETS[1][2]:g}); "
          f"v@14 = P(150, 14)/P(50, 14) (within {SN.TREND_TARGETS[2][2]:g} of 1)")


def _param_colour(k: int) -> tuple[int, int, int]:
    """Parameter k's colour in the recording: the run colours, a lighter shade of them from the ninth on."""
    return C.shade(C.run_colour(k), k // len(C.RUNS), 2) if k >= len(C.RUNS) else C.run_colour(k)


def _style(sens: Sensitivity, var: SN.Variant) -> tuple[tuple[int, int, int], float]:
    """(colour, line width) of a variant in the recording: the baseline grey (the reference) and thick;
    a parameter's levels in its colour, thin for its first level and thicker for its second; the
    combinations in shades of the wheel's grey."""
    if not var.levels:
        return C.REFERENCE, 3.0
    keys = [p.key for p in sens.params]
    if len(var.levels) == 1:
        k, lab = var.levels[0]
        labels = [lv.label for lv in sens.params[keys.index(k)].varied]
        return _param_colour(keys.index(k)), 1.0 + 1.2 * labels.index(lab)
    combos = [o.variant.key for o in sens.outcomes if len(o.variant.levels) > 1]
    return C.shade(C.WHEEL, combos.index(var.key), max(2, len(combos))), 1.5


def tornado_figure(sens: Sensitivity, path: Path) -> Path:
    """PNG: per case, each parameter's change of the lower-rail peak from the baseline [%] (a bar from its
    lowest to its highest level, each level a labelled point), largest span on top; then the same for
    the three trends (their ratio's change, the paper's value marked)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    outs = sens.by_key()
    base = outs["baseline"]
    panels = [(case_label(v, g), f"{v:g} km/h, {g:g} mm: lower-rail peak", (v, g)) for v, g in SN.CASES]
    panels += [(name, f"{name} (paper ≈ {paper:.2f})", name) for name, paper, _t, _h in SN.TREND_TARGETS]
    fig, axes = plt.subplots(3, 3, figsize=(17, 14), layout="constrained")
    for ax, (_lab, title, what) in zip(axes.ravel(), panels, strict=True):
        ref = base.peaks()[what] if isinstance(what, tuple) else base.trends[what]
        bars = []
        for k, p in enumerate(sens.params):
            pts = []
            for lv in p.varied:
                o = outs.get(f"{p.key}={lv.label}")
                if o is None:
                    continue
                val = o.peaks()[what] if isinstance(what, tuple) else o.trends[what]
                if math.isfinite(val):
                    pts.append((100.0 * (val / ref - 1.0), lv.label))
            if pts:
                bars.append((max(x for x, _ in pts) - min(min(x for x, _ in pts), 0.0), k, p, pts))
        bars.sort(key=lambda b: b[0])
        # one colour for the panel's quantity (the lower-rail peak, or a trend in grey): the bars are named
        colour = C.mpl(C.FORCE_LOWER if isinstance(what, tuple) else C.WHEEL)
        for y, (_span, _k, _p, pts) in enumerate(bars):
            lo, hi = min(0.0, *(x for x, _ in pts)), max(0.0, *(x for x, _ in pts))
            ax.barh(y, hi - lo, left=lo, color=colour, alpha=0.35, height=0.6)
            for i, (x, lab) in enumerate(pts):  # the levels' labels above and below the bar, not on each other
                ax.plot(x, y, "o", color=colour, ms=4)
                ax.annotate(lab, (x, y), textcoords="offset points", xytext=(0, 6 if i % 2 == 0 else -12),
                            fontsize=7, ha="center")
        ax.set_yticks(range(len(bars)), [b[2].title for b in bars], fontsize=7)
        ax.set_ylim(-0.7, len(bars) - 0.3)
        ax.axvline(0.0, color=C.mpl(C.REFERENCE), lw=1)
        if not isinstance(what, tuple):
            paper = next(t[1] for t in SN.TREND_TARGETS if t[0] == what)
            ax.axvline(100.0 * (paper / ref - 1.0), color=C.mpl(C.CONTACT_FORCE), ls="--", lw=1,
                       label=f"paper's value ({paper:.2f})")
            ax.legend(fontsize=7, loc="lower right")
        ax.set_title(f"{title}\nbaseline {ref:.3g}" + (" kN" if isinstance(what, tuple) else ""), fontsize=9)
        ax.set_xlabel("change from the baseline [%]")
        ax.grid(alpha=0.3, axis="x")
    fig.suptitle(f"Joint sensitivity: one parameter at a time ({sens.runs} runs, {sens.wall_time_s:.0f} s)",
                 fontsize=11)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def record(sens: Sensitivity, path: Path, name: str, command: str, files: OutputSet) -> None:
    """The lower-rail force of every variant against the wheel's position from the joint centre, one
    plot per case (the six side by side), and the table (module docstring)."""
    from .runner import tool_properties

    views = [rrb.TimeSeriesView(name=f"{v:g} km/h, {g:g} mm: lower-rail force [kN] against the wheel's position "
                                     "from the joint centre [µm]", origin=f"/sens/{case_label(v, g)}",
                                plot_legend=rrb.PlotLegend(visible=False)) for v, g in SN.CASES]
    table = rrb.TextDocumentView(name="Sensitivity table", origin="/sensitivity/table")
    bp = rrb.Blueprint(rrb.Vertical(rrb.Grid(*views, grid_columns=3), table, row_shares=[3, 1]),
                       rrb.TimePanel(timeline="wheel_from_joint_um", state="expanded"), collapse_panels=False)
    with RecordingFile(path, name=name, blueprint=bp, defer=True) as rf:
        props = tool_properties("joint-sensitivity", 1.0, 1, command)
        props.update(variants=[o.variant.key for o in sens.outcomes], wall_time_s=sens.wall_time_s)
        send_properties(rf.rec, "trackviz", props)
        rf.rec.log("/sensitivity/table", rr.TextDocument(markdown(sens), media_type=rr.MediaType.MARKDOWN), static=True)
        for k, o in enumerate(sens.outcomes):
            slug = f"{k:02d}-" + "".join(c if c.isalnum() else "_" for c in o.variant.key)[:60]
            for case, res in o.results.items():
                x = to_mm(res.wheel_x[:, 0] - o.centres[case])
                f = to_kn(res.rail_contact_force[:, 0, LOWER])
                sel = (x >= WINDOW_MM[0]) & (x <= WINDOW_MM[1])
                ent = f"/sens/{case_label(*case)}/{slug}"
                colour, width = _style(sens, o.variant)
                rf.rec.log(ent, rr.SeriesLines(colors=[colour], names=[o.variant.key], widths=[width]), static=True)
                rf.rec.send_columns(ent, indexes=[rr.TimeColumn("wheel_from_joint_um",
                                                                sequence=np.round(x[sel] * 1e3).astype(np.int64))],
                                    columns=rr.Scalars.columns(scalars=np.where(f[sel] > 0, f[sel], np.nan)))
        rf.status = "finished"
    files.adopt(rf.pending)


def markdown(sens: Sensitivity) -> str:
    rows = table_rows(sens)
    head = "| variant | " + " | ".join(f"{case_label(v, g)} [kN]" for v, g in SN.CASES) + \
        " | gap 50 | v@3 | v@14 | reproduced |"
    lines = [head, "|" + "---|" * (len(SN.CASES) + 5)]
    for r in rows:
        lines.append(f"| {r['variant']} | " + " | ".join(f"{r[f'peak_{case_label(v, g)}_kN']:.2f}" for v, g in SN.CASES)
                     + f" | {r['gap_rise_50']:.3f} | {r['speed_rise_3']:.3f} | {r['speed_ratio_14']:.3f} | "
                     f"{r['trends_reproduced'] or '-'} |")
    lines.append("")
    lines.append("Grey and thick: the baseline (the defaults); a parameter's levels in its colour, thin for its first "
                 "varied level, thicker for its second; the combinations in greys. Trends: gap 50 = "
                 "P(50, 14)/P(50, 3), paper ≈ 2.3; v@3 = P(150, 3)/P(50, 3), paper ≈ 1.5;"
                 " v@14 = P(150, 14)/P(50, 14), paper ≈ 1.")
    return "\n".join(lines)


# --- command line -------------------------------------------------------------------------------------
def configure_parser(p: argparse.ArgumentParser) -> None:
    keys = [q.key for q in SN.parameters()]
    p.add_argument("--quick", action="store_true",
                   help=f"{len(SN.QUICK_KEYS)} parameters ({', '.join(SN.QUICK_KEYS)}), one level each, on a short "
                        "wheel path (seconds)")
    p.add_argument("--params", default=None, metavar="KEY,...",
                   help=f"only these parameters (of {', '.join(keys)})")
    p.add_argument("--no-combine", action="store_true", help="skip the combinations (one parameter at a time only)")
    p.add_argument("--workers", type=positive_int, default=None, metavar="N",
                   help="local worker processes (default: one per core; 1 runs in this process)")
    p.add_argument("--out-dir", type=Path, default=Path("recordings"), help="output folder (default recordings/)")
    p.add_argument("--name", default="joint-sensitivity", help="file stem of the outputs (default joint-sensitivity)")
    p.add_argument("--no-recording", action="store_true", help="skip the .rrd (table, CSV and PNG only)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines on stderr")


def chosen_params(a: argparse.Namespace) -> tuple[SN.Parameter, ...]:
    params = SN.parameters()
    keys = [p.key for p in params]
    if a.params is not None:
        want = [k.strip() for k in a.params.split(",") if k.strip()]
        bad = [k for k in want if k not in keys]
        if bad or not want:
            raise S.ScenarioError(f"trackviz joint-sensitivity: --params: unknown {', '.join(bad) or '(empty)'}; "
                                  f"allowed: {', '.join(keys)}")
        return tuple(p for p in params if p.key in want)
    if a.quick:
        return tuple(p for p in params if p.key in SN.QUICK_KEYS)
    return params


def cmd_joint_sensitivity(a: argparse.Namespace, command: str) -> int:
    prog = "trackviz joint-sensitivity"
    check_outputs(a, prog)
    a.scheduler = None
    where = check_where(a, prog)
    params = chosen_params(a)
    variants = SN.one_at_a_time(params, only_first=a.quick)
    if not a.quiet:
        print(f"joint-sensitivity: {len(params)} parameter(s), {len(variants) - 1} level(s) besides the baseline, "
              f"× 6 cases on {where}" + (" (quick: short wheel path)" if a.quick else ""), file=sys.stderr, flush=True)
    progress = _Progress(a.quiet)
    t0 = time.perf_counter()
    outcomes = run_variants(variants, params, a, progress)
    if not a.no_combine:
        combos = combinations(outcomes, params)
        if combos:
            outcomes += run_variants(combos, params, a, progress)
    sens = Sensitivity(params, outcomes, time.perf_counter() - t0, progress.n)
    print_table(sens)
    print(f"wall time   {sens.wall_time_s:.1f} s for {sens.runs} runs")
    with OutputSet() as files:
        write_csv(table_rows(sens), files.add(a.out_dir / f"{a.name}.csv").tmp)
        tornado_figure(sens, files.add(a.out_dir / f"{a.name}.png").tmp)
        if not a.no_recording:
            record(sens, a.out_dir / f"{a.name}.rrd", a.name, command, files)
    for f in files.files:
        print(f"{f.path.suffix[1:]:<11} {f.path}" + (f"; look at it: {view_hint(f.path)}" if f.path.suffix == ".rrd"
                                                      else ""))
    return 0 if all(r.status == "finished" for o in outcomes for r in o.rows.values()) else 1
