"""The viser control panel: controls, status, chart, save, and the Rerun web viewer in an iframe.

:class:`Panel` owns the viser server and the GUI handles (``gui_<thing>``). Every control's callback
ends in :meth:`Panel.request_run` (debounced) or :meth:`Panel.run_now` (the Run button), which take a
:class:`~trackviz.panel.params.PanelParams` snapshot and hand it to one
:class:`~trackviz.panel.worker.LatestRunner`: a new input cancels the run in progress, runs never
overlap, so two browser tabs (which share the controls) cannot mix their values into one run.

:func:`serve` is ``trackviz serve``: the panel plus a Rerun web viewer, both on 127.0.0.1.
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import re
import shutil
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from html import escape
from pathlib import Path

import viser

from solver.model.params import CONTACT_LAWS, ELEMENT_CHOICES

from ..atomic import atomic_path
from ..signals import interrupts, wait_for_stop
from ..viewer import Viewer
from . import chart, feed
from .blas import limit_blas_threads
from .guard import check_bindable, is_loopback, new_token, own_origin_only
from .params import BOUNDS, SCENARIOS, VEHICLES, PanelParams
from .receptance_view import ReceptanceChart
from .run import RunRecord, record_panel_run
from .settle import TYPING_S, may_grow
from .worker import Debouncer, LatestRunner

log = logging.getLogger(__name__)

DEBOUNCE_S = 0.2  #: quiet time after the last change before a re-run


@dataclass(frozen=True)
class Waits:
    """How long the panel waits before a re-run: ``debounce_s`` of quiet after the last change, and
    ``typing_s`` after a number that may still be typed on (:mod:`trackviz.panel.settle`)."""

    debounce_s: float = DEBOUNCE_S
    typing_s: float = TYPING_S


DEFAULT_WAITS = Waits()
MAX_KEPT = 5  #: runs kept in view with "compare"
KEEP_RUN_FILES = 20  #: temporary run recordings kept on disk (older ones are deleted)
CHART_EVERY_S = 0.2  #: chart redraws while a run streams
_SAVE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")
LEFT_PANEL_PX = 1100  #: the left panel (the Rerun viewer, or the charts without one)
#: the id of the notice viser's page shows when WebGL runs in software (viser 1.1.1, client/src/BrowserWarning.tsx):
#: it never closes by itself and covers the lower right of the controls; the panel draws nothing in 3D
SOFTWARE_RENDERING_NOTICE = "webgl-software-rendering"


def hide_software_rendering_notice(client: viser.ClientHandle) -> None:
    """Ask ``client``'s page to close viser's "Software WebGL rendering detected" notice (a panel that draws no
    3D scene does not care). Through viser's own notification-removal message; nothing happens if viser's
    internals differ from 1.1.1's."""
    try:
        from viser._messages import RemoveNotificationMessage

        client._websock_connection.queue_message(RemoveNotificationMessage(SOFTWARE_RENDERING_NOTICE))
    except Exception:  # another viser version: the notice stays, the panel works
        log.debug("could not hide viser's software-rendering notice", exc_info=True)


@dataclass(frozen=True)
class RunRequest:
    params: PanelParams
    requested_at: float  #: time.perf_counter() of the input
    source: str  #: "change", "button", "start", "api"


def _int_if_whole(value: object) -> object:
    """A whole number as an int (a float control sends 4.0); any other value as it is, for PanelParams to refuse."""
    try:
        return int(value) if float(value).is_integer() else value  # type: ignore[arg-type]
    except (TypeError, ValueError, OverflowError):
        return value


def _md(text: str) -> str:
    """Markdown-escaped text (names contain underscores)."""
    return re.sub(r"([\\`*_{}\[\]<>#|~])", r"\\\1", text)


