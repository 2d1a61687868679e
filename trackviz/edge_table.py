"""``trackviz edge-table``: the modified Hertz table κ(s), α(s) of a rail end, worked out from
contact mechanics (:mod:`solver.analysis.rail_end_contact`; docs/model.md §8).

For a wheel tread radius, a rail crown radius and the moduli it solves the frictionless contact
of the wheel on a rail head that ends at a traction-free face (Hetényi's quarter space), for
wheel positions s from 45 mm over the gap to 80 mm onto the rail, fits P = κ k_c δ_ref^{3/2}
(δ/δ_ref)^α at each s, and writes into ``--out-dir`` (default ``recordings/``):

* ``<name>.csv`` — the table (``s_mm,kappa,alpha``, a header saying how it was computed); load it
  with ``--edge-table FILE`` or ``EdgeContactTable.from_file``;
* ``<name>.png`` — κ(s) and α(s), with the project's previous assumed table for comparison;
* ``<name>.rrd`` — the pressure patch at δ = δ_ref as the wheel moves over the rail end: one
  image per s on the timeline ``s_mm``, on one colour scale for every s (set by the Hertz-like patches
  clear of the edge, :func:`pressure_scale`), and κ, α and the
  load as series on the same timeline.

Every file is written under a temporary name and renamed when complete.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from solver.analysis.rail_end_contact import (
    CORRECTIONS,
    TABLE2_WHEEL_LOAD,
    TABLE_S_MM,
    EdgeGeometry,
    EdgeTable,
    GridSpec,
    LawFit,
    Patch,
    compute_table,
    table_csv,
)
from solver.joint import EdgeContactTable
from solver.model.hertz import Materials
from solver.units import to_kn, to_mm

from . import scenarios as S
from .argtypes import csv_list, positive_float, positive_int
from .atomic import OutputSet, Pending, write_atomic
from .recorder import RecordingFile
from .viewer import view_hint

#: the plots' x axis, rerun's sequence timeline s_mm (no unit of its own: #20 is s = 20 mm)
AGAINST_S = "against s [mm] (wheel centre onto the rail; axis #20 = 20 mm)"
#: grids by name: (cells along the rail, cells across half the patch region)
GRIDS = {"coarse": (24, 10), "fine": (48, 20)}


class EdgeTableError(ValueError):
    """A bad input: printed as one line, exit code 2."""


def configure_parser(p: argparse.ArgumentParser) -> None:
    p.add_argument("--wheel-radius", type=positive_float, default=0.43, metavar="M", help="tread radius [m] (0.43)")
    p.add_argument("--crown-radius", type=positive_float, default=0.30, metavar="M",
                   help="rail crown radius [m] (0.30: JIS 50 kg N, UIC 60)")
    p.add_argument("--E", type=positive_float, default=206e9, metavar="PA", dest="E",
                   help="Young's modulus of wheel and rail [Pa] (206e9)")
    p.add_argument("--nu", type=float, default=0.3, metavar="X", help="Poisson ratio of wheel and rail (0.3)")
    p.add_argument("--rail-E", type=positive_float, default=None, metavar="PA", dest="rail_E",
                   help="the rail's own Young's modulus [Pa] (default: --E)")
    p.add_argument("--rail-nu", type=float, default=None, metavar="X", help="the rail's own Poisson ratio")
    p.add_argument("--wheel-load", type=positive_float, default=TABLE2_WHEEL_LOAD, metavar="N",
                   help="W of δ_ref = (W/k_c)^(2/3) [N] (default: Table 2, m_b g + P_b = 62 892 N)")
    p.add_argument("--k-c", type=positive_float, default=None, metavar="N/M^1.5", dest="k_c",
                   help="k_c of δ_ref [N/m^1.5] (default: Hertz for this geometry)")
    p.add_argument("--reference-depth", type=positive_float, default=0.08, metavar="M",
                   help="depth below the running surface from which the rail end's extra compliance counts [m] "
                        "(0.08: about the rail's neutral axis)")
    p.add_argument("--s-mm", type=csv_list(float), default=list(TABLE_S_MM), metavar="MM,...",
                   help="wheel positions from the rail end [mm], > 0 over the rail (default: -45 ... 80); write "
                        "--s-mm=-10,0,10 when the list starts with a minus")
    p.add_argument("--grid", choices=sorted(GRIDS), default="coarse",
                   help="cells per patch region: coarse 24 x 10 (about 2 min), fine 48 x 20 (the shipped table)")
    p.add_argument("--correction", choices=CORRECTIONS, default="hetenyi",
                   help="the rail end: Hetényi's quarter space (default), its mirror-image first step, or none "
                        "(a half-space cut at the edge)")
    p.add_argument("--out-dir", type=Path, default=Path("recordings"), help="output folder (default recordings/)")
    p.add_argument("--name", default="edge-table", help="file stem of the outputs (default edge-table)")
    p.add_argument("--no-recording", action="store_true", help="skip the .rrd (CSV and PNG only)")
    p.add_argument("--n-delta", type=positive_int, default=7, metavar="N",
                   help="approaches per s in the fit (default 7, from δ_ref/4 to 2 δ_ref)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines on stderr")


def _inputs(a: argparse.Namespace) -> tuple[EdgeGeometry, GridSpec]:
    """The geometry and grid, or an :class:`EdgeTableError` naming the option and its range."""
    try:
        S.check_stem(a.name, "trackviz edge-table")
    except S.ScenarioError as err:
        raise EdgeTableError(str(err)) from None
    if a.out_dir.exists() and not a.out_dir.is_dir():
        raise EdgeTableError(f"trackviz edge-table: --out-dir {a.out_dir} is not a folder")
    for opt, v in (("--nu", a.nu), ("--rail-nu", a.rail_nu)):
        if v is not None and not 0.0 <= v < 0.5:
            raise EdgeTableError(f"trackviz edge-table: {opt}={v:g} is out of range: allowed [0, 0.5)")
    bad = [s for s in a.s_mm if not -100.0 <= s <= 100.0]
    if bad:
        raise EdgeTableError(f"trackviz edge-table: --s-mm {bad[0]:g} is out of range: allowed [-100, 100] mm")
    if len(set(a.s_mm)) != len(a.s_mm):
        raise EdgeTableError("trackviz edge-table: --s-mm has a repeated value")
    if not 3 <= a.n_delta <= 50:
        raise EdgeTableError(f"trackviz edge-table: --n-delta={a.n_delta} is out of range: allowed 3..50")
    mat = Materials(a.E, a.nu, a.rail_E if a.rail_E is not None else a.E, a.rail_nu if a.rail_nu is not None else a.nu)
    options = {"wheel_radius": "--wheel-radius", "crown_radius": "--crown-radius", "wheel_E": "--E",
               "rail_E": "--rail-E", "reference_depth": "--reference-depth"}
    try:
        geometry = EdgeGeometry(a.wheel_radius, a.crown_radius, mat, a.reference_depth)
    except ValueError as err:
        msg = str(err).splitlines()[0]
        field = msg.partition("=")[0]
        raise EdgeTableError(f"trackviz edge-table: {options.get(field, field)}{msg[len(field):]}") from None
    cells = GRIDS[a.grid]
    return geometry, GridSpec(cells[0], cells[1], correction=a.correction)


def table_figure(tables: dict[str, Sequence[LawFit]], path: Path, title: str = "", atomic: bool = True) -> Path:
    """PNG: κ(s) (top) and α(s) (bottom) of each table, and the earlier assumed table (dotted)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ak, aa) = plt.subplots(2, 1, figsize=(7.5, 6.5), sharex=True, layout="constrained")
    for k, (label, fits) in enumerate(tables.items()):
        s = [to_mm(f.s) for f in fits]
        style = dict(marker="o", ms=3, lw=1.4, color=f"C{k}", label=label)
        ak.plot(s, [f.kappa for f in fits], **style)
        aa.plot(s, [f.alpha for f in fits], **style)
    old = EdgeContactTable.assumed()
    s_old = to_mm(np.array(old.s))
    ak.plot(s_old, old.kappa, ":", color="0.4", label="earlier assumed table")
    aa.plot(s_old, old.alpha, ":", color="0.4", label="earlier assumed table")
    for ax in (ak, aa):
        ax.axvline(0.0, color="0.5", lw=0.8)
        ax.grid(alpha=0.3)
    ak.axhline(1.0, color="0.7", lw=0.8)
    aa.axhline(1.5, color="0.7", lw=0.8)
    ak.set_ylabel("κ, stiffness factor at δ_ref [–]")
    aa.set_ylabel("α, exponent of δ/δ_ref [–]")
    aa.set_xlabel("s: wheel centre from the rail end [mm] (< 0: over the gap)")
    ak.legend(fontsize=8)
    ak.set_title(title or "Modified Hertz law at a rail end: P = κ k_c δ_ref^1.5 (δ/δ_ref)^α", fontsize=10)
    try:
        if atomic:
            write_atomic(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
        else:  # ``path`` is already a temporary name (a file of an OutputSet)
            fig.savefig(path, dpi=110, format="png")
    finally:
        plt.close(fig)
    return path


def _unfold(patch: Patch) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The patch on the axes of s: distance onto the rail from its end [mm] (the solver's −x, ascending; the
    wheel centre at s, the gap below 0), y [mm] over the whole width (the solver keeps y >= 0), the pressure
    [MPa], as cell edges and (n_x, n_y) cells."""
    g = patch.grid
    p = np.nan_to_num(patch.pressure) / 1e6
    return to_mm(-g.x[::-1]), to_mm(np.concatenate([-g.y[:0:-1], g.y])), np.concatenate([p[:, ::-1], p], axis=1)[::-1]


#: the patch image's x axis: the timeline's s, so the wheel centre is drawn at x = s
PATCH_X_LABEL = "distance onto the rail from its end [mm] (as s; the gap below 0)"


def patch_image(patch: Patch, s: float, vmax: float, window: tuple[float, float, float]) -> np.ndarray:
    """An RGB image of the pressure patch [MPa] on the fixed scale 0..vmax (:func:`pressure_scale`; more is drawn
    in its top colour, the colour bar's arrow), axes in mm on s's axis (:data:`PATCH_X_LABEL`), the rail end
    marked and the gap left blank (there is no rail there). ``window``: (x_lo, x_hi, y_hi) [mm] on that axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x, y, p = _unfold(patch)
    fig, ax = plt.subplots(figsize=(6.4, 3.6), dpi=100, layout="constrained")
    cmap = matplotlib.colormaps["viridis"]
    ax.set_facecolor(cmap(0.0))  # the rail surface beyond the grid carries no pressure
    mesh = ax.pcolormesh(x, y, p.T, cmap=cmap, vmin=0.0, vmax=vmax, shading="flat")
    x_lo, x_hi, y_hi = window
    if x_lo < 0.0:
        ax.axvspan(x_lo, 0.0, color="0.85", zorder=0)
        ax.text(0.5 * x_lo, 0.8 * y_hi, "gap", ha="center", color="0.35", fontsize=9)
        ax.axvline(0.0, color="k", lw=1.0)
    if x_lo < to_mm(s) < x_hi:
        ax.plot([to_mm(s)], [0.0], "r+", ms=10, label="wheel centre (s)")
        ax.legend(fontsize=7, loc="lower right")
    else:
        ax.annotate(f"← wheel centre s = {to_mm(s):.0f} mm", (0.02, 0.04), xycoords="axes fraction", ha="left",
                    fontsize=8, color="r")
    ax.set_xlim(x_lo, x_hi)
    ax.set_ylim(-y_hi, y_hi)
    ax.set_aspect("equal")
    ax.set_xlabel(PATCH_X_LABEL)
    ax.set_ylabel("y across the rail [mm]")
    load = to_kn(patch.load)
    ax.set_title(f"s = {to_mm(s):+g} mm, δ = {patch.delta * 1e6:.1f} µm, P = {load:.1f} kN", fontsize=9)
    fig.colorbar(mesh, ax=ax, label="contact pressure [MPa]", shrink=0.9,
                 extend="max" if float(np.nanmax(p)) > vmax else "neither")
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return img


CLEAR_OF_EDGE = 0.02  #: a wheel centre this far onto the rail [m] has a Hertz-like patch, no edge singularity
SCALE_HEADROOM = 1.5  #: the colour scale's top, over the largest pressure of those patches


def pressure_scale(s: Sequence[float], patches: Sequence[Patch]) -> float:
    """The top of the pressure colour scale [MPa]: set by the informative range, not by the edge's singularity
    (it reaches 20 000 MPa at the rail end and would leave the Hertz patch black): 1.5 × the largest pressure
    of the patches with the wheel centre at least 20 mm onto the rail, else the 98th percentile of every
    pressure. Larger pressures show in the scale's top colour (the colour bar's arrow)."""
    clear = [p for v, p in zip(s, patches, strict=True) if v >= CLEAR_OF_EDGE]
    if clear:
        return SCALE_HEADROOM * max(float(np.nanmax(p.pressure)) for p in clear) / 1e6
    q = np.concatenate([p.pressure[np.isfinite(p.pressure) & (p.pressure > 0)].ravel() for p in patches])
    return float(np.percentile(q, 98)) / 1e6 if q.size else 1.0


def record_patches(table: EdgeTable, path: Path, *, name: str, command: str | None = None,
                   deferred: list[Pending] | None = None) -> Path:
    """The pressure patch at δ_ref for every s, on the timeline ``s_mm`` (module docstring). With
    ``deferred``, the complete file stays under its temporary name and its Pending is appended there."""
    from .recorder import send_properties

    patches = table.patches
    vmax = pressure_scale([f.s for f in table.fits], patches)
    blueprint = rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(name="Pressure patch at δ_ref [MPa] (x as s [mm])", origin="/edge/pressure"),
            rrb.Vertical(
                rrb.TimeSeriesView(name=f"κ [–] {AGAINST_S}", origin="/edge/kappa"),
                rrb.TimeSeriesView(name=f"α [–] {AGAINST_S}", origin="/edge/alpha"),
                rrb.TimeSeriesView(name=f"load at δ_ref [kN] {AGAINST_S}", origin="/edge/load"),
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline="s_mm"),
        collapse_panels=True,
    )
    with RecordingFile(path, name=name, blueprint=blueprint, deferred=deferred) as rf:
        rec = rf.rec
        send_properties(rec, "edge_table", {"command": command or "", "wheel_load_N": table.wheel_load,
                                            "k_c": table.k_c, "delta_ref_m": table.delta_ref,
                                            "correction": table.spec.correction,
                                            "grid": f"{table.spec.cells_x} x {table.spec.cells_y}"})
        rec.log("/edge/kappa", rr.SeriesLines(names="κ", colors=[31, 119, 180]), static=True)
        rec.log("/edge/alpha", rr.SeriesLines(names="α", colors=[255, 127, 14]), static=True)
        rec.log("/edge/load", rr.SeriesLines(names="load at δ_ref [kN]", colors=[44, 160, 44]), static=True)
        rec.log("/edge/table", rr.TextDocument(table_csv(table)), static=True)
        for fit, patch in zip(table.fits, patches, strict=True):
            x_hi = max(36.0, to_mm(fit.s) + 16.0)  # one window size: at the rail end, or following the wheel
            rec.set_time("s_mm", sequence=round(to_mm(fit.s)))
            rec.log("/edge/pressure", rr.Image(patch_image(patch, fit.s, vmax, (x_hi - 44.0, x_hi, 10.0))))
            rec.log("/edge/kappa", rr.Scalars(fit.kappa))
            rec.log("/edge/alpha", rr.Scalars(fit.alpha))
            rec.log("/edge/load", rr.Scalars(to_kn(patch.load)))
        rf.status = "finished"
    return rf.path


def cmd_edge_table(a: argparse.Namespace, command: str) -> int:
    geometry, spec = _inputs(a)
    t0 = time.perf_counter()

    def on_row(f: LawFit) -> None:
        if not a.quiet:
            print(f"s = {to_mm(f.s):+6g} mm: κ = {f.kappa:.4f}, α = {f.alpha:.4f} (fit within "
                  f"{100 * f.max_error:.1f} %), {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)

    try:
        table = compute_table(geometry, sorted(a.s_mm), spec, wheel_load=a.wheel_load, k_c=a.k_c,
                              n_delta=a.n_delta, on_row=on_row)
    except ValueError as err:
        raise EdgeTableError(f"trackviz edge-table: {str(err).splitlines()[0]}") from None
    csv_text = table_csv(table)
    try:
        EdgeContactTable.from_csv(csv_text)  # the joint must be able to use it
    except ValueError as err:
        raise EdgeTableError(f"trackviz edge-table: the table cannot serve as an edge table: {err}") from None
    print(f"k_c         {table.k_c:.5g} N/m^1.5, δ_ref = {table.delta_ref * 1e6:.2f} µm "
          f"at W = {table.wheel_load:.6g} N")
    print(f"{'s [mm]':>8} {'kappa':>8} {'alpha':>8} {'fit err':>8}")
    for f in table.fits:
        print(f"{to_mm(f.s):8g} {f.kappa:8.4f} {f.alpha:8.4f} {100 * f.max_error:7.2f}%")
    out = a.out_dir
    label = f"{spec.correction}, {spec.cells_x} x {spec.cells_y} cells"
    with OutputSet() as files:  # the CSV, PNG and RRD are replaced together, after all are complete
        csv = files.add(out / f"{a.name}.csv")
        csv.tmp.write_text(csv_text)
        png = files.add(out / f"{a.name}.png")
        table_figure({label: table.fits}, png.tmp, atomic=False)
        if not a.no_recording:
            record_patches(table, out / f"{a.name}.rrd", name=a.name, command=command, deferred=files.files)
    print(f"csv         {csv.path}")
    print(f"figure      {png.path}")
    if not a.no_recording:
        rrd = files.files[-1].path
        print(f"recording   {rrd} ({rrd.stat().st_size / 1e6:.1f} MB); look at it: {view_hint(rrd)}")
    print(f"run time    {time.perf_counter() - t0:.1f} s")
    return 0 if all(math.isfinite(f.kappa) for f in table.fits) else 1
