"""One panel run: a new Rerun recording (file + live viewer) named by its parameters.

:func:`record_panel_run` builds the scenario from a :class:`~trackviz.panel.params.PanelParams`
snapshot, runs the continuous or the jointed solver with the usual streaming contract
(``on_chunk`` / ``cancel``), logs it with :class:`trackviz.recorder.RunLogger` (the joint's
:class:`trackviz.joint.JointRunLogger` for a jointed track) and reports its
progress through a :class:`RunRecord`. Nothing raises: a bad value is ``status="invalid"``, a solver
or logging error ``status="failed"``, both with a one-line ``message``.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import rerun as rr

from solver import Result, Simulation
from solver.model.static_load import static_wheel_loads
from solver.run.result import OPTIONAL_ROW_FIELDS, ROW_FIELDS
from solver.units import to_kn, to_mm

from ..entities import AGGREGATION, profile_m_per_mm
from ..joint import has_joint, run_logger
from ..palette import run_colour
from ..recorder import (
    DEFAULT_OPTIONS,
    LogOptions,
    RecordingFile,
    RunLogger,
    result_summary,
    send_properties,
    send_scenario_properties,
)
from ..runner import tool_properties
from .chart import Curve, peak
from .layout import compare_path, panel_blueprint
from .params import PanelParams, base_scenario, build_scenario

#: recorded rows per streamed chunk: the first data reaches the viewer after the first one (~15 ms of stepping on
#: the default tracks; the jointed one steps about 4x slower than the continuous one)
CHUNK_ROWS = {"continuous": 512, "jointed": 128}
#: the chunks after the first are logged in blocks of at least this many rows: each logged block costs ~19
#: ``send_columns`` calls whatever its size (512-row blocks: +0.1 s on the default run of 0.3 s)
BLOCK_ROWS = {"continuous": 2048, "jointed": 512}
FIRST_FLUSH_TIMEOUT_S = 2.0  #: the longest the first chunk's flush to the viewer waits


@dataclass
class RunRecord:
    """What the panel knows about run number ``number`` (updated while it runs)."""

    number: int
    params: PanelParams
    requested_at: float  #: time.perf_counter() of the input that asked for it
    status: str = "running"  #: running, finished, cancelled, failed, invalid
    message: str = ""
    path: Path | None = None  #: its .rrd (complete once status != "running")
    recording_id: str = ""
    n_steps: int = 0
    steps_done: int = 0
    curve: Curve | None = None
    static_load_kN: float | None = None  #: wheel 0's static load W (the chart's reference line)
    started_at: float = 0.0
    first_data_at: float | None = None  #: first chunk flushed to the sinks (the file; the viewer if teed)
    finished_at: float | None = None
    kept: tuple[str, ...] = ()  #: labels of the runs shown with it (compare)
    extra: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.params.name()

    @property
    def label(self) -> str:
        return f"#{self.number} {self.name}"

    @property
    def done(self) -> bool:
        """The run has ended and its recording is complete under its final name (footer written)."""
        return self.finished_at is not None

    @property
    def progress(self) -> float:
        return 100.0 * min(1.0, self.steps_done / self.n_steps) if self.n_steps else 0.0

    @property
    def first_data_latency(self) -> float | None:
        """Seconds from the input to the first data in the viewer."""
        return None if self.first_data_at is None else self.first_data_at - self.requested_at

    @property
    def run_time(self) -> float | None:
        """Seconds from the start of the run to its end (model build, solver, logging)."""
        return None if self.finished_at is None else self.finished_at - self.started_at

    @property
    def total_latency(self) -> float | None:
        """Seconds from the input to the end of the run."""
        return None if self.finished_at is None else self.finished_at - self.requested_at

    def peak(self) -> tuple[float, float]:
        return peak(self.curve) if self.curve is not None else (float("nan"), float("nan"))


def _one_line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0]}" if text else type(err).__name__


def _log_kept(rec: rr.RecordingStream, kept: Sequence[Curve]) -> None:
    """The kept runs' contact forces, each on its own timeline values (sim_time, wheel_x_mm)."""
    for i, c in enumerate(kept):
        if c.empty:
            continue
        path = compare_path(c.label)
        rec.log(path, rr.SeriesLines(names=[f"{c.label}: contact force [kN]"], colors=[run_colour(i)], widths=1.0,
                                     aggregation_policy=AGGREGATION), static=True)
        rec.send_columns(path, indexes=[rr.TimeColumn("sim_time", duration=c.t),
                                        rr.TimeColumn("wheel_x_mm", sequence=np.rint(to_mm(c.x)).astype(np.int64))],
                         columns=rr.Scalars.columns(scalars=c.force_kN))


def concat_rows(chunks: Sequence[Result]) -> Result:
    """The rows of consecutive chunks of one run as one chunk."""
    if len(chunks) == 1:
        return chunks[0]
    fields = [*ROW_FIELDS, *(k for k in OPTIONAL_ROW_FIELDS if getattr(chunks[0], k) is not None)]
    return dataclasses.replace(chunks[0], **{k: np.concatenate([getattr(c, k) for c in chunks]) for k in fields})


class Blocks:
    """An ``on_chunk`` that hands the first chunk to ``log`` at once (the first data in the viewer) and the later
    ones in blocks of at least ``rows`` rows; :meth:`flush` logs the rest."""

    def __init__(self, log: Callable[[Result], object], rows: int) -> None:
        self.log, self.rows = log, int(rows)
        self.pending: list[Result] = []
        self.first = True

    def __call__(self, chunk: Result) -> None:
        if self.first:
            self.first = False
            self.log(chunk)
            return
        self.pending.append(chunk)
        if sum(c.n_rows for c in self.pending) >= self.rows:
            self.flush()

    def flush(self) -> None:
        if self.pending:
            chunks, self.pending = self.pending, []
            self.log(concat_rows(chunks))


