"""One run of a scenario, streamed into a ``.rrd`` (and optionally a live viewer).

:func:`record_run` is the library entry point behind ``trackviz run``::

    from solver import koro_table2
    from trackviz import record_run
    out = record_run(koro_table2(), "recordings/koro-table2.rrd")
    out.result.peak(), out.path

A :class:`solver.joint.JointScenario` runs with the same :class:`solver.Simulation` and is logged
with the joint's entities (:mod:`trackviz.joint`).
"""

from __future__ import annotations

import platform
import shutil
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import rerun as rr

from solver import Result, Scenario, Simulation
from solver.joint import JointScenario
from solver.run.simulation import check_scenario, row_bytes

from . import __version__
from .blueprint import run_blueprint
from .entities import profile_m_per_mm
from .joint import has_joint, run_logger
from .recorder import (
    DEFAULT_OPTIONS,
    SECTION_FORCE_COLOURS,
    LogOptions,
    RecordingFile,
    result_summary,
    send_properties,
    send_scenario_properties,
)

FLUSH_TIMEOUT_S = 5.0  #: the longest a chunk waits for the sinks


@dataclass
class RunOutcome:
    result: Result
    path: Path
    wall_time: float  #: solver + logging, wall clock [s]
    replaced: bool = False  #: an earlier file at ``path`` was replaced
    requested: Path | None = None  #: the path asked for (``path`` differs when an unfinished run kept an earlier file)


def tool_properties(kind: str, exaggeration: float, geometry_every: int, command: str | None) -> dict[str, object]:
    return {
        "kind": kind,
        "trackviz_version": __version__,
        "rerun_sdk_version": rr.__version__,
        "python": platform.python_version(),
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "command": command if command is not None else " ".join(["trackviz", *sys.argv[1:]]),
        "exaggeration": float(exaggeration),
        "geometry_every": int(geometry_every),
        "units": "3D scene m (z = -exaggeration*u); forces kN; displacements mm (down positive); "
        "profile y = u [mm] * profile_m_per_mm",
    }


def recording_bytes(sim: Simulation, geometry_every: int) -> int:
    """About how large the ``.rrd`` of ``sim`` will be: the scalar series of every row and the
    geometry every ``geometry_every`` rows (calibrated on the default run: 10.9 MB measured,
    12.4 MB estimated)."""
    wheels, fields = row_bytes(sim.model)
    n_rows = sim.n_steps // sim.model.base.run.output_every + 1
    return int(n_rows * 4 * wheels + n_rows / max(geometry_every, 1) * 3 * fields)


#: the step loop's speed with recording, in unknowns × steps per second: measured on the default run
#: (koro-table2, 301 unknowns, 8687 steps with recording in 6.5 s, 1343 steps/s, on the 2 shared cores of
#: the development machine); a faster machine only makes the estimate cautious
DOF_STEPS_PER_S = 4.0e5
LONG_RUN_S = 120.0  #: a run estimated longer than this is refused without --yes
LARGE_FILE_BYTES = 2e9  #: a recording estimated larger than this is refused without --yes


def run_estimate(sim: Simulation, geometry_every: int) -> tuple[float, int]:
    """About how long ``sim`` takes with its recording [s] (:data:`DOF_STEPS_PER_S`) and how large
    the ``.rrd`` will be [bytes] (:func:`recording_bytes`)."""
    return sim.n_steps * max(sim.model.n_dof, 1) / DOF_STEPS_PER_S, recording_bytes(sim, geometry_every)


def check_disk(sim: Simulation, path: Path, geometry_every: int) -> None:
    """A ``ValueError`` (before any file is opened) if the recording will not fit on its disk."""
    need = recording_bytes(sim, geometry_every)
    folder = next(p for p in (path.absolute().parent, *path.absolute().parents) if p.exists())
    free = shutil.disk_usage(folder).free
    if need > free:
        raise ValueError(f"run: the recording would need about {need / 1e9:.3g} GB, and {folder} has "
                         f"{free / 1e9:.3g} GB free: record fewer rows (--output-every), less geometry "
                         "(--geometry-every) or a shorter run (--duration)")


@dataclass(frozen=True)
class RunHooks:
    """What drives a recorded run from outside: ``cancel`` (set: the run stops between chunks and the file is
    complete), ``on_progress(step)`` after each logged chunk, and ``before_start(sim)`` once the run is built
    and checked, before the file is opened (the CLI states the run's estimated time and size there, and
    refuses a long one)."""

    cancel: threading.Event | None = None
    on_progress: Callable[[int], None] | None = None
    before_start: Callable[[Simulation], object] | None = None


def record_run(
    scenario: Scenario | JointScenario,
    path: str | Path,
    *,
    options: LogOptions = DEFAULT_OPTIONS,
    grpc_url: str | None = None,
    command: str | None = None,
    hooks: RunHooks = RunHooks(),
) -> RunOutcome:
    """Run ``scenario`` and log it to ``path`` (as ``options`` says; teed to ``grpc_url``); always leaves a
    complete file (status in properties).

    Logging runs on the solver's thread: a worker thread was measured to be no faster (the GIL is the
    bottleneck on both sides). ``hooks``: cancellation, progress, and a look at the run before it starts.
    """
    exaggeration, geometry_every, colour_by, chunk_rows = (options.exaggeration, options.geometry_every,
                                                           options.colour_by, options.chunk_rows)
    cancel, on_progress, before_start = hooks.cancel, hooks.on_progress, hooks.before_start
    t0 = time.perf_counter()
    check_scenario(scenario)
    jointed = has_joint(scenario)
    base = scenario.base
    sim = Simulation(scenario)
    sim.check(streamed=True, chunk_rows=chunk_rows)  # a refused run writes nothing
    check_disk(sim, Path(path), geometry_every)
    if before_start is not None:
        before_start(sim)
    with RecordingFile(path, name=scenario.name, blueprint=run_blueprint(scenario, exaggeration, jointed=jointed),
                       grpc_url=grpc_url) as rf:
        props = tool_properties("run", exaggeration, geometry_every, command)
        props["profile_m_per_mm"] = profile_m_per_mm(base.track.length)
        props["colour_by"] = colour_by
        props["track"] = "jointed" if jointed else "continuous"
        send_properties(rf.rec, "trackviz", props)
        send_scenario_properties(rf.rec, base)
        logger = run_logger(rf.rec, scenario, options=options)
        logger.start()

        def on_chunk(chunk: Result) -> None:
            logger.on_chunk(chunk)
            # rerun's sinks hold data until flushed; flushing each chunk halves the RSS growth of a
            # long run (568 -> 488 MB at 501 x 8, 0.4 s) at no measurable cost
            try:
                rf.rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
            except Exception:  # a slow live viewer must not stop the run
                pass
            if on_progress is not None:
                on_progress(int(chunk.step[-1]))

        res: Result | None = None
        try:
            res = sim.run(on_chunk=on_chunk, chunk_rows=chunk_rows, cancel=cancel, profile_every=geometry_every,
                          section_forces=colour_by in SECTION_FORCE_COLOURS)
        finally:
            if res is not None:
                rf.status = res.status
                logger.finish(res)
                send_properties(rf.rec, "result", result_summary(res))
            else:  # interrupted by an exception (e.g. KeyboardInterrupt): still a complete file
                send_properties(rf.rec, "result", {"status": "interrupted", "rows": logger.rows_logged})
    return RunOutcome(res, rf.path, time.perf_counter() - t0, rf.replaced, rf.requested)
