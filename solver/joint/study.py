"""The rail-joint impact study (paper Section 4), one case at a time: its scenarios, one run, its row.

A case reports the peak contact force on the lower rail (the peak of the history's continuous
interpolant, :func:`solver.analysis.peaks.interpolated_peak`), its ratio to the static wheel load, the
time and wheel position (relative to the joint centre) of the peak, and when the upper rail is
unloaded (the last instant it carries the wheel). :func:`study_cases` builds the grid of speeds ×
gaps, :func:`run_case` runs one case and :func:`summarise` makes its row; :func:`with_convergence`
is the convergence check of one case (:mod:`solver.analysis.convergence`; :func:`refined` refines Δt and
mesh together); :func:`run_cases` runs cases that share one model together
(:func:`solver.run.batch.run_batch`). Running a grid in parallel (process pool, Dask) and its tables and
files are :mod:`trackviz.sweep`'s.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..analysis.convergence import REFINEMENTS, Convergence, estimate
from ..analysis.peaks import interpolated_peak
from ..limits import MAX_ELEMENTS_PER_SPAN, MAX_GAP_MM, MAX_SPEED_KMH
from ..model.static_load import static_wheel_loads
from ..model.track_model import LOWER, UPPER
from ..run.batch import run_batch
from ..run.result import Result
from ..units import to_kmh, to_kn, to_mm
from ..validation import check_int, check_range
from .params import JointScenario, jointed_table2
from .simulation import simulate_joint

PAPER_SPEEDS_KMH = (50.0, 150.0)
PAPER_GAPS_MM = (3.0, 6.0, 14.0)


@dataclass(frozen=True)
class StudyRow:
    speed_kmh: float
    gap_mm: float
    peak_force_lower_kN: float  #: the peak of the recorded history's interpolant (``solver.analysis.peaks``)
    peak_ratio: float  #: peak / static wheel load (m_b g + P_b)
    peak_time_s: float
    peak_position_mm: float  #: wheel position at the peak, from the joint centre
    upper_unloading_time_s: float  #: last time the upper rail carries the wheel (NaN if never loaded)
    upper_unloading_position_mm: float
    status: str
    solver_time_s: float
    mesh_elements_per_span: int = 0
    dt_s: float = math.nan
    #: the convergence check (:func:`with_convergence`, :mod:`solver.analysis.convergence`): the peak at Δt/2 and
    #: Δt/4 (same mesh) and at 2× and 4× the elements per span (same Δt), each triple's observed order
    #: and error (extrapolated limit − peak), the limit with both errors and its error bar's half-width
    peak_dt2_kN: float = math.nan
    peak_dt4_kN: float = math.nan
    dt_order: float = math.nan
    dt_error_kN: float = math.nan
    peak_mesh2_kN: float = math.nan
    peak_mesh4_kN: float = math.nan
    mesh_order: float = math.nan
    mesh_error_kN: float = math.nan
    peak_limit_kN: float = math.nan
    error_bar_kN: float = math.nan
    convergence_note: str = ""
    warning: str = ""  #: the run's warnings (:func:`~solver.joint.simulation.edge_table_reach_warnings`)


def summarise(scenario: JointScenario, res: Result) -> StudyRow:
    """The study's table row of one run."""
    f = res.rail_contact_force[:, 0]
    static = float(static_wheel_loads(scenario.base)[0])
    peak, t_peak, _ = interpolated_peak(res.time, f[:, LOWER])
    loaded = np.nonzero(f[:, UPPER] > 0)[0]
    j = int(loaded[-1]) if loaded.size else -1
    x = to_mm(res.wheel_x[:, 0] - scenario.joint_centre)
    return StudyRow(
        speed_kmh=to_kmh(scenario.base.wheels.speed),
        gap_mm=to_mm(scenario.joint.gap),
        peak_force_lower_kN=to_kn(peak),
        peak_ratio=peak / static,
        peak_time_s=t_peak,
        peak_position_mm=float(np.interp(t_peak, res.time, x)),
        upper_unloading_time_s=float(res.time[j]) if j >= 0 else math.nan,
        upper_unloading_position_mm=float(x[j]) if j >= 0 else math.nan,
        status=res.status,
        solver_time_s=res.elapsed,
        mesh_elements_per_span=scenario.base.discretisation.elements_per_span,
        dt_s=scenario.base.discretisation.dt,
        warning="; ".join(res.extra.get("warnings", [])),
    )


