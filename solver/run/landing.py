"""Sub-steps around a landing (docs/model.md §8, "Sub-steps around a landing"): the part of
:class:`solver.run.stepper.Stepper` that takes a step of Δt as ``discretisation.landing_substeps``
sub-steps, from a wheel's loss of contact to one contact-resonance period after its landing.

The sub-steps run the same compiled loop on the stepper's state, with their own stepping (``_CLOCK``:
the model at Δt/n_s with its factor of A0, its cached columns, its loop scratch), swapped in for the
sub-steps of one step of Δt and out again; the rows stay those of the steps of Δt.
"""

from __future__ import annotations

import numpy as np

from ..analysis.resolution import resolution
from ..step import kernel as K
from ..step.channels import Candidates, CandidateStore, candidates
from ..step.rows import Rows, record
from ..step.step_status import OK
from ..step.track_arrays import track_arrays


class LandingSubSteps:
    """The sub-steps of a :class:`~solver.run.stepper.Stepper` (a mixin: it reads and swaps the
    stepper's attributes)."""

    #: what a time step's stepping holds besides the state: the sub-steps have their own (:meth:`_sub_step`)
    _CLOCK = ("track", "cache", "_slot_seg", "_age", "_tick", "n_cache_slots", "_loop", "_cand_store", "_columns")

    def _landing_setup(self) -> None:
        """The sub-steps' count, and how many steps of Δt after a landing they go on: one period of the
        contact resonance (``analysis.resolution``: the wheel mass on the linearised contact spring,
        the time scale of the landing's force, docs/model.md §8)."""
        m = self.model
        self.substeps = int(m.base.discretisation.landing_substeps)
        f_c = resolution(m.scenario).frequencies["contact resonance"]
        self._after_landing = max(1, int(np.ceil(1.0 / (f_c * m.dt)))) if f_c > 0 else 1
        self._loop.lift_stop[0] = self.substeps > 1
        self._sub_left = 0  #: steps of Δt still to take as sub-steps (0: none)
        self._sub_clock: dict | None = None  #: the sub-steps' model and stepping, made at the first lift
        self.sub_stepped = 0  #: steps of Δt taken as sub-steps so far

    def _swap_clock(self, clock: dict) -> dict:
        """Put ``clock``'s stepping (:data:`_CLOCK`) in place; returns the one it replaces."""
        old = {k: getattr(self, k) for k in self._CLOCK}
        for k, v in clock.items():
            setattr(self, k, v)
        return old

    def _sub_clock_made(self) -> dict:
        if self._sub_clock is None:
            fine = self.model.with_time_step(self.model.dt / self.substeps)
            coarse = self._swap_clock({"track": track_arrays(fine), "_cand_store": CandidateStore(), "_columns": None})
            self.setup_cache(coarse["n_cache_slots"])
            self._loop = K.make_loop(self.track, self.model.n_dof, 1, self.n_slots, self.model.width)
            self._sub_clock = self._swap_clock(coarse)
            self._sub_clock.update(model=fine, rows=self._rows(self.substeps, False))  # a row per sub-step
        return self._sub_clock

    def _sub_step(self, rows: Rows | None) -> tuple[int, int, float]:
        """The next step of Δt as ``substeps`` sub-steps, then recorded into ``rows``' first row if given;
        (status, info, value) of the loop. The state's outputs of a step are the step of Δt's: y_prev
        its start and the wheels' step force its mean (the sub-steps' impulse over Δt). The window
        ends ``_after_landing`` steps after every wheel is back in contact."""
        clock = self._sub_clock_made()
        st, f = self.st, self.substeps
        y0 = st.y.copy()
        coarse = self._swap_clock({k: clock[k] for k in self._CLOCK})
        try:
            j0 = self.step_index * f
            done, _, status, info, value = self._run_block(self._sub_candidates(clock, j0), clock["rows"], j0, 1)
        finally:
            clock.update(self._swap_clock(coarse))
        if status != OK or done != f:
            return status, info // f, value
        st.step_force[:] = clock["rows"].step_force.mean(axis=0)
        st.y_prev[:] = y0
        self.step_index += 1
        self.sub_stepped += 1
        self._sub_left = self._after_landing if self._airborne() else self._sub_left - 1
        if rows is not None:
            record(self.track, self.ch, st, rows, 0, self.step_index)
        return OK, 0, 0.0

    #: steps of Δt whose sub-steps' channel data are computed at once
    SUB_BLOCK = 32

    def _sub_candidates(self, clock: dict, j0: int) -> Candidates:
        """The channel data of sub-steps j0 + 1 … j0 + ``substeps``, from a block of :data:`SUB_BLOCK`
        steps' sub-steps computed at once (``channels.candidates``: the same per step as alone)."""
        f = self.substeps
        first, cand = clock.get("cand", (-1, None))
        if cand is None or not first <= j0 <= first + cand.x.shape[0] - f:
            n = min(self.SUB_BLOCK, max(1, self.n_steps - self.step_index)) * f
            cand = candidates(clock["model"], np.arange(j0 + 1, j0 + 1 + n), self._cand_store)
            clock["cand"] = first, cand = j0, cand
        return Candidates(*(v[j0 - first : j0 - first + f] for v in cand))

    def _airborne(self) -> bool:
        """Some wheel on a rail is compressed on none of its channels."""
        ch, nr = self.ch, len(self.model.rails)
        on = ch.active.reshape(-1, nr)
        pressed = (on & (np.nan_to_num(ch.delta, nan=0.0).reshape(-1, nr) > 0.0)).any(axis=1)
        return bool(np.any(on.any(axis=1) & ~pressed))

    def _release_sub_steps(self) -> None:
        """Let go of the sub-steps' storage reused from block to block (``Stepper.release_scratch``)."""
        if self._sub_clock is not None:
            self._sub_clock.update(_cand_store=CandidateStore(), _columns=None, cand=(-1, None))

    @property
    def in_landing(self) -> bool:
        """The next step is taken as sub-steps (a wheel in flight, or landed less than a contact
        period ago)."""
        return self._sub_left > 0

    @property
    def lifts(self) -> int:
        """Wheels that lost contact, summed over steps (each starts sub-steps, docs/model.md §8)."""
        return int(self.st.counters[2])
