"""The step loop of B cases of one model stepped together (docs/model.md §11; ``solver.run.batch``):
:func:`run_steps_batch` (:func:`batch_loop`), the step functions of :mod:`solver.step.kernel` applied to each
case's view (``case_state``, ``case_channels``, ... : its columns or rows of the stacked bundles), with every
step's free increments one multi-right-hand-side banded solve (``linalg.band_solve_many``)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..jit import by_ref, compiled, kernel
from ..jit_frame import bundle_refs
from .channels import Candidates, Channels
from .hat_state import hat_rhs
from .kernel import Scratch, State, advance_wheels, begin_step, finish_step, missing_segment
from .linalg import band_solve_many
from .rows import Rows, record
from .step_status import MISS, NONFINITE, OK, SINGULAR
from .trapezoid import add_velocity_step, advance_state, free_rhs


@kernel(inline="ir")
def case_state(st, b):
    """Case b's :class:`State` in a batch's: its columns of the (n, B) arrays, its rows of the others."""
    view = State(st.y[:, b], st.w[:, b], st.y_prev[:, b], st.u[b], st.v[b], st.step_force[b], st.counters[b],
                 st.qb[b], st.wb[b])
    return by_ref(view)


@kernel(inline="ir")
def case_channels(ch, b):
    view = Channels(ch.active[b], ch.mode[b], ch.seg[b], ch.t_local[b], ch.q_local[b], ch.compliance[b], ch.dx2[b],
                    ch.offset[b], ch.coef[b], ch.alpha[b], ch.seg_start[b], ch.seg_length[b], ch.x_c[b], ch.delta[b],
                    ch.k_local[b], ch.m_local[b], ch.hat_mass[b], ch.hat_stiffness[b], ch.eta[b], ch.eta_v[b],
                    ch.hat_r[b], ch.hat_b[b], ch.zk[b], ch.zm[b], ch.z_win[b], ch.prev_seg[b], ch.prev_xc[b],
                    ch.prev_mass[b], ch.t_obs[b], ch.obs_compliance[b], ch.obs_weight[b], ch.mcols[b], ch.mcol_seg[b],
                    ch.mcol_win[b])
    return by_ref(view)


@kernel(inline="ir")
def case_candidates(cand, b):
    view = Candidates(cand.x[b], cand.valid[b], cand.edge_distance[b], cand.coef[b], cand.alpha[b], cand.seg[b],
                      cand.n_local[b], cand.q_local[b], cand.compliance[b], cand.seg_start[b], cand.seg_length[b],
                      cand.x_c[b], cand.offset[b], cand.m_local[b], cand.mass[b], cand.n_obs[b], cand.q_obs[b],
                      cand.obs_compliance[b], cand.obs_weight[b])
    return by_ref(view)


@kernel(inline="ir")
def case_rows(rows, b):
    view = Rows(rows.step[b], rows.wheel_u[b], rows.wheel_v[b], rows.step_force[b], rows.rail_u_under_wheel[b],
                rows.force[b], rows.delta[b], rows.mode[b], rows.hat_amplitude[b], rows.seg_start[b],
                rows.seg_length[b], rows.x_c[b], rows.y[b], rows.y_prev[b], rows.body_u[b], rows.body_v[b],
                rows.obs[b], rows.obs_prev[b], rows.state_steps[b], rows.sleeper_u[b], rows.pad_force[b],
                rows.support_force[b], rows.rail_u[b], rows.rail_psi[b], rows.bar_u[b], rows.ops)
    return by_ref(view)


@kernel(inline="ir")
def case_scratch(scratch, per, b):
    """The shared ``scratch`` with case b's own act, old, delta, pbar and dq (``per``: their (B, ...) stacks)."""
    view = Scratch(per.act[b], per.old[b], scratch.rhs, scratch.dy, scratch.tt, scratch.tq, scratch.qq, scratch.tz,
                   scratch.sol, scratch.ty, per.delta[b], per.pbar[b], per.dq[b], scratch.work, scratch.oq)
    return by_ref(view)


def run_steps_batch(frame):
    """:func:`batch_loop`, compiled: ``frame``, a :class:`~solver.jit_frame.Frame` of its bundles (track, cand,
    ch, st, cache, rows, span, ctl, lp), handed by address."""
    return _run_steps_batch_at(frame.addresses, frame)


@compiled(nrt=False)
def _run_steps_batch_at(addresses, frame):
    return batch_loop(*bundle_refs(addresses, frame))


