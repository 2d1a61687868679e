"""The step loop (docs/model.md §6, §11): compiled, and the one loop of every track and engine.

:func:`run_steps` advances a :class:`~solver.stepper.Stepper`'s state by up to ``n_steps``
steps per call. Each step:

1. checks that the cached columns of every segment a channel may need are there (else it
   returns ``MISS`` and the segment, and the caller solves them);
2. sets the channels (``channels.classify``);
3. takes the step algebra (``step_algebra``): free increment, Gram matrices, Woodbury, Newton
   on the compressions, rail update, wheel recursion;
4. records a row when the global step is a multiple of ``every``.

The data come as typed bundles (named tuples): :class:`TrackArrays` (constant),
``channels.Candidates`` (position-only data of the block of steps), ``channels.Channels`` and
:class:`State` (the state, updated in place), :class:`SpanCache` and :class:`Rows`, and the
loop's scratch :class:`Loop`. The loops allocate nothing and are compiled without reference
counting (``_nrt=False``): the step functions they inline are free of its atomic calls.
The reference engine runs this same function interpreted (``run_steps.py_func``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .channels import NORMAL, Candidates, Channels, classify, hat_amplitude, kinematic_compression, rail_deflection
from .contact import force
from .elements.shapes import N_U
from .hat import hat_value, series_compliance
from .hat_state import free_increment, hat_advance, hat_rhs, save_hats, transfer_hats
from .jit import compiled, kernel
from .step_algebra import (
    MISS,
    NONFINITE,
    OK,
    SINGULAR,
    BandFactor,
    add_velocity_step,
    advance_state,
    apply_increment,
    band_solve_many,
    free_rhs,
    gram,
    local_dot,
    make_work,
    solve_compressions,
    wheel_recursion,
    woodbury,
    woodbury_terms,
)
from .vehicle import vehicle_advance, vehicle_free_increment
from .voigt import voigt


class TrackArrays(NamedTuple):
    """Everything constant over a run, as arrays."""

    dt: float
    law: int  #: ``contact.LINEAR`` or ``contact.POWER``
    radius: float  #: wheel radius [m] (edge contact)
    n_rails: int
    k_band: np.ndarray  #: (n, 2h + 1) Δt²/2 K in band rows (``step_algebra.band_product``) ...
    k_row: np.ndarray  #: ... and COO of its entries outside them
    k_col: np.ndarray
    k_half: np.ndarray
    c_row: np.ndarray  #: COO of Δt²/2 C
    c_col: np.ndarray
    c_half: np.ndarray
    factor: BandFactor  #: A0's Cholesky factor by rows of its envelope (``step_algebra.band_solve``)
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
    # vehicles (``solver.vehicle``): DOFs q of vehicle v are rows veh_ptr[v]:veh_ptr[v + 1]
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
    counters: np.ndarray  #: [Newton iterations, contact changes]
    qb: np.ndarray = _NO_BODIES  #: vehicle body DOFs (frames, car bodies; ``solver.vehicle``)
    wb: np.ndarray = _NO_BODIES  #: their velocities


class SpanCache(NamedTuple):
    """Z_s = A0⁻¹ E_s of some segments on rows [lo, hi) (``Stepper.load_segment``)."""

    slot_of: np.ndarray  #: (n_seg,) slot of each segment, -1 if not cached
    pool: np.ndarray  #: (n_slots, rows, width): [slot, i, j] is row lo + i of column j of the slot's segment
    lo: np.ndarray
    hi: np.ndarray


class FieldOps(NamedTuple):
    """The constant operators of a row's field histories (``stepper.field_ops``): the grid profiles
    are one sparse operator P on the state, the sleeper outputs are the Voigt units' step forces
    (``voigt``) on the observed rows O y, O y_prev summed per sleeper."""

    prof_ind: np.ndarray  #: (rows, PROFILE_WIDTH) P by rows [u on the grid | ψ | the joint bar's u on its grid]:
    prof_val: np.ndarray  #: row i is Σ_k prof_val[i, k] y[prof_ind[i, k]] (a short row padded with zeros)
    rail_ptr: np.ndarray  #: (n_rails + 1,): rail r's grid points are rail_col[rail_ptr[r]:rail_ptr[r + 1]] ...
    rail_col: np.ndarray  #: ... (columns of the grid, in increasing x) ...
    rail_x: np.ndarray  #: ... at these x [m]
    cp_k: np.ndarray  #: (n_cp,) the Voigt units (the first n_cp rows of O): stiffness, damping ...
    cp_c: np.ndarray
    cp_pad: np.ndarray  #: ... the sleeper a railpad belongs to (-1: not a railpad) ...
    cp_support: np.ndarray  #: ... and a support's (-1: not a support)
    fixed: np.ndarray  #: (n_sleepers,) bool: fixed to the ground (its support force is its pad force)


#: the entries of a row of the profile operator: an element's deflection DOFs (its rotation has as
#: many or fewer); a constant, so that the compiled row products are unrolled
PROFILE_WIDTH = N_U


class Rows(NamedTuple):
    """Recorded rows of one call (R rows). The field histories (sleeper_u ... bar_u) have R rows or 0
    (none recorded); with them, ``record`` writes every field of a row in the loop."""

    step: np.ndarray  #: (R,)
    wheel_u: np.ndarray  #: (R, n_wheels)
    wheel_v: np.ndarray
    step_force: np.ndarray
    rail_u_under_wheel: np.ndarray
    force: np.ndarray  #: (R, n_slots) P(δ) at the step's end
    delta: np.ndarray
    mode: np.ndarray
    hat_amplitude: np.ndarray
    seg_start: np.ndarray
    seg_length: np.ndarray
    x_c: np.ndarray
    y: np.ndarray  #: (R, n), filled on the rows whose step is a multiple of state_steps; (0, n): no states
    y_prev: np.ndarray
    body_u: np.ndarray  #: (R, n_bodies) vehicle body DOFs
    body_v: np.ndarray
    obs: np.ndarray  #: (R, n_obs) O y and O y_prev (the sleeper outputs' data) on every row, or (0, n_obs)
    obs_prev: np.ndarray
    state_steps: np.ndarray  #: (R,) int: the states y, y_prev and the grid profiles are recorded on its multiples
    sleeper_u: np.ndarray  #: (R, n_sleepers) [m], on every row
    pad_force: np.ndarray  #: (R, n_sleepers) step forces [N]
    support_force: np.ndarray
    rail_u: np.ndarray  #: (R, n_grid) [m] with the hats, on the rows of state_steps (NaN on the others)
    rail_psi: np.ndarray  #: (R, n_grid) [rad]
    bar_u: np.ndarray  #: (R, n_bar) [m] (n_bar = 0 without a joint bar)
    ops: FieldOps  #: (constant: not per row)


def map_rows(rows: Rows, f) -> Rows:
    """``rows`` with ``f`` applied to each per-row array (``ops`` kept as it is)."""
    return Rows(*(f(v) for v in rows[:-1]), rows.ops)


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
    work: object  #: ``step_algebra.Work``


@kernel(allocates=True)
def make_scratch(track, n, nc, width):
    return Scratch(np.empty(nc, dtype=np.int64), np.empty(nc), np.empty(n), np.empty(n), np.empty((nc, nc)),
                   np.empty((nc, nc)), np.empty((nc, nc)), np.empty((nc, nc)), np.zeros((nc, 1 + nc)), np.empty(nc),
                   np.empty(nc), np.empty(nc), np.empty(track.vdof_wheel.size), make_work(nc, width))


class Loop(NamedTuple):
    """Every array a step loop writes besides its bundles, allocated before the loop (:func:`make_loop`):
    the loops are compiled without numba's reference counting (``_nrt=False``), so they allocate
    nothing and make no array they would have to free. Without it, every array taken out of a
    bundle in a branch of the inlined step functions cost a pair of atomic reference-count calls,
    about 60 % of a one-wheel step on a small track."""

    sc: Scratch  #: the step algebra's scratch (shared by the cases of a batch)
    per: Scratch  #: (B, ...) stacks of the per-case act, old, delta, pbar and dq
    z: np.ndarray  #: (n, B) the steps' increments
    v: np.ndarray  #: (n, B) scratch of ``free_rhs``
    on: np.ndarray  #: (B,) bool: the case takes this step
    ms: np.ndarray  #: (B,) int: its active channels
    probe: np.ndarray  #: (B,) scratch of ``advance_state``


@kernel(allocates=True)
def make_loop(track, n, nb, nc, width):
    """The :class:`Loop` of B = ``nb`` cases of n DOFs and ``nc`` channel slots of ``width`` DOFs."""
    sc = make_scratch(track, n, nc, width)
    per = Scratch(np.empty((nb, nc), dtype=np.int64), np.empty((nb, nc)), sc.rhs, sc.dy, sc.tt, sc.tq, sc.qq,
                  sc.tz, sc.sol, sc.ty, np.empty((nb, nc)), np.empty((nb, nc)),
                  np.empty((nb, track.vdof_wheel.size)), sc.work)
    return Loop(sc, per, np.empty((n, nb)), np.empty((n, nb)), np.ones(nb, dtype=np.bool_),
                np.zeros(nb, dtype=np.int64), np.zeros(nb))


@kernel
def begin_step(track, cand, ch, st, k, sc):
    """The channels of step k (``channels.classify``), the state moved to their hats
    (``hat_state.transfer_hats``), the active ones in ``sc.act`` and their compressions at the
    step's start in ``sc.old``; returns how many are active (-1: a transfer's matrix is singular)."""
    save_hats(ch)
    st.counters[1] += classify(track, cand, ch, st, k)
    if not transfer_hats(track, ch, st, sc.work, sc.rhs):
        return -1
    m = 0
    for c in range(ch.active.size):
        if ch.active[c]:
            sc.act[m] = c
            m += 1
    for a in range(m):
        c = sc.act[a]
        sc.old[a] = ch.delta[c] if np.isfinite(ch.delta[c]) else kinematic_compression(track, ch, st, c)
    return m


@kernel
def finish_step(track, ch, st, cache, m, z, sc):
    """From the free increment ``z`` (hats not yet corrected) to the step's increment in ``z`` and
    the channels' compressions and forces in ``sc.delta``, ``sc.pbar``; returns (status, value)."""
    act = sc.act
    vehicle_free_increment(track, st, sc.dq)
    bw = gram(track, ch, act, m, cache, sc.tt, sc.tq, sc.qq)
    for a in range(m):
        c = act[a]
        sc.ty[a] = (local_dot(track, ch.seg[c], ch.t_local[c], st.y)
                    + local_dot(track, ch.seg[c], ch.t_local[c], z))
        for b in range(m):
            sc.tz[a, b] = sc.tt[a, b]
    nh, ps = woodbury(track, ch, act, m, z, sc.tq, sc.qq, sc.tz, sc.ty, sc.sol, sc.work, bw)
    if nh < 0:
        return SINGULAR, 0.0
    status, value = _contact(track, ch, st, m, sc, ps)
    if status != OK:
        return status, value
    woodbury_terms(track, ch, act, m, sc.tq, sc.pbar, sc.sol, nh, bw, sc.work)
    apply_increment(track, ch, act, m, sc.pbar, sc.work.beta, nh, cache, z, sc.rhs, sc.dy, sc.work)
    hat_advance(track, ch, act, m, sc.pbar, z)
    return OK, 0.0