def refined(scenario: JointScenario, factor: int = 2) -> JointScenario:
    """``scenario`` with ``factor`` × the elements per span (at most MAX_ELEMENTS_PER_SPAN) and
    Δt / ``factor`` (both together; the study's check refines them apart: :func:`with_convergence`).
    The impact peaks converge from below: at 150 km/h and 14 mm the defaults are 8 % under the
    12-element, Δt/4 value (README)."""
    check_int("study.refinement_factor", factor, low=2, high=8)
    d = scenario.base.discretisation
    d = dataclasses.replace(d, elements_per_span=min(d.elements_per_span * factor, MAX_ELEMENTS_PER_SPAN),
                            dt=d.dt / factor)
    return scenario.with_base(scenario.base.replace(discretisation=d))


def convergence(row: StudyRow, fine: Mapping[str, StudyRow]) -> Convergence:
    """The Δt and mesh errors of ``row``'s peak from the rows of the same case refined
    (:func:`solver.analysis.convergence.refinements`, by name); a failed or missing run leaves its estimate absent."""
    def peak(r: StudyRow | None) -> float:
        return r.peak_force_lower_kN if r is not None and r.status == "finished" else math.nan

    return estimate(peak(row), {k: peak(r) for k, r in fine.items() if k in REFINEMENTS})


def with_convergence(row: StudyRow, fine: Mapping[str, StudyRow]) -> StudyRow:
    """``row`` with its convergence check (:func:`convergence`): the refined peaks, the observed orders,
    the errors, the limit and the error bar (NaN where absent, with the reason in ``convergence_note``)."""
    c = convergence(row, fine)
    notes = [f"{what}: {r.note}" for what, r in (("dt", c.dt), ("mesh", c.mesh)) if r.note]
    return dataclasses.replace(
        row, peak_dt2_kN=c.dt.values[1], peak_dt4_kN=c.dt.values[2], dt_order=c.dt.order, dt_error_kN=c.dt.error,
        peak_mesh2_kN=c.mesh.values[1], peak_mesh4_kN=c.mesh.values[2], mesh_order=c.mesh.order,
        mesh_error_kN=c.mesh.error, peak_limit_kN=c.limit, error_bar_kN=c.bar, convergence_note="; ".join(notes),
    )


def run_case(scenario: JointScenario) -> tuple[StudyRow, Result]:
    """One case (top-level so that process pools and Dask workers can pickle it)."""
    res = simulate_joint(scenario)
    return summarise(scenario, res), res


def run_cases(
    scenarios: Sequence[JointScenario],
    keep: str = "all",
    on_done: Callable[[int, StudyRow], object] | None = None,
) -> list[tuple[StudyRow, Result]]:
    """Cases that share one model (:func:`solver.run.batch.groups`), stepped together by
    :func:`solver.run.batch.run_batch`: the (row, result) of each, in order, as :func:`run_case` gives
    them (``keep="wheels"``: the results without the field histories). ``on_done(k, row)`` as case
    k is complete. Top-level so that process pools and Dask workers can pickle it."""
    scenarios = list(scenarios)
    out: list[tuple[StudyRow, Result] | None] = [None] * len(scenarios)

    def done(k: int, res: Result) -> None:
        out[k] = (summarise(scenarios[k], res), res)
        if on_done is not None:
            on_done(k, out[k][0])

    run_batch(scenarios, keep=keep, on_done=done)
    return [p for p in out if p is not None]


def study_cases(
    speeds_kmh: Sequence[float] = PAPER_SPEEDS_KMH,
    gaps_mm: Sequence[float] = PAPER_GAPS_MM,
    make: Callable[[float, float], JointScenario] | None = None,
) -> list[JointScenario]:
    """The grid's scenarios, speed-major; ``make(speed_kmh, gap_mm)`` defaults to :func:`jointed_table2`."""
    if not speeds_kmh or not gaps_mm:
        raise ValueError("study: give at least one speed and one gap")
    for v in speeds_kmh:
        check_range("study.speeds_kmh", v, low=0.0, high=MAX_SPEED_KMH, low_open=True)
    out = []
    for v in speeds_kmh:
        for g in gaps_mm:
            check_range("study.gaps_mm", g, low=0.0, high=MAX_GAP_MM)
            if make is not None:
                out.append(make(v, g))
            else:
                out.append(jointed_table2(speed_kmh=v, gap_mm=g))  # (the default joint at this gap)
    return out