class Panel:
    """The panel on ``host:port`` (``port=0``: any free port); a finished run goes to ``viewer`` if given
    (:mod:`trackviz.panel.feed`).

    Parameters
    ----------
    viewer : a running :class:`trackviz.viewer.Viewer` (``Viewer.serve``); its web URL is shown in an
        iframe and as a link. ``None``: no live viewer (runs are still recorded).
    out_dir : where "Save current run" writes ``<name>.rrd``.
    run_at_start : start a run of the default parameters at once.
    token : a secret every request must present (:mod:`trackviz.panel.guard`); :attr:`url` carries it.
    waits : the quiet time after a change before a re-run, and the wait after a number that may still be
        typed on (:class:`Waits`).
    """

    def __init__(
        self,
        *,
        host: str = "127.0.0.1",
        port: int = 8080,
        viewer: Viewer | None = None,
        out_dir: str | Path = "recordings",
        run_at_start: bool = True,
        defaults: PanelParams | None = None,
        token: str | None = None,
        waits: Waits = DEFAULT_WAITS,
    ) -> None:
        limit_blas_threads(1)  # see trackviz.panel.blas
        self.typing_s = float(waits.typing_s)
        self.viewer = viewer
        self.out_dir = Path(out_dir)
        self.defaults = defaults or PanelParams()
        self.runs: list[RunRecord] = []  #: every run, oldest first
        self._lock = threading.Lock()  # runs, kept curves
        self._chart_lock = threading.Lock()
        self._kept: list[chart.Curve] = []
        self._numbers = itertools.count(1)
        self._chart_series: tuple[str, ...] | None = None
        self._last_chart = 0.0
        check_bindable(host, port)
        self._run_dir = Path(tempfile.mkdtemp(prefix="trackviz-panel-"))
        self.token = token
        with own_origin_only(host, token):
            self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self._build_gui()
        self._runner: LatestRunner[RunRequest] = LatestRunner(self._execute, on_error=self._on_worker_error)
        self._input_at = time.perf_counter()  #: the latest input (latencies are measured from it)
        self._debounce = Debouncer(waits.debounce_s, lambda: self.run_now("change", requested_at=self._input_at))
        self.receptance.request(self.params())
        if run_at_start:
            self.run_now("start")

    # --- layout -------------------------------------------------------------------------------------------
    def _build_gui(self) -> None:
        g, d = self.server.gui, self.defaults
        g.configure_theme(control_width="large", show_share_button=False, dark_mode=False)
        with g.add_folder("Scenario"):
            self.gui_scenario = g.add_dropdown("Scenario", options=SCENARIOS, initial_value=d.scenario,
                                               hint="continuous: koro-table2; jointed: Table 2 track with a rail joint")
            self.gui_speed = g.add_slider("Speed [km/h]", **BOUNDS["speed_kmh"].limits, step=5.0,
                                          initial_value=d.speed_kmh)
            self.gui_gap = g.add_slider("Gap [mm]", **BOUNDS["gap_mm"].limits, step=0.5, initial_value=d.gap_mm,
                                        disabled=d.scenario != "jointed", hint="rail-joint gap (jointed track only)")
        with g.add_folder("Mesh and solver"):
            # a float handle: viser casts a client's value to the initial value's type, and int(2.5) = 2
            # would round silently; PanelParams refuses a value that is not a whole number
            self.gui_elements = g.add_slider("Elements per span", **BOUNDS["elements_per_span"].limits,
                                             step=1.0, initial_value=float(d.elements_per_span))
            self.gui_element = g.add_dropdown("Element", options=ELEMENT_CHOICES, initial_value=d.element)
            self.gui_contact = g.add_dropdown("Contact law", options=CONTACT_LAWS, initial_value=d.contact)
            self.gui_dt = g.add_number("Δt [µs]", d.dt_us, **BOUNDS["dt_us"].limits, step=0.5,
                                       hint="time step (62.5 µs = 1/16000 s)")
        self._build_excitation_gui()
        with g.add_folder("Run"):
            self.gui_auto = g.add_checkbox("Re-run on change", initial_value=True)
            self.gui_run = g.add_button("Run", color="green", icon=viser.Icon.PLAYER_PLAY)
            self.gui_progress = g.add_progress_bar(0.0, animated=False)
            self.gui_status = g.add_markdown("**Status:** starting")
        live = self.viewer is not None and bool(self.viewer.web_url)
        # without a live viewer the charts take the wide left panel the viewer would have (else viser's empty 3D
        # canvas fills three quarters of the page)
        self.gui_charts_panel = None if live else g.add_panel()
        tab = (self.gui_charts_panel.add_tab("Charts", viser.Icon.CHART_LINE) if self.gui_charts_panel is not None
               else contextlib.nullcontext())
        with tab:
            self.gui_chart = g.add_uplot(
                data=chart.chart_data(None), series=chart.series("", []), scales=chart.scales(()), axes=chart.AXES,
                title="Contact force, wheel 0", aspect=1.5 if live else 2.5)
            self.receptance = ReceptanceChart(self.server)  # its own thread; recomputed when the track changes
        self.gui_charts_tab = None if self.gui_charts_panel is None else tab
        with g.add_folder("Compare and save"):
            self.gui_compare = g.add_checkbox("Compare", initial_value=False,
                                              hint=f"keep up to {MAX_KEPT} earlier runs in the chart and the viewer")
            self.gui_save_name = g.add_text("Save as", initial_value="", hint="file name (empty: the run's name)")
            self.gui_save = g.add_button("Save current run", icon=viser.Icon.DEVICE_FLOPPY)
            self.gui_save_status = g.add_markdown(f"Saves to `{self.out_dir}/<name>.rrd`")
        with g.add_folder("Rerun viewer"):
            if self.viewer is not None and self.viewer.web_url:
                url = self.viewer.web_url
                self.gui_viewer_link = g.add_markdown(f"[Open the Rerun viewer]({url}) (each run is a new recording)")
            else:
                self.gui_viewer_link = g.add_markdown("No live viewer (runs are still recorded).")
        self.gui_viewer_frame = self.gui_viewer_state = None
        self._viewer_shows: int | None = None  #: the number of the last run sent to the viewer
        if self.viewer is not None and self.viewer.web_url:
            panel = g.add_panel()
            with panel.add_tab("Rerun viewer", viser.Icon.CHART_LINE):
                self.gui_viewer_state = g.add_markdown("**Viewer:** waiting for the first run")
                self.gui_viewer_frame = g.add_html(
                    f'<iframe src="{escape(self.viewer.web_url + "&renderer=webgl")}" title="Rerun viewer" '
                    'style="width:100%;height:calc(100vh - 7rem);border:0"></iframe>')
            panel.dock_left()
            panel.set_width(LEFT_PANEL_PX)
        if self.gui_charts_panel is not None:
            self.gui_charts_panel.dock_left()
            self.gui_charts_panel.set_width(LEFT_PANEL_PX)
        g.main_panel.dock_right()
        self.server.on_client_connect(hide_software_rendering_notice)

        for h in self.inputs:
            h.on_update(self._on_input)
        self.gui_run.on_click(lambda _: self.run_now("button"))
        self.gui_compare.on_update(lambda _: self._on_compare())
        self.gui_save.on_click(lambda _: self._save_clicked())

    def _build_excitation_gui(self) -> None:
        """The vehicle and the excitations, as the CLI's ``--vehicle``, ``--roughness``, ``--flat``, ``--corrugation``
        and ``--corrugation-um`` (docs/model.md §15-16)."""
        g, d = self.server.gui, self.defaults
        with g.add_folder("Vehicle and excitations"):
            self.gui_vehicle = g.add_dropdown(
                "Vehicle", options=VEHICLES, initial_value=d.vehicle,
                hint="the Manchester benchmark vehicle (one side) on the wheels (car: the koro-table2-car preset); "
                     "the track grows to hold it")
            self.gui_rough = g.add_checkbox("Roughness (ISO 3095)", initial_value=d.roughness_seed is not None,
                                            hint="random rail roughness at the ISO 3095 limit spectrum")
            self.gui_rough_seed = g.add_number("Roughness seed", float(d.roughness_seed or 0),
                                               **BOUNDS["roughness_seed"].limits, step=1.0,
                                               disabled=d.roughness_seed is None)
            self.gui_flat = g.add_slider("Flat depth [mm]", **BOUNDS["flat_mm"].limits, step=0.1,
                                         initial_value=d.flat_mm,
                                         hint="a rounded wheel flat on wheel 0, reaching the rail after 1 m (0: none)")
            self.gui_corr = g.add_number("Corrugation λ [mm]", d.corrugation_mm, **BOUNDS["corrugation_mm"].limits,
                                         step=1.0, hint="sinusoidal rail corrugation wavelength, 1-2000 mm (0: none)")
            self.gui_corr_um = g.add_number("Corrugation amplitude [µm]", d.corrugation_um,
                                            **BOUNDS["corrugation_um"].limits, step=0.5,
                                            disabled=not d.corrugation_mm)

    @property
    def inputs(self) -> tuple:
        """The handles whose values make up :class:`PanelParams`."""
        return (self.gui_scenario, self.gui_speed, self.gui_gap, self.gui_elements, self.gui_element,
                self.gui_contact, self.gui_dt, self.gui_vehicle, self.gui_rough, self.gui_rough_seed, self.gui_flat,
                self.gui_corr, self.gui_corr_um)

    @property
    def port(self) -> int:
        return self.server.get_port()

    @property
    def url(self) -> str:
        url = f"http://{self.server.get_host()}:{self.port}/"
        return url if self.token is None else f"{url}?token={self.token}"

    def params(self) -> PanelParams:
        """A snapshot of the controls."""
        n = self.gui_elements.value  # a whole number becomes an int; PanelParams refuses any other
        seed = self.gui_rough_seed.value
        return PanelParams(scenario=self.gui_scenario.value, speed_kmh=float(self.gui_speed.value),
                           gap_mm=float(self.gui_gap.value), elements_per_span=_int_if_whole(n),
                           element=self.gui_element.value, contact=self.gui_contact.value,
                           dt_us=float(self.gui_dt.value), vehicle=self.gui_vehicle.value,
                           roughness_seed=_int_if_whole(seed) if self.gui_rough.value else None,
                           flat_mm=float(self.gui_flat.value), corrugation_mm=float(self.gui_corr.value),
                           corrugation_um=float(self.gui_corr_um.value))

    # --- requests -----------------------------------------------------------------------------------------
    @property
    def typed(self) -> dict[int, tuple[object, str]]:
        """The controls with a number box (``id(handle)``: (handle, its :data:`BOUNDS` field))."""
        return {id(h): (h, f) for h, f in ((self.gui_speed, "speed_kmh"), (self.gui_gap, "gap_mm"),
                                           (self.gui_elements, "elements_per_span"), (self.gui_dt, "dt_us"),
                                           (self.gui_rough_seed, "roughness_seed"), (self.gui_flat, "flat_mm"),
                                           (self.gui_corr, "corrugation_mm"), (self.gui_corr_um, "corrugation_um"))}

    def settle_s(self, handle) -> float:
        """How long to wait after ``handle``'s new value before a run: :attr:`typing_s` if the value may be the
        first digits of a longer one in range (:func:`~trackviz.panel.settle.may_grow`), else the debounce."""
        h, field = self.typed.get(id(handle), (None, ""))
        if h is None:
            return self._debounce.delay
        try:
            value = float(h.value)
        except (TypeError, ValueError):
            return self._debounce.delay
        step = float(getattr(h, "step", None) or 1.0)
        return max(self._debounce.delay, self.typing_s) if may_grow(value, BOUNDS[field], step) \
            else self._debounce.delay

    def _on_input(self, event) -> None:
        if event.target is self.gui_scenario:
            self.gui_gap.disabled = self.gui_scenario.value != "jointed"
        self.gui_rough_seed.disabled = not self.gui_rough.value
        self.gui_corr_um.disabled = not self.gui_corr.value
        if self.gui_auto.value:
            self.request_run(self.settle_s(event.target))
        self.receptance.request(self.params())  # last: once it is seen, the whole callback has run

    def request_run(self, delay: float | None = None) -> None:
        """Debounced re-run after a quiet spell of ``delay`` s (default: the debounce). A short wait stops the run
        in progress now; a longer one (a number still being typed) lets it go on until the wait is over."""
        self._input_at = time.perf_counter()
        if delay is None or delay <= self._debounce.delay:
            self._runner.cancel_current()
        self._debounce.trigger(delay)

    def run_now(self, source: str = "api", requested_at: float | None = None) -> None:
        """Run the current controls now (cancelling the run in progress)."""
        self._debounce.cancel()
        at = time.perf_counter() if requested_at is None else requested_at
        self._runner.submit(RunRequest(self.params(), at, source))

    def wait_idle(self, timeout: float = 30.0) -> bool:
        """Block until no change is pending and no run is in progress (tests, benchmarks)."""
        t_end = time.monotonic() + timeout
        if not self._debounce.wait(timeout):
            return False
        return (self._runner.wait_idle(max(0.0, t_end - time.monotonic()))
                and self.receptance.wait_idle(max(0.0, t_end - time.monotonic())))

    @property
    def current(self) -> RunRecord | None:
        with self._lock:
            return self.runs[-1] if self.runs else None

    def finished_runs(self) -> list[RunRecord]:
        with self._lock:
            return [r for r in self.runs if r.status == "finished"]

    # --- the worker ---------------------------------------------------------------------------------------
    def _execute(self, request: RunRequest, cancel: threading.Event) -> None:
        with self._lock:
            record = RunRecord(next(self._numbers), request.params, request.requested_at)
            record.extra["source"] = request.source
            self.runs.append(record)
            kept = list(self._kept) if self.gui_compare.value else []
        self.gui_progress.value = 0.0
        self.gui_progress.animated = True
        self._set_status(f"running {_md(record.label)} …")
        self._show_viewer_run(record)
        self._last_chart = 0.0
        record_panel_run(record, self._run_dir, grpc_url=None, cancel=cancel, kept=kept,
                         on_update=self._on_progress)  # the viewer gets the run once done (trackviz.panel.feed)
        self.gui_progress.animated = False
        self.gui_progress.value = 100.0 if record.status == "finished" else record.progress
        self._set_status(self._summary(record))
        if record.curve is not None:
            with self._lock:
                if record.status == "finished" and self.gui_compare.value:
                    self._kept = [*self._kept, record.curve][-MAX_KEPT:]
            self._draw_chart(record)
        self._feed_viewer(record)
        self._prune_run_files()

    def _show_viewer_run(self, record: RunRecord) -> None:
        """Say that run ``record`` computes and what the live viewer shows meanwhile."""
        was = "" if self._viewer_shows is None else f" (it shows #{self._viewer_shows} meanwhile)"
        self._viewer_note(f"**#{record.number}** computes; the viewer gets it when it is done{was}.")

    def _viewer_note(self, text: str) -> None:
        """``text`` above the viewer and beside its link (nothing without a live viewer)."""
        if self.viewer is None or not self.viewer.web_url:
            return
        self.gui_viewer_link.content = f"[Open the Rerun viewer]({self.viewer.web_url}): {text}"
        if self.gui_viewer_state is not None:
            self.gui_viewer_state.content = f"**Viewer:** {text}"

    def _newer_input(self) -> bool:
        """An input after the run in progress waits (its quiet time or its turn)."""
        return self._debounce.pending or self._runner.has_pending

    def _feed_viewer(self, record: RunRecord) -> None:
        """Send a finished run to the live viewer unless a newer input waits (:mod:`trackviz.panel.feed`: a
        superseded run would only hold the viewer back)."""
        if self.viewer is None or not self.viewer.web_url:
            return
        if record.status != "finished" or record.path is None or self._newer_input():
            why = "a newer input waits" if record.status == "finished" else record.status
            was = "" if self._viewer_shows is None else f"; it still shows #{self._viewer_shows}"
            self._viewer_note(f"#{record.number} not sent ({_md(why)}){was}.")
            return
        if not self.viewer.grpc_url:
            self._viewer_note(f"**#{record.number}** done (no viewer connection to send it to).")
            return
        try:
            n = feed.send_run(record.path, self.viewer.grpc_url, recording_id=record.recording_id,
                              blueprint=record.extra.get("blueprint"))
        except Exception as err:  # a viewer that went away must not stop the panel
            log.warning("could not send run #%d to the viewer", record.number, exc_info=True)
            self._viewer_note(f"could not send #{record.number}: {_md(str(err).splitlines()[0] if str(err) else '')}")
            return
        record.extra["viewer_chunks"] = n
        self._viewer_shows = record.number
        size = record.path.stat().st_size / 1e6
        self._viewer_note(
            f"**#{record.number}** sent ({n} chunks, {size:.1f} MB). The viewer shows it, named at its top left, "
            "once it has taken it in; until then it names the run before (under software rendering this can take "
            "a minute).")

    def _on_progress(self, record: RunRecord) -> None:
        if record.done:
            return
        self.gui_progress.value = round(record.progress, 1)
        now = time.perf_counter()
        if now - self._last_chart >= CHART_EVERY_S:
            self._last_chart = now
            self._draw_chart(record)

    def _on_worker_error(self, request: RunRequest, err: BaseException) -> None:
        self.gui_progress.animated = False
        lines = str(err).strip().splitlines()
        self._set_status(f"**error:** {_md(type(err).__name__ + (': ' + lines[0] if lines else ''))}")

    def _set_status(self, text: str) -> None:
        self.gui_status.content = f"**Status:** {text}"

    @staticmethod
    def _summary(r: RunRecord) -> str:
        if r.status == "invalid":
            return f"**invalid input:** {_md(r.message)}"
        if r.status == "failed":
            return f"**{_md(r.label)} failed:** {_md(r.message)}"
        pk, x = r.peak()
        peak = f"peak force {pk:.1f} kN at x = {x:.2f} m" if pk == pk else "no data"
        first = f", first data after {r.first_data_latency:.2f} s" if r.first_data_latency is not None else ""
        if r.status == "cancelled":
            return f"{_md(r.label)} **cancelled** at step {r.steps_done} of {r.n_steps} (newer input); {peak}"
        warn = "".join(f"<br>**warning:** {_md(w)}" for w in r.extra.get("warnings", []))
        return f"{_md(r.label)} **finished** in {r.run_time:.2f} s ({r.n_steps} steps{first}); {peak}{warn}"

    # --- chart and compare --------------------------------------------------------------------------------
    def _draw_chart(self, record: RunRecord | None) -> None:
        with self._lock:
            kept = [c for c in self._kept if record is None or c.label != record.label] \
                if self.gui_compare.value else []
        current = record.curve if record is not None else None
        static = record.static_load_kN if record is not None else None
        labels = (current.label if current is not None else "", *[c.label for c in kept],
                  *([chart.STATIC_LABEL] if static is not None else []))
        data = chart.with_static_load(chart.chart_data(current, kept), static)
        with self._chart_lock, self.server.atomic():
            if labels != self._chart_series:
                self.gui_chart.series = chart.series(labels[0], [c.label for c in kept], static=static is not None)
                self._chart_series = labels
            self.gui_chart.scales = chart.scales(data)
            self.gui_chart.data = data

    def _on_compare(self) -> None:
        cur = self.current
        with self._lock:
            if self.gui_compare.value:
                done = [r for r in self.runs if r.status == "finished" and r.curve is not None]
                self._kept = [done[-1].curve] if done else []
            else:
                self._kept = []
        self._draw_chart(cur)

    # --- saving -------------------------------------------------------------------------------------------
    def save_current(self, name: str | None = None) -> Path:
        """Copy the latest complete run's recording to ``out_dir/<name>.rrd`` (default: the run's name)."""
        with self._lock:
            done = [r for r in self.runs if r.done and r.path is not None and r.path.exists()]
        if not done:
            raise ValueError("no complete run to save yet")
        r = done[-1]
        name = (name or "").strip().removesuffix(".rrd") or r.name
        if not _SAVE_NAME.fullmatch(name):
            raise ValueError(f"file name may use letters, digits, '.', '_' and '-' only, got {name!r}")
        target = self.out_dir / f"{name}.rrd"
        if target.exists():
            raise ValueError(f"{target} exists: choose another name (the panel never overwrites a file)")
        with atomic_path(target) as f:
            shutil.copyfile(r.path, f.tmp)
        return target

    def _save_clicked(self) -> None:
        try:
            p = self.save_current(self.gui_save_name.value)
            self.gui_save_status.content = f"saved `{p}` ({p.stat().st_size / 1e6:.1f} MB)"
        except (ValueError, OSError) as err:
            self.gui_save_status.content = f"**not saved:** {_md(str(err))}"

    def _prune_run_files(self) -> None:
        with self._lock:
            old = [r for r in self.runs[:-KEEP_RUN_FILES] if r.path is not None]
            for r in old:
                r.path.unlink(missing_ok=True)
                r.path = None

    # --- life ---------------------------------------------------------------------------------------------
    def close(self) -> None:
        self._debounce.cancel()
        self._runner.stop()
        self.receptance.close()
        self.server.stop()
        shutil.rmtree(self._run_dir, ignore_errors=True)

    def __enter__(self) -> Panel:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