@kernel
def batch_loop(track, cand, ch, st, cache, rows, span, ctl, lp):
    """:func:`run_steps` for B cases of one model at once (``solver.run.batch``): the bundles hold the
    cases stacked (the state's vectors as columns of (n, B) arrays), and every step's free
    increments are one multi-right-hand-side banded solve (``linalg.band_solve_many``).
    The cases share one :class:`SpanCache` (the columns A0⁻¹ E_s depend on the model only).

    ``ctl`` (:class:`BatchControl`): case b takes steps up to ``ctl.last[b]`` while ``ctl.live[b]``;
    a case that fails is stopped (``live`` cleared, ``fail`` = status, step, value) and the others
    go on. The steps are rows k0, k0 + 1, ... of the block ``cand``; case b's rows are recorded
    from row ``ctl.n_rows[b]`` of ``rows`` on (the count is updated). Returns (steps done, status,
    case, info): ``MISS`` with the case and the segment whose columns it needs, before any case
    took that step, else ``OK``. ``lp``: a :class:`Loop` of B cases. ``span`` (:class:`BlockSpan`):
    the block's rows and steps to take."""
    track, cand, ch, st, cache = by_ref(track), by_ref(cand), by_ref(ch), by_ref(st), by_ref(cache)
    rows, span, ctl, lp = by_ref(rows), by_ref(span), by_ref(ctl), by_ref(lp)
    k0, n_steps, step0, every = span.k0, span.n_steps, span.step0, span.every
    nb = st.y.shape[1]
    scratch, per, ms, z, v, on = lp.scratch, lp.per, lp.ms, lp.z, lp.v, lp.on
    for k in range(n_steps):
        step = step0 + k + 1
        kc = k0 + k
        n_on = 0
        for b in range(nb):
            on[b] = ctl.live[b] and step <= ctl.last[b]
            n_on += on[b]
        if n_on == 0:
            return k, OK, 0, 0
        for b in range(nb):
            if on[b]:
                seg = missing_segment(case_candidates(cand, b), track, cache, kc)
                if seg >= 0:
                    return k, MISS, b, seg
        for b in range(nb):  # (the hats' transfer changes y and w: before the free increments)
            if on[b]:
                ms[b] = begin_step(track, case_candidates(cand, b), case_channels(ch, b), case_state(st, b), kc,
                                   case_scratch(scratch, per, b))
                if ms[b] < 0:
                    _stop(ctl, on, b, SINGULAR, step, 0.0)
        free_rhs(track, st.y, st.w, z, v)
        for b in range(nb):
            if on[b]:
                stb, chb, scb = case_state(st, b), case_channels(ch, b), case_scratch(scratch, per, b)
                hat_rhs(track, chb, scb.act, ms[b], stb, z[:, b])
        band_solve_many(track.factor, z)
        add_velocity_step(track.dt, st.w, z)
        for b in range(nb):
            if on[b]:
                status, value = finish_step(track, case_channels(ch, b), case_state(st, b), cache,
                                            ms[b], z[:, b], case_scratch(scratch, per, b))
                if status != OK:
                    _stop(ctl, on, b, status, step, value)
        for b in range(nb):
            ctl.nonfinite[b] = on[b]
        advance_state(track, st.y, st.w, st.y_prev, z, on, lp.probe)
        for b in range(nb):
            if ctl.nonfinite[b] and not on[b]:
                _stop(ctl, on, b, NONFINITE, step, 0.0)
            elif on[b]:
                chb, stb = case_channels(ch, b), case_state(st, b)
                advance_wheels(track, chb, stb, ms[b], case_scratch(scratch, per, b))
                if step % every == 0:
                    record(track, chb, stb, case_rows(rows, b), ctl.n_rows[b], step)
                    ctl.n_rows[b] += 1
    return n_steps, OK, 0, 0


class BlockSpan(NamedTuple):
    """The steps one call of :func:`run_steps_batch` takes."""

    k0: int  #: the first row of the block ``cand`` to step
    n_steps: int  #: steps to take at most
    step0: int  #: the step done before the first (the cases' common step count)
    every: int  #: a row is recorded at every ``every``-th step


class BatchControl(NamedTuple):
    """Per-case control of :func:`run_steps_batch` (B cases)."""

    last: np.ndarray  #: (B,) int: the last step of each case
    live: np.ndarray  #: (B,) bool: the case is running
    fail: np.ndarray  #: (B, 3): status, step and value of a failed case
    n_rows: np.ndarray  #: (B,) int: rows recorded by the last call
    nonfinite: np.ndarray  #: (B,) bool scratch


@kernel
def _stop(ctl, on, b, status, step, value):
    on[b] = False
    ctl.live[b] = False
    ctl.fail[b, 0], ctl.fail[b, 1], ctl.fail[b, 2] = status, step, value