@compiled(nrt=False)
def run_steps(track, cand, ch, st, cache, rows, n_steps, step0, every, lp):
    """Advance up to ``n_steps`` steps; returns (steps done, status, rows recorded, info, value).
    ``lp``: a one-case :class:`Loop` (``make_loop(track, n, 1, ...)``)."""
    n = st.y.size
    sc = lp.sc
    z2 = lp.z
    z = z2.reshape(n)
    y2, w2, yp2 = st.y.reshape((n, 1)), st.w.reshape((n, 1)), st.y_prev.reshape((n, 1))
    live = lp.on
    live[0] = True
    n_rows = 0
    for k in range(n_steps):
        step = step0 + k + 1
        seg = missing_segment(cand, track, cache, k)
        if seg >= 0:
            return k, MISS, n_rows, seg, 0.0
        m = begin_step(track, cand, ch, st, k, sc)
        if m < 0:
            return k, SINGULAR, n_rows, step, 0.0
        free_increment(track, st, ch, sc.act, m, sc.rhs, z)
        status, value = finish_step(track, ch, st, cache, m, z, sc)
        if status != OK:
            return k, status, n_rows, step, value
        if advance_state(track, y2, w2, yp2, z2, live, lp.probe) > 0:
            return k, NONFINITE, n_rows, step, 0.0
        advance_wheels(track, ch, st, m, sc)
        if step % every == 0:
            record(track, ch, st, rows, n_rows, step)
            n_rows += 1
    return n_steps, OK, n_rows, 0, 0.0