def _flush_first_data(rec: rr.RecordingStream, record: RunRecord) -> threading.Thread:
    """Flush the first chunk to the sinks (the viewer) on a helper thread and note when it got there
    (``record.first_data_at``). rerun's flush waits without the GIL, so the run steps on meanwhile
    instead of waiting for the viewer (10-15 ms a run)."""

    def flush() -> None:
        try:
            rec.flush(timeout_sec=FIRST_FLUSH_TIMEOUT_S)
        except Exception:  # a slow viewer must not stop the run
            pass
        record.first_data_at = time.perf_counter()

    t = threading.Thread(target=flush, name="trackviz-first-flush", daemon=True)
    t.start()
    return t


def record_panel_run(
    record: RunRecord,
    run_dir: Path,
    *,
    grpc_url: str | None,
    cancel: threading.Event,
    kept: Sequence[Curve] = (),
    on_update: Callable[[RunRecord], object] | None = None,
    options: LogOptions = DEFAULT_OPTIONS,
) -> RunRecord:
    """Run ``record.params`` into ``run_dir/<number>_<name>.rrd`` (teed to ``grpc_url``, logged as ``options``
    says: its exaggeration and geometry stride); fills in ``record``.

    ``on_update(record)`` is called after each streamed chunk and once at the end.
    """
    record.started_at = time.perf_counter()
    notify = on_update or (lambda r: None)
    sim = _prepare(record, kept)
    if sim is None:  # invalid parameters or a model that cannot be built: record says why
        record.finished_at = time.perf_counter()
        notify(record)
        return record
    sc = sim.scenario
    record.recording_id = f"panel-{record.number:03d}-{record.name}"
    record.path = run_dir / f"{record.number:03d}_{record.name}.rrd"
    blueprint = panel_blueprint(sc, options.exaggeration, compare=bool(kept), jointed=has_joint(sc))
    record.extra["blueprint"] = blueprint  # the layout the live viewer is given with the run (trackviz.panel.feed)
    with RecordingFile(record.path, name=f"#{record.number} {record.name}", blueprint=blueprint, grpc_url=grpc_url,
                       recording_id=record.recording_id) as rf:
        rec = rf.rec
        props = tool_properties("panel", options.exaggeration, options.geometry_every,
                                f"trackviz serve (run #{record.number})")
        props["profile_m_per_mm"] = profile_m_per_mm(base_scenario(sc).track.length)
        props["colour_by"] = "none"
        send_properties(rec, "trackviz", props)
        send_properties(rec, "panel", record.params.properties())
        send_scenario_properties(rec, base_scenario(sc))
        if kept:
            _log_kept(rec, kept)
        logger = run_logger(rec, sc, options=LogOptions(exaggeration=options.exaggeration,
                                                        geometry_every=options.geometry_every))
        logger.start()
        _stream(sim, record, rf, logger, cancel, notify)
    record.finished_at = time.perf_counter()
    record.extra.update(first_data_s=record.first_data_latency, run_time_s=record.run_time)
    notify(record)
    return record


def _prepare(record: RunRecord, kept: Sequence[Curve]) -> Simulation | None:
    """The run's simulation, with ``record``'s static load, step count, empty curve and kept curves filled in;
    None (``record.status`` "invalid" or "failed", with a one-line message) if it cannot be built."""
    try:
        sc = build_scenario(record.params)
    except ValueError as err:
        record.status, record.message = "invalid", str(err).splitlines()[0]
        return None
    record.static_load_kN = to_kn(float(static_wheel_loads(base_scenario(sc))[0]))
    record.n_steps = sc.n_steps
    record.curve = Curve(record.label, np.zeros(0), np.zeros(0), np.zeros(0))
    record.kept = tuple(c.label for c in kept)
    try:
        return Simulation(sc)
    except Exception as err:  # model assembly (singular matrix, bad combination, ...)
        record.status, record.message = "failed", _one_line(err)
        return None


def _stream(sim: Simulation, record: RunRecord, rf: RecordingFile, logger: RunLogger, cancel: threading.Event,
            notify: Callable[[RunRecord], object]) -> None:
    """Run ``sim`` into ``logger`` in blocks (the first chunk flushed to the viewer at once), updating ``record``
    after each; a failure is ``record.status`` "failed" (the file is still complete)."""
    rec = rf.rec
    flusher: list[threading.Thread] = []

    def log_block(chunk: Result) -> None:
        logger.on_chunk(chunk)
        if not flusher:
            flusher.append(_flush_first_data(rec, record))
        record.steps_done = int(chunk.step[-1])
        record.curve = record.curve.append(chunk)
        notify(record)

    blocks = Blocks(log_block, BLOCK_ROWS[record.params.scenario])
    res = None
    try:
        res = sim.run(on_chunk=blocks, chunk_rows=CHUNK_ROWS[record.params.scenario], cancel=cancel,
                      profile_every=logger.geometry_every)
        blocks.flush()
        record.status, record.message = res.status, res.message or ""
        rf.status = res.status
        record.extra["warnings"] = list(res.extra.get("warnings", []))
    except Exception as err:
        record.status, record.message = "failed", _one_line(err)
    finally:
        if res is not None:
            logger.finish(res)
            send_properties(rec, "result", result_summary(res))
        else:
            send_properties(rec, "result", {"status": record.status, "rows": logger.rows_logged})
        for t in flusher:
            t.join(FIRST_FLUSH_TIMEOUT_S + 1.0)
