"""The step loop (docs/model.md §6, §11): compiled, and the one loop of every track and engine.

:func:`run_steps` advances a :class:`~solver.run.stepper.Stepper`'s state by up to ``n_steps``
steps per call. Each step:

1. checks that the cached columns of every segment a channel may need are there (else it
   returns ``MISS`` and the segment, and the caller solves them);
2. sets the channels (``channels.classify``);
3. takes the step algebra: free increment (``hat_state``, ``trapezoid``), Gram matrices and
   Woodbury (``woodbury``), Newton on the compressions (``contact_newton``), rail update, wheel
   recursion (``trapezoid``);
4. records a row (``rows.record``) when the global step is a multiple of ``every``.

The data come as typed bundles (named tuples): :class:`TrackArrays` (constant),
``channels.Candidates`` (position-only data of the block of steps), ``channels.Channels`` and
:class:`State` (the state, updated in place), :class:`SpanCache` and ``rows.Rows``, and the
loop's scratch :class:`Loop`. The loops allocate nothing and are compiled without reference
counting (``_nrt=False``): the step functions they inline are free of its atomic calls.
The reference engine runs this same loop interpreted (``step_loop.py_func``). The loop of
B cases stepped together is ``batch_kernel.run_steps_batch``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..jit import by_ref, compiled, kernel
from ..jit_frame import bundle_refs
from ..jit_views import column, flat
from ..model.vehicle import vehicle_advance, vehicle_free_increment
from .channels import classify, kinematic_compression
from .contact_newton import solve_compressions
from .hat_state import free_increment, hat_advance, save_hats, transfer_hats
from .linalg import BandFactor
from .rows import record
from .step_status import LIFT, MISS, NONFINITE, OK, SINGULAR
from .trapezoid import advance_state, wheel_recursion
from .woodbury import apply_increment, gram, local_dot, woodbury, woodbury_terms
from .work import Work, make_work


class TrackArrays(NamedTuple):
    """Everything constant over a run, as arrays."""

    dt: float
    law: int  #: ``contact.LINEAR`` or ``contact.POWER``
    radius: float  #: wheel radius [m] (edge contact)
    n_rails: int
    k_band: np.ndarray  #: (n, 2h + 1) Δt²/2 K in band rows (``linalg.band_product``) ...
    k_row: np.ndarray  #: ... and COO of its entries outside them
    k_col: np.ndarray
    k_half: np.ndarray
    c_row: np.ndarray  #: COO of Δt²/2 C
    c_col: np.ndarray
    c_half: np.ndarray
    factor: BandFactor  #: A0's Cholesky factor by rows of its envelope (``linalg.band_solve``)
    seg_dofs: np.ndarray  #: (n_seg, width) global DOF basis of each hat segment
    seg_size: np.ndarray  #: (n_seg,)
    wheel_mass: np.ndarray
    wheel_weight: np.ndarray  #: m_b g + P_b
    edge_x: np.ndarray  #: (n_edges,) rail edges at a joint (empty on a continuous track)
    edge_dir: np.ndarray
    edge_off: np.ndarray
    edge_seg: np.ndarray
    edge_u: np.ndarray  #: (n_edges, width) u(x_E) on the edge segment's basis
    edge_t: np.ndarray  #: u'(x_E)
    # vehicles (``solver.model.vehicle``): DOFs q of vehicle v are rows veh_ptr[v]:veh_ptr[v + 1]
    veh_ptr: np.ndarray  #: (n_vehicles + 1,)
    vdof_wheel: np.ndarray  #: (n_q,) the wheel of a vehicle DOF, -1 for a body DOF
    vdof_body: np.ndarray  #: (n_q,) index into State.qb of a body DOF, -1 for a wheel
    wheel_vdof: np.ndarray  #: (n_wheels,) local DOF of each wheel in its vehicle, -1: a lone wheel
    wheel_veh: np.ndarray  #: (n_wheels,) vehicle of each wheel, -1: a lone wheel
    veh_ainv: np.ndarray  #: (n_vehicles, n, n) A_v⁻¹ (padded)
    veh_aim: np.ndarray  #: A_v⁻¹ M_v
    veh_aik: np.ndarray  #: A_v⁻¹ K_v
    veh_aif: np.ndarray  #: (n_vehicles, n) A_v⁻¹ F_g
    obs_ptr: np.ndarray  #: CSR of the observation O (``TrackModel.observation``): what a row records of y
    obs_ind: np.ndarray
    obs_val: np.ndarray
    k_factor: BandFactor  #: K's and M's Cholesky factors, for the inertial hat's transfer (``hat_state``)
    m_factor: BandFactor


_NO_BODIES = np.zeros(0)


class State(NamedTuple):
    y: np.ndarray  #: rail, bar and sleeper DOFs
    w: np.ndarray  #: their velocities
    y_prev: np.ndarray
    u: np.ndarray  #: wheel displacements (down)
    v: np.ndarray
    step_force: np.ndarray  #: total P̄ of each wheel over the last step
    counters: np.ndarray  #: [Newton iterations, contact changes, lifts (a wheel's contact lost: :func:`count_lifts`)]
    qb: np.ndarray = _NO_BODIES  #: vehicle body DOFs (frames, car bodies; ``solver.model.vehicle``)
    wb: np.ndarray = _NO_BODIES  #: their velocities


class SpanCache(NamedTuple):
    """Z_s = A0⁻¹ E_s of some segments on rows [lo, hi) (``Stepper.load_segment``)."""

    slot_of: np.ndarray  #: (n_seg,) slot of each segment, -1 if not cached
    pool: np.ndarray  #: (n_slots, rows, width): [slot, i, j] is row lo + i of column j of the slot's segment
    lo: np.ndarray
    hi: np.ndarray


@kernel
def missing_segment(cand, track, cache, k):
    """A segment some channel of step k may need whose columns are not cached, else -1."""
    for c in range(cand.seg.shape[1]):
        if not cand.valid[k, c]:
            continue
        s = cand.seg[k, c]
        if s >= 0 and cache.slot_of[s] < 0:
            return s
        if track.edge_x.size > 0:
            e = track.edge_seg[c % track.n_rails]
            if cache.slot_of[e] < 0:
                return e
    return -1


class Scratch(NamedTuple):
    """Scratch arrays of one case's step algebra (allocated once per kernel call; in a batch the
    cases take their steps' algebra one after another and share it)."""

    act: np.ndarray  #: (n_slots,) int: the active channels of the step
    old: np.ndarray  #: (n_slots,) their compressions at the step's start
    rhs: np.ndarray  #: (n,)
    dy: np.ndarray  #: (n,)
    tt: np.ndarray  #: (n_slots, n_slots)
    tq: np.ndarray
    qq: np.ndarray
    tz: np.ndarray
    sol: np.ndarray  #: (n_slots, 1 + n_slots)
    ty: np.ndarray  #: (n_slots,)
    delta: np.ndarray
    pbar: np.ndarray
    dq: np.ndarray  #: (n_q,) the vehicles' free increments
    work: Work  #: ``work.Work``
    oq: np.ndarray  #: (n_slots, n_slots) O_aᵀ A0⁻¹ q_b (``woodbury.gram``)