@kernel
def _contact(track, ch, st, m, sc, ps):
    """Newton on the compressions of the active channels; returns (status, residual).

    A lone wheel's free increment is Δt v + Δt²/2 W/m_b and its channels are coupled through
    1/m_b; a vehicle's wheel takes its row of the vehicle's free increment ``dq`` and is coupled
    to every channel of the same vehicle through A_v⁻¹ (``solver.vehicle``). The rail couples
    channels up to ``ps`` apart (``woodbury``); a wheel's or a vehicle's channels are adjacent
    among the active ones (a vehicle's wheels are numbered in a row), and S's band covers them."""
    if m == 0:
        return OK, 0.0
    act, work = sc.act, sc.work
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
            r0[a] = (st.u[i] + dt * st.v[i] + half * track.wheel_weight[i] / track.wheel_mass[i] - sc.ty[a]
                     + ch.offset[c])
        else:
            r0[a] = st.u[i] + sc.dq[track.veh_ptr[veh] + track.wheel_vdof[i]] - sc.ty[a] + ch.offset[c]
        for b in range(max(0, a - ps), min(m, a + ps + 1)):
            s[a, b] = half * sc.tz[a, b]
        if ch.hat_mass[c] > 0.0:  # the inertial hat's increment under the wheel (``hat_state.hat_row``)
            r0[a] -= ch.hat_b[c]
            s[a, a] += 2.0 * ch.compliance[c]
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
    its, status, value = solve_compressions(track, ch, act, m, sc.old, r0, s, sc.delta, sc.pbar, work, ps)
    st.counters[0] += its
    return status, value


