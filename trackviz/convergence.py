"""``trackviz run --check-convergence``: the peak's Δt and mesh errors (:mod:`solver.analysis.convergence`).

The run's scenario is run again at Δt/2, Δt/4 (same mesh) and 2×, 4× the elements per span (same Δt),
without recording (only the wheels' histories are kept), and each peak the run prints gets its
Richardson estimates: the observed orders, the errors, the extrapolated limit and an error bar.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable

import numpy as np

from solver import Result, Simulation
from solver.analysis.convergence import Convergence, estimate, refinements
from solver.model.scenario import ScenarioLike
from solver.model.track_model import LOWER


def peaks(res: Result) -> dict[str, float]:
    """The peaks ``trackviz run`` prints [N], by name: each wheel's contact force and, on a jointed
    track, the first wheel's force on the lower rail (NaN for a run that did not finish)."""
    if res.status != "finished" or res.n_rows == 0:
        return {}
    n = res.contact_force.shape[1]
    out = {("peak force" if n == 1 else f"wheel {w}"): float(np.max(res.contact_force[:, w])) for w in range(n)}
    if res.rail_contact_force is not None:
        out["lower rail"] = float(np.max(res.rail_contact_force[:, 0, LOWER]))
    return out


def check_convergence(scenario: ScenarioLike, res: Result, quiet: bool = False,
                      run: Callable[[object], Result] | None = None) -> dict[str, Convergence]:
    """The :class:`~solver.analysis.convergence.Convergence` of every peak of ``res`` (:func:`peaks`), from the
    refined runs of ``scenario`` (``run(sc)``, default ``Simulation(sc).run(keep="wheels")``, in this
    process); one progress line per refined run on stderr unless ``quiet``."""
    run = run or (lambda sc: Simulation(sc).run(keep="wheels"))
    base = peaks(res)
    fine: dict[str, dict[str, float]] = {}
    todo = refinements(scenario)
    t0 = time.perf_counter()
    for k, (name, sc) in enumerate(todo.items()):
        r = run(sc)
        fine[name] = peaks(r)
        if not quiet:
            print(f"[{k + 1}/{len(todo)}] convergence check {name}: {r.status} ({time.perf_counter() - t0:.1f} s)",
                  file=sys.stderr, flush=True)
    return {q: estimate(v, {name: p.get(q, math.nan) for name, p in fine.items()}) for q, v in base.items()}


def describe(checks: dict[str, Convergence]) -> list[str]:
    """The lines ``trackviz run`` prints: one per peak."""
    return [f"{'error of ' + q:<22}{c.describe()}" for q, c in checks.items()] + [
        "  (Richardson from dt/2, dt/4 and from 2x, 4x the elements per span; order: the observed one; "
        "bar: 1.25 x the sum of |errors|)"]
