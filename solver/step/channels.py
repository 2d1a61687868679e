"""Contact channels: which contacts a wheel has in a step, and of what kind (docs/model.md §8).

Every wheel has one channel slot per rail (slot c = wheel · n_rails + rail). On a continuous
track the one channel is always the normal contact under the wheel, with its moving hat. At a
joint, a rail's channel exists while the wheel centre is within the κ/α table's reach of that
rail's edge (s >= s_min, s the distance from the edge, positive over the rail), and its kind
follows from the wheel's position alone:

* s < 0 (the wheel centre past the rail's end): contact at the edge, the wheel circle on the rail's
  corner E, δ = R - |v| with v = C - E (C the wheel centre; ``contact.edge_kinematic``), the
  load at the end element;
* s >= 0 (the wheel over the rail): the normal contact under the wheel (with its hat).

At s = 0 the two compressions are the same function of the state (R - |v| with the wheel
vertically above E is the vertical compression there), and a standing wheel never changes kind:
the contact's potential is one function of the state, and the undamped step conserves the
discrete energy through a joint's contacts (docs/model.md §8, "Energy"). The tilted rail end's
plane (``PLANE``, the wheel touching the surface just before E) is no longer produced: its kind
depended on the end's slope, so a standing wheel switched kind, and its vertical compression
differed from the edge's by Rθ²/2 at the switch; the code stays reserved in recorded modes.

What depends on the wheel positions only (κ, α, the normal load with its hat, the surface
height) is built for a block of steps by :func:`candidates`; :func:`classify` (compiled) makes
the choice each step.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..jit import compiled, kernel
from .contact import POWER, edge_compression, force
from .hat import HatArrays, hat_slope, hat_values
from .hat_state import MASS_ROWS
from .woodbury import local_dot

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
    m_local: np.ndarray  #: the hat's mass coupling m (``hat.hat_mass``)
    mass: np.ndarray  #: m_hh (0: no hat, or a massless one)
    n_obs: np.ndarray  #: N of the observation point (:func:`observation_positions`) on the load's segment basis
    q_obs: np.ndarray  #: the massless hat's coupling k at the observation point (0 without a hat)
    obs_compliance: np.ndarray  #: its 1/k_hh there (0 without a hat)
    obs_weight: np.ndarray  #: the inertial hat's shape at the observation point, w(x_obs) (1 otherwise)


class Channels(NamedTuple):
    """The channels of the current step, per slot; the kernel updates them in place."""

    active: np.ndarray  #: (n_slots,) bool
    mode: np.ndarray  #: NONE / NORMAL / EDGE (PLANE: reserved, no longer produced)
    seg: np.ndarray
    t_local: np.ndarray  #: (n_slots, width) load/observation vector T = N - C q on the segment's basis
    q_local: np.ndarray  #: the hat's vector in the step matrix (k + 4/Δt² m; k for a massless hat)
    compliance: np.ndarray  #: C = 1/(k_hh + 4/Δt² m_hh), the Woodbury coefficient (0: no hat)
    dx2: np.ndarray  #: squared horizontal distance wheel centre - edge (edge contact), else 0
    offset: np.ndarray
    coef: np.ndarray
    alpha: np.ndarray
    seg_start: np.ndarray
    seg_length: np.ndarray
    x_c: np.ndarray
    delta: np.ndarray  #: compression δ, NaN where there is no channel
    # the inertial hat (``tim7-hat``, ``solver.step.hat_state``): its matrices, its state, its transfer
    k_local: np.ndarray  #: (n_slots, width) the hat's stiffness coupling k = GAK ∫ w' B
    m_local: np.ndarray  #: (n_slots, width) its mass coupling m = rho A ∫ w N
    hat_mass: np.ndarray  #: m_hh (0: no inertial hat in the slot)
    hat_stiffness: np.ndarray  #: k_hh
    eta: np.ndarray  #: the hat's amplitude Δu
    eta_v: np.ndarray  #: its velocity
    hat_r: np.ndarray  #: the hat row's right-hand side of the step (without P̄)
    hat_b: np.ndarray  #: the part of the contact point's deflection fixed at the step's start
    zk: np.ndarray  #: (n_slots, n) K⁻¹ k of the slot's hat (zero outside its window)
    zm: np.ndarray  #: (n_slots, n) M⁻¹ m
    z_win: np.ndarray  #: (n_slots, 4) int: the rows [lo, hi) of zk, then of zm, beyond which they are zero
    prev_seg: np.ndarray  #: the slot's hat of the last step: segment, x_c and m_hh (0: none)
    prev_xc: np.ndarray
    prev_mass: np.ndarray
    t_obs: np.ndarray  #: (n_slots, width) the observation vector: the contact point's deflection is t_obsᵀy (+ C P)
    #: (= T with an inertial hat; else N − C q at the step's end, load T the middle's: :func:`observation_positions`)
    obs_compliance: np.ndarray  #: the massless hat's series compliance C at the observation point (0 otherwise)
    obs_weight: np.ndarray  #: the inertial hat's shape at the observation point (1 otherwise)
    mcols: np.ndarray  #: (n_slots, 2, width, rows) K⁻¹e_q, then M⁻¹e_q, of segment ``mcol_seg``'s DOFs q
    #: (``hat_state.segment_columns``)
    mcol_seg: np.ndarray  #: the segment of the slot's columns ``mcols`` (-1: none yet)
    mcol_win: np.ndarray  #: (n_slots, 2, 3) int: K's, then M's: the rows [lo, hi) of ``mcols`` (zero beyond), the
    #: row of their first entry (-1: they do not fit, K⁻¹k or M⁻¹m is solved; ``hat_state.MASS_ROWS``)


def empty_channels(n_slots: int, width: int, n: int = 0) -> Channels:
    """Channels of ``n_slots`` slots on segment bases of ``width`` DOFs, on a model of ``n`` DOFs
    (the inertial hat's columns; 0 without it)."""
    z = [np.zeros(n_slots) for _ in range(16)]
    zw = [np.zeros((n_slots, width)) for _ in range(4)]
    return Channels(np.zeros(n_slots, dtype=np.bool_), np.zeros(n_slots, dtype=np.int64),
                    np.zeros(n_slots, dtype=np.int64), zw[0], zw[1],
                    *z[:8], np.full(n_slots, np.nan), zw[2], zw[3], *z[8:14], np.zeros((n_slots, n)),
                    np.zeros((n_slots, n)), np.zeros((n_slots, 4), dtype=np.int64),
                    np.full(n_slots, -1, dtype=np.int64), z[14], z[15], np.zeros((n_slots, width)),
                    np.zeros(n_slots), np.ones(n_slots), np.zeros((n_slots, 2, width, min(n, MASS_ROWS))),
                    np.full(n_slots, -1, dtype=np.int64), np.zeros((n_slots, 2, 3), dtype=np.int64))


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
    """Channel data of every wheel and rail at the given steps (vectorised over steps and wheels):
    the geometry at the step's end t_k; at its middle (:func:`law_positions`) the contact law (κ, α)
    and, at a joint, the moving load's hats (:func:`hat_positions`)."""
    t = np.asarray(steps) * model.dt
    x = model.wheel_positions(t).reshape(len(steps), -1)
    return candidates_at(model, x, store, law_positions(model, steps), t)


def law_positions(model: object, steps: np.ndarray) -> np.ndarray:
    """The wheel positions (K, n_wheels) whose contact law a step uses: the step's middle t_k − Δt/2
    (step 0, the start state, at t = 0). κ(s) and α(s) of a joint vary along the rail; held at the
    step's end they lag the wheel by half a step, a first-order error in Δt; at the middle the
    step's force is second order (docs/model.md §8, "The law over a step")."""
    t = np.maximum(np.asarray(steps, dtype=float) - 0.5, 0.0) * model.dt
    return model.wheel_positions(t).reshape(len(steps), -1)


def hat_positions(model: object, rail: int, x: np.ndarray, x_mid: np.ndarray) -> np.ndarray:
    """Where the wheels' moving loads (their hats, or N without one) sit on rail ``rail`` in a step
    whose wheels are at ``x`` at its end and ``x_mid`` at its middle ((K, n_wheels) each).

    The middle, for every element and track: the trapezoidal rule's impulse
    of a moving load is ∫N(x(τ))P dτ = N(x_{M−½}) P̄ Δt + O(Δt³) (and the massless hat's K̃ y its
    mean at x_{M−½}), while the load held at the step's end runs half a step ahead of the wheel, a
    first-order error in Δt (docs/model.md §7, "A load that moves over a step", "The consistent
    pair"). A step whose middle is still off the rail (the first step of the lower rail's normal
    contact) keeps the end."""
    if not model.edges:
        return x_mid
    e = model.edges[rail]
    return np.where((e.x - x_mid) * e.direction >= 0.0, x_mid, x)


def observation_positions(model: object, rail: int, x: np.ndarray, x_load: np.ndarray) -> np.ndarray:
    """Where a step observes the rail's deflection under the wheels (the compression δ_M = u_b − Tᵀy_M
    + r of the step's end) on rail ``rail``, the loads being at ``x_load`` (:func:`hat_positions`).

    The step's end ``x``: the compression is a relation at t_M, observed with
    the end's N − C q and C (the massless hat's there), while the load and K̃ are the step's means at
    the middle; this consistent pair makes the rolling wheel's trajectory second order in Δt (a load
    at the middle observed there lags a quarter step, by reciprocity; docs/model.md §7, "The
    consistent pair"). The inertial hat's amplitude, a DOF of the load's basis, is seen there with the
    hat's shape (``Candidates.obs_weight``). At a joint the inertial hat observes at the load's own
    position (T observes and loads alike): the pair measured a worse 150/14 peak ladder there
    (docs/model.md §7)."""
    return x_load if model.edges and inertial_hat(model, rail) else x


def inertial_hat(model: object, rail: int) -> bool:
    """Whether rail ``rail``'s wheels carry the inertial hat (``tim7-hat``: a DOF of the step)."""
    hd = model.hats[rail].data
    return bool(hd.with_hat and hd.rho_a > 0.0)


def observation_fill(model: object, rail: int, x_obs: np.ndarray, x_load: np.ndarray, on: np.ndarray,
                     hr: HatArrays, out: tuple[np.ndarray, np.ndarray, np.ndarray], take: object) -> None:
    """N, and a massless hat's k and 1/k_hh, of the observation points ``x_obs`` (K, n_wheels) of the
    wheels over rail ``rail`` (``on``), on the bases of their loads' segments (``hr``, filled at
    ``x_load``), into ``out`` (the candidates' n_obs, q_obs, obs_compliance, obs_weight) at ``[:, :, rail]``.
    Where an observation point lies in another segment than its load (a step across a sleeper), the
    load moves to the observation point (both at the step's end, ``hr`` refilled there): an O(Δt²)
    impulse error of that one step, while its compression stays the end's. An inertial hat observed on
    its own segment needs N alone there (:func:`inertial_observation`); its q_obs and obs_compliance stay
    the load's, which its step does not use (``hat_terms``)."""
    out[3][:, :, rail] = 1.0
    o = [v[:, :, rail] for v in out[:3]]
    for v, load in zip(o, (hr.n_local, hr.q_local, hr.compliance), strict=True):
        v[...] = load[:, :, rail]
    full = on & (x_obs != x_load)  # the observation points that need the whole fill
    if full.any() and inertial_hat(model, rail):
        full = inertial_observation(model, rail, x_obs, full, hr, out, take)
    ki, ii = np.nonzero(full)
    if ki.size == 0:
        return
    shape, width = (ki.size, 1, out[0].shape[2]), out[0].shape[3]  # those points alone, as one wheel's
    ho = HatArrays(take("o_seg", shape, np.int64), take("o_n_local", (*shape, width), np.float64),
                   take("o_q_local", (*shape, width), np.float64),
                   *(take(f, shape, np.float64) for f in ("o_compliance", "o_x_c", "o_start", "o_length")),
                   take("o_m_local", (*shape, width), np.float64), take("o_mass", shape, np.float64))
    model.hats[rail].fill(x_obs[ki, ii].reshape(-1, 1), np.ones((ki.size, 1), dtype=np.bool_), rail,
                          int(model.segment_first[rail]), ho)
    for v, obs in zip(o, (ho.n_local, ho.q_local, ho.compliance), strict=True):
        v[ki, ii] = obs[:, 0, rail]
    across = ho.seg[:, 0, rail] != hr.seg[ki, ii, rail]
    if across.any():
        for load, obs in zip(hr, ho, strict=True):
            load[ki[across], ii[across], rail] = obs[:, 0, rail][across]


def inertial_observation(model: object, rail: int, x_obs: np.ndarray, moved: np.ndarray, hr: HatArrays,
                         out: tuple[np.ndarray, ...], take: object) -> np.ndarray:
    """The inertial hat's observation points ``x_obs`` off their loads (``moved``) on rail ``rail``
    (:func:`observation_fill`): where the load has its hat on the point's own segment, N there
    (``HatBuilder.shape_fill``, without the hat's terms) into ``out[0]`` and the hat's shape w(x_obs)
    (its amplitude, a DOF of the load's basis, seen at the observation point) into ``out[3]``; returns
    the other moved points (a load on a sleeper, without its hat, or in another segment), which need
    the whole fill."""
    shape, width = out[0].shape[:3], out[0].shape[3]
    seg, n_local = take("o_seg", shape, np.int64), take("o_n_local", (*shape, width), np.float64)
    model.hats[rail].shape_fill(x_obs, moved, rail, int(model.segment_first[rail]), seg, n_local)
    ok = moved & (seg[:, :, rail] == hr.seg[:, :, rail]) & (hr.compliance[:, :, rail] > 0.0)
    out[0][:, :, rail][ok] = n_local[:, :, rail][ok]
    weight = np.empty((moved.size, 1))
    hat_values((x_obs - hr.start[:, :, rail]).reshape(-1, 1), hr.length[:, :, rail].ravel(),
               hr.x_c[:, :, rail].ravel(), weight)
    out[3][:, :, rail][ok] = weight.reshape(moved.shape)[ok]
    return moved & ~ok


def edge_law(model: object, rail: int, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """c and α of the modified Hertz law P = c δ^α (c = κ k_c δ_ref^{3/2 − α}) of the wheels at
    ``x`` (K, n_wheels) on rail ``rail`` of a joint (docs/model.md §8)."""
    sc, e = model.base, model.edges[rail]
    kap, alp = model.joint.edge_table.at((e.x - x) * e.direction)
    # P = κ k_c δ_ref^{3/2} (δ/δ_ref)^α with δ_ref the static Hertz compression of the wheel
    delta_ref = model.static_compression
    return kap * sc.contact.stiffness * delta_ref[None, :] ** (1.5 - alp), alp


def step_end_forces(model: object, x: np.ndarray, delta: np.ndarray, mode: np.ndarray, out: np.ndarray) -> None:
    """Recorded rows' forces P(δ_k) with the law at the step's end (the wheels at ``x``, (R, n_wheels)),
    written into ``out`` (R, n_slots); ``delta`` and ``mode`` are the rows' compressions and kinds.
    The kernel records P with the step's (mid-step) law; at a joint, whose law varies along the rail,
    the force at t_k is the end's. A continuous track's law is constant: nothing to do."""
    if not model.edges or len(x) == 0:
        return
    coef, alpha = slot_law(model, x)
    forces_at(POWER, coef, alpha, delta, mode, out)


def slot_law(model: object, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """c and α (R, n_slots) of every channel slot of a joint's wheels at ``x`` (R, n_wheels)."""
    nr = len(model.rails)
    coef, alpha = np.empty((len(x), x.shape[1] * nr)), np.empty((len(x), x.shape[1] * nr))
    for r in range(nr):
        coef[:, r::nr], alpha[:, r::nr] = edge_law(model, r, x)
    return coef, alpha


@compiled
def forces_at(law, coef, alpha, delta, mode, out):
    """out = P(δ) (``contact.force``) where a channel is (mode != NONE), else 0."""
    for i in range(delta.shape[0]):
        for c in range(delta.shape[1]):
            out[i, c] = force(law, coef[i, c], alpha[i, c], delta[i, c]) if mode[i, c] != NONE else 0.0


def candidates_at(model: object, x: np.ndarray, store: CandidateStore | None = None,
                  x_law: np.ndarray | None = None, t: np.ndarray | None = None) -> Candidates:
    """Channel data of wheels at positions ``x`` (K, n_wheels), in ``store``'s arrays if given
    (they hold the previous block's data until this call); the law and the hats at a joint from the
    step's middle positions ``x_law`` (default ``x``; :func:`hat_positions`); ``t`` (K,), the times,
    for a wheel flat with its own speed (``WheelFlat.speed``)."""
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
                 *(take(f, shape, np.float64) for f in ("compliance", "x_c", "start", "length")),
                 take("m_local", (*shape, width), np.float64), take("mass", shape, np.float64))
    obs = (take("n_obs", (*shape, width), np.float64), take("q_obs", (*shape, width), np.float64),
           take("obs_compliance", shape, np.float64), take("obs_weight", shape, np.float64))
    off = take("offset", shape, np.float64)
    off.fill(0.0)
    flat_depth = m.wheel_flat_depth(x, t)  # (the same on every rail)
    x_mid = x if x_law is None else np.ascontiguousarray(x_law, dtype=float)
    for r, hats in enumerate(m.hats):
        on = np.ones((kk, nw), dtype=bool)
        if m.edges:
            e = m.edges[r]
            s = (e.x - x) * e.direction
            dist[:, :, r] = s
            valid[:, :, r] = s >= m.joint.edge_table.s_min
            coef[:, :, r], alpha[:, :, r] = edge_law(m, r, x_mid)
            on = s >= 0
        x_load = hat_positions(m, r, x, x_mid)
        hats.fill(x_load, on, r, int(m.segment_first[r]), hr)
        observation_fill(m, r, observation_positions(m, r, x, x_load), x_load, on, hr, obs, take)
        off[on, r] = m.surface_offset(x[on], r) - flat_depth[on]
    flat = (kk, nw * nr)
    return Candidates(x, *(v.reshape(flat) for v in (valid, dist, coef, alpha, hr.seg)),
                      hr.n_local.reshape(*flat, width), hr.q_local.reshape(*flat, width),
                      *(v.reshape(flat) for v in (hr.compliance, hr.start, hr.length, hr.x_c, off)),
                      hr.m_local.reshape(*flat, width), hr.mass.reshape(flat),
                      obs[0].reshape(*flat, width), obs[1].reshape(*flat, width), obs[2].reshape(flat),
                      obs[3].reshape(flat))


@kernel(inline=True)
def hat_amplitude(track, ch, st, c):
    """Δu of slot c's hat (0 without one): the inertial hat's state, or the massless hat's
    equilibrium Δu = (P - kᵀy)/k_hh."""
    if not ch.active[c] or ch.compliance[c] <= 0.0:
        return 0.0
    if ch.hat_mass[c] > 0.0:
        return ch.eta[c]
    p = force(track.law, ch.coef[c], ch.alpha[c], ch.delta[c])
    return ch.compliance[c] * (p - local_dot(track, ch.seg[c], ch.q_local[c], st.y))


@kernel(inline=True)
def rail_deflection(track, ch, st, c):
    """The rail's deflection at slot c's contact point from the current state, less the massless
    hat's series term C P: Tᵀy, plus C qᵀy + Δu = the full N(x)ᵀy + Δu for an inertial hat."""
    u = local_dot(track, ch.seg[c], ch.t_obs[c], st.y)
    if ch.hat_mass[c] > 0.0:
        u += ch.obs_weight[c] * (ch.compliance[c] * local_dot(track, ch.seg[c], ch.q_local[c], st.y) + ch.eta[c])
    return u


@kernel(inline=True)
def kinematic_compression(track, ch, st, c):
    """δ of slot c from the current state, without the massless hat's series term."""
    s = st.u[c // track.n_rails] - rail_deflection(track, ch, st, c) + ch.offset[c]
    return edge_compression(track.radius, ch.dx2[c], s)


@kernel(inline=True)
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


@kernel
def classify(track, cand, ch, st, k):
    """Set the channels of step k of the block ``cand`` (their kinds from the wheels' positions, the
    start-of-step state for the rest); returns the number of slots whose channel appeared,
    disappeared or changed kind."""
    n_slots = ch.active.size
    nr = track.n_rails
    width = ch.t_local.shape[1]
    changes = 0
    for c in range(n_slots):
        before = ch.mode[c] if ch.active[c] else NONE
        mode = NONE
        if cand.valid[k, c]:  # the kind follows the wheel's position only (module docstring)
            mode = EDGE if cand.edge_distance[k, c] < 0.0 else NORMAL
        ch.active[c] = mode != NONE
        ch.mode[c] = mode
        if mode == NORMAL:
            ch.seg[c] = cand.seg[k, c]
            hat_terms(track.dt, cand, ch, k, c)
            ch.dx2[c] = 0.0
            ch.offset[c] = cand.offset[k, c]
            ch.seg_start[c], ch.seg_length[c], ch.x_c[c] = cand.seg_start[k, c], cand.seg_length[k, c], cand.x_c[k, c]
        elif mode != NONE:
            r = c % nr
            dx = cand.x[k, c // nr] - track.edge_x[r]
            ch.seg[c] = track.edge_seg[r]
            ch.compliance[c] = 0.0
            ch.hat_mass[c] = 0.0
            ch.hat_stiffness[c] = 0.0
            for q in range(width):
                ch.q_local[c, q] = 0.0
                ch.k_local[c, q] = 0.0
                ch.m_local[c, q] = 0.0
                ch.t_local[c, q] = track.edge_u[r, q]
                ch.t_obs[c, q] = track.edge_u[r, q]
            ch.obs_compliance[c] = 0.0
            ch.obs_weight[c] = 1.0
            ch.dx2[c] = dx * dx
            ch.offset[c] = track.edge_off[r]
        elif ch.hat_mass[c] > 0.0:  # no channel: no hat
            ch.hat_mass[c] = 0.0
            ch.compliance[c] = 0.0
        ch.coef[c] = cand.coef[k, c]
        ch.alpha[c] = cand.alpha[k, c]
        if mode != before:
            changes += 1
    return changes


@kernel
def hat_terms(dt, cand, ch, k, c):
    """Slot c's normal contact at step k of the block: its hat's k, m, k_hh and m_hh, the vector q
    and coefficient C of the hat in the step matrix and the load vector T = N - C q.

    With the hat's mass (``tim7-hat``), the hat's row of A = M + Δt²/4 K is (m + Δt²/4 k,
    m_hh + Δt²/4 k_hh) = Δt²/4 (q, 1/C) with q = k + 4/Δt² m and C = 1/(k_hh + 4/Δt² m_hh):
    eliminating the hat from the step leaves A0 - Δt²/4 C q qᵀ, as the massless hat (m = 0,
    C = 1/k_hh) does (docs/model.md §4, §6)."""
    cs = cand.compliance[k, c]  # 1/k_hh
    lam = cand.mass[k, c] if cs > 0.0 else 0.0
    g = 4.0 / (dt * dt)
    ch.hat_mass[c] = lam
    ch.hat_stiffness[c] = 1.0 / cs if cs > 0.0 else 0.0
    ch.compliance[c] = cs / (1.0 + g * lam * cs)
    for q in range(ch.q_local.shape[1]):
        kq, mq = cand.q_local[k, c, q], cand.m_local[k, c, q]
        ch.k_local[c, q] = kq
        ch.m_local[c, q] = mq
        ch.q_local[c, q] = kq + g * mq
        ch.t_local[c, q] = cand.n_local[k, c, q] - ch.compliance[c] * ch.q_local[c, q]
        # the observation: N at the observation point with the inertial hat's amplitude (a DOF of the load's
        # basis) seen there, w(x_obs) (C q + η); else T = N − C q of the massless hat (C = 1/k_hh, q = k) there
        ch.t_obs[c, q] = (cand.n_obs[k, c, q] - cand.obs_weight[k, c] * ch.compliance[c] * ch.q_local[c, q]
                          if lam > 0.0 else cand.n_obs[k, c, q] - cand.obs_compliance[k, c] * cand.q_obs[k, c, q])
    ch.obs_compliance[c] = 0.0 if lam > 0.0 else cand.obs_compliance[k, c]
    ch.obs_weight[c] = cand.obs_weight[k, c] if lam > 0.0 else 1.0

def law_kind(model: object) -> int:
    """The law of every channel: the scenario's, or the modified Hertz (power) law at a joint."""
    return POWER if model.edges else model.law_kind
