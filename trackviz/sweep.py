"""Running a grid of jointed cases in parallel, and its table and CSV file.

:func:`run_study` sorts the cases into batches of cases that share one model (the same track,
mesh and time step: :func:`solver.run.batch.groups`; a grid's speeds at one gap), runs each batch
together (:func:`solver.joint.run_cases`, :func:`solver.run.batch.run_batch`) on the local process pool
(one worker per core, one batch per task) by default, or on a Dask cluster (``dask.distributed``)
when ``scheduler`` gives its address, and collects the rows (:class:`solver.joint.StudyRow`) into a
:class:`StudyResult`, in the order of the cases. The cases themselves (:func:`solver.joint.study_cases`)
and what each row reports are the solver's; ``trackviz study`` (:mod:`trackviz.study`) adds the figure
and the recording.
"""

from __future__ import annotations

import csv
import multiprocessing
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from solver import Result
from solver.analysis.convergence import refinements
from solver.joint import JointScenario, StudyRow, run_cases, with_convergence
from solver.run.batch import groups

from .signals import pool_worker_init

DASK_MISSING = "a Dask scheduler needs `pip install distributed` (the project's dask extra)"
#: the convergence check's fields, left out of tables and files of an unchecked study
CHECK_FIELDS = ("peak_dt2_kN", "peak_dt4_kN", "dt_order", "dt_error_kN", "peak_mesh2_kN", "peak_mesh4_kN",
                "mesh_order", "mesh_error_kN", "peak_limit_kN", "error_bar_kN", "convergence_note")


CHECK_LEGEND = ("dt err: Richardson estimate of (limit - peak) from dt/2 and dt/4 on the same mesh; mesh err: from 2x "
                "and 4x the elements per span at the same dt; order: the observed order of each (nan: none); limit: "
                "peak + both errors; ± bar: 1.25 x (|dt err| + |mesh err|) (Roache's factor); nan: absent")


@dataclass
class StudyResult:
    rows: list[StudyRow]
    results: list[Result] = field(repr=False)
    scenarios: list[JointScenario] = field(repr=False)
    wall_time_s: float = 0.0
    engine: str = ""
    checked: bool = False  #: the rows carry the convergence check (``run_study(check_convergence=True)``)
    batches: list[list[int]] = field(default_factory=list, repr=False)  #: the case indices run together

    def table(self) -> str:
        check = self.checked
        head = (f"{'speed':>7} {'gap':>6} {'peak lower':>11} {'ratio':>6} {'t peak':>8} {'x peak':>8} "
                f"{'upper off':>9} {'x off':>7}" + (f" {'dt err':>7} {'order':>5} {'mesh err':>8} {'order':>5} "
                                                    f"{'limit':>8} {'± bar':>6}" if check else "") + "  status")
        units = (f"{'km/h':>7} {'mm':>6} {'kN':>11} {'':>6} {'s':>8} {'mm':>8} {'s':>9} {'mm':>7}"
                 + (f" {'kN':>7} {'':>5} {'kN':>8} {'':>5} {'kN':>8} {'kN':>6}" if check else ""))
        lines = [head, units]
        for r in self.rows:
            extra = (f" {r.dt_error_kN:+7.2f} {r.dt_order:5.2f} {r.mesh_error_kN:+8.2f} {r.mesh_order:5.2f} "
                     f"{r.peak_limit_kN:8.2f} {r.error_bar_kN:6.2f}" if check else "")
            lines.append(
                f"{r.speed_kmh:7.1f} {r.gap_mm:6.1f} {r.peak_force_lower_kN:11.2f} {r.peak_ratio:6.3f} "
                f"{r.peak_time_s:8.4f} {r.peak_position_mm:8.1f} {r.upper_unloading_time_s:9.4f} "
                f"{r.upper_unloading_position_mm:7.1f}{extra}  {r.status}"
            )
        if check:
            lines.append(CHECK_LEGEND)
            lines += [f"no estimate at {r.speed_kmh:g} km/h, {r.gap_mm:g} mm: {r.convergence_note}"
                      for r in self.rows if r.convergence_note]
            notes = {sc.base.discretisation.refinement_note for sc in self.scenarios} - {""}
            lines += [f"note: {n}" for n in sorted(notes)]
        lines += [f"warning at {r.speed_kmh:g} km/h, {r.gap_mm:g} mm: {r.warning}" for r in self.rows if r.warning]
        return "\n".join(lines)

    def row_dicts(self) -> list[dict[str, object]]:
        """The rows as dicts; without the convergence check's fields unless it ran."""
        drop = () if self.checked else CHECK_FIELDS
        return [{k: v for k, v in asdict(r).items() if k not in drop} for r in self.rows]

    def to_csv(self, path: str | Path) -> Path:
        """Write the rows to ``path`` as it is (``trackviz study`` passes a temporary name)."""
        path = Path(path)
        rows = self.row_dicts()
        with path.open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        return path