EXIT_INTERRUPTED = 130  #: the CLI's exit code after a stop signal


def serve(
    host: str = "127.0.0.1",
    port: int = 8080,
    web_port: int = 9090,
    grpc_port: int = 9876,
    out_dir: Path = Path("recordings"),
    viewer: bool = True,
    token: bool | None = None,
) -> int:
    """``trackviz serve``: the panel on ``host:port`` and a Rerun web viewer on 127.0.0.1 until Ctrl-C
    (then 130, as every command a signal stops).

    ``token``: whether every request must present a random secret that the printed URL carries
    (default: when ``host`` is not a loopback address); a panel beyond loopback always prints a warning.

    The viewer is the ``rerun`` CLI started with ``--bind 127.0.0.1`` (``rr.serve_grpc`` /
    ``rr.serve_web_viewer`` would bind every interface). Raises :class:`trackviz.viewer.ViewerError`.
    """
    check_bindable(host, port)  # before the viewer starts: a bad host fails at once
    secret = new_token() if (token if token is not None else not is_loopback(host)) else None
    if not is_loopback(host):
        print(f"trackviz serve: warning: --host {host} listens beyond this machine: "
              + ("only a browser with the token in the URL below may connect" if secret else
                 "--no-token: ANYONE who can reach this address can run the solver and save files"),
              file=sys.stderr, flush=True)
    panel = v = None
    try:
        v = Viewer.serve(web_port=web_port, grpc_port=grpc_port) if viewer else None
        panel = Panel(host=host, port=port, viewer=v, out_dir=out_dir, token=secret)
        print(f"trackviz panel:     {panel.url}", file=sys.stderr)
        if v is not None:
            print(f"rerun web viewer:   {v.web_url}", file=sys.stderr)
        print("Ctrl-C to stop", file=sys.stderr, flush=True)
        with interrupts():  # SIGINT, SIGTERM and SIGHUP
            wait_for_stop()
    except KeyboardInterrupt:
        print("trackviz: panel stopped", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        if panel is not None:
            panel.close()
        if v is not None:
            v.stop()
    return 0  # pragma: no cover - the loop above ends by a signal only
