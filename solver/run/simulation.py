"""Running a scenario: recording, streaming to observers, cancellation.

``Simulation(scenario).run()`` returns a :class:`Result`, for a continuous track
(:class:`~solver.model.params.Scenario`) or a jointed one (:class:`~solver.joint.JointScenario`)
alike. Observers watch a run while it computes in two ways, neither of which drives the solver:

* ``run(on_chunk=f, chunk_rows=k)`` calls ``f(chunk)`` with each block of k recorded rows
  (a :class:`Result` view) — for columnar logging;
* ``for state in Simulation(sc).iter_steps(): ...`` yields every step's
  :class:`StepState` — break out of the loop to stop.

``cancel`` is any object with ``is_set()`` (e.g. ``threading.Event``); it is checked between
kernel calls (every few milliseconds). A cancelled run returns the rows recorded so far with
``status == "cancelled"``; a solver failure (contact iteration not converging, non-finite
state) returns ``status == "failed"`` and a message.

``engine="fast"`` (the default) runs the compiled step loop; ``engine="reference"`` runs the
same loop interpreted (``solver/run/stepper.py``).
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable, Iterator
from typing import Protocol

import numpy as np

from ..analysis.edge_reach import edge_table_reach_warnings
from ..analysis.plausibility import plausibility_warnings, scenario_warnings
from ..analysis.resolution import resolution_warnings
from ..analysis.section_forces import rail_section_forces
from ..model.scenario import ScenarioLike, check_scenario
from ..model.track_model import HatRows, TrackModel
from ..step.rows import Rows
from .result import OPTIONAL_ROW_FIELDS, ROW_FIELDS, Result
from .stepper import ENGINES, Chunk, FieldRows, Stepper, StepState, chunk_states, max_compression


class CancelToken(Protocol):
    def is_set(self) -> bool: ...


class Simulation:
    """One run of ``scenario`` (the model is assembled, factorised and started on construction,
    so a start that cannot be built fails before any output)."""

    def __init__(self, scenario: ScenarioLike, engine: str = "fast") -> None:
        check_scenario(scenario)
        if engine not in ENGINES:
            raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
        self.scenario = scenario
        self.model = TrackModel(scenario)
        self.engine = engine
        self._start: Stepper | None = Stepper(self.model, engine=engine)

    @property
    def n_steps(self) -> int:
        return self.scenario.n_steps

    def stepper(self) -> Stepper:
        """A stepper at the start state (the one built on construction, once)."""
        st, self._start = self._start or Stepper(self.model, engine=self.engine), None
        return st

    def iter_steps(self) -> Iterator[StepState]:
        """Every step's state, step 0 (the start) first."""
        st = self.stepper()
        yield st.state
        block = 16
        while st.status == "running":
            ch = st.advance(block)
            yield from chunk_states(self.model, ch)
            if ch.error is not None:
                raise ch.error
            block = min(2 * block, 1024)

    def check(self, *, streamed: bool = False, chunk_rows: int = 256, keep: str | None = None) -> str:
        """Check that :meth:`run`'s outputs fit in memory (:class:`OutputTooLarge` if not, a
        ``ValueError`` naming a bad argument); returns ``keep``. Call it before opening output
        files, so that a refused run writes nothing."""
        keep = _check_run_arguments(None, chunk_rows, None, keep, streamed)
        check_memory(self.scenario, self.model, keep, streamed, chunk_rows)
        return keep

    def run(
        self,
        *,
        on_chunk: Callable[[Result], object] | None = None,
        chunk_rows: int = 256,
        cancel: CancelToken | None = None,
        keep: str | None = None,
        profile_every: int = 1,
        section_forces: bool = False,
    ) -> Result:
        """Run to the end (or until ``cancel``); the recorded rows as a :class:`Result`.

        ``profile_every`` samples the rail (and bar) profile on the grid at every k-th recorded row
        only (NaN between; :func:`write_rows`): the recorder passes its geometry rate.
        ``section_forces`` also records the rail's bending moment and shear force on the grid
        (``Result.rail_moment``, ``rail_shear``) on the same rows, from the recorded states through
        the element's operators (:mod:`solver.analysis.section_forces`); it copies the state on those rows.

        ``keep`` is what the returned Result holds: ``"all"`` (every row of every history, the
        default without ``on_chunk``) or ``"wheels"`` (the per-wheel histories only, the default
        with ``on_chunk``, which sees every field chunk by chunk). Memory is then bounded by
        ``chunk_rows`` rows, not by the step count. A run whose kept rows would not fit in the
        memory available is refused before it starts (:class:`OutputTooLarge`).

        What the rows cost: the step loop computes every field of a row itself and writes it into
        the Result's arrays. ``keep="wheels"`` (no field recorded) costs about the stepping alone;
        ``keep="all"`` with every step recorded and ``profile_every=1`` (the defaults) adds the grid
        profiles (two values per grid point, ``run.grid_points_per_span`` points per span) and the
        sleeper outputs (three per sleeper) to every step: measured 1.4–1.9× the stepping alone at 8
        points per span on the Table 2 track (``benchmarks/bench.py``, full rows; docs/verification.md),
        and 16 bytes per grid point and 24 per sleeper of memory a row. The profile's share falls as
        1/``profile_every`` and the whole row's as 1/``run.output_every``. When a row would cost more
        than the steps themselves (:func:`row_cost`), ``extra["warnings"]`` says so and what to change.
        """
        _check_run_arguments(on_chunk, chunk_rows, cancel, keep, on_chunk is not None)
        if isinstance(profile_every, bool) or not isinstance(profile_every, int | np.integer) or profile_every < 1:
            raise ValueError(f"profile_every must be an integer >= 1, got {profile_every!r}")
        keep = self.check(streamed=on_chunk is not None, chunk_rows=chunk_rows, keep=keep)
        t0 = time.perf_counter()
        m = self.model
        every = m.base.run.output_every
        n_rows = self.n_steps // every + 1
        block = buffer_rows(m, n_rows, on_chunk is not None, chunk_rows)
        fields = keep == "all" or on_chunk is not None  # else nobody sees the fields: no states recorded
        forces = bool(section_forces) and fields
        sink = RowSink(m, allocate(self.scenario, m, n_rows, fields=keep == "all", forces=forces),
                       lambda: allocate(self.scenario, m, block, fields=fields, forces=forces), block, on_chunk)
        st = self.stepper()
        sink.write(st.snapshot(keep_state=forces, fields=sink.field_rows() or False), fields_written=True)

        def advance(k: int) -> Exception | None:
            # the step loop writes the fields straight into the sink's block (``rows.record``);
            # ``field_rows()`` is None (no fields recorded) when nobody sees them
            ch = st.advance(k, every=every, keep_states=forces, state_every=profile_every,
                            fields=sink.field_rows() or False)
            sink.write(ch, fields_written=True)
            return ch.error

        n = m.n_dof
        res = record_chunked(
            sink, self.n_steps, every, lambda: st.step_index, advance,
            max_rows=max(1, Stepper.BUFFER_VALUES // max(n, 1)), max_steps=max(1, 2_000_000 // max(n, 1)),
            cancel=cancel,
        )
        res.elapsed = time.perf_counter() - t0
        res.extra["newton_iterations"] = st.newton_iterations
        res.extra["contact_changes"] = st.contact_changes
        res.extra["lifts"] = st.lifts  # wheels that lost contact, and the steps taken as sub-steps around them
        res.extra["sub_stepped"] = st.sub_stepped
        res.extra["warnings"] = run_warnings(self.scenario, res)
        if fields:
            res.extra["warnings"] += row_cost_warnings(m, profile_every)
        return res


KEEP = ("all", "wheels")


def row_cost(m: TrackModel, profile_every: int = 1) -> float:
    """The work of recording every field of a row over that of a step, by operation count (multiply-adds
    and values written): a row samples the grid profiles (the nonzeros of the samplers' rows, on every
    ``profile_every``-th row) and observes O y and O y_prev for the sleeper outputs; a step passes
    twice over the step matrix's band factor and once over K's band (n (2h + 1) each), which bound
    its time. It counts arithmetic, not the first touch of the memory the kept rows fill, so it is
    low: ``benchmarks/bench.py`` (full rows) prints it beside the measured cost, which was 3–10× the
    estimate on the Table 2 track (0.24 against 0.78 at 101 sleepers, 1 element a span). A run it
    warns about is one whose rows dominate its time."""
    smp = [*m.samplers, *([m.bar_sampler] if m.bar_sampler is not None else [])]
    profile = sum(s.su.nnz + s.spsi.nnz + 2 * s.su.shape[0] for s in smp)
    ns = len(m.base.track.sleeper_positions)
    row = profile / profile_every + 2 * m.observation.nnz + 3 * ns
    step = 3 * m.n_dof * (2 * m.step_factor.bandwidth + 1)
    return row / step


def row_cost_warnings(m: TrackModel, profile_every: int) -> list[str]:
    """A note when recording every field of every row would cost more than the steps themselves
    (:func:`row_cost` over ``run.output_every`` > 1)."""
    every = m.base.run.output_every
    r = row_cost(m, profile_every) / every
    if r <= 1.0:
        return []
    return [f"recording: every field of every recorded row costs about {r:.1g}x the steps themselves (an operation "
            f"count: the profile on {len(m.grid)} grid points every {profile_every} row(s), one row every {every} "
            "step(s)); run(keep='wheels') keeps only the per-wheel histories, run(profile_every=k) samples the "
            "profile on every k-th row, run.output_every records fewer rows"]


class OutputTooLarge(ValueError):
    """The rows a run would keep do not fit in the memory available."""


def _check_run_arguments(on_chunk: object, chunk_rows: object, cancel: object, keep: object, streamed: bool) -> str:
    if on_chunk is not None and not callable(on_chunk):
        raise TypeError(f"on_chunk must be a callable taking a Result chunk, got {type(on_chunk).__name__}")
    if isinstance(chunk_rows, bool) or not isinstance(chunk_rows, int | np.integer) or chunk_rows < 1:
        raise ValueError(f"chunk_rows must be an integer >= 1, got {chunk_rows!r}")
    if cancel is not None and not callable(getattr(cancel, "is_set", None)):
        raise TypeError(f"cancel must have an is_set() method (e.g. threading.Event), got {type(cancel).__name__}")
    if keep is None:
        return "wheels" if streamed else "all"
    if keep not in KEEP:
        raise ValueError(f"keep must be one of {', '.join(KEEP)}, got {keep!r}")
    return str(keep)


def available_memory() -> int:
    """Bytes of memory available to a new allocation (Linux ``MemAvailable``; else free pages)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not Linux
        return 1 << 62


#: the share of the available memory a run may plan to fill
MEMORY_SHARE = 0.8


def row_bytes(m: TrackModel) -> tuple[int, int]:
    """Bytes of one recorded row: (per-wheel histories, field histories)."""
    nw, nr = len(m.wheel_x0), len(m.rails)
    wheels = 8 * (2 + 5 * nw + (nw * nr if m.joint is not None else 0))
    fields = 8 * (3 * len(m.base.track.sleeper_positions) + 2 * len(m.grid) + (len(m.bar_grid) if m.joint else 0))
    return wheels, fields


#: rows buffered between kernel calls when nobody streams the chunks: at most this many bytes
UNSTREAMED_BUFFER_BYTES = 64 << 20


def buffer_rows(m: TrackModel, n_rows: int, streamed: bool, chunk_rows: int) -> int:
    """Rows recorded between two hand-overs: ``chunk_rows`` for an observer, else what fits in
    :data:`UNSTREAMED_BUFFER_BYTES`."""
    if streamed:
        return min(chunk_rows, n_rows)
    return min(n_rows, max(1, UNSTREAMED_BUFFER_BYTES // sum(row_bytes(m))))


def memory_estimate(scenario: ScenarioLike, m: TrackModel, keep: str, streamed: bool = False,
                    chunk_rows: int = 256) -> int:
    """Bytes a run will hold: the kept rows, the row buffer and the stepper's state buffer."""
    n_rows = scenario.n_steps // m.base.run.output_every + 1
    wheels, fields = row_bytes(m)
    kept = n_rows * (wheels + (fields if keep == "all" else 0))
    buffer = buffer_rows(m, n_rows, streamed, chunk_rows) * (wheels + fields)
    return kept + buffer + 3 * 8 * Stepper.BUFFER_VALUES


def check_memory(scenario: ScenarioLike, m: TrackModel, keep: str, streamed: bool = False,
                 chunk_rows: int = 256) -> None:
    """:class:`OutputTooLarge`, with the estimate and what to change, if the run will not fit."""
    need, have = memory_estimate(scenario, m, keep, streamed, chunk_rows), available_memory()
    if need <= MEMORY_SHARE * have:
        return
    every = m.base.run.output_every
    wheels, fields = row_bytes(m)
    per_row = wheels + (fields if keep == "all" else 0)
    raise OutputTooLarge(
        f"run: the recorded outputs would need {need / 1e9:.3g} GB of memory "
        f"({scenario.n_steps // every + 1} rows of {per_row / 1e3:.3g} kB), more than the "
        f"{MEMORY_SHARE * have / 1e9:.3g} GB available: record fewer rows (run.output_every, --output-every), "
        "a shorter run (run.duration, --duration) or a coarser time step (discretisation.dt, --dt)"
    )


def run_warnings(scenario: ScenarioLike, res: Result) -> list[str]:
    """The unit-slip warnings on the inputs, the discretisation's resolution, the plausibility
    warnings on the result, and at a joint the edge table's reach warnings."""
    out = scenario_warnings(scenario) + resolution_warnings(scenario) + plausibility_warnings(res, scenario)
    if scenario.joint is not None:
        out = edge_table_reach_warnings(scenario, res) + out
    return out


def simulate(scenario: ScenarioLike, engine: str = "fast", **kwargs: object) -> Result:
    """Shorthand for ``Simulation(scenario, engine).run(**kwargs)``."""
    return Simulation(scenario, engine).run(**kwargs)  # type: ignore[arg-type]


# ---------------------------------------------------------------------- recording
def allocate(scenario: ScenarioLike, m: TrackModel, n_rows: int, fields: bool = True, forces: bool = False) -> Result:
    """An empty :class:`Result` of ``n_rows`` rows for ``m``'s outputs (``fields=False``: the
    per-wheel histories only; ``forces``: with the rail's section forces, ``Simulation.run(section_forces=True)``)."""
    res = Result.allocate(m.base, m.grid, m.base.track.sleeper_positions.copy(), n_rows, fields=fields)
    if m.joint is not None:
        res.rail_contact_force = np.zeros((n_rows, len(m.wheel_x0), len(m.rails)))
        res.bar_x = m.bar_grid
        res.bar_u = np.zeros((n_rows if fields else 0, len(m.bar_grid)))
        res.extra["joint"] = dataclasses.asdict(m.joint) | {"centre": m.centre}
    if m.fleet.n_bodies:
        res.body_u = np.zeros((n_rows, m.fleet.n_bodies))
    if forces:
        res.rail_moment, res.rail_shear = (np.zeros((n_rows if fields else 0, len(m.grid))) for _ in range(2))
    return res


def write_rows(m: TrackModel, res: Result, row: int, ch: Chunk, fields_written: bool = False) -> int:
    """Write a chunk's rows into ``res`` from ``row`` on; returns the next row.

    The step loop computes every field of a row (``rows.record``: the sleeper outputs, and the
    rail and bar profiles on the grid, ``rail_u``, ``rail_psi``, ``bar_u``, on the rows the stepper
    was asked for, NaN on the others); ``fields_written``: it wrote them into ``res`` itself (the
    chunk's field arrays are ``res``'s rows), else they are copied from the chunk."""
    nr_rows = ch.n_rows
    if nr_rows == 0:
        return row
    sl = slice(row, row + nr_rows)
    r = ch.rows
    nw, nr = len(m.wheel_x0), len(m.rails)
    res.step[sl] = r.step
    res.time[sl] = r.step * m.dt
    res.wheel_x[sl] = ch.wheel_x
    force = r.force.reshape(nr_rows, nw, nr)
    res.contact_force[sl] = force.sum(axis=2)
    res.compression[sl] = max_compression(r.delta.reshape(nr_rows, nw, nr))
    res.wheel_u[sl] = r.wheel_u
    res.rail_u_under_wheel[sl] = r.rail_u_under_wheel
    if res.rail_contact_force is not None:
        res.rail_contact_force[sl] = force
    if res.body_u is not None:
        res.body_u[sl] = r.body_u
    if len(res.rail_u) == 0:  # the per-wheel histories only (``allocate(fields=False)``): no states needed
        return row + nr_rows
    if not fields_written:
        if len(r.rail_u) != nr_rows:
            raise ValueError("write_rows: the chunk has no field histories (Stepper.advance(fields=True))")
        for name in FieldRows._fields:
            dest = getattr(res, name)
            if dest is not None:
                dest[sl] = getattr(r, name)
    if res.rail_moment is not None:
        res.rail_moment[sl], res.rail_shear[sl] = recorded_section_forces(m, r)
    return row + nr_rows


def recorded_section_forces(m: TrackModel, r: Rows) -> tuple[np.ndarray, np.ndarray]:
    """The rail's bending moment and shear force on the grid
    (:func:`~solver.analysis.section_forces.rail_section_forces`)
    of recorded rows whose states were kept (``Stepper.advance(keep_states=True)``: the rows whose step is a
    multiple of ``state_steps``); NaN on the other rows (absent, not 0)."""
    moment, shear = (np.full((len(r.step), len(m.grid)), np.nan) for _ in range(2))
    full = np.nonzero(r.step % r.state_steps == 0)[0] if len(r.y) else np.empty(0, dtype=int)
    if full.size:
        nr = len(m.rails)
        rail = np.broadcast_to(np.arange(r.force.shape[1]) % nr, r.force.shape)[full]
        hats = HatRows(rail, r.hat_amplitude[full], r.seg_start[full], r.seg_length[full], r.x_c[full])
        moment[full], shear[full] = rail_section_forces(m, r.y[full], hats)
    return moment, shear


class RowSink:
    """Where recorded rows go: blocks of ``size`` rows, each handed to ``on_chunk`` when full.

    With every history kept, a block is a view of ``kept`` itself (no copy); otherwise each block
    is a new buffer (``fresh()``), so a chunk an observer holds on to is never overwritten, and
    only its per-wheel histories are copied into ``kept``.
    """

    def __init__(self, m: TrackModel, kept: Result, fresh: Callable[[], Result], size: int,
                 on_chunk: Callable[[Result], object] | None) -> None:
        self.m, self.kept, self.fresh, self.size, self.on_chunk = m, kept, fresh, size, on_chunk
        self.total = 0  #: rows handed on
        self.pending = 0  #: rows in the current block
        self._next_block()

    def _next_block(self) -> None:
        if self.kept.has_fields:
            self.block = self.kept.rows(self.total, self.total + self.size)
        else:
            self.block = self.fresh()

    @property
    def room(self) -> int:
        return len(self.block.step) - self.pending

    def field_rows(self) -> FieldRows | None:
        """Views of the current block's field histories from its first free row (for the step loop to
        write into: ``Stepper.advance(fields=...)``); None if the block keeps no fields."""
        b, k = self.block, self.pending
        if len(b.rail_u) == 0:
            return None
        bar = b.bar_u[k:] if b.bar_u is not None else np.empty((self.room, 0))
        return FieldRows(b.sleeper_u[k:], b.pad_force[k:], b.support_force[k:], b.rail_u[k:], b.rail_psi[k:], bar)

    def write(self, ch: Chunk, fields_written: bool = False) -> None:
        """Take a chunk's rows (``fields_written``: its fields are in the block already, from :meth:`field_rows`)."""
        self.pending = write_rows(self.m, self.block, self.pending, ch, fields_written)
        if self.room <= 0:
            self.flush()

    def flush(self) -> None:
        k = self.pending
        if k == 0:
            return
        chunk = self.block.rows(0, k)
        if not self.kept.has_fields:
            sl = slice(self.total, self.total + k)
            for name in (*ROW_FIELDS, *OPTIONAL_ROW_FIELDS):
                arr = getattr(self.kept, name)
                if arr is not None and len(arr) == len(self.kept.step):  # a kept (per-wheel) history
                    arr[sl] = getattr(chunk, name)
        if self.on_chunk is not None:
            self.on_chunk(chunk)
        self.total += k
        self.pending = 0
        self._next_block()

    def result(self) -> Result:
        self.flush()
        return self.kept.rows(0, self.total)


def record_chunked(
    sink: RowSink,
    n_steps: int,
    every: int,
    step_index: Callable[[], int],
    advance: Callable[[int], Exception | None],
    *,
    max_rows: int,
    max_steps: int,
    cancel: CancelToken | None,
) -> Result:
    """The recording loop (row 0 already written): ``advance(k)`` takes k steps, writes their
    rows to ``sink`` and returns an error or None; ``cancel`` is checked between calls."""
    status, message = "finished", ""
    while step_index() < n_steps:
        i = step_index()
        if cancel is not None and cancel.is_set():
            status, message = "cancelled", f"cancelled at step {i} of {n_steps}"
            break
        rows = max(1, min(max_rows, sink.room))  # (a full last block: the steps after the last row)
        target = min(n_steps, (i // every + rows) * every, i + max_steps)
        err = advance(target - i)
        if err is not None:
            status, message = "failed", str(err)
            break
    res = sink.result()
    res.status, res.message = status, message
    return res