def run_study(
    scenarios: Sequence[JointScenario],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    on_done: Callable[[StudyRow], object] | None = None,
    check_convergence: bool = False,
    keep: str = "all",
) -> StudyResult:
    """Run ``scenarios`` in parallel: a Dask cluster at ``scheduler`` (e.g. "tcp://host:8786"),
    else a local process pool of ``workers`` processes (default: one per core; 1 runs inline).

    ``check_convergence`` also runs every case refined (:data:`solver.analysis.convergence.REFINEMENTS`: Δt/2 and
    Δt/4 on its mesh, 2× and 4× the elements per span at its Δt; about 13× its cost) and fills the rows'
    convergence fields (:func:`~solver.joint.with_convergence`); ``on_done`` sees those runs' rows too
    (``mesh_elements_per_span``/``dt_s`` tell them apart). The refined runs are batched and run like
    the base runs (their own models: a refinement shares its model with the same refinement at the
    grid's other speeds). Only the base runs' results are kept;
    ``keep="wheels"`` keeps only their per-wheel histories (what the rows need; less to send back)."""
    t0 = time.perf_counter()
    scenarios = list(scenarios)
    pairs, engine, batches = _execute(scenarios, workers, scheduler, on_done, keep)
    rows = [p[0] for p in pairs]
    if check_convergence:  # the refined runs keep only the wheels' histories: their rows are all that is used
        extra = [(k, name, fine) for k, sc in enumerate(scenarios) for name, fine in refinements(sc).items()]
        fine_pairs, _, fine_batches = _execute([f for _, _, f in extra], workers, scheduler, on_done, "wheels")
        batches = batches + [[len(scenarios) + i for i in b] for b in fine_batches]
        fine: list[dict[str, StudyRow]] = [{} for _ in scenarios]
        for (k, name, _), (row, _res) in zip(extra, fine_pairs, strict=True):
            fine[k][name] = row
        rows = [with_convergence(row, f) for row, f in zip(rows, fine, strict=True)]
    return StudyResult(
        rows=rows, results=[p[1] for p in pairs], scenarios=scenarios,
        wall_time_s=time.perf_counter() - t0, engine=engine, checked=check_convergence, batches=batches,
    )


def check_scheduler(address: str) -> str:
    """``address`` if it is a well-formed Dask scheduler address (reachable or not), else a ValueError."""
    try:
        from distributed.comm.addressing import parse_address, parse_host_port
        from distributed.comm.registry import get_backend
    except ImportError as err:  # pragma: no cover - depends on the install
        raise RuntimeError(DASK_MISSING) from err

    try:
        scheme, location = parse_address(address)
        get_backend(scheme)
        if scheme != "inproc":
            parse_host_port(location)
    except (ValueError, TypeError) as err:
        raise ValueError(f"study.scheduler={address!r} is not a Dask scheduler address (e.g. tcp://host:8786): "
                         f"{str(err).splitlines()[0]}") from None
    return address


