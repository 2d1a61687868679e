"""Cases that share one model, run together (docs/model.md §6.2).

A sweep over speeds runs many cases on the same track, mesh and time step: the same matrices,
the same factor of A0. :func:`run_batch` steps such cases together; :func:`groups` sorts a list of
cases into the groups that can be batched. Two cases share a model when they differ only in the
wheels' speed, the run's length (``run.duration``, ``run.end_position``) and the name
(:func:`shared_model`).
"""

from __future__ import annotations

import copy
import dataclasses
import time
from collections.abc import Callable, Sequence

import numpy as np

from ..jit_frame import Frames
from ..model.scenario import ScenarioLike
from ..model.track_model import TrackModel
from ..step import kernel as K
from ..step.batch_kernel import BatchControl, BlockSpan, case_state, run_steps_batch
from ..step.channels import Candidates, CandidateStore, Channels, candidates_at, law_positions, step_end_forces
from ..step.rows import Rows, map_rows
from ..step.step_status import MISS
from ..step.track_arrays import field_widths
from .result import Result
from .simulation import (
    KEEP,
    MEMORY_SHARE,
    CancelToken,
    OutputTooLarge,
    RowSink,
    Simulation,
    allocate,
    available_memory,
    check_scenario,
    memory_estimate,
    run_warnings,
)
from .stepper import Chunk, Stepper, kernel_error

#: what may differ between the cases of one batch
FREE_FIELDS = ("wheels.speed", "run.duration", "run.end_position", "name")
#: cases stepped together at most (more run as further batches on the same model): with the
#: cases sharing one cache of columns, the per-case cost measured by benchmarks/bench_batch.py (64
#: cases) is lowest near 32 on tracks of 359 and 1421 DOFs: 0.64 / 0.86-0.91 floors, against
#: 0.73 / 0.95-0.97 with 16 and 0.68 / 0.90 with 64 (the (n, B) arrays leave the caches)
BATCH_CASES = 32


