"""Logging a run into a Rerun recording: the static scene once, then columnar chunks.

:class:`RunLogger` is the ``on_chunk`` observer of :meth:`solver.Simulation.run`: each block of
recorded rows becomes one ``send_columns`` call per entity (see :mod:`trackviz.entities` for the
tree). :class:`RecordingFile` owns the stream and its ``.rrd`` file: it writes to a unique hidden
temporary name and renames it to the final name only after the footer is written and read back,
so a partial file never sits under the final name, and only a finished run replaces an earlier
file (:mod:`trackviz.atomic`). Before the rename the file is compacted into fewer, larger chunks
(:mod:`trackviz.compact`), which the web viewer opens faster.
"""

from __future__ import annotations

import functools
import json
import secrets
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb
from rerun.components import LineStrip2DBatch, LineStrip3DBatch
from rerun.encodings import Vec2DBatch, Vec3DBatch

from solver import Result, Scenario
from solver.model.static_load import static_wheel_loads
from solver.units import MM_PER_M, N_PER_KN, to_kmh, to_kn, to_mm

from . import entities as E
from . import palette as C
from .argtypes import MAX_EXAGGERATION
from .atomic import Pending, discard_all, free_name, signals_held
from .events import EventDetector
from .palette import shade
from .vehicle_view import VehicleView

APPLICATION_ID = "trackviz"
DEFAULT_EXAGGERATION = 200.0
#: 3D geometry, bars and the profile every k-th recorded row (the scalars and the force arrow: every row). 16: 1 ms at
#: the default Δt, ≈ 14 mm of wheel travel at 50 km/h; the web viewer takes in the 3D strips (rail, railpads,
#: supports) as most of a file's bytes, and half of them as before (8) draws the same plots
DEFAULT_GEOMETRY_EVERY = 16
#: the same for a comparison or a study: many runs, one 3D tab shown at a time; the plots are what they are for
OVERLAY_GEOMETRY_EVERY = 32
#: series no view of a run's layout shows (:func:`trackviz.blueprint.run_blueprint`): logged at the geometry rows
#: only, and named so ("1 row in 16"); the web viewer takes in a file's rows whether a view shows them or not,
#: and these three were 40 % of a default recording's rows of data. The plotted series keep every row
SPARSE_SERIES = ("compression", "sleeper_u", "support_force")
#: the same for a run overlaid with others (compare, study), whose layouts show no railpad-force plot either
OVERLAY_SPARSE_SERIES = (*SPARSE_SERIES, "pad_force")
#: series shown (a run's railpad-force plot, in a tab) as the largest and the smallest value of each block of
#: geometry_every rows, two rows a block (:func:`envelope_rows`): one series per sleeper at every row was a fifth
#: of a default recording and about half of the web viewer's time on its data (``scripts/open_time.py``,
#: 2026-12-24). Each pixel of the zoomed-out plot (≥ 17 rows of a default run) draws the same extremes; zoomed in
#: the line is a band of the block's extremes, and the names say so
ENVELOPE_SERIES = ("pad_force",)


def is_partial(path: Path) -> bool:
    """Whether ``path`` is one of the temporary names a recording is written under
    (``.<stem>.<random>.partial.rrd``, see :mod:`trackviz.atomic`)."""
    return path.name.startswith(".") and path.name.endswith(".partial.rrd")


