"""Running a scenario: recording, streaming to observers, cancellation.

``Simulation(scenario).run()`` returns a :class:`Result`, for a continuous track
(:class:`~solver.params.Scenario`) or a jointed one (:class:`~solver.joint.JointScenario`)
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
same loop interpreted (``solver/stepper.py``).
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable, Iterator
from typing import Protocol

import numpy as np

from .edge_reach import edge_table_reach_warnings
from .model import HatRows, TrackModel
from .plausibility import plausibility_warnings, scenario_warnings
from .resolution import resolution_warnings
from .result import OPTIONAL_ROW_FIELDS, ROW_FIELDS, Result
from .scenario import ScenarioLike, check_scenario
from .stepper import ENGINES, Chunk, Stepper, StepState, chunk_states, max_compression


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
    ) -> Result:
        """Run to the end (or until ``cancel``); the recorded rows as a :class:`Result`.

        ``profile_every`` samples the rail (and bar) profile on the grid at every k-th recorded row
        only (NaN between; :func:`write_rows`): the recorder passes its geometry rate.

        ``keep`` is what the returned Result holds: ``"all"`` (every row of every history, the
        default without ``on_chunk``) or ``"wheels"`` (the per-wheel histories only, the default
        with ``on_chunk``, which sees every field chunk by chunk). Memory is then bounded by
        ``chunk_rows`` rows, not by the step count. A run whose kept rows would not fit in the
        memory available is refused before it starts (:class:`OutputTooLarge`).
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
        sink = RowSink(m, allocate(self.scenario, m, n_rows, fields=keep == "all"),
                       lambda: allocate(self.scenario, m, block, fields=fields), block, on_chunk, profile_every)
        st = self.stepper()
        sink.write(st.snapshot(keep_state=fields))

        def advance(k: int) -> Exception | None:
            ch = st.advance(k, every=every, keep_states=fields, state_every=profile_every)
            sink.write(ch)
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
        res.extra["warnings"] = run_warnings(self.scenario, res)
        return res


KEEP = ("all", "wheels")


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
def allocate(scenario: ScenarioLike, m: TrackModel, n_rows: int, fields: bool = True) -> Result:
    """An empty :class:`Result` of ``n_rows`` rows for ``m``'s outputs (``fields=False``: the
    per-wheel histories only)."""
    res = Result.allocate(m.base, m.grid, m.base.track.sleeper_positions.copy(), n_rows, fields=fields)
    if m.joint is not None:
        res.rail_contact_force = np.zeros((n_rows, len(m.wheel_x0), len(m.rails)))
        res.bar_x = m.bar_grid
        res.bar_u = np.zeros((n_rows if fields else 0, len(m.bar_grid)))
        res.extra["joint"] = dataclasses.asdict(m.joint) | {"centre": m.centre}
    if m.fleet.n_bodies:
        res.body_u = np.zeros((n_rows, m.fleet.n_bodies))
    return res


def write_rows(m: TrackModel, res: Result, row: int, ch: Chunk, profile_every: int = 1) -> int:
    """Write a chunk's rows into ``res`` from ``row`` on; returns the next row.

    The rail and bar profiles on the grid (``rail_u``, ``rail_psi``, ``bar_u``) are sampled only on
    recorded rows r with r % ``profile_every`` == 0 and are NaN (absent) on the others: sampling
    the grid is the costliest output, and the views draw it at their own rate."""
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
    res.sleeper_u[sl], res.pad_force[sl], res.support_force[sl] = m.sleeper_outputs_observed(r.obs, r.obs_prev)
    sel = slice(None) if profile_every == 1 else np.nonzero((r.step // m.base.run.output_every) % profile_every == 0)[0]
    rail = np.broadcast_to(np.arange(r.force.shape[1]) % nr, r.force.shape)[sel]
    hats = HatRows(rail, r.hat_amplitude[sel], r.seg_start[sel], r.seg_length[sel], r.x_c[sel])
    profiles = [res.rail_u[sl], res.rail_psi[sl]] + ([res.bar_u[sl]] if res.bar_u is not None else [])
    if profile_every > 1:
        for a in profiles:
            a[:] = np.nan
    profiles[0][sel], profiles[1][sel] = m.rail_profile(r.y[sel], hats)
    if res.bar_u is not None:
        profiles[2][sel] = m.bar_profile(r.y[sel])
    return row + nr_rows


class RowSink:
    """Where recorded rows go: blocks of ``size`` rows, each handed to ``on_chunk`` when full.

    With every history kept, a block is a view of ``kept`` itself (no copy); otherwise each block
    is a new buffer (``fresh()``), so a chunk an observer holds on to is never overwritten, and
    only its per-wheel histories are copied into ``kept``.
    """

    def __init__(self, m: TrackModel, kept: Result, fresh: Callable[[], Result], size: int,
                 on_chunk: Callable[[Result], object] | None, profile_every: int = 1) -> None:
        self.m, self.kept, self.fresh, self.size, self.on_chunk = m, kept, fresh, size, on_chunk
        self.profile_every = profile_every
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

    def write(self, ch: Chunk) -> None:
        self.pending = write_rows(self.m, self.block, self.pending, ch, self.profile_every)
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
