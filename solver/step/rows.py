"""The recorded rows of the step loop (docs/model.md §11): :class:`Rows`, and :func:`record`, which
writes the state after a step into one row, with the field histories (every sleeper's displacement
and railpad and support forces, :func:`sleeper_fields`; the rail's deflection and rotation on the
grid and the joint bar's deflection, :func:`profile_fields`) from their constant operators
(:class:`FieldOps`, built by ``track_arrays.field_ops``)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..jit import by_ref, compiled, kernel
from ..model.elements.shapes import N_U
from ..model.mesh import count_below
from .channels import NORMAL, hat_amplitude, rail_deflection
from .contact import force
from .hat import hat_value, series_compliance
from .voigt import voigt


class FieldOps(NamedTuple):
    """The constant operators of a row's field histories (``track_arrays.field_ops``): the grid profiles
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


@kernel(call=True)
def record(track, ch, st, rows, row, step):
    """Write the state after ``step`` into row ``row``."""
    track, ch, st = by_ref(track), by_ref(ch), by_ref(st)  # (the loop's own versions of the kernels below)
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


@compiled(inline=True)
def _profile_rows(val, ind, row0, y, out):
    """out[g] = (P y)[row0 + g], P by rows of PROFILE_WIDTH entries (``FieldOps.prof_val``, ``prof_ind``). Compiled,
    so that the reference engine (which interprets the kernels) does not sum element by element in Python."""
    for g in range(out.size):
        i = row0 + g
        a = 0.0
        for k in range(PROFILE_WIDTH):
            a += val[i, k] * y[np.uint64(ind[i, k])]
        out[g] = a


@kernel
def profile_fields(ops, n_rails, y, amplitude, start, length, x_c, u, psi, bar):
    """The rail's deflection (with the hats: Δu w(x − a) of every slot's hat, on its rail's grid
    points within the segment) and rotation on the grid, and the joint bar's deflection: P y."""
    ng = u.size
    _profile_rows(ops.prof_val, ops.prof_ind, 0, y, u)
    _profile_rows(ops.prof_val, ops.prof_ind, ng, y, psi)
    _profile_rows(ops.prof_val, ops.prof_ind, 2 * ng, y, bar)
    for c in range(amplitude.size):
        a = amplitude[c]
        if a == 0.0:  # no hat
            continue
        r = c % n_rails
        lo, hi = ops.rail_ptr[r], ops.rail_ptr[r + 1]
        k = lo + count_below(ops.rail_x[lo:hi], start[c])  # the first point with x - a >= 0
        while k < hi:
            s = ops.rail_x[k] - start[c]
            if s > length[c]:
                break
            u[ops.rail_col[k]] += a * hat_value(s, length[c], x_c[c])
            k += 1
