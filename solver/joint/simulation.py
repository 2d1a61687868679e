"""Running a jointed track: the same recording, streaming and cancellation as
:class:`solver.Simulation`, plus the contact force on each rail and the joint bar."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import numpy as np

from ..result import Result
from ..simulation import CancelToken, record_steps
from .model import JointModel
from .params import JointScenario
from .stepper import JointStepper


class JointSimulation:
    """One run of a :class:`JointScenario` (model assembled on construction)."""

    def __init__(self, scenario: JointScenario) -> None:
        self.scenario = scenario
        self.model = JointModel(scenario)

    @property
    def n_steps(self) -> int:
        return self.scenario.n_steps

    def run(
        self,
        *,
        on_chunk: Callable[[Result], object] | None = None,
        chunk_rows: int = 256,
        cancel: CancelToken | None = None,
    ) -> Result:
        t0 = time.perf_counter()
        sc, m = self.scenario, self.model
        every = sc.base.run.output_every
        n_rows = self.n_steps // every + 1
        res = Result.allocate(sc.base, m.grid, sc.base.track.sleeper_positions.copy(), n_rows)
        res.rail_contact_force = np.zeros((n_rows, sc.base.wheels.n, 2))
        res.bar_x = m.bar_grid
        res.bar_u = np.zeros((n_rows, len(m.bar_grid)))
        res.extra["joint"] = dataclasses.asdict(sc.joint) | {"centre": m.centre}
        st = JointStepper(m)
        res = record_steps(
            res, self.n_steps, every, st.step, lambda row: self._record(res, row, st),
            on_chunk=on_chunk, chunk_rows=chunk_rows, cancel=cancel,
        )
        res.elapsed = time.perf_counter() - t0
        res.extra["newton_iterations"] = st.newton_iterations
        return res

    def _record(self, res: Result, row: int, st: JointStepper) -> None:
        m, s = self.model, st.state
        res.record_wheels(row, s)
        res.rail_contact_force[row] = s.rail_force
        res.compression[row] = np.nanmax(np.where(np.isfinite(s.compression), s.compression, -np.inf), axis=1)
        res.sleeper_u[row], res.pad_force[row], res.support_force[row] = m.sleeper_outputs(st.y, st.y_prev)
        hats = st.hat_amplitudes()
        for r, (sel, smp) in enumerate(m.samplers):
            yl = m.local(m.rails[r], st.y)
            mine = [(ld, a) for rr, ld, a in hats if rr == r]
            res.rail_u[row, sel] = smp.deflection(yl, [ld for ld, _ in mine], np.array([a for _, a in mine]),
                                                  m.rails[r].mesh.segment_bounds)
            res.rail_psi[row, sel] = smp.rotation(yl)
        res.bar_u[row] = m.bar_sampler.su @ m.local(m.bar, st.y)


def simulate_joint(scenario: JointScenario, **kwargs: object) -> Result:
    """Shorthand for ``JointSimulation(scenario).run(**kwargs)``."""
    return JointSimulation(scenario).run(**kwargs)  # type: ignore[arg-type]
