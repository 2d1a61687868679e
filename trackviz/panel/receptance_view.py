"""The panel's receptance chart: the current track's point receptance over a sleeper and at mid-span.

The curves are :func:`solver.analysis.frequency.receptance` of the scenario's own
:class:`~solver.model.track_model.TrackModel` (the M, K and C a run steps, docs/model.md §14) at
:func:`~solver.analysis.frequency.middle_points` (a sleeper near the middle and the mid-span after it, away from a
joint), on :data:`N_FREQ` log-spaced frequencies from :data:`F_MIN` to :data:`F_MAX` plus the
characteristic frequencies inside that range, so the drawn peaks have their true height (on the grid alone
the ``tim7`` pinned–pinned peak comes out 11 % low). The line under the chart gives the full-track resonance
and the pinned–pinned peak from :func:`~solver.analysis.frequency.characteristic_frequencies`.

Magnitudes are drawn in nm/kN (1 nm/kN = 10⁻¹² m/N): uPlot's default tick labels keep three decimals, so
values near 10⁻⁹ m/N would all read "0"; in nm/kN the Table 2 track spans about 50 to 20 000.

:class:`ReceptanceChart` owns the chart and the line, and refreshes them on a thread of its own
(:class:`~trackviz.panel.worker.LatestRunner`), so a time-domain run never waits for it and it never
waits for a run. It recomputes only when :func:`track_key` changes (speed, Δt and the contact law do not
enter the track model) and keeps the last :data:`CACHE_SIZE` results.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import viser
import viser.uplot

from solver.analysis.frequency import (
    Receptance,
    TrackFrequencies,
    characteristic_frequencies,
    middle_points,
    receptance,
)
from solver.model.scenario import ScenarioLike
from solver.model.track_model import TrackModel
from solver.units import to_mm

from .. import entities as E
from .params import PanelParams, base_scenario, build_scenario
from .worker import LatestRunner

F_MIN, F_MAX, N_FREQ = 20.0, 3000.0, 200  #: the frequency grid [Hz]
NM_PER_KN = 1e12  #: |u/F| in nm/kN per m/N
UNIT = "nm/kN"
CACHE_SIZE = 8  #: track models whose receptance is kept
#: scan points of :func:`characteristic_frequencies` (its default is 400). Each extremum is refined by golden
#: section, so the scan only has to bracket it: on the panel's tracks (both kinds, every element, 1 to 12 elements
#: per span) 200 give the same resonance and pinned–pinned peak to 5e-7 with 0.6 of the solves.
CHARACTERISTIC_SCAN = 200
#: over a sleeper: the sleepers' colour; at mid-span: near-black. Neither is a run, wheel, rail or force colour.
SLEEPER_COLOUR = "#{:02x}{:02x}{:02x}".format(*E.SLEEPER)
MIDSPAN_COLOUR = "#1e1e1e"
#: the y axis is wide enough for "100,000" (uPlot's default 50 px cuts it)
AXES = (viser.uplot.Axis(label="frequency [Hz]"), viser.uplot.Axis(label=f"receptance |u/F| [{UNIT}]", size=70))


def track_key(scenario: ScenarioLike) -> str:
    """What the track model's M, K, C and hats are built from: the kind of track, the rail, the track,
    the element and elements per span, and the joint. The wheels, their speed, the contact law, Δt and the
    run length do not enter."""
    base = base_scenario(scenario)
    d = base.discretisation
    return repr((type(scenario).__name__, base.rail, base.track, d.element, int(d.elements_per_span),
                 scenario.joint))


def describe(scenario: ScenarioLike) -> str:
    """``continuous track, tim7-hat, 3 elements per span`` (jointed: with the gap)."""
    base = base_scenario(scenario)
    d = base.discretisation
    kind = (f"jointed track (gap {to_mm(scenario.joint.gap):g} mm)" if scenario.joint is not None
            else "continuous track")
    return f"{kind}, {d.element}, {d.elements_per_span} elements per span"


@dataclass(frozen=True)
class ReceptanceView:
    """One track's curves as the panel shows them."""

    key: str  #: :func:`track_key` of the scenario
    description: str
    data: Receptance  #: at (over the sleeper, mid-span) [m/N]
    frequencies: TrackFrequencies | None  #: None: not found (``note`` says why)
    seconds: float  #: model build and solves
    moving_hat: bool = False  #: ``tim7-hat-static``: the mid-span curve carries the massless hat's error (§14)
    note: str = ""


def frequency_grid(tf: TrackFrequencies | None) -> np.ndarray:
    """:data:`N_FREQ` log-spaced frequencies and the characteristic frequencies inside [F_MIN, F_MAX] [Hz]."""
    f = np.geomspace(F_MIN, F_MAX, N_FREQ)
    if tf is not None:
        marks = [tf.full_track, tf.antiresonance, tf.pinned_pinned, tf.pinned_pinned_antiresonance]
        f = np.union1d(f, [v for v in marks if v is not None and F_MIN < v < F_MAX])
    return f


def compute(scenario: ScenarioLike, cancel: threading.Event | None = None) -> ReceptanceView | None:
    """The receptance view of ``scenario`` (None if ``cancel`` was set part-way)."""
    t0 = time.perf_counter()
    model = TrackModel(scenario)
    note = ""
    try:
        tf = characteristic_frequencies(model, n=CHARACTERISTIC_SCAN)
    except ValueError as err:
        tf, note = None, f"characteristic frequencies not found: {err}"
    if cancel is not None and cancel.is_set():
        return None
    data = receptance(model, middle_points(model), frequency_grid(tf))
    return ReceptanceView(track_key(scenario), describe(scenario), data, tf, time.perf_counter() - t0,
                          base_scenario(scenario).discretisation.element == "tim7-hat-static", note)