def batches(scenarios: Sequence[JointScenario], tasks: int = 1) -> list[list[int]]:
    """The indices of ``scenarios`` in the batches a parallel run steps together: the groups of cases
    that share a model (:func:`solver.run.batch.groups`), the costliest split in two while there are fewer
    batches than ``tasks`` (the workers) and then costliest first (the cost of a case: its number of
    steps); for one task, in the order of the cases."""
    cost = [sc.n_steps for sc in scenarios]
    out = groups(scenarios)
    while len(out) < tasks:
        big = max(out, key=lambda b: (len(b) > 1, sum(cost[i] for i in b)))
        if len(big) == 1:
            break
        out.remove(big)
        by_steps = sorted(big, key=lambda i: cost[i])  # similar lengths together: a batch runs to its longest
        acc = np.cumsum([cost[i] for i in by_steps])
        cut = min(max(int(np.searchsorted(acc, acc[-1] / 2)), 1), len(big) - 1)
        out += [sorted(by_steps[:cut]), sorted(by_steps[cut:])]
    return out if tasks <= 1 else sorted(out, key=lambda b: -sum(cost[i] for i in b))


def _execute(
    scenarios: list[JointScenario], workers: int | None, scheduler: str | None,
    on_done: Callable[[StudyRow], object] | None, keep: str,
) -> tuple[list[tuple[StudyRow, Result]], str, list[list[int]]]:
    """(row, result) of every scenario, in order, a description of where they ran, and the batches."""
    if scheduler is not None:
        pairs, tasks = _on_dask(scenarios, scheduler, on_done, keep)
        return pairs, f"dask ({scheduler})", tasks
    n = workers or os.cpu_count() or 1
    tasks = batches(scenarios, n)
    slots: list[tuple[StudyRow, Result] | None] = [None] * len(scenarios)
    if n <= 1 or len(tasks) == 1:
        tasks = batches(scenarios, 1)  # in this process, in the order of the cases
        each = None if on_done is None else (lambda _k, row: on_done(row))  # every case as it finishes
        for task in tasks:
            for k, out in zip(task, run_cases([scenarios[i] for i in task], keep, on_done=each), strict=True):
                slots[k] = out
        return [p for p in slots if p is not None], "inline", tasks
    n = min(n, len(tasks))
    # Pool.__exit__ terminates the workers: an exception or a signal (KeyboardInterrupt) in the
    # parent stops them at once; pool_worker_init makes them die with the parent in any case.
    with multiprocessing.get_context("fork").Pool(n, initializer=pool_worker_init) as pool:
        items = [(task, [scenarios[i] for i in task], keep) for task in tasks]
        for task, outs in pool.imap_unordered(_indexed_batch, items):  # each batch as it finishes
            for k, out in zip(task, outs, strict=True):
                slots[k] = out
                if on_done is not None:
                    on_done(out[0])
    return [p for p in slots if p is not None], f"process pool ({n} workers)", tasks


def _indexed_batch(item: tuple[list[int], list[JointScenario], str]) -> tuple[list[int], list[tuple[StudyRow, Result]]]:
    task, cases, keep = item
    return task, run_cases(cases, keep)


def _on_dask(
    scenarios: list[JointScenario], scheduler: str, on_done: Callable[[StudyRow], object] | None, keep: str,
) -> tuple[list[tuple[StudyRow, Result]], list[list[int]]]:
    """(row, result) of every scenario, in order, run on the Dask cluster at ``scheduler``, and the batches."""
    try:
        from dask.distributed import Client
        from dask.distributed import as_completed as dask_completed
    except ImportError as err:  # pragma: no cover - depends on the install
        raise RuntimeError(DASK_MISSING) from err
    check_scheduler(scheduler)
    with Client(scheduler, timeout="10s") as client:
        tasks = batches(scenarios, sum(client.nthreads().values()))
        futures = client.map(run_cases, [[scenarios[i] for i in t] for t in tasks], keep=keep, pure=False)
        index = {f.key: t for t, f in enumerate(futures)}
        done: list[tuple[StudyRow, Result] | None] = [None] * len(scenarios)
        for fut in dask_completed(futures):
            for k, out in zip(tasks[index[fut.key]], fut.result(), strict=True):
                done[k] = out
                if on_done is not None:
                    on_done(out[0])
    return [d for d in done if d is not None], tasks
