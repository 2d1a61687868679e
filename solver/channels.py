"""Contact channels: which contacts a wheel has in a step, and of what kind (docs/model.md §8).

Every wheel has one channel slot per rail (slot c = wheel · n_rails + rail). On a continuous
track the one channel is always the normal contact under the wheel, with its moving hat. At a
joint, a rail's channel exists while the wheel centre is within the κ/α table's reach of that
rail's edge (s >= s_min, s the distance from the edge, positive over the rail), and its kind
follows from the state at the start of the step: with E the rail edge, a the rail surface's
outward unit tangent at E and v = C - E (C the wheel centre),

* a·v > 0: contact at the edge, δ = R - |v| (``contact.edge_kinematic``), load at the end element;
* else, wheel over the rail: the normal contact under the wheel (with its hat);
* else (wheel past the end, end sloping away): contact with the plane through E,
  u = u_E + θ_E (x - x_E).

What depends on the wheel positions only (κ, α, the normal load with its hat, the surface
height) is built for a block of steps by :func:`candidates`; :func:`classify` (compiled) makes
the choice each step.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from .contact import POWER, edge_compression, force
from .hat import HatArrays, hat_slope
from .step_algebra import local_dot

NONE, NORMAL, EDGE, PLANE = 0, 1, 2, 3
MODE_NAMES = ("", "normal", "edge", "plane")


class Candidates(NamedTuple):
    """Position-only channel data of a block of K steps; (K, n_slots[, width]) arrays."""

    x: np.ndarray  #: (K, n_wheels) wheel positions
    valid: np.ndarray  #: the channel may exist (within the edge table's reach)
    edge_distance: np.ndarray  #: s from the rail's edge, positive over the rail (inf: no edge)
    coef: np.ndarray  #: c of P = c δ^α
    alpha: np.ndarray
    seg: np.ndarray  #: global hat segment of the normal contact (-1: the wheel is off this rail)
    n_local: np.ndarray  #: N on the segment's basis
    q_local: np.ndarray  #: the hat coupling q
    compliance: np.ndarray  #: 1/k_hh (0: no hat)
    seg_start: np.ndarray
    seg_length: np.ndarray
    x_c: np.ndarray
    offset: np.ndarray  #: rail-surface height under the wheel


class Channels(NamedTuple):
    """The channels of the current step, per slot; the kernel updates them in place."""

    active: np.ndarray  #: (n_slots,) bool
    mode: np.ndarray  #: NONE / NORMAL / EDGE / PLANE
    seg: np.ndarray
    t_local: np.ndarray  #: (n_slots, width) load/observation vector T = N - C q on the segment's basis
    q_local: np.ndarray
    compliance: np.ndarray
    dx2: np.ndarray  #: squared horizontal distance wheel centre - edge (edge contact), else 0
    offset: np.ndarray
    coef: np.ndarray
    alpha: np.ndarray
    seg_start: np.ndarray
    seg_length: np.ndarray
    x_c: np.ndarray
    delta: np.ndarray  #: compression δ, NaN where there is no channel


def empty_channels(n_slots: int, width: int) -> Channels:
    z = [np.zeros(n_slots) for _ in range(10)]
    return Channels(np.zeros(n_slots, dtype=np.bool_), np.zeros(n_slots, dtype=np.int64),
                    np.zeros(n_slots, dtype=np.int64), np.zeros((n_slots, width)), np.zeros((n_slots, width)),
                    *z[:8], np.full(n_slots, np.nan))


class CandidateStore:
    """Storage that :func:`candidates_at` reuses from block to block: each block overwrites the
    last one's arrays. Fresh arrays of a block's size (megabytes) would be faulted in page by
    page on every block, which cost about half as much again as filling them."""

    def __init__(self) -> None:
        self._flat: dict[str, np.ndarray] = {}

    def take(self, name: str, shape: tuple[int, ...], dtype: type) -> np.ndarray:
        """A C-contiguous array of ``shape`` (contents undefined), reusing the one last taken
        under ``name`` if it is large enough."""
        need = math.prod(shape)
        a = self._flat.get(name)
        if a is None or a.size < need or a.dtype != dtype:
            a = self._flat[name] = np.empty(need, dtype=dtype)
        return a[:need].reshape(shape)


def candidates(model: object, steps: np.ndarray, store: CandidateStore | None = None) -> Candidates:
    """Channel data of every wheel and rail at the given steps (vectorised over steps and wheels)."""
    x = model.wheel_positions(np.asarray(steps) * model.dt).reshape(len(steps), -1)
    return candidates_at(model, x, store)


def candidates_at(model: object, x: np.ndarray, store: CandidateStore | None = None) -> Candidates:
    """Channel data of wheels at positions ``x`` (K, n_wheels), in ``store``'s arrays if given
    (they hold the previous block's data until this call)."""
    m = model
    sc = m.base
    x = np.ascontiguousarray(x, dtype=float)
    kk, nw = x.shape
    nr, width = len(m.rails), m.width
    shape = (kk, nw, nr)
    take = (store if store is not None else CandidateStore()).take
    valid = take("valid", shape, np.bool_)
    valid.fill(True)
    dist = take("dist", shape, np.float64)
    dist.fill(np.inf)
    coef = take("coef", shape, np.float64)
    coef.fill(float(sc.contact.stiffness))
    alpha = take("alpha", shape, np.float64)
    alpha.fill(1.5)
    hr = HatArrays(take("seg", shape, np.int64), take("n_local", (*shape, width), np.float64),
                 take("q_local", (*shape, width), np.float64),
                 *(take(f, shape, np.float64) for f in ("compliance", "x_c", "start", "length")))
    off = take("offset", shape, np.float64)
    off.fill(0.0)
    flat_depth = m.wheel_flat_depth(x)  # (the same on every rail)
    for r, hats in enumerate(m.hats):
        on = np.ones((kk, nw), dtype=bool)
        if m.edges:
            e = m.edges[r]
            table = m.joint.edge_table
            s = (e.x - x) * e.direction
            dist[:, :, r] = s
            valid[:, :, r] = s >= table.s_min
            kap, alp = table.at(s)
            alpha[:, :, r] = alp
            # P = κ k_c δ_ref^{3/2} (δ/δ_ref)^α with δ_ref the static Hertz compression of the wheel
            delta_ref = (m.static_wheel_load / sc.contact.stiffness) ** (2.0 / 3.0)
            coef[:, :, r] = kap * sc.contact.stiffness * delta_ref[None, :] ** (1.5 - alp)
            on = s >= 0
        hats.fill(x, on, r, int(m.segment_first[r]), hr)
        off[on, r] = m.surface_offset(x[on], r) - flat_depth[on]
    flat = (kk, nw * nr)
    return Candidates(x, *(v.reshape(flat) for v in (valid, dist, coef, alpha, hr.seg)),
                      hr.n_local.reshape(*flat, width), hr.q_local.reshape(*flat, width),
                      *(v.reshape(flat) for v in (hr.compliance, hr.start, hr.length, hr.x_c, off)))


@njit(cache=True, error_model="numpy", inline="always")
def hat_amplitude(track, ch, st, c):
    """Δu = C (P - qᵀy) of slot c's hat (0 without one)."""
    if not ch.active[c] or ch.compliance[c] <= 0.0:
        return 0.0
    p = force(track.law, ch.coef[c], ch.alpha[c], ch.delta[c])
    return ch.compliance[c] * (p - local_dot(track, ch.seg[c], ch.q_local[c], st.y))


@njit(cache=True, error_model="numpy", inline="always")
def kinematic_compression(track, ch, st, c):
    """δ of slot c from the current state, without the hat's series term."""
    s = st.u[c // track.n_rails] - local_dot(track, ch.seg[c], ch.t_local[c], st.y) + ch.offset[c]
    return edge_compression(track.radius, ch.dx2[c], s)


@njit(cache=True, error_model="numpy", inline="always")
def edge_slope(track, ch, st, r):
    """Rail r's slope u'(x_E) at its edge in the start-of-step state: N'(x_E) y plus the slopes of
    the hats on that rail (a hat tilts its segment)."""
    nr = track.n_rails
    th = local_dot(track, track.edge_seg[r], track.edge_t[r], st.y)
    for c in range(ch.active.size):
        if c % nr == r and ch.active[c] and ch.compliance[c] > 0.0:
            amp = hat_amplitude(track, ch, st, c)
            th += amp * hat_slope(track.edge_x[r] - ch.seg_start[c], ch.seg_length[c], ch.x_c[c])
    return th


@njit(cache=True, error_model="numpy", inline="always")
def classify(track, cand, ch, st, k):
    """Set the channels of step k of the block ``cand`` from the start-of-step state; returns the
    number of slots whose channel appeared, disappeared or changed kind."""
    n_slots = ch.active.size
    nr = track.n_rails
    edges = track.edge_x.size > 0
    width = ch.t_local.shape[1]
    slope0 = edge_slope(track, ch, st, 0) if edges else 0.0  # (no array: the step loop allocates nothing;
    slope1 = edge_slope(track, ch, st, 1) if edges and nr > 1 else 0.0  # a track has one or two rails)
    changes = 0
    for c in range(n_slots):
        before = ch.mode[c] if ch.active[c] else NONE
        mode = NONE
        if cand.valid[k, c]:
            mode = NORMAL
            if edges:
                r = c % nr
                i = c // nr
                s_kin = st.u[i] - local_dot(track, track.edge_seg[r], track.edge_u[r], st.y) + track.edge_off[r]
                slope = slope0 if r == 0 else slope1
                a_dot_v = -cand.edge_distance[k, c] - track.edge_dir[r] * slope * (track.radius - s_kin)
                if a_dot_v > 0.0:
                    mode = EDGE
                elif cand.edge_distance[k, c] < 0.0:
                    mode = PLANE
        ch.active[c] = mode != NONE
        ch.mode[c] = mode
        if mode == NORMAL:
            ch.seg[c] = cand.seg[k, c]
            ch.compliance[c] = cand.compliance[k, c]
            for q in range(width):
                ch.q_local[c, q] = cand.q_local[k, c, q]
                ch.t_local[c, q] = cand.n_local[k, c, q] - ch.compliance[c] * ch.q_local[c, q]
            ch.dx2[c] = 0.0
            ch.offset[c] = cand.offset[k, c]
            ch.seg_start[c], ch.seg_length[c], ch.x_c[c] = cand.seg_start[k, c], cand.seg_length[k, c], cand.x_c[k, c]
        elif mode != NONE:
            r = c % nr
            dx = cand.x[k, c // nr] - track.edge_x[r]
            ch.seg[c] = track.edge_seg[r]
            ch.compliance[c] = 0.0
            for q in range(width):
                ch.q_local[c, q] = 0.0
                ch.t_local[c, q] = track.edge_u[r, q] + (dx * track.edge_t[r, q] if mode == PLANE else 0.0)
            ch.dx2[c] = dx * dx if mode == EDGE else 0.0
            ch.offset[c] = track.edge_off[r]
        ch.coef[c] = cand.coef[k, c]
        ch.alpha[c] = cand.alpha[k, c]
        if mode != before:
            changes += 1
    return changes


def law_kind(model: object) -> int:
    """The law of every channel: the scenario's, or the modified Hertz (power) law at a joint."""
    return POWER if model.edges else model.law_kind