@kernel(allocates=True)
def make_scratch(track, n, nc, width):
    return Scratch(np.empty(nc, dtype=np.int64), np.empty(nc), np.empty(n), np.empty(n), np.empty((nc, nc)),
                   np.empty((nc, nc)), np.empty((nc, nc)), np.empty((nc, nc)), np.zeros((nc, 1 + nc)), np.empty(nc),
                   np.empty(nc), np.empty(nc), np.empty(track.vdof_wheel.size), make_work(nc, width),
                   np.empty((nc, nc)))


class Loop(NamedTuple):
    """Every array a step loop writes besides its bundles, allocated before the loop (:func:`make_loop`):
    the loops are compiled without numba's reference counting (``_nrt=False``), so they allocate
    nothing and make no array they would have to free. Without it, every array taken out of a
    bundle in a branch of the inlined step functions cost a pair of atomic reference-count calls,
    about 60 % of a one-wheel step on a small track."""

    scratch: Scratch  #: the step algebra's scratch (shared by the cases of a batch)
    per: Scratch  #: (B, ...) stacks of the per-case act, old, delta, pbar and dq
    z: np.ndarray  #: (n, B) the steps' increments
    v: np.ndarray  #: (n, B) scratch of ``free_rhs``
    on: np.ndarray  #: (B,) bool: the case takes this step
    ms: np.ndarray  #: (B,) int: its active channels
    probe: np.ndarray  #: (B,) scratch of ``advance_state``
    lift_stop: np.ndarray  #: (1,) bool: ``run_steps`` returns ``LIFT`` after a step in which a wheel lost contact


@kernel(allocates=True)
def make_loop(track, n, nb, nc, width):
    """The :class:`Loop` of B = ``nb`` cases of n DOFs and ``nc`` channel slots of ``width`` DOFs."""
    scratch = make_scratch(track, n, nc, width)
    per = Scratch(np.empty((nb, nc), dtype=np.int64), np.empty((nb, nc)), scratch.rhs, scratch.dy, scratch.tt,
                  scratch.tq, scratch.qq, scratch.tz, scratch.sol, scratch.ty, np.empty((nb, nc)), np.empty((nb, nc)),
                  np.empty((nb, track.vdof_wheel.size)), scratch.work, scratch.oq)
    return Loop(scratch, per, np.empty((n, nb)), np.empty((n, nb)), np.ones(nb, dtype=np.bool_),
                np.zeros(nb, dtype=np.int64), np.zeros(nb), np.zeros(1, dtype=np.bool_))