def _same(a: object, b: object, path: str = "") -> bool:
    """Equality of scenario parts (numpy arrays included), skipping the paths in :data:`FREE_FIELDS`."""
    if path in FREE_FIELDS:
        return True
    if type(a) is not type(b):
        return False
    if isinstance(a, np.ndarray):
        return a.shape == b.shape and bool(np.array_equal(a, b))
    if dataclasses.is_dataclass(a):
        pre = f"{path}." if path else ""
        return all(_same(getattr(a, f.name), getattr(b, f.name), pre + f.name) for f in dataclasses.fields(a))
    if isinstance(a, tuple | list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    return bool(a == b)


def shared_model(a: ScenarioLike, b: ScenarioLike) -> bool:
    """True if cases ``a`` and ``b`` differ only in :data:`FREE_FIELDS` (so they share every matrix)."""
    return _same(a.base, b.base) and _same(a.joint, b.joint)


def groups(scenarios: Sequence[ScenarioLike]) -> list[list[int]]:
    """The indices of ``scenarios`` in groups of cases that share a model, in first-seen order."""
    out: list[list[int]] = []
    for k, sc in enumerate(scenarios):
        check_scenario(sc)
        for g in out:
            if shared_model(scenarios[g[0]], sc):
                g.append(k)
                break
        else:
            out.append([k])
    return out


def run_batch(
    scenarios: Sequence[ScenarioLike],
    *,
    engine: str = "fast",
    keep: str = "wheels",
    cancel: CancelToken | None = None,
    on_done: Callable[[int, Result], object] | None = None,
) -> list[Result]:
    """Run cases that share one model (``ValueError`` if they do not: :func:`groups`) together;
    the :class:`Result` of each, in order, with the histories ``Simulation(sc).run(keep=keep)``
    gives (the same to round-off). ``on_done(k, result)`` is called as case k's result is
    complete; ``cancel`` is checked between blocks of steps. A case that fails stops with its
    message and the others go on. ``engine="reference"`` runs the cases one after another on the
    interpreted loop. ``Result.elapsed`` is the batch's time until the case finished, shared over
    its cases (set before ``on_done`` sees the result)."""
    scenarios = list(scenarios)
    if not scenarios:
        raise ValueError("run_batch: give at least one scenario")
    if keep not in KEEP:
        raise ValueError(f"keep must be one of {', '.join(KEEP)}, got {keep!r}")
    if len(groups(scenarios)) != 1:
        raise ValueError(f"run_batch: the cases must differ only in {', '.join(FREE_FIELDS)}; "
                         "use solver.run.batch.groups() to split them")
    if engine != "fast":
        out = []
        for k, sc in enumerate(scenarios):
            out.append(Simulation(sc, engine).run(keep=keep, cancel=cancel))
            if on_done is not None:
                on_done(k, out[-1])
        return out
    first = TrackModel(scenarios[0])
    models = [first] + [case_model(first, sc) for sc in scenarios[1:]]
    check_memory(scenarios, models, keep)
    out = []
    for start in range(0, len(scenarios), BATCH_CASES):  # a finished chunk frees its arrays
        done = None if on_done is None else (lambda k, r, start=start: on_done(start + k, r))
        batch = Batch(scenarios[start : start + BATCH_CASES], model=first)
        out += batch.run(keep=keep, cancel=cancel, on_done=done)
    return out


def check_memory(scenarios: Sequence[ScenarioLike], models: Sequence[TrackModel], keep: str) -> None:
    """:class:`~solver.run.simulation.OutputTooLarge` if the cases' kept rows together would not fit
    in memory (``Simulation.check`` for a batch)."""
    kept = sum(memory_estimate(sc, m, keep) for sc, m in zip(scenarios, models, strict=True))
    have = available_memory()
    if kept > MEMORY_SHARE * have:
        raise OutputTooLarge(
            f"run_batch: the {len(scenarios)} cases' recorded outputs would need {kept / 1e9:.3g} GB of "
            f"memory, more than the {MEMORY_SHARE * have / 1e9:.3g} GB available: keep fewer histories "
            "(keep='wheels'), record fewer rows (run.output_every) or run fewer cases at once")


def case_model(model: TrackModel, scenario: ScenarioLike) -> TrackModel:
    """``model`` (its matrices and factor shared, not copied) for another case of its batch."""
    m = copy.copy(model)
    m.scenario, m.base = scenario, scenario.base
    return m


def _stack(parts: Sequence[tuple], cls: type, axis: int = 0) -> tuple:
    """The named tuples ``parts`` of one type stacked field by field (a new leading axis, or
    ``axis=-1``: a new last axis)."""
    return cls(*(np.stack(f, axis=axis) for f in zip(*parts, strict=True)))


class Batch:
    """B cases of one model stepped together by ``batch_kernel.run_steps_batch``: each case has its
    own :class:`~solver.run.stepper.Stepper` (start state, counters) whose state arrays are views of
    the batch's stacked ones; the cached columns A0⁻¹ E_s are one cache for all the cases, the
    first stepper's (:meth:`_share_cache`)."""

    def __init__(self, scenarios: Sequence[ScenarioLike], model: TrackModel | None = None) -> None:
        self.scenarios = list(scenarios)
        first = TrackModel(self.scenarios[0]) if model is None else case_model(model, self.scenarios[0])
        self.models = [first] + [case_model(first, sc) for sc in self.scenarios[1:]]
        self.steppers = [Stepper(m) for m in self.models]
        self.track = self.steppers[0].track
        self.starts = [s.snapshot(keep_state=False, fields=True) for s in self.steppers]
        ss = [s.st for s in self.steppers]
        st = K.State(*(np.stack([getattr(x, f) for x in ss], axis=-1 if f in ("y", "w", "y_prev") else 0)
                       for f in K.State._fields))
        self.st = st
        self.ch = _stack([s.ch for s in self.steppers], Channels)
        self.cur = np.arange(len(self.steppers))  #: the cases in the stacked arrays, by column
        self._share_cache()
        self._cand_store = CandidateStore()  #: the blocks' channel data, reused
        for b, s in enumerate(self.steppers):  # the steppers see (and update) the batch's arrays
            s.st = case_state.py_func(st, b)
            s.ch = Channels(*(f[b] for f in self.ch))

    def _share_cache(self) -> None:
        """One cache of columns for all the cases (they share A0): the first stepper's, with as
        many slots as all the cases would hold apart (at most every segment of the track)."""
        owner = self.steppers[0]
        n_seg = len(self.models[0].segment_bounds)
        owner.setup_cache(min(n_seg, owner.n_cache_slots * len(self.steppers)))
        self.cache = owner.cache

    def _load(self, seg: int, busy: np.ndarray, ahead: np.ndarray) -> None:
        owner = self.steppers[0]
        owner.load_segment(seg, busy, ahead)
        self.cache = owner.cache  # (a new array if the windows grew)

    def run(self, *, keep: str = "wheels", cancel: CancelToken | None = None,
            on_done: Callable[[int, Result], object] | None = None) -> list[Result]:
        """Step every case to its end (blocks of steps; a case that is done leaves the batch at
        the end of its block, so that the long cases do not carry the short ones' columns)."""
        self._t0, self._keep = time.perf_counter(), keep
        nb, m0 = len(self.scenarios), self.models[0]
        every = m0.base.run.output_every
        last = np.array([sc.n_steps for sc in self.scenarios], dtype=np.int64)
        sinks = []
        for sc, m, start in zip(self.scenarios, self.models, self.starts, strict=True):
            n_rows = sc.n_steps // every + 1
            size = min(n_rows, 4096)
            sinks.append(RowSink(m, allocate(sc, m, n_rows, fields=keep == "all"),
                                 lambda sc=sc, m=m, size=size: allocate(sc, m, size, fields=False), size, None))
            sinks[-1].write(start)
        n, fields = m0.n_dof, keep == "all"
        field_values = sum(field_widths(m0))  # per row
        step, cur = 0, self.cur
        loop = None
        frames = Frames()  # (the bundles that stay are written once)
        self._results: dict[int, Result] = {}
        stopped = "failed"
        while cur.size:
            if cancel is not None and cancel.is_set():
                stopped = "cancelled"
                break
            b_now = cur.size
            if loop is None or loop.on.size != b_now:  # the cases left after a compaction
                loop = K.make_loop(self.track, n, b_now, self.ch.active.shape[1], self.ch.t_local.shape[2])
            per_step = b_now * self.ch.t_local.shape[1] * self.ch.t_local.shape[2]  # channel data of a step
            block = min(4096, max(1, Stepper.BLOCK_VALUES // per_step))
            if fields:
                block = min(block, Stepper.BUFFER_VALUES // max(1, b_now * field_values) * every)
            block = max(every, block)
            ctl = BatchControl(last[cur].copy(), np.ones(b_now, dtype=np.bool_), np.zeros((b_now, 3)),
                                 np.zeros(b_now, dtype=np.int64), np.zeros(b_now, dtype=np.bool_))
            kk = int(min(block, last[cur].max() - step))
            steps = np.arange(step + 1, step + 1 + kk)
            cand = self._candidates(cur, steps)
            one = self.steppers[0]._rows(int(np.sum(steps % every == 0)), False, every, fields)
            rows = map_rows(one, lambda f, b=b_now: np.repeat(f[None], b, axis=0))
            off = 0
            while off < kk:
                span = BlockSpan(int(off), int(kk - off), int(step), int(every))
                k_done, status, _case, info = run_steps_batch(frames(self.track, cand, self.ch, self.st, self.cache,
                                                                     rows, span, ctl, loop))
                off += k_done
                step += k_done
                if status == MISS:  # the running cases' segments are kept, and what they need next loaded
                    run = ctl.live & (step + 1 <= ctl.last)
                    need = np.concatenate([cand.seg[run, off].ravel(), self.track.edge_seg])
                    ahead = cand.seg[run, off : off + Stepper.LOOK_AHEAD].transpose(1, 0, 2)  # by step
                    self._load(int(info), need[need >= 0], ahead.ravel())
                elif off < kk:  # every case has stopped
                    break
            done = []
            for j, c in enumerate(cur):
                _write(sinks[c], map_rows(rows, lambda v, j=j, r=ctl.n_rows[j]: v[j, :r]), cand.x[j], steps[0])
                if not ctl.live[j] or step >= last[c] or self._flies(int(c)):
                    self._finish(int(c), sinks[c], ctl.fail[j] if not ctl.live[j] else None, on_done)
                    done.append(j)
            if done:
                cur = self._compact(cur, np.setdiff1d(np.arange(b_now), done))
        for c in cur:  # cancelled (or, if the loop ended otherwise, failed)
            self._finish(int(c), sinks[c], None, on_done, stopped)
        self._cand_store = CandidateStore()  # the reused channel data and scratch are let go
        self.steppers[0].release_scratch()
        return [self._results[c] for c in range(nb)]

    def _flies(self, b: int) -> bool:
        """Case b's wheel lost contact, and its scenario takes sub-steps around a landing: it leaves the
        batch at the end of this block and runs alone (:meth:`_finish`)."""
        s = self.steppers[b]
        return s.substeps > 1 and s.lifts > 0

    def _candidates(self, cur: np.ndarray, steps: np.ndarray) -> Candidates:
        """The channel data of cases ``cur`` at ``steps``, (B, K, ...): one vectorised call over all
        their wheel positions (the cases share the model, so only the positions differ)."""
        m0 = self.models[0]
        x = np.stack([self.models[c].wheel_positions(steps * m0.dt).reshape(len(steps), -1) for c in cur])
        xl = np.stack([law_positions(self.models[c], steps) for c in cur])  # the law at mid-step (channels.candidates)
        t = np.tile(steps * m0.dt, len(cur))
        flat = candidates_at(m0, x.reshape(-1, x.shape[-1]), self._cand_store, xl.reshape(-1, xl.shape[-1]), t)
        return Candidates(*(f.reshape(len(cur), len(steps), *f.shape[1:]) for f in flat))

    def _compact(self, cur: np.ndarray, keep: np.ndarray) -> np.ndarray:
        """Only the columns ``keep`` of the stacked arrays (the steppers re-pointed); the new ``cur``."""
        st = self.st  # (numpy's f[:, keep] is F-ordered: kept C, else the loop compiles again for F arrays)
        self.st = K.State(*(np.ascontiguousarray(f[:, keep]) if f.ndim == 2 and name in ("y", "w", "y_prev")
                            else f[keep] for name, f in zip(K.State._fields, st, strict=True)))
        self.ch = Channels(*(f[keep] for f in self.ch))
        self.cur = cur = cur[keep]
        for j, c in enumerate(cur):
            s = self.steppers[c]
            s.st = case_state.py_func(self.st, j)
            s.ch = Channels(*(f[j] for f in self.ch))
        return cur

    def _finish(self, b: int, sink: RowSink, fail: np.ndarray | None,
                on_done: Callable[[int, Result], object] | None, stopped: str = "") -> None:
        """Case b's :class:`Result` (``fail``: status, step and value of its failure)."""
        res = sink.result()
        sc, s = self.scenarios[b], self.steppers[b]
        res.status, res.message = "finished", ""
        if fail is not None:
            res.status, res.message = "failed", str(kernel_error(int(fail[0]), int(fail[1]), float(fail[2])))
        elif stopped:
            res.status, res.message = stopped, f"{stopped} at step {int(res.step[-1])} of {sc.n_steps}"
        elif self._flies(b) or (s.substeps > 1 and s.in_landing):
            # a wheel flew: the batch has no sub-steps (its cases share one Δt), so the case runs alone
            # and takes them around its landings (docs/model.md §8, "Sub-steps around a landing")
            res = Simulation(sc).run(keep=self._keep)
            res.extra["batch_size"] = 1
            self._results[b] = res
            if on_done is not None:
                on_done(b, res)
            return
        res.extra["newton_iterations"] = s.newton_iterations
        res.extra["contact_changes"] = s.contact_changes
        res.extra["lifts"], res.extra["sub_stepped"] = s.lifts, 0
        res.extra["batch_size"] = len(self.scenarios)
        res.extra["warnings"] = run_warnings(sc, res)
        res.elapsed = (time.perf_counter() - self._t0) / len(self.scenarios)  # (set before on_done sees it)
        self._results[b] = res
        if on_done is not None:
            on_done(b, res)


def _write(sink: RowSink, rows: Rows, x: np.ndarray, first_step: int) -> None:
    """Rows of one case into its sink, in pieces that fit its blocks (``x``: the block's wheel positions)."""
    i, total = 0, len(rows.step)
    while i < total:
        k = min(sink.room, total - i)
        r = map_rows(rows, lambda v, i=i, k=k: v[i : i + k])
        xr = x[r.step - first_step]
        step_end_forces(sink.m, xr, r.delta, r.mode, r.force)
        sink.write(Chunk(r, xr))
        i += k