@kernel
def advance_wheels(track, ch, st, m, sc):
    """The wheels and vehicles to the end of the step, and the channels' compressions."""
    act = sc.act
    for i in range(st.u.size):
        st.step_force[i] = 0.0
    for a in range(m):
        st.step_force[act[a] // track.n_rails] += sc.pbar[a]
    for i in range(st.u.size):
        if track.wheel_veh[i] < 0:
            st.u[i], st.v[i] = wheel_recursion(st.u[i], st.v[i], track.wheel_weight[i] - st.step_force[i],
                                               track.wheel_mass[i], track.dt)
    vehicle_advance(track, st, sc.dq, st.step_force)
    for c in range(ch.active.size):
        ch.delta[c] = np.nan
    for a in range(m):
        ch.delta[act[a]] = sc.delta[a]


@kernel
def record(track, ch, st, rows, row, step):
    """Write the state after ``step`` into row ``row``."""
    rows.step[row] = step
    nr = track.n_rails
    for i in range(st.u.size):
        rows.wheel_u[row, i] = st.u[i]
        rows.wheel_v[row, i] = st.v[i]
        rows.step_force[row, i] = st.step_force[i]
        rows.rail_u_under_wheel[row, i] = np.nan  # no normal contact: no rail point under the wheel
    for c in range(ch.active.size):
        rows.delta[row, c] = ch.delta[c]
        rows.mode[row, c] = ch.mode[c] if ch.active[c] else 0
        rows.force[row, c] = 0.0
        rows.hat_amplitude[row, c] = 0.0
        if not ch.active[c]:
            continue
        p = force(track.law, ch.coef[c], ch.alpha[c], ch.delta[c])
        rows.force[row, c] = p
        if ch.mode[c] == NORMAL:
            rows.rail_u_under_wheel[row, c // nr] = rail_deflection(track, ch, st, c) + series_compliance(ch, c) * p
        rows.hat_amplitude[row, c] = hat_amplitude(track, ch, st, c)
        rows.seg_start[row, c], rows.seg_length[row, c], rows.x_c[row, c] = ch.seg_start[c], ch.seg_length[c], ch.x_c[c]
    for j in range(st.qb.size):
        rows.body_u[row, j] = st.qb[j]
        rows.body_v[row, j] = st.wb[j]
    for i in range(track.obs_ptr.size - 1 if rows.obs.shape[0] > row else 0):
        a = 0.0
        b = 0.0
        for p in range(track.obs_ptr[i], track.obs_ptr[i + 1]):
            j = np.uint64(track.obs_ind[p])
            a += track.obs_val[p] * st.y[j]
            b += track.obs_val[p] * st.y_prev[j]
        rows.obs[row, i] = a
        rows.obs_prev[row, i] = b
    full = step % rows.state_steps[row] == 0
    if rows.y.shape[0] > row and full:
        for r in range(st.y.size):
            rows.y[row, r] = st.y[r]
            rows.y_prev[row, r] = st.y_prev[r]
    if rows.sleeper_u.shape[0] > row:
        sleeper_fields(rows.ops, track.dt, rows.obs[row], rows.obs_prev[row], rows.sleeper_u[row],
                       rows.pad_force[row], rows.support_force[row])
        if full:
            profile_fields(rows.ops, nr, st.y, rows.hat_amplitude[row], rows.seg_start[row], rows.seg_length[row],
                           rows.x_c[row], rows.rail_u[row], rows.rail_psi[row], rows.bar_u[row])
        else:  # absent, not 0
            for g in range(rows.rail_u.shape[1]):
                rows.rail_u[row, g] = np.nan
                rows.rail_psi[row, g] = np.nan
            for g in range(rows.bar_u.shape[1]):
                rows.bar_u[row, g] = np.nan


@kernel
def sleeper_fields(ops, dt, obs, obs_prev, u, pad, support):
    """Every sleeper's displacement and railpad and support step forces (``voigt``) from a row's
    observed O y, O y_prev (``TrackModel.observation``: the Voigt units' elongations, then the
    sleepers' displacements); a sleeper fixed to the ground has its pad force as support force."""
    n_cp = ops.cp_k.size
    for s in range(u.size):
        u[s] = obs[n_cp + s]
        pad[s] = 0.0
        support[s] = 0.0
    for p in range(n_cp):
        f = voigt(ops.cp_k[p], ops.cp_c[p], obs[p], obs_prev[p], dt)
        if ops.cp_pad[p] >= 0:
            pad[ops.cp_pad[p]] += f
        elif ops.cp_support[p] >= 0:
            support[ops.cp_support[p]] += f
    for s in range(u.size):
        if ops.fixed[s]:
            support[s] = pad[s]


@kernel(inline=True)
def _profile_row(ops, i, y):
    a = 0.0
    for k in range(PROFILE_WIDTH):
        a += ops.prof_val[i, k] * y[np.uint64(ops.prof_ind[i, k])]
    return a


@kernel
def profile_fields(ops, n_rails, y, amplitude, start, length, x_c, u, psi, bar):
    """The rail's deflection (with the hats: Δu w(x − a) of every slot's hat, on its rail's grid
    points within the segment) and rotation on the grid, and the joint bar's deflection: P y."""
    ng = u.size
    for g in range(ng):
        u[g] = _profile_row(ops, g, y)
        psi[g] = _profile_row(ops, ng + g, y)
    for g in range(bar.size):
        bar[g] = _profile_row(ops, 2 * ng + g, y)
    for c in range(amplitude.size):
        a = amplitude[c]
        if a == 0.0:  # no hat
            continue
        r = c % n_rails
        lo, hi = ops.rail_ptr[r], ops.rail_ptr[r + 1]
        k = lo + np.searchsorted(ops.rail_x[lo:hi], start[c])  # the first point with x - a >= 0
        while k < hi:
            s = ops.rail_x[k] - start[c]
            if s > length[c]:
                break
            u[ops.rail_col[k]] += a * hat_value(s, length[c], x_c[c])
            k += 1


# ---------------------------------------------------------------- cases stepped together
@kernel(inline=True)
def case_state(st, b):
    """Case b's :class:`State` in a batch's: its columns of the (n, B) arrays, its rows of the others."""
    return State(st.y[:, b], st.w[:, b], st.y_prev[:, b], st.u[b], st.v[b], st.step_force[b], st.counters[b],
                 st.qb[b], st.wb[b])


@kernel(inline=True)
def case_channels(ch, b):
    return Channels(ch.active[b], ch.mode[b], ch.seg[b], ch.t_local[b], ch.q_local[b], ch.compliance[b], ch.dx2[b],
                    ch.offset[b], ch.coef[b], ch.alpha[b], ch.seg_start[b], ch.seg_length[b], ch.x_c[b], ch.delta[b],
                    ch.k_local[b], ch.m_local[b], ch.hat_mass[b], ch.hat_stiffness[b], ch.eta[b], ch.eta_v[b],
                    ch.hat_r[b], ch.hat_b[b], ch.zk[b], ch.zm[b], ch.z_win[b], ch.prev_seg[b], ch.prev_xc[b],
                    ch.prev_mass[b])


@kernel(inline=True)
def case_candidates(cand, b):
    return Candidates(cand.x[b], cand.valid[b], cand.edge_distance[b], cand.coef[b], cand.alpha[b], cand.seg[b],
                      cand.n_local[b], cand.q_local[b], cand.compliance[b], cand.seg_start[b], cand.seg_length[b],
                      cand.x_c[b], cand.offset[b], cand.m_local[b], cand.mass[b])


@kernel(inline=True)
def case_rows(rows, b):
    return Rows(rows.step[b], rows.wheel_u[b], rows.wheel_v[b], rows.step_force[b], rows.rail_u_under_wheel[b],
                rows.force[b], rows.delta[b], rows.mode[b], rows.hat_amplitude[b], rows.seg_start[b],
                rows.seg_length[b], rows.x_c[b], rows.y[b], rows.y_prev[b], rows.body_u[b], rows.body_v[b],
                rows.obs[b], rows.obs_prev[b], rows.state_steps[b], rows.sleeper_u[b], rows.pad_force[b],
                rows.support_force[b], rows.rail_u[b], rows.rail_psi[b], rows.bar_u[b], rows.ops)


@kernel(inline=True)
def case_scratch(sc, per, b):
    """The shared scratch ``sc`` with case b's own act, old, delta, pbar and dq (``per``: their (B, ...) stacks)."""
    return Scratch(per.act[b], per.old[b], sc.rhs, sc.dy, sc.tt, sc.tq, sc.qq, sc.tz, sc.sol, sc.ty, per.delta[b],
                   per.pbar[b], per.dq[b], sc.work)


@compiled(nrt=False)
def run_steps_batch(track, cand, ch, st, cache, rows, k0, n_steps, step0, every, ctl, lp):
    """:func:`run_steps` for B cases of one model at once (``solver.batch``): the bundles hold the
    cases stacked (the state's vectors as columns of (n, B) arrays), and every step's free
    increments are one multi-right-hand-side banded solve (``step_algebra.band_solve_many``).
    The cases share one :class:`SpanCache` (the columns A0⁻¹ E_s depend on the model only).

    ``ctl`` (:class:`BatchControl`): case b takes steps up to ``ctl.last[b]`` while ``ctl.live[b]``;
    a case that fails is stopped (``live`` cleared, ``fail`` = status, step, value) and the others
    go on. The steps are rows k0, k0 + 1, ... of the block ``cand``; case b's rows are recorded
    from row ``ctl.n_rows[b]`` of ``rows`` on (the count is updated). Returns (steps done, status,
    case, info): ``MISS`` with the case and the segment whose columns it needs, before any case
    took that step, else ``OK``. ``lp``: a :class:`Loop` of B cases."""
    nb = st.y.shape[1]
    sc, per, ms, z, v, on = lp.sc, lp.per, lp.ms, lp.z, lp.v, lp.on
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
                                   case_scratch(sc, per, b))
                if ms[b] < 0:
                    _stop(ctl, on, b, SINGULAR, step, 0.0)
        free_rhs(track, st.y, st.w, z, v)
        for b in range(nb):
            if on[b]:
                stb, chb, scb = case_state(st, b), case_channels(ch, b), case_scratch(sc, per, b)
                hat_rhs(track, chb, scb.act, ms[b], stb, z[:, b])
        band_solve_many(track.factor, z)
        add_velocity_step(track, st.w, z)
        for b in range(nb):
            if on[b]:
                status, value = finish_step(track, case_channels(ch, b), case_state(st, b), cache,
                                            ms[b], z[:, b], case_scratch(sc, per, b))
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
                advance_wheels(track, chb, stb, ms[b], case_scratch(sc, per, b))
                if step % every == 0:
                    record(track, chb, stb, case_rows(rows, b), ctl.n_rows[b], step)
                    ctl.n_rows[b] += 1
    return n_steps, OK, 0, 0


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