@kernel
def begin_step(track, cand, ch, st, k, scratch):
    """The channels of step k (``channels.classify``), the state moved to their hats
    (``hat_state.transfer_hats``), the active ones in ``scratch.act`` and their compressions at the
    step's start in ``scratch.old``; returns how many are active (-1: a transfer's matrix is singular)."""
    save_hats(ch)
    st.counters[1] += classify(track, cand, ch, st, k)
    if not transfer_hats(track, ch, st, scratch.work, scratch.rhs):
        return -1
    m = 0
    for c in range(ch.active.size):
        if ch.active[c]:
            scratch.act[m] = c
            m += 1
    for a in range(m):
        c = scratch.act[a]
        scratch.old[a] = ch.delta[c] if np.isfinite(ch.delta[c]) else kinematic_compression(track, ch, st, c)
    return m


@kernel
def finish_step(track, ch, st, cache, m, z, scratch):
    """From the free increment ``z`` (hats not yet corrected) to the step's increment in ``z`` and
    the channels' compressions and forces in ``scratch.delta``, ``scratch.pbar``; returns (status, value)."""
    act = scratch.act
    vehicle_free_increment(track, st, scratch.dq)
    bw = gram(track, ch, act, m, cache, scratch.tt, scratch.tq, scratch.qq, scratch.oq)
    for a in range(m):
        c = act[a]
        scratch.ty[a] = (local_dot(track, ch.seg[c], ch.t_obs[c], st.y)
                    + local_dot(track, ch.seg[c], ch.t_obs[c], z))
        for b in range(m):
            scratch.tz[a, b] = scratch.tt[a, b]
    nh, ps = woodbury(track, ch, scratch, m, z, bw)
    if nh < 0:
        return SINGULAR, 0.0
    status, value = _contact(track, ch, st, m, scratch, ps)
    if status != OK:
        return status, value
    woodbury_terms(track, ch, scratch, m, nh, bw)
    apply_increment(track, ch, scratch, m, nh, cache, z)
    hat_advance(track, ch, act, m, scratch.pbar, z)
    return OK, 0.0


def run_steps(frame, cand, rows, n_steps, step0, every):
    """Advance up to ``n_steps`` steps; returns (steps done, status, rows recorded, info, value).
    ``frame``: a :class:`~solver.jit_frame.Frame` of the bundles that stay from call to call, the track,
    channels, state, span cache and loop scratch (a one-case :class:`Loop`, ``make_loop(track, n, 1,
    ...)``), handed to the compiled :func:`step_loop` by address; the block's ``cand`` and ``rows``, new
    at every call, by value."""
    return _run_steps_at(frame.addresses, frame, cand, rows, n_steps, step0, every)


def run_steps_reference(frame, cand, rows, n_steps, step0, every):
    """:func:`run_steps` interpreted (``step_loop`` as Python, calling the compiled equation functions)."""
    track, ch, st, cache, lp = frame.bundles
    return step_loop.py_func(track, cand, ch, st, cache, rows, n_steps, step0, every, lp)


@compiled(nrt=False)
def _run_steps_at(addresses, frame, cand, rows, n_steps, step0, every):
    track, ch, st, cache, lp = bundle_refs(addresses, frame)
    return step_loop(track, cand, ch, st, cache, rows, n_steps, step0, every, lp)


@kernel
def step_loop(track, cand, ch, st, cache, rows, n_steps, step0, every, lp):
    """The loop of :func:`run_steps`, compiled into it (and run as Python by :func:`run_steps_reference`)."""
    track, cand, ch, st, cache, rows, lp = (by_ref(track), by_ref(cand), by_ref(ch), by_ref(st), by_ref(cache),
                                            by_ref(rows), by_ref(lp))
    scratch = lp.scratch
    z2 = lp.z
    z = flat(z2)
    y2, w2, yp2 = column(st.y), column(st.w), column(st.y_prev)
    live = lp.on
    live[0] = True
    n_rows = 0
    for k in range(n_steps):
        step = step0 + k + 1
        seg = missing_segment(cand, track, cache, k)
        if seg >= 0:
            return k, MISS, n_rows, seg, 0.0
        m = begin_step(track, cand, ch, st, k, scratch)
        if m < 0:
            return k, SINGULAR, n_rows, step, 0.0
        free_increment(track, st, ch, scratch.act, m, scratch.rhs, z)
        status, value = finish_step(track, ch, st, cache, m, z, scratch)
        if status != OK:
            return k, status, n_rows, step, value
        if advance_state(track, y2, w2, yp2, z2, live, lp.probe) > 0:
            return k, NONFINITE, n_rows, step, 0.0
        lifts = st.counters[2]
        advance_wheels(track, ch, st, m, scratch)
        if step % every == 0:
            record(track, ch, st, rows, n_rows, step)
            n_rows += 1
        if lp.lift_stop[0] and st.counters[2] != lifts:
            return k + 1, LIFT, n_rows, step, 0.0
    return n_steps, OK, n_rows, 0, 0.0


