"""``trackviz receptance``: the track's receptance and operating shapes (docs/model.md §14).

The receptance u/F of the scenario's own FE track model (:mod:`solver.analysis.frequency`: K − ω²M + iωC, the
matrices the time stepper uses) at one or more positions, by default over the sleeper nearest the
track's middle and at the mid-span after it (away from a joint). Written into ``--out-dir`` (default ``recordings/``):

* ``<name>.csv``: ``frequency_Hz``, then per curve and position ``<curve>_x<x>m_abs_m_per_N`` and
  ``<curve>_x<x>m_phase_deg`` (curves ``<element>_e<n>``: the scenario's, or each of
  ``--compare-elements`` × ``--compare-meshes``; ``exact`` with ``--exact``);
* ``<name>.png``: magnitude (log–log) and phase against frequency, the characteristic frequencies
  (full-track resonance, antiresonance, pinned–pinned) marked;
* ``<name>.rrd``: the same curves as a log–log plot with labelled decades, and the operating deflection
  shape at each characteristic frequency in 3D, animated over one period (timeline ``phase_deg``);
* ``<name>-decay.csv`` with ``--decay-rate``: the track decay rate per one-third-octave band [dB/m].

Every file is written under a unique temporary name, and all are renamed together once all are complete
(an interrupted run leaves the earlier set whole).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from solver import Scenario
from solver.analysis.frequency import (
    DecayRate,
    OperatingShape,
    Receptance,
    TrackFrequencies,
    characteristic_frequencies,
    decay_rate,
    middle_points,
    operating_shape,
    receptance,
)
from solver.model.params import ELEMENT_CHOICES
from solver.model.scenario import ScenarioLike
from solver.model.track_model import TrackModel

from . import entities as E
from . import palette as C
from . import scenarios as S
from .argtypes import csv_list, nonneg_float, positive_float, positive_int
from .atomic import OutputSet, Pending, write_atomic
from .viewer import view_hint

if TYPE_CHECKING:
    import rerun as rr
    import rerun.blueprint as rrb

DEFAULT_F_MIN, DEFAULT_F_MAX, DEFAULT_POINTS = 10.0, 3000.0, 500
MAX_POINTS = 20_000
MAX_FREQUENCY = 1e5  #: [Hz]: far beyond what a few elements per span resolve (a few kHz); above it, a unit slip
SHAPE_HEIGHT = 0.15  #: the peak rail deflection of an operating shape is drawn this high in 3D [m]
PHASE_STEP_DEG = 10
LINESTYLES = ("-", "--", ":", "-.", (0, (5, 1)), (0, (3, 1, 1, 1)))


@dataclass(frozen=True)
class Curve:
    """One receptance curve set: ``label`` (CSV/legend name), at every position of ``value``."""

    label: str
    data: Receptance
    colour: tuple[int, int, int] | None = None  #: one colour for all positions (comparison), else per position
    linestyle: object = "-"


@dataclass(frozen=True)
class Shape:
    """An operating shape to draw: its name (entity path part), title and the solution."""

    slug: str
    title: str
    shape: OperatingShape


@dataclass
class Outputs:
    """Everything one ``trackviz receptance`` computes."""

    scenario: ScenarioLike
    curves: list[Curve]
    frequencies: TrackFrequencies | None
    shapes: list[Shape]
    decay: DecayRate | None = None
    note: str = ""  #: why the characteristic frequencies are missing, if they are
    marks: list[Mark] = field(default_factory=list)  #: the characteristic frequencies as drawn on a curve


@dataclass(frozen=True)
class Mark:
    """A characteristic frequency as marked on a curve: on the exact one (its own extremum, near the FE
    model's) if there is one, else on the first FE curve at the FE model's frequency."""

    slug: str  #: entity path part
    name: str  #: "full-track resonance", ...
    fe_frequency: float  #: the FE model's [Hz] (:func:`solver.analysis.frequency.characteristic_frequencies`)
    frequency: float  #: where the mark sits [Hz]
    magnitude: float  #: |u/F| of the curve there [m/N]
    curve: str  #: the curve's label ("exact", "tim7_e3")
    position: int  #: the curve's position index

    @property
    def text(self) -> str:
        if self.curve == "exact":
            return f"{self.name}: {self.frequency:.0f} Hz exact ({self.fe_frequency:.0f} Hz FE)"
        return f"{self.name}: {self.fe_frequency:.1f} Hz"


# --- files -----------------------------------------------------------------------------------------------
def _column_stem(label: str, x: float) -> str:
    return f"{label}_x{x:.3f}m"


def _write(path: Path, write: object, atomic: bool) -> Path:
    """``write(path)`` under a temporary name (:func:`~trackviz.atomic.write_atomic`), or straight to
    ``path`` when it is already one (``atomic=False``: a file of an :class:`~trackviz.atomic.OutputSet`)."""
    if atomic:
        return write_atomic(path, write)
    write(path)
    return path


def write_receptance_csv(curves: Sequence[Curve], path: Path, atomic: bool = True) -> Path:
    """``frequency_Hz`` and, per curve and position, the magnitude [m/N] and phase [deg]."""
    f = curves[0].data.frequency
    names, cols = ["frequency_Hz"], [f]
    for c in curves:
        for i, x in enumerate(c.data.x):
            names += [f"{_column_stem(c.label, x)}_abs_m_per_N", f"{_column_stem(c.label, x)}_phase_deg"]
            cols += [c.data.magnitude[:, i], c.data.phase_deg[:, i]]
    data = np.column_stack(cols)
    return _write(path, lambda p: np.savetxt(p, data, delimiter=",", header=",".join(names), comments="",
                                             fmt="%.10g"), atomic)


def write_decay_csv(dr: DecayRate, path: Path, atomic: bool = True) -> Path:
    data = np.column_stack([dr.band_centre, dr.value])
    return _write(path, lambda p: np.savetxt(p, data, delimiter=",", header="band_centre_Hz,decay_rate_dB_per_m",
                                             comments="", fmt="%.6g"), atomic)


# --- computing --------------------------------------------------------------------------------------------
def default_positions(scenario: ScenarioLike) -> list[float]:
    """Over a sleeper near the track's middle and at the mid-span after it (away from a joint)."""
    return list(middle_points(TrackModel(scenario)))


def _base(scenario: ScenarioLike) -> Scenario:
    return scenario.base


def with_mesh(scenario: ScenarioLike, element: str, n_e: int) -> ScenarioLike:
    """The scenario with another element formulation and elements per span."""
    b = scenario.base
    return scenario.with_base(b.replace(discretisation=dataclasses.replace(b.discretisation, element=element,
                                                                          elements_per_span=n_e)))


def shape_list(model: TrackModel, tf: TrackFrequencies) -> list[Shape]:
    """The operating shapes at the characteristic frequencies: full track and antiresonance loaded over
    the sleeper, pinned–pinned at mid-span (the p-p antiresonance over the sleeper if there is no
    antiresonance below it)."""
    out = [Shape("full-track", "full-track resonance", operating_shape(model, tf.x_sleeper, tf.full_track))]
    if tf.antiresonance is not None:
        out.append(Shape("antiresonance", "antiresonance", operating_shape(model, tf.x_sleeper, tf.antiresonance)))
    else:
        out.append(Shape("pp-antiresonance", "pinned–pinned antiresonance (over the sleeper)",
                         operating_shape(model, tf.x_sleeper, tf.pinned_pinned_antiresonance)))
    out.append(Shape("pinned-pinned", "pinned–pinned resonance (mid-span)",
                     operating_shape(model, tf.x_midspan, tf.pinned_pinned)))
    return out


@dataclass(frozen=True)
class Request:
    """What ``trackviz receptance`` was asked for."""

    x: tuple[float, ...]
    frequency: np.ndarray
    exact: bool = False
    compare_elements: tuple[str, ...] = ()
    compare_meshes: tuple[int, ...] = ()
    shapes_hz: tuple[float, ...] = ()  #: explicit shape frequencies (force at the first position); () = automatic
    decay: bool = False


def compute(scenario: ScenarioLike, req: Request) -> Outputs:
    """The curves, characteristic frequencies, shapes (and decay rate) of ``scenario``."""
    base = _base(scenario)
    model = TrackModel(scenario)
    d = base.discretisation
    curves = [Curve(f"{d.element}_e{d.elements_per_span}", receptance(model, req.x, req.frequency))]
    compare = bool(req.compare_elements or req.compare_meshes)
    if compare:
        curves = []
        for k, el in enumerate(req.compare_elements or (d.element,)):
            for j, n in enumerate(req.compare_meshes or (d.elements_per_span,)):
                m = TrackModel(with_mesh(scenario, el, n))
                curves.append(Curve(f"{el}_e{n}", receptance(m, req.x[:1], req.frequency), E.palette(k),
                                    LINESTYLES[j % len(LINESTYLES)]))
    if req.exact:
        if base is not scenario:
            raise S.ScenarioError("trackviz receptance: --exact: the exact solution covers continuous tracks only "
                                  "(no joint)")
        from solver.analysis.exact import exact_receptance

        xs = req.x[:1] if compare else req.x
        curves.append(Curve("exact", exact_receptance(base.track, base.rail, xs, req.frequency), C.EXACT, "--"))
    tf, note = None, ""
    try:
        tf = characteristic_frequencies(model)
    except ValueError as err:
        note = str(err)
    if req.shapes_hz:
        shapes = [Shape(f"f{f:g}Hz".replace(".", "p"), f"{f:g} Hz", operating_shape(model, req.x[0], f))
                  for f in req.shapes_hz]
    else:
        shapes = shape_list(model, tf) if tf is not None else []
    f_lo, f_hi = float(req.frequency.min()), float(req.frequency.max())
    dr = decay_rate(model, f_low=max(50.0, f_lo), f_high=min(5000.0, f_hi)) if req.decay else None
    return Outputs(scenario, curves, tf, shapes, dr, note, curve_marks(base, curves, tf))


def marks(tf: TrackFrequencies | None) -> list[tuple[str, float]]:  # the FE model's
    """(label, frequency) of the characteristic frequencies that exist."""
    if tf is None:
        return []
    out = [("full-track resonance", tf.full_track)]
    if tf.antiresonance is not None:
        out.append(("antiresonance", tf.antiresonance))
    out += [("pinned–pinned (mid-span)", tf.pinned_pinned),
            ("p–p antiresonance (sleeper)", tf.pinned_pinned_antiresonance)]
    return out


#: each mark: its name, slug, whether it is a maximum, and whether it is taken at mid-span (else over the sleeper)
_MARK_KINDS = {"full-track resonance": ("full-track", True, False), "antiresonance": ("antiresonance", False, False),
               "pinned–pinned (mid-span)": ("pinned-pinned", True, True),
               "p–p antiresonance (sleeper)": ("pp-antiresonance", False, False)}
MARK_SEARCH = 1.25  #: the exact curve's extremum is looked for within this factor of the FE model's frequency


def _exact_extremum(base: Scenario, x: float, f0: float, maximum: bool) -> tuple[float, float] | None:
    """The exact receptance's extremum near ``f0`` at ``x``: ``(f, |u/F|)``, or None if it lies on the window's
    edge (no extremum of that kind nearby)."""
    from solver.analysis.exact import exact_receptance

    f = np.geomspace(f0 / MARK_SEARCH, f0 * MARK_SEARCH, 161)
    for _ in range(2):  # a coarse look, then a fine one around the best
        v = exact_receptance(base.track, base.rail, [x], f).magnitude[:, 0]
        j = int(np.argmax(v) if maximum else np.argmin(v))
        if j in (0, len(f) - 1):
            return None
        f = np.geomspace(f[j - 1], f[j + 1], 41)
    return float(f[j]), float(v[j])


def curve_marks(base: Scenario, curves: Sequence[Curve], tf: TrackFrequencies | None) -> list[Mark]:
    """The characteristic frequencies placed on the exact curve at their positions, if it was computed there,
    else on the first curve (the FE model's frequency, interpolated on it)."""
    out = []
    for name, f_fe in marks(tf):
        slug, maximum, midspan = _MARK_KINDS[name]
        x = tf.x_midspan if midspan else tf.x_sleeper
        exact = next((c for c in curves if c.label == "exact"), None)
        i = int(np.argmin(np.abs(exact.data.x - x))) if exact is not None else -1
        if exact is not None and abs(exact.data.x[i] - x) < 1e-6:
            found = _exact_extremum(base, float(exact.data.x[i]), f_fe, maximum)
            if found is not None:
                out.append(Mark(slug, name, f_fe, found[0], found[1], "exact", i))
                continue
        c = curves[0]
        i = int(np.argmin(np.abs(c.data.x - x)))
        v = 10 ** np.interp(np.log10(f_fe), np.log10(c.data.frequency), np.log10(c.data.magnitude[:, i]))
        out.append(Mark(slug, name, f_fe, f_fe, float(v), c.label, i))
    return out


# --- the figure -------------------------------------------------------------------------------------------
def curve_rgb(c: Curve, i: int) -> tuple[int, int, int]:
    """A curve's colour at its i-th position: the comparison's colour, the exact solution's black, else the
    i-th run colour (FE curves at several positions)."""
    return tuple(c.colour) if c.colour is not None else E.palette(i)  # type: ignore[return-value]


def _curve_colour(c: Curve, i: int) -> np.ndarray:
    return np.array(curve_rgb(c, i)) / 255


#: the exact solution's dash pattern per position (all black): dashed, dotted, dash-dot
EXACT_DASHES = ((0.022, 0.012), (0.006, 0.008), (0.022, 0.008))
_EXACT_MPL = ("--", ":", "-.")


def _linestyle(c: Curve, i: int) -> object:
    """matplotlib's line style of a curve: the exact solution's per position (as :data:`EXACT_DASHES`)."""
    return _EXACT_MPL[i % len(_EXACT_MPL)] if c.label == "exact" and c.colour == C.EXACT else c.linestyle


def _where(x: float, tf: TrackFrequencies | None) -> str:
    """"over a sleeper, 6.090 m" / "mid-span, 6.380 m" at the default positions, else ``x = … m``."""
    if tf is not None and abs(x - tf.x_sleeper) < 1e-6:
        return f"over a sleeper, {x:.3f} m"
    if tf is not None and abs(x - tf.x_midspan) < 1e-6:
        return f"mid-span, {x:.3f} m"
    return f"x = {x:.3f} m"


def curve_name(c: Curve, i: int, tf: TrackFrequencies | None) -> str:
    """The legend's name of curve ``c`` at its i-th position: "FE tim7 e3, mid-span, 9.890 m", "exact, …"."""
    who = "exact" if c.label == "exact" else "FE " + c.label.replace("_e", " e")
    return f"{who}, {_where(float(c.data.x[i]), tf)}"


def receptance_figure(out: Outputs, path: Path, title: str, atomic: bool = True) -> Path:
    """PNG: |u/F| [m/N] (log–log) above the phase [deg] (log frequency), characteristic frequencies marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (am, ap) = plt.subplots(2, 1, figsize=(8.5, 7.5), sharex=True, height_ratios=[2, 1], layout="constrained")
    for c in out.curves:
        for i in range(len(c.data.x)):
            kw = dict(color=_curve_colour(c, i), ls=_linestyle(c, i), lw=1.3 if c.label != "exact" else 1.0)
            am.loglog(c.data.frequency, c.data.magnitude[:, i], label=curve_name(c, i, out.frequencies), **kw)
            ap.semilogx(c.data.frequency, c.data.phase_deg[:, i], **kw)
    grey = C.mpl(C.FREQUENCY_MARK)
    for k, m in enumerate(sorted(out.marks, key=lambda m: m.frequency)):
        for ax in (am, ap):
            ax.axvline(m.frequency, color=grey, lw=0.7, ls=":")
        am.plot([m.frequency], [m.magnitude], "o", color=grey, ms=4)
        am.annotate(m.text.replace(": ", "\n", 1), (m.frequency, 1.0), xycoords=("data", "axes fraction"),
                    fontsize=7, color=grey, ha="left", va="top", xytext=(2, -2 - 22 * k), textcoords="offset points")
    am.set_ylabel("receptance |u/F| [m/N]")
    am.set_title(title, fontsize=10)
    am.grid(True, which="both", alpha=0.25)
    am.legend(fontsize=7, loc="lower left")
    ap.set_ylabel("phase of u/F [deg]")
    ap.set_xlabel("frequency [Hz]")
    ap.set_ylim(-185, 5 if np.nanmax([np.nanmax(c.data.phase_deg) for c in out.curves]) < 5 else 185)
    ap.grid(True, which="both", alpha=0.25)
    try:
        _write(path, lambda p: fig.savefig(p, dpi=110, format="png"), atomic)
    finally:
        plt.close(fig)
    return path


# --- the recording ----------------------------------------------------------------------------------------
def _plot_xy(f: np.ndarray, v: np.ndarray) -> np.ndarray:
    """2D-view coordinates of a log–log curve: x = log10 f [Hz], y = −YS·log10 |u/F| [m/N] (the view's y
    points down, so a larger receptance is drawn higher)."""
    return np.c_[np.log10(f), -YS * np.log10(v)]


def _decades(lo: float, hi: float) -> np.ndarray:
    return 10.0 ** np.arange(np.floor(np.log10(lo)), np.ceil(np.log10(hi)) + 1)


#: a 2D view keeps x and y to one scale: a decade of |u/F| is drawn YS as high as a decade of frequency, and
#: 180° of phase PHASE_UNIT high, so that each plot fills its view
YS = 0.4
PHASE_UNIT = 0.6
ROW = 0.16  #: vertical spacing of the marks' label rows and the legend's entries [plot units]
LEGEND_HALF_WIDTH = 0.6  #: the room a legend entry's name takes each side of its sample line [decades of f]
PHASE_LIMIT = 1.05 * PHASE_UNIT  #: the phase grid's half height (±180° and a little)


def _phase_y(deg: np.ndarray | float) -> np.ndarray | float:
    """The phase plot's y of a phase [deg] (the view's y points down: +180° at the top)."""
    return -np.asarray(deg) / 180.0 * PHASE_UNIT


def dashed(points: np.ndarray, on: float, off: float, scale: Sequence[float],
           keep: Sequence[int] = ()) -> list[np.ndarray]:
    """The polyline ``points (n, 2)`` cut into dashes ``on`` long with gaps ``off`` long, lengths measured after
    dividing x and y by ``scale`` (the view's extent, so the dashes look alike along the whole curve); a dash
    is centred on each point of ``keep`` (indices) too, so that those points are drawn."""
    q = points / np.asarray(scale, dtype=float)
    s = np.r_[0.0, np.cumsum(np.hypot(*np.diff(q, axis=0).T))]
    spans = [(a, min(a + on, s[-1])) for a in np.arange(0.0, s[-1], on + off)]
    spans += [(max(s[k] - on / 2, 0.0), min(s[k] + on / 2, s[-1])) for k in keep]
    out = []
    for a, b in spans:
        inner = points[(s >= a) & (s <= b)]
        ends = [np.array([np.interp(v, s, points[:, 0]), np.interp(v, s, points[:, 1])]) for v in (a, b)]
        out.append(np.vstack([ends[0], inner, ends[1]]))
    return out


#: the recording's dash pattern (on, off) of each of LINESTYLES after the first (solid): a comparison's meshes
MESH_DASHES = ((0.022, 0.012), (0.006, 0.008), (0.022, 0.008), (0.035, 0.006), (0.015, 0.005))


def _strips(c: Curve, i: int, xy: np.ndarray, scale: Sequence[float], keep: Sequence[int] = ()) -> list[np.ndarray]:
    """A curve as drawn: the exact solution dashed in the position's pattern, a comparison's curve in its mesh's
    pattern (as its PNG line style), else solid; with a dash around each point of ``keep``."""
    if c.label == "exact" and c.colour == C.EXACT:
        on, off = EXACT_DASHES[i % len(EXACT_DASHES)]
        return dashed(xy, on, off, scale, keep)
    if c.linestyle in LINESTYLES[1:]:
        on, off = MESH_DASHES[LINESTYLES.index(c.linestyle) - 1]
        return dashed(xy, on, off, scale, keep)
    return [xy]


def _with_marks(c: Curve, i: int, out: Outputs) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The curve's frequencies and magnitudes with the marks on it inserted (a peak keeps its height), and the
    marks' indices."""
    f, v = c.data.frequency, c.data.magnitude[:, i]
    extra = [(m.frequency, m.magnitude) for m in out.marks if m.curve == c.label and m.position == i]
    if not extra:
        return f, v, np.array([], dtype=int)
    fe, ve = np.array(extra).T
    order = np.argsort(np.r_[f, fe], kind="stable")
    return np.r_[f, fe][order], np.r_[v, ve][order], np.nonzero(order >= len(f))[0]


def _log_grid(rec: rr.RecordingStream, fx: np.ndarray, hy: Sequence[float], mag_range: Sequence[float]) -> None:
    """Decade lines of frequency and receptance; their labels along the bottom and the left edge, off the curves."""
    import rerun as rr

    for dec in _decades(10 ** fx[0], 10 ** fx[1]):
        lx = float(np.log10(dec))
        if fx[0] - 1e-9 <= lx <= fx[1] + 1e-9:
            lab = f"{dec / 1e3:g} kHz" if dec >= 1e3 else f"{dec:g} Hz"
            for plot, (y0, y1) in (("magnitude", (hy[0], hy[1])), ("phase", (-PHASE_LIMIT, PHASE_LIMIT))):
                rec.log(f"/receptance/{plot}/grid/f{dec:g}", rr.LineStrips2D([[[lx, y0], [lx, y1]]], colors=[E.GREY],
                        radii=0.003), static=True)
                rec.log(f"/receptance/{plot}/grid/f{dec:g}/label", rr.Points2D(
                    [[lx, y1 + 0.06]], radii=0.001, colors=[E.GREY], labels=[lab], show_labels=True), static=True)
    for dec in _decades(*mag_range):
        ly = -YS * float(np.log10(dec))
        if hy[0] - 1e-9 <= ly <= hy[1] + 1e-9:
            rec.log(f"/receptance/magnitude/grid/h{-ly:g}", rr.LineStrips2D([[[fx[0], ly], [fx[1], ly]]],
                    colors=[E.GREY], radii=0.003), static=True)
            rec.log(f"/receptance/magnitude/grid/h{-ly:g}/label", rr.Points2D(
                [[fx[0] - 0.22, ly - 0.07]], radii=0.001, colors=[E.GREY], labels=[f"{dec:.0e} m/N"],
                show_labels=True), static=True)
    for deg in (-180, -90, 0, 90, 180):
        rec.log(f"/receptance/phase/grid/p{deg}", rr.LineStrips2D([[[fx[0], _phase_y(deg)], [fx[1], _phase_y(deg)]]],
                colors=[E.GREY], radii=0.003), static=True)
        rec.log(f"/receptance/phase/grid/p{deg}/label", rr.Points2D(
            [[fx[0] - 0.12, _phase_y(deg) - 0.05]], radii=0.001, colors=[E.GREY], labels=[f"{deg}°"], show_labels=True),
            static=True)


def legend_box(out: Outputs, fx: Sequence[float], hy: Sequence[float]) -> tuple[float, float, float, float]:
    """Where the legend goes, ``(x0, x1, y0, y1)`` in plot coordinates: right of the curves, from their top (a 2D
    view keeps x and y to one scale, so the plot leaves room beside it in a wide view)."""
    n = sum(len(c.data.x) for c in out.curves)
    x0 = fx[1] + 0.12
    return x0, x0 + 2 * LEGEND_HALF_WIDTH, hy[0], hy[0] + ROW * n + 0.05


def _log_legend(rec: rr.RecordingStream, out: Outputs, box: Sequence[float], scale: Sequence[float]) -> None:
    """One entry per curve and position: a sample of its line (colour and dashes) with its name under it."""
    import rerun as rr

    x0, x1, y0, _ = box
    xc = 0.5 * (x0 + x1)
    k = 0
    for c in out.curves:
        for i in range(len(c.data.x)):
            y = y0 + ROW * k + 0.03
            sample = np.array([[xc - 0.22, y], [xc + 0.22, y]])
            col = curve_rgb(c, i)
            strips = _strips(c, i, np.linspace(sample[0], sample[1], 12), scale)
            rec.log(f"/receptance/magnitude/legend/{k}", rr.LineStrips2D(strips, colors=[col], radii=0.006),
                    static=True)
            rec.log(f"/receptance/magnitude/legend/{k}/name", rr.Points2D(
                [[xc, y + 0.015]], radii=0.001, colors=[col], labels=[curve_name(c, i, out.frequencies)],
                show_labels=True), static=True)
            k += 1


def _log_marks(rec: rr.RecordingStream, out: Outputs, top: float) -> float:
    """Each characteristic frequency: a point on its curve (the exact one if there is one), a leader up to its
    label, the labels one row each above the curves (in frequency order), so no two overlap; returns the
    highest row's y."""
    import rerun as rr

    y = top
    for k, m in enumerate(sorted(out.marks, key=lambda m: m.frequency)):
        pos = _plot_xy(np.array([m.frequency]), np.array([m.magnitude]))[0]
        y = top - ROW * (len(out.marks) - k)
        slug = f"/receptance/magnitude/marks/{m.slug}"
        rec.log(slug, rr.Points2D([pos], radii=0.02, colors=[C.FREQUENCY_MARK]), static=True)
        rec.log(f"{slug}/leader", rr.LineStrips2D([[pos, [pos[0], y]]], colors=[C.FREQUENCY_MARK], radii=0.002),
                static=True)
        rec.log(f"{slug}/label", rr.Points2D([[pos[0], y]], radii=0.001, colors=[C.FREQUENCY_MARK],
                                             labels=[m.text], show_labels=True), static=True)
    return min(y, top) if out.marks else top


def _log_plots(rec: rr.RecordingStream, out: Outputs) -> tuple[list[float], list[float]]:
    """The magnitude and phase plots under /receptance; returns the magnitude plot's bounds (x, y)."""
    import rerun as rr

    f = out.curves[0].data.frequency
    mags = np.concatenate([c.data.magnitude.ravel() for c in out.curves] + [np.array([m.magnitude for m in out.marks])])
    mags = mags[mags > 0]
    fx, hy = np.log10([f.min(), f.max()]), [-YS * np.log10(mags.max()) - 0.05, -YS * np.log10(mags.min()) + 0.05]
    box = legend_box(out, fx, hy)
    label_top = hy[0] - ROW * len(out.marks) - 0.08
    bounds = ([float(fx[0]) - 0.4, float(box[1]) + 0.05], [float(label_top) - 0.1, float(max(hy[1], box[3])) + 0.2])
    scale = (bounds[0][1] - bounds[0][0], bounds[1][1] - bounds[1][0])
    _log_grid(rec, fx, hy, (mags.min(), mags.max()))
    for c in out.curves:
        for i in range(len(c.data.x)):
            col = curve_rgb(c, i)
            key = f"{c.label}/x{i}"
            fm, vm, at = _with_marks(c, i, out)
            rec.log(f"/receptance/magnitude/curves/{key}", rr.LineStrips2D(
                _strips(c, i, _plot_xy(fm, vm), scale, at), colors=[col], radii=0.006), static=True)
            rec.log(f"/receptance/phase/curves/{key}", rr.LineStrips2D(
                _strips(c, i, np.c_[np.log10(c.data.frequency), _phase_y(c.data.phase_deg[:, i])],
                        (scale[0], 2.2 * PHASE_LIMIT)),
                colors=[col], radii=0.006), static=True)
    _log_legend(rec, out, box, scale)
    _log_marks(rec, out, hy[0] - 0.05)
    return bounds[0], bounds[1]


def _runs(mask: np.ndarray) -> list[int]:
    """Lengths of the runs of equal values (the rail pieces of a jointed track's grid)."""
    cut = np.nonzero(np.diff(mask))[0] + 1
    return np.diff(np.r_[0, cut, mask.size]).tolist()


def _log_shape(rec: rr.RecordingStream, shape: Shape, root: str) -> None:
    """One operating shape, animated over a period on the ``phase_deg`` timeline."""
    import rerun as rr

    from .recorder import _springs, strips_column

    s = shape.shape
    scale = SHAPE_HEIGHT / max(float(np.abs(s.rail).max()), 1e-300)
    phases = np.arange(0, 360, PHASE_STEP_DEG)
    rot = np.exp(1j * np.radians(phases))[:, None]
    u = (s.rail[None, :] * rot).real  # (G, ng) per newton
    us = (s.sleeper[None, :] * rot).real
    G, ng, ns = phases.size, s.x.size, s.sleeper_x.size
    idx = [rr.TimeColumn("phase_deg", sequence=phases)]
    rec.log(root, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    x0, x1 = float(s.x.min()), float(s.x.max())
    rec.log(f"{root}/track/ground", rr.Boxes3D(half_sizes=[[(x1 - x0) / 2 + 0.3, 0.8, 0.02]],
            centers=[[(x0 + x1) / 2, 0.0, E.GROUND_Z - 0.02]], colors=[E.GROUND], fill_mode="solid"), static=True)
    rec.log(f"{root}/track/label", rr.Points3D([[(x0 + x1) / 2, 0.0, 0.9]], radii=0.001, labels=[
        f"{shape.title}: {s.frequency:.1f} Hz, unit force at x = {s.x_force:.3f} m; vertical: displacement per newton "
        f"× {scale:.3g} (peak {SHAPE_HEIGHT:g} m drawn = {1 / scale * SHAPE_HEIGHT:.3g} m/N)"], show_labels=True),
        static=True)
    rec.log(f"{root}/track/rail", rr.LineStrips3D.from_fields(colors=[E.RAIL], radii=E.RAIL_RADIUS), static=True)
    strips = np.empty((G, ng, 3))
    strips[..., 0], strips[..., 1], strips[..., 2] = s.x, 0.0, -scale * u
    pieces = _runs(s.grid_rail) if np.any(s.grid_rail != s.grid_rail[0]) else None
    rec.send_columns(f"{root}/track/rail", indexes=idx, columns=[strips_column(strips, pieces=pieces)])
    rec.log(f"{root}/track/sleepers", rr.Boxes3D(half_sizes=[E.SLEEPER_HALF] * ns, colors=[E.SLEEPER],
                                                 fill_mode="solid"), static=True)
    centres = np.stack([np.broadcast_to(s.sleeper_x, (G, ns)), np.zeros((G, ns)), E.SLEEPER_Z - scale * us], axis=-1)
    rec.send_columns(f"{root}/track/sleepers", indexes=idx,
                     columns=rr.Boxes3D.columns(centers=centres.reshape(-1, 3)).partition(np.full(G, ns)))
    u_at = np.stack([np.interp(s.sleeper_x, s.x, row) for row in u])  # rail over each sleeper (for drawing)
    half = E.SLEEPER_HALF[2]
    for name, colour, top, bot in (("railpads", E.PAD, E.PAD_TOP - scale * u_at, E.SLEEPER_Z + half - scale * us),
                                   ("supports", E.SUPPORT, E.SLEEPER_Z - half - scale * us,
                                    np.full_like(us, E.GROUND_Z))):
        rec.log(f"{root}/track/{name}", rr.LineStrips3D.from_fields(colors=[colour], radii=0.008), static=True)
        rec.send_columns(f"{root}/track/{name}", indexes=idx, columns=[strips_column(_springs(s.sleeper_x, top, bot),
                                                                                     ns)])
    if s.bar is not None:
        ub = (s.bar[None, :] * rot).real
        bar = np.stack([np.broadcast_to(s.bar_x, ub.shape), np.full(ub.shape, -0.04), -0.04 - scale * ub], axis=-1)
        rec.log(f"{root}/track/joint_bar", rr.LineStrips3D.from_fields(colors=[E.GREY], radii=0.012), static=True)
        rec.send_columns(f"{root}/track/joint_bar", indexes=idx, columns=[strips_column(bar)])
    force = np.cos(np.radians(phases))  # the force F cos ωt, down positive
    z0 = -scale * (s.point * rot[:, 0]).real
    rec.log(f"{root}/track/force", rr.Arrows3D.from_fields(colors=[E.WHEEL], radii=0.015), static=True)
    rec.send_columns(f"{root}/track/force", indexes=idx, columns=rr.Arrows3D.columns(
        origins=np.c_[np.full(G, s.x_force), np.zeros(G), z0 + 0.35 * force + 0.02 * np.sign(force)],
        vectors=np.c_[np.zeros(G), np.zeros(G), -0.35 * force]))


def receptance_blueprint(out: Outputs, bounds: tuple[list[float], list[float]]) -> rrb.Blueprint:
    import rerun.blueprint as rrb

    views3d = []
    for sh in out.shapes:
        xc = sh.shape.x_force
        views3d.append(rrb.Spatial3DView(
            name=f"{sh.title}: {sh.shape.frequency:.1f} Hz (vertical: normalised shape)",
            origin=f"/shapes/{sh.slug}", line_grid=rrb.LineGrid3D(visible=False),
            eye_controls=rrb.EyeControls3D(position=[xc - 2.0, -4.5, 1.4], look_target=[xc, 0, -0.2],
                                           eye_up=[0, 0, 1])))
    plots = rrb.Vertical(
        rrb.Spatial2DView(name="Receptance |u/F| [m/N] vs frequency [Hz], log–log (grid: decades; ● characteristic "
                               "frequencies)",
                          origin="/receptance/magnitude",
                          visual_bounds=rrb.VisualBounds2D(x_range=bounds[0], y_range=bounds[1])),
        rrb.Spatial2DView(name="Phase of u/F [deg] vs frequency [Hz] (log; curves as above)",
                          origin="/receptance/phase",
                          visual_bounds=rrb.VisualBounds2D(x_range=bounds[0],
                                                           y_range=[-PHASE_LIMIT - 0.1, PHASE_LIMIT + 0.2])),
        row_shares=[3, 2])
    main = rrb.Horizontal(plots, rrb.Tabs(*views3d), column_shares=[3, 2]) if views3d else plots
    return rrb.Blueprint(main, rrb.TimePanel(timeline="phase_deg", play_state="playing", loop_mode="all"),
                         rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
                         collapse_panels=False)


def record_receptance(out: Outputs, path: Path, name: str, command: str = "",
                      deferred: list[Pending] | None = None) -> Path:
    """The ``.rrd``: curves, marks, shapes, the scenario as recording properties. With ``deferred``,
    the complete file stays under its temporary name and its :class:`~trackviz.atomic.Pending` is
    appended there, to be put in place with the other files."""
    from .recorder import RecordingFile, send_properties, send_scenario_properties

    with RecordingFile(path, name=name, deferred=deferred) as rf:
        bounds = _log_plots(rf.rec, out)
        for sh in out.shapes:
            _log_shape(rf.rec, sh, f"/shapes/{sh.slug}")
        rf.rec.send_blueprint(receptance_blueprint(out, bounds), make_active=True, make_default=True)
        send_scenario_properties(rf.rec, _base(out.scenario))
        props: dict[str, object] = {"command": command, "curves": [c.label for c in out.curves]}
        for label, f in marks(out.frequencies):
            props[label.split()[0].replace("–", "-") + "_Hz"] = f
        send_properties(rf.rec, "receptance", props)
        rf.status = "finished"  # a complete recording may replace an earlier file
    return rf.path


# --- command line -----------------------------------------------------------------------------------------
def configure_parser(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", nargs="?", default=None,
                   help=f"a preset ({', '.join(sorted(S.PRESETS))}) or a .toml scenario file")
    p.add_argument("--element", choices=ELEMENT_CHOICES, help="rail element formulation")
    p.add_argument("--elements-per-span", type=positive_int, metavar="N", help="elements per sleeper span")
    p.add_argument("--gap", type=nonneg_float, metavar="MM", help="a rail joint with this gap [mm] in the middle")
    p.add_argument("--set", action="append", default=[], metavar="PART.FIELD=VALUE", dest="settings",
                   help="any scenario field, e.g. --set track.pad_stiffness=80e6 (repeatable)")
    p.add_argument("--x", type=csv_list(float), default=None, metavar="M,...",
                   help="force positions [m] (default: over the middle sleeper and at the mid-span after it)")
    p.add_argument("--f-min", type=positive_float, default=DEFAULT_F_MIN, metavar="HZ",
                   help=f"lowest frequency [Hz] (default {DEFAULT_F_MIN:g})")
    p.add_argument("--f-max", type=positive_float, default=DEFAULT_F_MAX, metavar="HZ",
                   help=f"highest frequency [Hz] (default {DEFAULT_F_MAX:g})")
    p.add_argument("--points", type=positive_int, default=DEFAULT_POINTS, metavar="N",
                   help=f"log-spaced frequencies (default {DEFAULT_POINTS})")
    p.add_argument("--exact", action="store_true", help="also the exact solution (continuous tracks)")
    p.add_argument("--compare-elements", type=csv_list(str), default=None, metavar="E,...",
                   help=f"one plot: these formulations ({','.join(ELEMENT_CHOICES)}) at the first position")
    p.add_argument("--compare-meshes", type=csv_list(positive_int), default=None, metavar="N,...",
                   help="one plot: these elements per span at the first position")
    p.add_argument("--shapes", type=csv_list(positive_float), default=None, metavar="HZ,...",
                   help="operating shapes at these frequencies, force at the first position (default: the "
                        "full-track resonance, the antiresonance and the pinned–pinned frequency)")
    p.add_argument("--decay-rate", action="store_true", help="also the track decay rate per 1/3-octave band")
    p.add_argument("--out-dir", type=Path, default=Path("recordings"), help="output folder (default recordings/)")
    p.add_argument("--name", default=None, help="file stem of the outputs (default receptance_<scenario>)")
    p.add_argument("--no-recording", action="store_true", help="CSV and PNG only")


def _request(a: argparse.Namespace, sc: ScenarioLike) -> Request:
    base = _base(sc)
    for option, values in (("--f-min", [a.f_min]), ("--f-max", [a.f_max]), ("--shapes", a.shapes or [])):
        for v in values:
            if v > MAX_FREQUENCY:
                raise S.ScenarioError(f"trackviz receptance: {option} {v:g} Hz is above {MAX_FREQUENCY / 1e3:g} kHz, "
                                      "far beyond what the model resolves (a few kHz): a frequency in Hz was meant? "
                                      "(3 kHz = 3000)")
    if a.f_max <= a.f_min:
        raise S.ScenarioError(f"trackviz receptance: --f-max {a.f_max:g} must exceed --f-min {a.f_min:g} Hz")
    if not 2 <= a.points <= MAX_POINTS:
        raise S.ScenarioError(f"trackviz receptance: --points {a.points}: allowed 2 to {MAX_POINTS}")
    for el in a.compare_elements or ():
        if el not in ELEMENT_CHOICES:
            raise S.ScenarioError(f"trackviz receptance: --compare-elements: unknown formulation {el!r} "
                                  f"({', '.join(ELEMENT_CHOICES)})")
    x = tuple(a.x) if a.x is not None else tuple(default_positions(sc))
    length = base.track.length
    for v in x:
        if not (np.isfinite(v) and 0.0 <= v <= length):
            raise S.ScenarioError(f"trackviz receptance: --x {v:g}: not on the rail, allowed 0 to {length:g} m")
    return Request(x, np.geomspace(a.f_min, a.f_max, a.points), a.exact, tuple(a.compare_elements or ()),
                   tuple(a.compare_meshes or ()), tuple(a.shapes or ()), a.decay_rate)


def cmd_receptance(a: argparse.Namespace, command: str) -> int:
    ov = S.Overrides(element=a.element, elements_per_span=a.elements_per_span, gap_mm=a.gap,
                     settings=tuple(a.settings))
    sc = S.build(a.scenario, ov)
    req = _request(a, sc)
    name = a.name or "receptance_" + S.output_name(sc, ov)
    S.check_stem(name, "trackviz receptance")
    if a.out_dir.exists() and not a.out_dir.is_dir():
        raise S.ScenarioError(f"trackviz receptance: --out-dir {a.out_dir} is not a folder")
    t0 = time.perf_counter()
    try:
        out = compute(sc, req)
    except ValueError as err:
        raise S.ScenarioError(f"trackviz receptance: {str(err).splitlines()[0]}") from None
    t1 = time.perf_counter()
    b = _base(sc)
    d = b.discretisation
    print(f"scenario    {sc.name}: {d.element} {d.elements_per_span}/span, {b.track.n_sleepers} sleepers"
          + (", jointed" if b is not sc else ""))
    print(f"computed    {len(req.frequency)} frequencies × {len(out.curves)} curve set(s) in {t1 - t0:.2f} s")
    for label, f in marks(out.frequencies):
        print(f"{label:<30} {f:9.2f} Hz")
    if out.frequencies is not None and out.frequencies.antiresonance is None:
        print(f"{'antiresonance':<30} none below the pinned–pinned range (the supports' damping smooths it out)")
    if out.note:
        print(f"note        {out.note}")
    if d.element == "tim7-hat-static" and not (req.compare_elements or req.compare_meshes):
        print("note        tim7-hat-static: the hat is massless (docs/model.md §4, §14), so inside a span the "
              "receptance is not converged above a few hundred Hz; the default tim7-hat converges")
    if out.decay is not None:
        print("decay rate  " + ", ".join(f"{c:g} Hz: {v:.2f}" for c, v in zip(out.decay.band_centre, out.decay.value,
                                                                               strict=True)) + " dB/m")
    title = (f"{sc.name}: receptance u/F" + ("" if req.compare_elements or req.compare_meshes
                                            else f" ({d.element}, {d.elements_per_span} el/span)"))
    write_outputs(out, a, name, title, command)
    return 0


def write_outputs(out: Outputs, a: argparse.Namespace, name: str, title: str, command: str) -> None:
    """The CSV, PNG, decay CSV and ``.rrd`` as one set (:class:`~trackviz.atomic.OutputSet`): each is
    written under a temporary name and all are renamed once all are complete, so an interrupted run
    leaves the earlier set, whole."""
    a.out_dir.mkdir(parents=True, exist_ok=True)
    rows = []
    with OutputSet() as files:
        csv = files.add(a.out_dir / f"{name}.csv")
        write_receptance_csv(out.curves, csv.tmp, atomic=False)
        rows.append(("csv", csv, ""))
        png = files.add(a.out_dir / f"{name}.png")
        receptance_figure(out, png.tmp, title, atomic=False)
        rows.append(("figure", png, ""))
        if out.decay is not None:
            dec = files.add(a.out_dir / f"{name}-decay.csv")
            write_decay_csv(out.decay, dec.tmp, atomic=False)
            rows.append(("decay csv", dec, ""))
        if not a.no_recording:
            record_receptance(out, a.out_dir / f"{name}.rrd", name, command, deferred=files.files)
            rows.append(("recording", files.files[-1], "rrd"))
    for what, f, kind in rows:
        note = f"; replaced the earlier {f.path.name}" if f.existed else ""
        if kind == "rrd":
            print(f"recording   {f.path} ({f.path.stat().st_size / 1e6:.1f} MB){note}; look at it: {view_hint(f.path)}")
        else:
            print(f"{what:<11} {f.path}{note}")


__all__ = ["Curve", "Outputs", "Request", "Shape", "cmd_receptance", "compute", "configure_parser",
           "receptance_figure", "record_receptance", "write_outputs", "write_receptance_csv"]