def chart_data(view: ReceptanceView | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(f [Hz], |u/F| over the sleeper [nm/kN], at mid-span [nm/kN])`` (empty without a view)."""
    if view is None:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    mag = view.data.magnitude * NM_PER_KN
    return view.data.frequency.copy(), mag[:, 0].copy(), mag[:, 1].copy()


def series(view: ReceptanceView | None) -> tuple[viser.uplot.Series, ...]:
    where = ("", "") if view is None else tuple(f", x = {x:.2f} m" for x in view.data.x)
    return (viser.uplot.Series(label="frequency [Hz]"),
            viser.uplot.Series(label=f"over a sleeper{where[0]} [{UNIT}]", stroke=SLEEPER_COLOUR, width=2),
            viser.uplot.Series(label=f"mid-span{where[1]} [{UNIT}]", stroke=MIDSPAN_COLOUR, width=2))


def scales(data: tuple[np.ndarray, ...]) -> dict[str, viser.uplot.Scale]:
    """Both axes logarithmic (uPlot ``distr=3``, base 10); x over the grid, y over the whole decades around the
    data (uPlot puts a log axis' ticks at the range's lower end times powers of ten, so a decade keeps them round)."""
    ys = np.concatenate([np.asarray(d) for d in data[1:]])
    ys = ys[np.isfinite(ys) & (ys > 0)]
    lo, hi = ((10.0 ** np.floor(np.log10(ys.min())), 10.0 ** np.ceil(np.log10(ys.max()))) if ys.size
              else (10.0, 1e5))
    return {"x": viser.uplot.Scale(time=False, distr=3, log=10, range=(F_MIN, F_MAX)),
            "y": viser.uplot.Scale(distr=3, log=10, range=(lo, hi))}


def summary(view: ReceptanceView) -> str:
    """The markdown line under the chart."""
    tf = view.frequencies
    if tf is None:
        head = f"**Receptance:** {_code(view.note)}"
    else:
        anti = f" · antiresonance **{tf.antiresonance:.1f} Hz**" if tf.antiresonance is not None else ""
        head = (f"Full-track resonance **{tf.full_track:.1f} Hz**{anti} · pinned–pinned "
                f"**{tf.pinned_pinned:.1f} Hz** (mid-span peak)")
    xs, xm = view.data.x
    hat = (" The tim7-hat-static mid-span curve carries the massless hat's error above a few hundred Hz "
           "(docs/model.md §14)." if view.moving_hat else "")
    return (f"{head}<br>{view.description}: over the sleeper at x = {xs:.2f} m and at mid-span x = {xm:.2f} m, "
            f"unit harmonic force; 1 {UNIT} = 10⁻¹² m/N; computed in {view.seconds:.2f} s.{hat}")


def _code(text: str) -> str:
    """``text`` as a markdown code span (error messages hold underscores)."""
    return "`" + " ".join(str(text).replace("`", "'").split()) + "`"


class ReceptanceChart:
    """The receptance chart and its line in ``server``'s GUI, refreshed by :meth:`request` on its own thread."""

    def __init__(self, server: viser.ViserServer, cache_size: int = CACHE_SIZE) -> None:
        self.server = server
        g = server.gui
        empty = chart_data(None)
        self.gui_chart = g.add_uplot(data=empty, series=series(None), scales=scales(empty), axes=AXES,
                                     title="Receptance (point, unit harmonic force)", aspect=1.5)
        self.gui_info = g.add_markdown("**Receptance:** waiting")
        self.shown: ReceptanceView | None = None
        self.computed: list[str] = []  #: :func:`track_key` of every computation, in order
        self._cache: OrderedDict[str, ReceptanceView] = OrderedDict()
        self._cache_size = int(cache_size)
        self._runner: LatestRunner[PanelParams] = LatestRunner(self._work, on_error=self._on_error)
        self.requested: PanelParams | None = None  #: the last request (tests wait for it to be the controls' values)

    def request(self, params: PanelParams) -> None:
        """Show the receptance of ``params``' track (computed if it is not the one shown or cached)."""
        self.requested = params
        self._runner.submit(params)

    def wait_idle(self, timeout: float = 30.0) -> bool:
        return self._runner.wait_idle(timeout)

    def close(self) -> None:
        self._runner.stop()

    def _work(self, params: PanelParams, cancel: threading.Event) -> None:
        try:
            sc = build_scenario(params)
        except ValueError as err:
            self._draw(None, f"**Receptance:** skipped, invalid input: {_code(str(err).splitlines()[0])}")
            return
        key = track_key(sc)
        if self.shown is not None and self.shown.key == key:
            return
        view = self._cache.get(key)
        if view is None:
            self.gui_info.content = f"**Receptance:** computing for the {describe(sc)} …"
            view = compute(sc, cancel)
            if view is None:  # a newer request is waiting
                return
            self.computed.append(key)
            self._cache[key] = view
            while len(self._cache) > self._cache_size:
                self._cache.popitem(last=False)
        self._cache.move_to_end(key)
        self._draw(view, summary(view))

    def _on_error(self, params: PanelParams, err: BaseException) -> None:
        lines = str(err).strip().splitlines()
        self._draw(None, f"**Receptance failed:** {_code(type(err).__name__ + (': ' + lines[0] if lines else ''))}")

    def _draw(self, view: ReceptanceView | None, text: str) -> None:
        data = chart_data(view)
        with self.server.atomic():
            self.gui_chart.series = series(view)
            self.gui_chart.scales = scales(data)
            self.gui_chart.data = data
            self.gui_info.content = text
        self.shown = view