@kernel
def _contact(track, ch, st, m, scratch, ps):
    """Newton on the compressions of the active channels; returns (status, residual).

    A lone wheel's free increment is Δt v + Δt²/2 W/m_b and its channels are coupled through
    1/m_b; a vehicle's wheel takes its row of the vehicle's free increment ``dq`` and is coupled
    to every channel of the same vehicle through A_v⁻¹ (``solver.model.vehicle``). The rail couples
    channels up to ``ps`` apart (``woodbury``); a wheel's or a vehicle's channels are adjacent
    among the active ones (a vehicle's wheels are numbered in a row), and S's band covers them."""
    if m == 0:
        return OK, 0.0
    act, work = scratch.act, scratch.work
    dt = track.dt
    half = 0.5 * dt * dt
    nr = track.n_rails
    r0, s = work.r0, work.s
    first = work.cnt  # (free after woodbury) the first active channel of each channel's wheel or vehicle
    for a in range(m):
        i = act[a] // nr
        veh = track.wheel_veh[i]
        f = first[a - 1] if a > 0 else 0
        j = act[f] // nr
        first[a] = f if (j == i or (veh >= 0 and track.wheel_veh[j] == veh)) else a
        ps = max(ps, a - first[a])
    for a in range(m):
        c = act[a]
        i = c // nr
        veh = track.wheel_veh[i]
        if veh < 0:
            r0[a] = (st.u[i] + dt * st.v[i] + half * track.wheel_weight[i] / track.wheel_mass[i]
                     - scratch.ty[a] + ch.offset[c])
        else:
            r0[a] = st.u[i] + scratch.dq[track.veh_ptr[veh] + track.wheel_vdof[i]] - scratch.ty[a] + ch.offset[c]
        for b in range(max(0, a - ps), min(m, a + ps + 1)):
            s[a, b] = half * scratch.tz[a, b]
        if ch.hat_mass[c] > 0.0:  # the inertial hat's increment under the wheel (``hat_state.hat_row``)
            r0[a] -= ch.obs_weight[c] * ch.hat_b[c]  # seen at the observation point (``channels.hat_terms``)
            s[a, a] += 2.0 * ch.obs_weight[c] * ch.compliance[c]
        for b in range(first[a], a + 1):  # the channels of one wheel (through its mass) or one vehicle
            if veh < 0:
                s[a, b] += half / track.wheel_mass[i]
                if b != a:
                    s[b, a] += half / track.wheel_mass[i]
            else:
                vi, vj = track.wheel_vdof[i], track.wheel_vdof[act[b] // nr]
                s[a, b] += half * track.veh_ainv[veh, vi, vj]
                if b != a:
                    s[b, a] += half * track.veh_ainv[veh, vj, vi]
    its, status, value = solve_compressions(track, ch, scratch, m, ps)
    st.counters[0] += its
    return status, value


@kernel
def advance_wheels(track, ch, st, m, scratch):
    """The wheels and vehicles to the end of the step, and the channels' compressions."""
    act = scratch.act
    for i in range(st.u.size):
        st.step_force[i] = 0.0
    for a in range(m):
        st.step_force[act[a] // track.n_rails] += scratch.pbar[a]
    for i in range(st.u.size):
        if track.wheel_veh[i] < 0:
            st.u[i], st.v[i] = wheel_recursion(st.u[i], st.v[i], track.wheel_weight[i] - st.step_force[i],
                                               track.wheel_mass[i], track.dt)
    vehicle_advance(track, st, scratch.dq, st.step_force)
    for c in range(ch.active.size):
        ch.delta[c] = np.nan
    for a in range(m):
        ch.delta[act[a]] = scratch.delta[a]
    st.counters[2] += count_lifts(track, act, scratch.old, scratch.delta, m, st.u.size)


@kernel(inline=True)
def count_lifts(track, act, old, delta, m, n_wheels):
    """The wheels that lost contact over the step: compressed on some channel at its start
    (``old`` > 0) and on none at its end (``delta``; the ``m`` active channels ``act``)."""
    lifts = 0
    for i in range(n_wheels):
        was = False
        now = False
        for a in range(m):
            if act[a] // track.n_rails == i:
                was |= old[a] > 0.0
                now |= delta[a] > 0.0
        lifts += 1 if (was and not now) else 0
    return lifts