class RecordingFile:
    """A :class:`rerun.RecordingStream` writing to ``path`` (via a unique temporary name),
    optionally teed to a live viewer at ``grpc_url``.

    Use as a context manager; :meth:`close` (also called on any exception, including
    ``KeyboardInterrupt``) writes the footer, checks that the file reads back with its footer, and
    renames it into place. Set :attr:`status` to the run's status before closing: only a
    ``"finished"`` recording replaces an existing file. Any other (``"cancelled"``, ``"failed"``,
    ``"interrupted"``, the default) goes to ``path`` only if nothing is there, else next to it as
    ``<stem>.<status>.rrd`` (:func:`trackviz.atomic.free_name`); :attr:`path` is where it went,
    :attr:`replaced` says whether an earlier file was replaced. With ``defer=True`` the complete
    file is left under its temporary name for the caller to commit with others (:attr:`pending`);
    ``deferred``: appended to that list of the caller's files at once (so that a signal at any moment
    leaves no temporary file the caller does not know of).

    Before that the complete file is compacted (:func:`trackviz.compact.compact`; ``compact=False``: not); if
    that fails, the file is kept as written, :attr:`uncompacted` says why and a warning line goes to stderr.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        name: str,
        blueprint: rrb.Blueprint | None = None,
        grpc_url: str | None = None,
        recording_id: str | None = None,
        defer: bool = False,
        compact: bool = True,
        deferred: list[Pending] | None = None,
    ) -> None:
        self.path = Path(path)
        self.compact = compact
        self.uncompacted: str | None = None  #: why the file was kept uncompacted (None: compacted or not asked)
        self._blueprints = [blueprint] if blueprint is not None else []  #: what the compacted copy is given
        self.requested = self.path
        self.defer = defer or deferred is not None
        self.status = "interrupted"
        self.replaced = False
        self._closed = False
        made: list[Pending] = []
        try:
            with signals_held():  # a half-built stream cannot be closed: a signal waits until it is whole
                self._pending = Pending.create(self.path, into=made)
                if deferred is not None:  # the caller's set holds it from its creation: discarded with the set
                    deferred.append(self._pending)
                self.tmp_path = self._pending.tmp
                self.rec = rr.RecordingStream(APPLICATION_ID,
                                              recording_id=recording_id or f"{name}-{secrets.token_hex(4)}")
                self.rec.set_log_time_enabled(False)
                sinks: list = [rr.FileSink(str(self.tmp_path))]
                if grpc_url is not None:
                    sinks.append(rr.GrpcSink(grpc_url))
                try:
                    self.rec.set_sinks(*sinks)
                except RuntimeError as err:  # rerun's "Failed to create file": the folder cannot be written
                    raise OSError(f"cannot write to {self.path.parent} ({str(err).split(',')[0]})") from None
            self.rec.send_recording_name(name)
            if blueprint is not None:
                self.rec.send_blueprint(blueprint, make_active=True, make_default=True)
        except BaseException:  # an interrupt or an error before the block: no temporary file left behind
            discard_all(made)
            raise

    def close(self) -> Path:
        """Complete the file and put it in place. The stop signals wait until this is done (a second
        Ctrl-C then ends the command at once, with the file whole)."""
        with signals_held():
            return self._close()

    def _close(self) -> Path:
        if not self._closed:
            self._closed = True
            self.rec.disconnect()
            from .readback import has_footer

            if not has_footer(self.tmp_path):
                self._pending.discard()
                raise OSError(f"the recording for {self.requested} did not read back complete; "
                              "the earlier file (if any) is unchanged")
            if self.compact:
                self._compact()
            if self.defer:  # the caller commits (or discards) :attr:`pending` with other files
                return self.path
            target = self.requested
            if self.status != "finished" and target.exists():
                target = free_name(target, self.status)
            self.path = self._pending.commit(target)
            self.replaced = self._pending.existed
        return self.path

    def _compact(self) -> None:
        from .compact import compact

        self.uncompacted = compact(self.tmp_path, self._blueprints)
        if self.uncompacted is not None:
            print(f"warning     the recording {self.requested} is kept uncompacted ({self.uncompacted}); "
                  "it opens more slowly in the web viewer", file=sys.stderr)

    @property
    def pending(self) -> Pending:
        """The complete temporary file of a ``defer=True`` recording, after :meth:`close`."""
        return self._pending

    def __enter__(self) -> RecordingFile:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        try:
            self.close()
        except BaseException:  # e.g. a stop signal held during the closing, raised as it ends
            if self.defer:
                self._pending.discard()
            raise
        finally:
            if exc_type is not None and self.defer:  # nobody will commit it: no stale partial file
                self._pending.discard()


# --- recording properties ---------------------------------------------------------------------------
def _property_value(v: object) -> object:
    if isinstance(v, bool | int | float | str):
        return v
    if v is None:
        return "none"
    return json.dumps(v)


def send_properties(rec: rr.RecordingStream, name: str, values: dict[str, object]) -> None:
    """One recording property (``/__properties/<name>``) with scalar or JSON-string fields."""
    rec.send_property(name, rr.AnyValues(**{k: _property_value(v) for k, v in values.items()}))


def send_scenario_properties(rec: rr.RecordingStream, scenario: Scenario, base: str = "scenario") -> None:
    """The whole scenario: ``<base>/<part>`` per dataclass part and ``<base>`` with its name and JSON.

    Part fields are stored as JSON text: ``rr.AnyValues`` fixes a field's arrow type the first time
    a name is logged in a process, and a field such as ``pad_stiffness`` may be a number in one
    scenario and a per-sleeper list in the next.
    """
    d = scenario.to_dict()
    send_properties(rec, base, {"name": scenario.name, "n_steps": scenario.n_steps, "json": json.dumps(d)})
    for part, fields in d.items():
        if isinstance(fields, dict):
            send_properties(rec, f"{base}/{part}", {k: json.dumps(v) for k, v in fields.items()})


def result_summary(res: Result) -> dict[str, object]:
    pk = res.peak() if res.n_rows else {"force": float("nan"), "time": float("nan"), "position": float("nan")}
    return {
        "status": res.status,
        "message": res.message,
        "rows": res.n_rows,
        "last_step": int(res.step[-1]) if res.n_rows else -1,
        "n_steps": res.scenario.n_steps,
        "peak_force_N": pk["force"],
        "peak_time_s": pk["time"],
        "peak_position_m": pk["position"],
        "solver_elapsed_s": res.elapsed,
        "warnings": json.dumps(list(res.extra.get("warnings", []))),
    }


# --- geometry helpers ------------------------------------------------------------------------------
def _springs(x: np.ndarray, z_top: np.ndarray, z_bot: np.ndarray) -> np.ndarray:
    """Zig-zag springs in the x–z plane: x (ns,), z_top/z_bot (G, ns) -> (G*ns, 2*coils+2, 3), float32 (what the
    viewer takes; computed in float64 and rounded once)."""
    n = 2 * E.SPRING_COILS + 2
    t = np.linspace(0.0, 1.0, n)
    wiggle = np.zeros(n)
    wiggle[1:-1] = E.SPRING_AMPLITUDE * np.where(np.arange(n - 2) % 2 == 0, 1.0, -1.0)
    G, ns = z_top.shape
    out = np.empty((G, ns, n, 3), np.float32)
    out[..., 0] = x[None, :, None] + wiggle
    out[..., 1] = 0.0
    out[..., 2] = z_top[..., None] + (z_bot - z_top)[..., None] * t
    return out.reshape(G * ns, n, 3)


def envelope_rows(rows: np.ndarray, every: int) -> tuple[np.ndarray, np.ndarray]:
    """Blocks of ``every`` recorded rows (a block starts where ``rows % every == 0`` and at the first row):
    indices ``(first, middle)`` of each block's first and middle row (equal for a block of one row). A series'
    block maximum goes at the first row's time, its minimum at the middle row's."""
    rows = np.asarray(rows)
    starts = np.flatnonzero(np.r_[True, rows[1:] % every == 0]) if len(rows) else np.zeros(0, int)
    return starts, starts + (np.r_[starts[1:], len(rows)] - starts) // 2


def envelope_values(values: np.ndarray, starts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each block's largest and smallest value per series, ``values (n, k)``; NaN (absent) is left out, an
    all-absent block is NaN."""
    return np.fmax.reduceat(values, starts, axis=0), np.fmin.reduceat(values, starts, axis=0)


class _ArrowBatch:
    """A ready-made arrow array that ``rr.ComponentColumn`` accepts as its component batch."""

    def __init__(self, array: pa.Array) -> None:
        self._array = array

    def as_arrow_array(self) -> pa.Array:
        return self._array


_SCALARS = rr.Scalars.descriptor_scalars()


