"""``trackviz compare``: several formulations / meshes / speeds in one recording.

Each run is logged under ``/runs/<label>/…`` (the tree of :mod:`trackviz.entities`). Runs with the
same speed form a group; the group's finest run (most elements per span, then smallest Δt, then
``tim7-hat`` first) is its reference, is run first, and every other run of the group also logs its
contact force minus the reference's as ``/runs/<label>/diff/contact_force`` — the fictitious
fluctuation of ``tim7`` and ``hermite`` (docs/model.md §4–5) shows up there as a wave with the period
of the element passage. The default is the paper's Section 3 study (koro-table1): ``tim7-hat``,
``tim7`` and ``hermite`` at 3 elements per span against ``tim7-hat`` at 12.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from solver import Result, Scenario, Simulation, kmh
from solver.model.static_load import static_wheel_loads
from solver.units import to_kmh

from .blueprint import compare_blueprint
from .entities import Paths, palette, profile_m_per_mm
from .lesson import RMS, TEXT, coarse_meshes, lesson_markdown, log_markers, log_text, rms_markdown
from .recorder import (
    OVERLAY_OPTIONS,
    LogOptions,
    Overlay,
    RecordingFile,
    RunLogger,
    result_summary,
    send_properties,
    send_scenario_properties,
)
from .runner import tool_properties

ELEMENT_ORDER = ("tim7-hat", "tim7-hat-static", "tim7", "hermite")


@dataclass
class CompareRun:
    label: str
    scenario: Scenario
    reference: str | None = None  #: label of this run's reference (None: it is one)
    result: Result | None = None
    max_abs_diff: float = float("nan")  #: max |P − P_ref| over the run [N]
    rms_diff: float = float("nan")


@dataclass
class CompareOutcome:
    runs: list[CompareRun]
    path: Path
    wall_time: float
    status: str = "finished"
    references: dict[float, str] = field(default_factory=dict)


def _label(sc: Scenario, many_speeds: bool) -> str:
    d = sc.discretisation
    lab = f"{d.element}-e{d.elements_per_span}"
    return lab + (f"-v{to_kmh(sc.wheels.speed):g}" if many_speeds else "")


def plan(
    base: Scenario,
    elements: Sequence[str] = ELEMENT_ORDER,
    meshes: Sequence[int] = (3,),
    speeds_kmh: Sequence[float] | None = None,
    reference_mesh: int | None = 12,
) -> list[CompareRun]:
    """The runs of a comparison, references first within each speed group."""
    speeds = list(speeds_kmh) if speeds_kmh else [to_kmh(base.wheels.speed)]
    many = len(speeds) > 1
    runs: list[CompareRun] = []
    seen: set[str] = set()
    for v in speeds:
        group: list[Scenario] = []
        combos = [(el, n) for el in elements for n in meshes]
        if reference_mesh is not None and ("tim7-hat", reference_mesh) not in combos:
            combos.append(("tim7-hat", reference_mesh))
        for el, n in combos:
            d = dataclasses.replace(base.discretisation, element=el, elements_per_span=n)
            sc = base.replace(discretisation=d, wheels=dataclasses.replace(base.wheels, speed=kmh(v)))
            group.append(sc)
        ref = max(group, key=lambda s: (s.discretisation.elements_per_span, -s.discretisation.dt,
                                        -ELEMENT_ORDER.index(s.discretisation.element)))
        ref_label = _label(ref, many)
        for sc in [ref, *[s for s in group if s is not ref]]:
            label = _label(sc, many)
            if label in seen:
                continue
            seen.add(label)
            runs.append(CompareRun(label, sc.replace(name=f"{base.name}:{label}"),
                                   None if sc is ref else ref_label))
    return runs


def record_compare(
    runs: list[CompareRun],
    path: str | Path,
    *,
    name: str = "compare",
    options: LogOptions = OVERLAY_OPTIONS,
    grpc_url: str | None = None,
    cancel: threading.Event | None = None,
    on_run: Callable[[CompareRun, int, int], Callable[[int], None] | None] | None = None,
    command: str | None = None,
) -> CompareOutcome:
    """Run every :class:`CompareRun` in order into one recording (``runs`` from :func:`plan`), logged as
    ``options`` says."""
    exaggeration, geometry_every, chunk_rows = options.exaggeration, options.geometry_every, options.chunk_rows
    t0 = time.perf_counter()
    refs_present = {r.label for r in runs if r.reference is None}
    has_diffs = any(r.reference in refs_present for r in runs if r.reference)
    shown_ref = next((r.label for r in runs if r.reference is None), None) if has_diffs else None
    meshes = coarse_meshes([(r.label, r.scenario, r.reference) for r in runs])
    bp = compare_blueprint([(r.label, r.scenario) for r in runs], shown_ref, exaggeration, meshes=meshes)
    by_label: dict[str, CompareRun] = {}
    status = "finished"
    with RecordingFile(path, name=name, blueprint=bp, grpc_url=grpc_url) as rf:
        props = tool_properties("compare", exaggeration, geometry_every, command)
        props["runs"] = [r.label for r in runs]
        props["profile_m_per_mm"] = profile_m_per_mm(runs[0].scenario.track.length) if runs else 1.0
        props["references"] = {r.label: r.reference for r in runs}
        send_properties(rf.rec, "trackviz", props)
        if runs:
            log_text(rf.rec, TEXT, lesson_markdown(shown_ref, runs[0].scenario, meshes))
            log_markers(rf.rec, runs[0].scenario, meshes)
        for k, run in enumerate(runs):
            ref = by_label.get(run.reference) if run.reference else None
            reference = (ref.result.time, ref.result.contact_force) if ref and ref.result is not None else None
            send_scenario_properties(rf.rec, run.scenario, base=f"runs/{run.label}")
            logger = RunLogger(rf.rec, run.scenario, Paths(f"/runs/{run.label}"), options=options,
                               overlay=Overlay(palette(k), run.label, reference, run.reference or ""))
            logger.start()
            progress = on_run(run, k, len(runs)) if on_run is not None else None

            def on_chunk(chunk: Result, logger: RunLogger = logger, progress=progress) -> None:
                logger.on_chunk(chunk)
                if progress is not None:
                    progress(int(chunk.step[-1]))

            res = Simulation(run.scenario).run(on_chunk=on_chunk, chunk_rows=chunk_rows, cancel=cancel,
                                               profile_every=geometry_every)
            run.result = res
            logger.finish(res)
            if reference is not None and res.n_rows:
                d = res.contact_force[:, 0] - np.interp(res.time, reference[0], reference[1][:, 0])
                run.max_abs_diff, run.rms_diff = float(np.max(np.abs(d))), float(np.sqrt(np.mean(d**2)))
            summary = result_summary(res)
            summary.update(max_abs_diff_N=run.max_abs_diff, rms_diff_N=run.rms_diff, reference=run.reference or "")
            send_properties(rf.rec, f"runs/{run.label}/result", summary)
            by_label[run.label] = run
            if res.status != "finished":
                status = res.status
                break
        log_rms_table(rf.rec, runs)
        rf.status = status
    return CompareOutcome(runs, rf.path, time.perf_counter() - t0, status)


def log_rms_table(rec, runs: Sequence[CompareRun]) -> None:
    """The RMS of each run's ΔP as a table in the viewer (``/lesson/rms``)."""
    done = [r for r in runs if r.result is not None and r.result.n_rows]
    if not done:
        return
    static = float(static_wheel_loads(done[0].scenario)[0])  # W = m_b g + P_b, or the vehicle's share
    rows = [(r.label, r.reference, float(np.nanmax(r.result.contact_force[:, 0])), r.max_abs_diff, r.rms_diff)
            for r in done]
    log_text(rec, RMS, rms_markdown(rows, static))