def strips_column(strips: np.ndarray, per_row: int = 1, pieces: Sequence[int] | None = None) -> rr.ComponentColumn:
    """A LineStrips3D/2D ``strips`` column from equal-length strips ``(S, n, 3|2)``, ``per_row`` strips a row.

    Same arrow data as ``rr.LineStrips3D.columns(strips=...)``, whose numpy path computes the
    offsets strip by strip in Python (most of the logging time for many springs); here they are
    one ``arange``. ``pieces``: split each of the S rows into consecutive strips of these lengths
    (summing to n), all in the same row (the jointed track's two rails); ``per_row`` is then ignored.
    """
    S, n, d = strips.shape
    batch, dtype, desc = (
        (Vec3DBatch, LineStrip3DBatch._ARROW_DATATYPE, rr.LineStrips3D.descriptor_strips())
        if d == 3
        else (Vec2DBatch, LineStrip2DBatch._ARROW_DATATYPE, rr.LineStrips2D.descriptor_strips())
    )
    points = batch(np.ascontiguousarray(strips, dtype=np.float32).reshape(-1, d)).as_arrow_array()
    if pieces is not None:
        if sum(pieces) != n:
            raise ValueError(f"pieces {tuple(pieces)} must add up to the strip length {n}")
        offsets = np.concatenate([[0], np.cumsum(np.tile(np.asarray(pieces, dtype=np.int64), S))]).astype(np.int32)
        arr = pa.ListArray.from_arrays(offsets, points, type=dtype)
        return rr.ComponentColumn(desc, _ArrowBatch(arr), lengths=np.full(S, len(pieces)))
    arr = pa.ListArray.from_arrays(np.arange(0, S * n + 1, n, dtype=np.int32), points, type=dtype)
    return rr.ComponentColumn(desc, _ArrowBatch(arr), lengths=np.full(S // per_row, per_row))


@functools.cache
def _tensor_parts() -> tuple[pa.DataType, int, int, tuple[pa.Array, ...]]:
    """The TensorData struct rerun expects, the union's F64 type code and child index, and its other
    (empty) children."""
    t = rr.BarChart(np.zeros(1)).values.as_arrow_array().type
    buffer_t = t.field(2).type
    i64 = [buffer_t.field(i).name for i in range(buffer_t.num_fields)].index("F64")
    empty = tuple(pa.array([], type=buffer_t.field(i).type) for i in range(buffer_t.num_fields))
    return t, buffer_t.type_codes[i64], i64, empty


def tensors_column(values: np.ndarray, descriptor) -> rr.ComponentColumn:
    """A column of 1-D float64 TensorData, one ``values[k]`` (shape (n,)) a row: the same arrow data as
    ``rr.BarChart(values[k])`` row by row (0.5 ms each), built in one go."""
    G, n = values.shape
    t, code, i64, empty = _tensor_parts()
    shape_t, names_t, buffer_t = (t.field(i).type for i in range(3))
    shape = pa.ListArray.from_arrays(np.arange(G + 1, dtype=np.int32), pa.array(np.full(G, n, np.uint64)),
                                     type=shape_t)
    children = list(empty)
    children[i64] = pa.ListArray.from_arrays(np.arange(0, G * n + 1, n, dtype=np.int32),
                                             pa.array(np.ascontiguousarray(values, np.float64).reshape(-1)),
                                             type=buffer_t.field(i64).type)
    buffer = pa.UnionArray.from_buffers(buffer_t, G, [None, pa.py_buffer(np.full(G, code, np.int8)),
                                                      pa.py_buffer(np.arange(G, dtype=np.int32))], children=children)
    arr = pa.StructArray.from_arrays([shape, pa.nulls(G, type=names_t), buffer], fields=[t.field(i) for i in range(3)])
    return rr.ComponentColumn(descriptor, _ArrowBatch(arr), lengths=np.ones(G, dtype=np.int64))


def vectors_column(values: np.ndarray, descriptor: rr.ComponentDescriptor, per_row: int = 1) -> rr.ComponentColumn:
    """A column of float32 2D/3D vectors (positions, translations, arrow vectors) from ``values (N, d)``,
    ``per_row`` a row: the arrow data of ``rr.Points3D.columns(positions=...).partition(...)`` and the like
    without their per-call conversions."""
    d = values.shape[-1]
    batch = Vec3DBatch if d == 3 else Vec2DBatch
    arr = batch(np.ascontiguousarray(values, dtype=np.float32).reshape(-1, d)).as_arrow_array()
    return rr.ComponentColumn(descriptor, _ArrowBatch(arr), lengths=np.full(len(arr) // per_row, per_row))


def force_labels(f_kn: np.ndarray) -> pa.Array:
    """``"P = 65.3 kN"`` for each force [kN] (as ``f"P = {f:.1f} kN"``, except that −0.04 reads 0.0): one string
    per distinct 0.1 kN (a few hundred in a run, not one f-string per row), taken into a row-aligned arrow array."""
    tenths = np.rint(np.asarray(f_kn, dtype=float) * 10.0)
    uniq, inv = np.unique(tenths, return_inverse=True)
    return pa.array([f"P = {v / 10.0:.1f} kN" for v in uniq], pa.utf8()).take(pa.array(inv.reshape(-1)))


#: rail colouring: name -> (unit, scale from SI) of the quantity shown
COLOUR_BY = {"none": ("", 1.0), "deflection": ("mm", MM_PER_M), "moment": ("kN m", 1 / N_PER_KN),
             "shear": ("kN", 1 / N_PER_KN)}


#: the colourings that need the rail's section forces recorded (``Simulation.run(section_forces=True)``)
SECTION_FORCE_COLOURS = ("moment", "shear")


@dataclass(frozen=True)
class LogOptions:
    """How a run is logged into a recording (``record_run``, ``record_compare``, ``record_study``, the panel's
    runs and :class:`RunLogger`): the 3D scene's vertical scale (z = −exaggeration·u), the row stride of the 3D
    geometry, bars and profile (the scalars: every row), the rail's colouring (:data:`COLOUR_BY`) and the rows
    a streamed chunk holds."""

    exaggeration: float = DEFAULT_EXAGGERATION
    geometry_every: int = DEFAULT_GEOMETRY_EVERY
    colour_by: str = "none"
    chunk_rows: int = 1024

    def __post_init__(self) -> None:
        e = self.exaggeration
        if isinstance(e, bool) or not isinstance(e, int | float) or not 0 < e <= MAX_EXAGGERATION:
            raise ValueError(f"exaggeration must be in (0, {MAX_EXAGGERATION:g}], got {e!r}")
        g = self.geometry_every
        if isinstance(g, bool) or not isinstance(g, int | np.integer) or g < 1:
            raise ValueError(f"geometry_every must be an integer >= 1, got {g!r}")
        if self.colour_by not in COLOUR_BY:
            raise ValueError(f"colour_by must be one of {', '.join(COLOUR_BY)}, got {self.colour_by!r}")
        c = self.chunk_rows
        if isinstance(c, bool) or not isinstance(c, int | np.integer) or c < 1:
            raise ValueError(f"chunk_rows must be an integer >= 1, got {c!r}")


#: the options of a run alone, and of a comparison's or a study's runs (many runs in one recording)
DEFAULT_OPTIONS = LogOptions()
OVERLAY_OPTIONS = LogOptions(geometry_every=OVERLAY_GEOMETRY_EVERY)


@dataclass(frozen=True)
class Overlay:
    """One of several runs in one recording (compare, study): its series colour and name prefix, and with
    ``reference = (time (n,), contact_force (n, nw))`` of the run it is compared with (named
    ``reference_label``), its difference to it is logged under ``paths.diff_contact_force`` too."""

    colour: Sequence[int]
    label: str
    reference: tuple[np.ndarray, np.ndarray] | None = None
    reference_label: str = "reference"


def rail_quantity(kind: str, chunk: Result, mask: np.ndarray) -> np.ndarray:
    """Deflection u, bending moment M = EI ψ′ or shear force Q = GAK (u′ − ψ) on the grid at the rows
    ``mask``, (G, ng). M and Q are the solver's (``Result.rail_moment``, ``rail_shear``: the element's own
    operators, ``solver.analysis.section_forces``), not differences of the sampled profile; signs as docs/model.md
    §2."""
    if kind == "deflection":
        return chunk.rail_u[mask]
    if kind in SECTION_FORCE_COLOURS:
        q = chunk.rail_moment if kind == "moment" else chunk.rail_shear
        if q is None:
            raise ValueError(f"colour_by={kind!r} needs the run's section forces: Simulation.run(section_forces=True)")
        return q[mask]
    raise ValueError(f"colour_by must be one of {', '.join(COLOUR_BY)}, got {kind!r}")


def diverging_rgba(t: np.ndarray) -> np.ndarray:
    """Blue (−1) – grey (0) – red (+1) as packed 0xRRGGBBAA uint32; t clipped to [−1, 1] and
    shown as sign(t)·√|t| so that the small hogging moments away from the wheel stay visible."""
    t = np.clip(t, -1.0, 1.0)
    t = np.sign(t) * np.sqrt(np.abs(t))
    neg, pos = np.clip(-t, 0, 1), np.clip(t, 0, 1)
    grey = np.array([150.0, 150.0, 150.0])
    c = grey + neg[..., None] * (np.array([30.0, 90.0, 255.0]) - grey) + pos[..., None] * (
        np.array([255.0, 40.0, 30.0]) - grey)
    c = c.round().astype(np.uint32)
    return (c[..., 0] << 24) | (c[..., 1] << 16) | (c[..., 2] << 8) | np.uint32(255)


def _interp_columns(x_grid: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Indices and weights so that ``u[:, i0]*(1-w) + u[:, i1]*w`` interpolates rows of u at x."""
    i1 = np.clip(np.searchsorted(x_grid, x), 1, len(x_grid) - 1) if len(x_grid) > 1 else np.zeros(len(x), int)
    i0 = np.maximum(i1 - 1, 0)
    span = x_grid[i1] - x_grid[i0]
    w = np.where(span > 0, (x - x_grid[i0]) / np.where(span > 0, span, 1.0), 0.0)
    return i0, i1, np.clip(w, 0.0, 1.0)


class RunLogger:
    """Logs one run into ``rec`` under ``paths``; pass :meth:`on_chunk` to ``Simulation.run``.

    Parameters
    ----------
    options : the exaggeration, geometry stride and rail colouring (:class:`LogOptions`).
    overlay : one of several runs in one recording (compare, study; :class:`Overlay`): its colour, label and
        reference; :data:`OVERLAY_SPARSE_SERIES` (else :data:`SPARSE_SERIES`), the series its layout shows in
        no view, are logged at the geometry rows only. None: a run alone (per-wheel palette colours).
    """

    def __init__(
        self,
        rec: rr.RecordingStream,
        scenario: Scenario,
        paths: E.Paths | None = None,
        *,
        options: LogOptions = DEFAULT_OPTIONS,
        overlay: Overlay | None = None,
    ) -> None:
        self.rec, self.scenario = rec, scenario
        self.paths = paths or E.Paths()
        self.exaggeration = float(options.exaggeration)
        self.geometry_every = int(options.geometry_every)
        self.colour = tuple(overlay.colour) if overlay is not None else None
        self.label = overlay.label if overlay is not None else None
        self.reference = overlay.reference if overlay is not None else None
        self.reference_label = overlay.reference_label if overlay is not None else "reference"
        self.colour_by = options.colour_by
        #: series logged at the geometry rows only (in no view of the layout)
        self.sparse = frozenset(OVERLAY_SPARSE_SERIES if overlay is not None else SPARSE_SERIES)
        #: series logged as each block's largest and smallest value (:data:`ENVELOPE_SERIES`)
        self.envelope = frozenset(ENVELOPE_SERIES) - self.sparse if self.geometry_every > 1 else frozenset()
        self.colour_scale: float | None = None  #: |value| drawn fully red/blue, fixed on the first chunk
        #: every support rigid (k = ∞): the sleepers stay at rest (u_s ≡ 0), so they and the supports are static
        self.fixed_sleepers = bool(np.all(np.isinf(scenario.track.support_stiffness_array())))
        self.events = EventDetector(scenario.track.sleeper_positions, contact_events=scenario.contact.law == "hertz")
        self.rows_logged = 0
        self.profile_scale = E.profile_m_per_mm(scenario.track.length)
        #: lengths of the rail pieces along x_grid (None: one continuous rail); a jointed track sets two
        self.rail_pieces: tuple[int, ...] | None = None
        self._static_done = False

    # -- static scene ----------------------------------------------------------------------------------
    def _who(self, n: int) -> list[str]:
        """Series name prefixes: "wheel 0"; comparison: "tim7-e3" ("tim7-e3 wheel 1" if several wheels)."""
        return [" ".join(filter(None, [self.label, f"wheel {i}" if n > 1 or not self.label else ""])) for i in range(n)]

    def _series_style(self, name: str, n: int, sleeper_x: np.ndarray | None = None) -> rr.SeriesLines:
        """Names with units ("wheel 0: contact force [kN]", "railpad 7 at x = 4.35 m [kN]"), the quantity's
        colour (a comparison run's colour instead), shades of it for several wheels or sleepers, min/max
        aggregation."""
        _, _, unit, per, quantity = E.SERIES[name]
        base = self.colour or E.SERIES_COLOUR[name]
        k = self.geometry_every
        every = f", 1 row in {k}" if name in self.sparse and k > 1 else ""  # (not every recorded row)
        if name in self.envelope:
            every = f", max and min of each {k} rows"
        if per == "wheel":
            names = [f"{w}: {quantity}{every} [{unit}]" for w in self._who(n)]
        else:
            xs = sleeper_x if sleeper_x is not None else np.full(n, np.nan)
            names = [f"{quantity} {j} at x = {x:.2f} m{every} [{unit}]" for j, x in zip(range(n), xs, strict=True)]
        colours = [shade(base, i, n) for i in range(n)]
        return rr.SeriesLines(names=names, colors=colours, widths=1.5 if per == "wheel" else 1.0,
                              aggregation_policy=E.AGGREGATION)

    def log_static(self, x_grid: np.ndarray, sleeper_x: np.ndarray) -> None:
        rec, P, sc, e = self.rec, self.paths, self.scenario, self.exaggeration
        nw, ns = sc.wheels.n, len(sleeper_x)
        rec.log(P.root, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        cuts = np.cumsum(self.rail_pieces)[:-1] if self.rail_pieces else []
        rec.log(P.rail_undeformed, rr.LineStrips3D([np.c_[x, 0 * x, 0 * x] for x in np.split(x_grid, cuts)],
                                                   colors=[E.GREY], radii=E.RAIL_RADIUS * 0.4), static=True)
        # static components shadow temporal ones in Rerun: no static colour when colours change per step
        rec.log(P.rail, rr.LineStrips3D.from_fields(colors=[E.RAIL] if self.colour_by == "none" else None,
                                                    radii=E.RAIL_RADIUS), static=True)
        rec.log(P.sleepers, rr.Boxes3D(half_sizes=[E.SLEEPER_HALF] * ns, centers=np.c_[
            sleeper_x, 0 * sleeper_x, np.full(ns, E.SLEEPER_Z)], colors=[E.SLEEPER], fill_mode="solid"),
            static=True)
        rec.log(P.railpads, rr.LineStrips3D.from_fields(colors=[E.PAD], radii=0.008), static=True)
        if self.fixed_sleepers:  # rigid supports: the sleepers and their supports never move, logged once
            half_z = E.SLEEPER_HALF[2]
            rest = _springs(np.asarray(sleeper_x, float), np.full((1, ns), E.SLEEPER_Z - half_z),
                            np.full((1, ns), E.GROUND_Z))
            rec.log(P.supports, rr.LineStrips3D(rest, colors=[E.SUPPORT], radii=0.008), static=True)
        else:
            rec.log(P.supports, rr.LineStrips3D.from_fields(colors=[E.SUPPORT], radii=0.008), static=True)
        L = float(x_grid[-1] - x_grid[0]) if len(x_grid) else sc.track.length
        rec.log(P.ground, rr.Boxes3D(half_sizes=[[L / 2 + 0.3, 0.8, 0.02]],
                                     centers=[[float(x_grid[0]) + L / 2, 0.0, E.GROUND_Z - 0.02]],
                                     colors=[E.GROUND], fill_mode="solid"), static=True)
        rec.log(P.exaggeration_label, rr.Points3D([[float(x_grid[0]) + L / 2, 0.0, 1.0]], radii=0.001,
                                                  labels=[f"vertical displacements × {e:g}"], show_labels=True),
                static=True)
        for i in range(nw):
            rec.log(P.wheel_body(i), rr.Cylinders3D(
                lengths=[E.WHEEL_WIDTH], radii=[E.WHEEL_RADIUS], centers=[[0.0, 0.0, 0.0]],
                rotation_axis_angles=[rr.RotationAxisAngle(axis=[1, 0, 0], degrees=90)],
                colors=[self.colour or E.WHEEL], fill_mode="solid"), static=True)
            rec.log(P.contact_point(i), rr.Points3D.from_fields(colors=[E.CONTACT], radii=0.035), static=True)
            # what the following camera frames: invisible corners of a box 4 m long around the wheel
            rec.log(P.camera_frame(i), rr.Points3D([[-2.0, -0.6, -0.9], [2.0, 0.6, 0.9]], radii=0.001,
                                                   colors=[[0, 0, 0, 0]]), static=True)
            rec.log(P.force_arrow(i), rr.Arrows3D.from_fields(colors=[C.CONTACT_FORCE], radii=0.025,
                                                              show_labels=True), static=True)
        for name, spec in E.SERIES.items():
            rec.log(P.series(name), self._series_style(name, nw if spec[3] == "wheel" else ns, sleeper_x),
                    static=True)
        if self.reference is not None:
            names = [f"{self.label or 'run'} − {self.reference_label}" + (f" wheel {i}" if nw > 1 else "") + " [kN]"
                     for i in range(nw)]
            rec.log(P.diff_contact_force, rr.SeriesLines(
                names=names, colors=[shade(self.colour or C.DIFFERENCE, i, nw) for i in range(nw)], widths=1.5,
                aggregation_policy=E.AGGREGATION), static=True)
        self._log_static_extras(sleeper_x)
        rec.log(P.profile_rail, rr.LineStrips2D.from_fields(colors=[self.colour or E.RAIL], radii=0.02), static=True)
        rec.log(P.profile_sleepers, rr.Points2D(np.c_[sleeper_x, np.zeros(ns)], colors=[E.SLEEPER], radii=0.04),
                static=True)
        rec.log(P.profile_wheels, rr.Points2D.from_fields(colors=[E.WHEEL], radii=0.06), static=True)
        self._sx = np.asarray(sleeper_x, dtype=float)
        self._interp = _interp_columns(np.asarray(x_grid, dtype=float), self._sx)
        self.vehicle_view = VehicleView(rec, sc, P.prefix, e)
        self.vehicle_view.log_static(x_grid)
        self._static_done = True

    def _log_static_extras(self, sleeper_x: np.ndarray) -> None:
        """Reference lines (the static wheel load, 0 kN; 0 mm), the peak marker's style, the bar views' colours."""
        rec, P, sc = self.rec, self.paths, self.scenario
        w = sc.wheels
        loads = sorted({float(v) for v in static_wheel_loads(sc)})  # W = m_b g + P_b, or the vehicle's share
        what = "the vehicle's share" if sc.vehicles else "m g + P"
        names = [f"static wheel load W = {what} = {to_kn(v):.1f} kN [kN]" for v in loads] + ["no contact, P = 0 [kN]"]
        colours = [C.REFERENCE] * len(loads) + [C.UNDEFORMED]
        rec.log(P.static_load, rr.SeriesLines(names=names, colors=colours, widths=1.0), static=True)
        rec.log(P.at_rest, rr.SeriesLines(names=["at rest, u = 0 [mm]"], colors=[C.UNDEFORMED], widths=1.0,
                                          aggregation_policy=E.AGGREGATION), static=True)
        rec.flush(timeout_sec=0)  # the styles before their values (send_columns passes the batcher: on_chunk)
        x0, T = float(w.positions[0]), sc.n_steps * sc.discretisation.dt
        idx = [rr.TimeColumn("step", sequence=[0, sc.n_steps]), rr.TimeColumn("sim_time", duration=[0.0, T]),
               rr.TimeColumn("wheel_x_mm", sequence=np.rint(to_mm(np.array([x0, x0 + w.speed * T]))).astype(np.int64))]
        self._send_scalars(P.static_load, idx, to_kn(np.array([[*loads, 0.0]] * 2)))
        self._send_scalars(P.at_rest, idx, np.zeros((2, 1)))
        nw = w.n
        rec.log(P.peak, rr.SeriesPoints(names=[f"{who}: peak contact force [kN]" for who in self._who(nw)],
                                        colors=[shade(self.colour or C.CONTACT_FORCE, i, nw) for i in range(nw)],
                                        markers=["diamond"] * nw, marker_sizes=[7.0] * nw), static=True)
        self._log_static_bars(np.asarray(sleeper_x, dtype=float))

    #: the two bar charts: Result field, colour, bar offset from the sleeper [m]
    _BARS = (("pad_force", C.PAD, -0.02), ("support_force", C.SUPPORT, 0.02))

    def _log_static_bars(self, xs: np.ndarray) -> None:
        """The bar charts' fixed parts, once (static): each railpad's bar just before its sleeper, each
        support's just after it (4 cm apart), 6 cm wide, in the quantity's colour; only the values change."""
        B = rr.BarChart  # (rerun 0.41's BarChart.from_fields without values raises: the batches directly)
        for name, colour, dx in self._BARS:
            self.rec.log(self.paths.bars(name), [
                rr.components.TensorDataBatch(xs + dx).described(B.descriptor_abscissa()),
                rr.components.LengthBatch(np.full(len(xs), 0.06, np.float32)).described(B.descriptor_widths()),
                rr.components.ColorBatch([colour]).described(B.descriptor_color())], static=True)

    def _send_bars(self, chunk: Result, mask: np.ndarray, idx: list[rr.TimeColumn]) -> None:
        """Railpad and support forces [kN] at each logged moment (the bar charts against the sleeper position x [m];
        their positions, widths and colours are static, :meth:`_log_static_bars`); ``idx``: the masked rows' times."""
        for name, _, _ in self._BARS:
            self.rec.send_columns(self.paths.bars(name), indexes=idx, columns=[
                tensors_column(to_kn(getattr(chunk, name)[mask]), rr.BarChart.descriptor_values())])

    def _send_force_arrows(self, idx: list, chunk: Result) -> None:
        """The contact force as an arrow down onto the contact point, ARROW_M_PER_KN long per kN, labelled; at
        every recorded row (a peak a few steps wide would fall between the 3D geometry's rows)."""
        e = self.exaggeration
        wx, force = chunk.wheel_x, chunk.contact_force
        z_contact = -e * self._contact_u(chunk, slice(None))
        G, nw = force.shape
        for i in range(nw):
            f_kn = to_kn(force[:, i])
            length = np.maximum(f_kn, 0.0) * E.ARROW_M_PER_KN
            origins = np.c_[wx[:, i], np.full(G, E.FRONT_Y), z_contact[:, i] + length]
            vectors = np.c_[np.zeros(G), np.zeros(G), -length]
            A = rr.Arrows3D
            self.rec.send_columns(self.paths.force_arrow(i), indexes=idx, columns=[
                vectors_column(origins, A.descriptor_origins()), vectors_column(vectors, A.descriptor_vectors()),
                rr.ComponentColumn(A.descriptor_labels(), _ArrowBatch(force_labels(f_kn)))])

    @staticmethod
    def _contact_u(chunk: Result, mask: np.ndarray | slice) -> np.ndarray:
        """u at the contact point (n, nw): the rail under the wheel where there is a normal contact, else the
        wheel's lowest point less the compression (at a rail edge or over a gap no rail point is under it)."""
        ru, wu = chunk.rail_u_under_wheel[mask], chunk.wheel_u[mask]
        delta = chunk.compression[mask]
        delta = np.where(np.isfinite(delta), np.maximum(delta, 0.0), 0.0)
        return np.where(np.isfinite(ru), ru, wu - delta)

    def _log_colour_key(self) -> None:
        """The rail's colour scale in the 3D scene, above wheel 0 (it moves with the wheel, which the camera
        follows): a bar from −full scale to +full scale, its unit and what the signs mean (docs/model.md §2:
        u down; M = EIψ′ < 0 where the rail sags under a load)."""
        unit, scale = COLOUR_BY[self.colour_by]
        full = self.colour_scale * scale
        meaning = {
            "deflection": ("lifted", "pushed down"),
            "moment": ("sagging, under a load", "hogging, between loads"),
            "shear": ("Q < 0", "Q > 0"),
        }[self.colour_by]
        title = {"deflection": "rail deflection u", "moment": "bending moment M = EI ψ′",
                 "shear": "shear force Q = GAK (u′ − ψ)"}[self.colour_by]
        n, half, z = 24, 1.2, 0.75  # relative to the wheel's centre [m]
        xs = np.linspace(-half, half, n + 1)
        seg = np.stack([np.c_[xs[:-1], np.zeros(n), np.full(n, z)], np.c_[xs[1:], np.zeros(n), np.full(n, z)]], axis=1)
        key = f"{self.paths.wheel_body(0)}/colour_key"  # a child of the wheel: it inherits the wheel's transform
        self.rec.log(key, rr.LineStrips3D(seg, colors=diverging_rgba(np.linspace(-1.0, 1.0, n)), radii=0.04),
                     static=True)
        self.rec.log(f"{key}/labels", rr.Points3D(
            [[-half, 0.0, z - 0.12], [0.0, 0.0, z - 0.12], [half, 0.0, z - 0.12], [0.0, 0.0, z + 0.15]],
            radii=0.001, show_labels=True,
            labels=[f"−{full:.3g} {unit} ({meaning[0]})", "0", f"+{full:.3g} {unit} ({meaning[1]})",
                    f"rail colour: {title} [{unit}] (square-root scale)"]), static=True)

    # -- per chunk --------------------------------------------------------------------------------------
    @staticmethod
    def _indexes(chunk: Result, mask: np.ndarray | slice = slice(None)) -> list[rr.TimeColumn]:
        return [
            rr.TimeColumn("step", sequence=chunk.step[mask]),
            rr.TimeColumn("sim_time", duration=chunk.time[mask]),
            rr.TimeColumn("wheel_x_mm", sequence=np.rint(to_mm(chunk.wheel_x[mask, 0])).astype(np.int64)),
        ]

    def _send_scalars(self, path: str, idx: list[rr.TimeColumn], values: np.ndarray) -> None:
        """``values (n, k)``: k series (same as ``rr.Scalars.columns(...).partition``, built directly)."""
        n, k = values.shape
        flat = pa.array(np.ascontiguousarray(values, dtype=np.float64).reshape(-1), type=pa.float64())
        col = rr.ComponentColumn(_SCALARS, _ArrowBatch(flat), lengths=np.full(n, k))
        self.rec.send_columns(path, indexes=idx, columns=[col])

    def _ensure_static(self, chunk: Result) -> None:
        """The static scene, once, on the first chunk, queued to the sinks before any column. ``log`` goes through
        rerun's micro-batcher, ``send_columns`` straight to the sinks: without the flush the first columns reached
        the viewer before the static colours and sizes (the rail drawn in the viewer's fallback colour, with an
        error, until they came). ``flush(timeout_sec=0)`` queues them now and does not wait."""
        if not self._static_done:
            self.log_static(chunk.x_grid, chunk.sleeper_x)
            self.rec.flush(timeout_sec=0)

    def on_chunk(self, chunk: Result) -> None:
        if chunk.n_rows == 0:
            return
        self._ensure_static(chunk)
        _rec, P, _e = self.rec, self.paths, self.exaggeration
        idx = self._indexes(chunk)
        rows = chunk.step // self.scenario.run.output_every
        mask = rows % self.geometry_every == 0
        sparse_idx = self._indexes(chunk, mask) if np.any(mask) else None
        for name, (field, scale, *_) in E.SERIES.items():
            values = getattr(chunk, field) * scale
            values = np.where(np.isfinite(values), values, np.nan)  # absent: NaN
            if name in self.envelope:
                self._send_envelope(P.series(name), chunk, rows, values)
            elif name not in self.sparse:
                self._send_scalars(P.series(name), idx, values)
            elif sparse_idx is not None:  # in no view: at the geometry rows only
                self._send_scalars(P.series(name), sparse_idx, values[mask])
        if self.reference is not None:
            t_ref, f_ref = self.reference
            diff = np.stack([chunk.contact_force[:, i] - np.interp(chunk.time, t_ref, f_ref[:, i])
                             for i in range(chunk.contact_force.shape[1])], axis=1)
            self._send_scalars(P.diff_contact_force, idx, to_kn(diff))
        self.vehicle_view.send_scalars(chunk, idx)
        evs = self.events.feed(chunk)
        if evs:
            self._send_events(evs)
        if np.any(mask):
            self._send_geometry(chunk, mask)
        self._send_force_arrows(idx, chunk)
        self.rows_logged += chunk.n_rows

    def _send_envelope(self, path: str, chunk: Result, rows: np.ndarray, values: np.ndarray) -> None:
        """Each block's maximum at its first row, its minimum at its middle row (:func:`envelope_rows`)."""
        first, middle = envelope_rows(rows, self.geometry_every)
        hi, lo = envelope_values(values, first)
        at = np.stack([first, middle], axis=1).reshape(-1)
        v = np.stack([hi, lo], axis=1).reshape(-1, values.shape[1])
        one = first == middle  # a block of one row: its value once
        keep = ~np.repeat(one, 2) | (np.arange(len(at)) % 2 == 0)
        self._send_scalars(path, self._indexes(chunk, at[keep]), v[keep])

    def _send_geometry(self, chunk: Result, mask: np.ndarray) -> None:
        rec, P, e = self.rec, self.paths, self.exaggeration
        idx = self._indexes(chunk, mask)
        u = chunk.rail_u[mask]  # (G, ng)
        G, ng = u.shape
        x = chunk.x_grid
        ns, nw = len(self._sx), chunk.wheel_x.shape[1]
        strips = np.empty((G, ng, 3), np.float32)  # (the float32 the viewer takes: no copy in strips_column)
        strips[..., 0], strips[..., 1], strips[..., 2] = x, 0.0, -e * u
        if self.colour_by == "none":
            rec.send_columns(P.rail, indexes=idx, columns=[strips_column(strips, pieces=self.rail_pieces)])
        else:
            self._send_coloured_rail(chunk, mask, idx, strips)
        us = chunk.sleeper_u[mask]
        if not self.fixed_sleepers:  # (fixed: the static boxes sit at rest)
            centres = np.empty((G, ns, 3), np.float32)
            centres[..., 0], centres[..., 1], centres[..., 2] = self._sx, 0.0, E.SLEEPER_Z - e * us
            rec.send_columns(P.sleepers, indexes=idx,
                             columns=[vectors_column(centres, rr.Boxes3D.descriptor_centers(), ns)])
        i0, i1, w = self._interp
        u_at_sleeper = u[:, i0] * (1 - w) + u[:, i1] * w
        half_z = E.SLEEPER_HALF[2]
        pads = _springs(self._sx, E.PAD_TOP - e * u_at_sleeper, E.SLEEPER_Z + half_z - e * us)
        rec.send_columns(P.railpads, indexes=idx, columns=[strips_column(pads, ns)])
        if not self.fixed_sleepers:
            sup = _springs(self._sx, E.SLEEPER_Z - half_z - e * us, np.full_like(us, E.GROUND_Z))
            rec.send_columns(P.supports, indexes=idx, columns=[strips_column(sup, ns)])
        wx, wu = chunk.wheel_x[mask], chunk.wheel_u[mask]
        ru = self._contact_u(chunk, mask)
        z_contact = -e * ru
        for i in range(nw):
            rec.send_columns(P.wheel_body(i), indexes=idx, columns=[vectors_column(
                np.c_[wx[:, i], np.zeros(G), E.WHEEL_RADIUS - e * wu[:, i]], rr.Transform3D.descriptor_translation())])
            rec.send_columns(P.contact_point(i), indexes=idx, columns=[vectors_column(
                np.c_[wx[:, i], np.full(G, E.FRONT_Y), z_contact[:, i]], rr.Points3D.descriptor_positions())])
        self._send_bars(chunk, mask, idx)
        prof = np.empty((G, ng, 2), np.float32)
        prof[..., 0], prof[..., 1] = x, to_mm(u) * self.profile_scale
        rec.send_columns(P.profile_rail, indexes=idx, columns=[strips_column(prof, pieces=self.rail_pieces)])
        pw = np.stack([wx, to_mm(ru) * self.profile_scale], axis=-1).reshape(-1, 2)
        rec.send_columns(P.profile_wheels, indexes=idx,
                         columns=[vectors_column(pw, rr.Points2D.descriptor_positions(), nw)])
        self.vehicle_view.send(chunk, mask, idx)

    def _send_coloured_rail(self, chunk: Result, mask: np.ndarray, idx: list, strips: np.ndarray) -> None:
        """The rail as ng−1 two-point segments a row, each coloured by the quantity at its middle."""
        cuts = np.cumsum(self.rail_pieces)[:-1] if self.rail_pieces else []
        q = rail_quantity(self.colour_by, chunk, mask)  # segments bridging a joint gap are dropped
        keep = np.ones(q.shape[1] - 1, dtype=bool)
        keep[np.asarray(cuts, dtype=int) - 1] = False
        mid = 0.5 * (q[:, 1:] + q[:, :-1])[:, keep]
        if self.colour_scale is None:
            peak = float(np.max(np.abs(mid))) if mid.size else 0.0
            self.colour_scale = 1.25 * peak if peak > 0 else 1.0
            unit, scale = COLOUR_BY[self.colour_by]
            send_properties(self.rec, f"{self.paths.prefix.strip('/') + '/' if self.paths.prefix else ''}rail_colour",
                            {"quantity": self.colour_by, "unit": unit, "full_scale": self.colour_scale * scale})
            self._log_colour_key()
        G = strips.shape[0]
        nseg = int(keep.sum())
        seg = np.stack([strips[:, :-1], strips[:, 1:]], axis=2)[:, keep].reshape(G * nseg, 2, 3)
        colours = diverging_rgba(mid / self.colour_scale).reshape(-1)
        col = rr.ComponentColumn(rr.LineStrips3D.descriptor_colors(), _ArrowBatch(pa.array(colours, pa.uint32())),
                                 lengths=np.full(G, nseg))
        self.rec.send_columns(self.paths.rail, indexes=idx, columns=[strips_column(seg, nseg), col])

    def _send_events(self, evs: Sequence) -> None:
        idx = [
            rr.TimeColumn("step", sequence=[ev.step for ev in evs]),
            rr.TimeColumn("sim_time", duration=[ev.time for ev in evs]),
            rr.TimeColumn("wheel_x_mm", sequence=[round(to_mm(ev.wheel_x)) for ev in evs]),
        ]
        self.rec.send_columns(self.paths.events, indexes=idx,
                              columns=rr.TextLog.columns(text=[ev.text for ev in evs], level=[ev.level for ev in evs]))

    def log_text(self, step: int, time: float, wheel_x: float, text: str, level: str = "INFO") -> None:
        from .events import Event

        self._send_events([Event(step, time, wheel_x, text, level)])

    def log_peak(self, res: Result) -> None:
        """Each wheel's largest contact force: a point on the force plot (``P/series/peak``) and an event."""
        sc = self.scenario
        loads = static_wheel_loads(sc)
        nw = res.contact_force.shape[1]
        for i in range(nw):
            if not np.any(np.isfinite(res.contact_force[:, i])):
                continue
            r = int(np.nanargmax(res.contact_force[:, i]))
            f = float(res.contact_force[r, i])
            values = np.full((1, nw), np.nan)
            values[0, i] = to_kn(f)
            step, t, x = int(res.step[r]), float(res.time[r]), float(res.wheel_x[r, 0])
            idx = [rr.TimeColumn("step", sequence=[step]), rr.TimeColumn("sim_time", duration=[t]),
                   rr.TimeColumn("wheel_x_mm", sequence=[round(to_mm(x))])]
            self._send_scalars(self.paths.peak, idx, values)
            ratio = f" ({f / loads[i]:.2f} × the static load)" if loads[i] > 0 else ""
            who = " ".join(filter(None, [self.label, f"wheel {i}"]))
            self.log_text(step, t, x, f"peak: {who} contact force {to_kn(f):.2f} kN{ratio} at x = "
                          f"{float(res.wheel_x[r, i]):.3f} m, t = {t:.4f} s")

    def start(self) -> None:
        sc = self.scenario
        d = sc.discretisation
        self.log_text(0, 0.0, sc.wheels.positions[0],
                      f"start: {sc.name}, {d.element} {d.elements_per_span}/span, dt = {d.dt:.4g} s, "
                      f"{to_kmh(sc.wheels.speed):g} km/h, {sc.n_steps} steps")

    def finish(self, res: Result) -> None:
        """Log the peak (a marker on the force plot and an event) and the end-of-run event."""
        if res.n_rows == 0:
            return
        self.log_peak(res)
        level = {"finished": "INFO", "cancelled": "WARN"}.get(res.status, "ERROR")
        text = f"run {res.status}" + (f": {res.message}" if res.message else "")
        self.log_text(int(res.step[-1]), float(res.time[-1]), float(res.wheel_x[-1, 0]), text, level)

