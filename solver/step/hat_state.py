"""The inertial moving hat through the steps (docs/model.md §4, §6): ``tim7-hat``.

With its mass the hat's amplitude Δu = η is a DOF with a velocity η̇, in the basis {N, w} of the
wheel's position. The step (``kernel``) takes it in the basis of the step's end, so at the
start of every step the state is moved from the last step's hats to the new ones
(:func:`transfer_hats`), in the two energies the trapezoidal rule conserves:

* the displacement by the projection orthogonal in the stiffness K (the field u = N y + Σ w η
  closest to the old one in strain energy), the velocity by the projection orthogonal in the
  mass M. Both are orthogonal projections, so neither energy can grow: the transfer only ever
  removes energy (the old kink under the wheel that the new basis cannot hold), and the step in a
  fixed basis conserves it. With the old hats' amplitudes η_o and the new hats n,

      S η' = b,   S_nn' = k_hh,n δ_nn' − k_nᵀ K⁻¹ k_n',   b_n = Σ_o (κ_no − k_nᵀ K⁻¹ k_o) η_o
      y' = y + Σ_o K⁻¹ k_o η_o − Σ_n K⁻¹ k_n η'_n

  with κ_no = GAK ∫ w_n' w_o' (zero unless both are on one segment), and the same with M, m,
  m_hh and μ_no = rho A ∫ w_n w_o for the velocity. K⁻¹ k and M⁻¹ m of each hat are kept from
  the step that made it (``Channels.zk``, ``zm``), so a step solves them for the new hats only:
  each as a sum of the columns K⁻¹e_q (M⁻¹e_q) of its segment's DOFs, solved once when the hat enters the
  segment, or by a local banded solve where those columns are too long to keep (K's on a long track;
  :func:`hat_columns`).

Then the hat's row of the step (:func:`hat_rhs`) and, after the contact, its update
(:func:`hat_advance`) are those of any DOF of the trapezoidal rule.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..jit import kernel
from ..jit_views import column
from .hat import hat_overlap
from .linalg import add_scaled, band_solve, band_solve_local, small_solve
from .trapezoid import add_velocity_step, free_rhs
from .woodbury import WINDOW_TOL, local_dot


@kernel(inline=True)
def save_hats(ch):
    """Keep each slot's hat (segment, x_c, m_hh) as the last step's, before the channels change (its
    K⁻¹ k and M⁻¹ m stay in ``zk``, ``zm`` until the transfer has used them)."""
    for c in range(ch.active.size):
        lam = ch.hat_mass[c] if ch.active[c] else 0.0
        ch.prev_mass[c] = lam
        if lam > 0.0:
            ch.prev_seg[c] = ch.seg[c]
            ch.prev_xc[c] = ch.x_c[c]


#: the rows a slot keeps of each column K⁻¹e_q and M⁻¹e_q of its segment's DOFs (``Channels.mcols``; fewer on a
#: smaller model): on the Table 2 track a segment's mass columns span at most 320 rows above ``WINDOW_TOL`` at 1–8
#: elements per span; where a factor's columns reach beyond these rows (K's on a long track), the slot's K⁻¹k
#: (M⁻¹m) is solved by substitution every step (:func:`hat_columns`)
MASS_ROWS = 1024


@kernel
def hat_columns(track, ch, c, r):
    """K⁻¹ k and M⁻¹ m of slot c's hat into ``ch.zk[c]``, ``ch.zm[c]``, and their windows into
    ``ch.z_win[c]``: as the sums k_q K⁻¹e_q and m_q M⁻¹e_q of the segment's columns (:func:`segment_columns`,
    solved when the slot's hat enters the segment; the short sum costs less than a substitution) where they
    fit the slot's rows, else by a local banded solve with K's (M's) factor (``TrackArrays.k_factor``,
    ``m_factor``; ``linalg.band_solve_local``), zero where it is below ``WINDOW_TOL`` of its peak: K⁻¹ k decays
    over the track's static decay length (tens of metres: on a long track its window, not the track), M⁻¹ m
    within a few elements. ``r``: (n,) scratch."""
    seg = ch.seg[c]
    if ch.mcol_seg[c] != seg:
        for which in range(2):
            segment_columns(track, ch, c, seg, which, r)
        ch.mcol_seg[c] = seg
    d = track.seg_size[seg]
    first, last = track.seg_dofs[seg, 0], track.seg_dofs[seg, d - 1]
    u = np.uint64  # (unsigned indices: the loops are vectorised)
    for which in range(2):
        out = ch.zk[c] if which == 0 else ch.zm[c]
        vec = ch.k_local[c] if which == 0 else ch.m_local[c]
        for i in range(u(ch.z_win[c, 2 * which]), u(ch.z_win[c, 2 * which + 1])):  # the last column's window
            out[i] = 0.0
        lo, hi, base = ch.mcol_win[c, which, 0], ch.mcol_win[c, which, 1], ch.mcol_win[c, which, 2]
        if base >= 0:  # the sum of the segment's columns
            for q in range(d):
                a = vec[q]
                if a != 0.0:
                    add_scaled(out, a, ch.mcols[c, which, q], lo, hi, base)
        else:
            for i in range(first, last + 1):
                r[i] = 0.0
            for q in range(d):
                r[track.seg_dofs[seg, q]] = vec[q]
            lo, hi = band_solve_local(track.k_factor if which == 0 else track.m_factor, r, out, first, last,
                                      WINDOW_TOL)
        ch.z_win[c, 2 * which], ch.z_win[c, 2 * which + 1] = lo, hi


@kernel
def segment_columns(track, ch, c, seg, which, r):
    """The columns K⁻¹e_q (``which`` 0) or M⁻¹e_q (1) of segment ``seg``'s DOFs q (``TrackArrays.seg_dofs``), by
    local banded solves with K's or M's factor (``TrackArrays.k_factor``, ``m_factor``; each zero where it is
    below ``WINDOW_TOL`` of its peak), into ``ch.mcols[c, which]`` as rows base, base + 1, ... of the model, and
    the rows they span and the base into ``ch.mcol_win[c, which]`` (base -1: some column reaches beyond the
    slot's rows, and the slot solves K⁻¹k or M⁻¹m). K's are solved only where the slot's rows hold the whole
    model (base -1 otherwise): on a longer track they reach further than K⁻¹k's own window (1126 rows against
    240 on 101 × 3), and solving them for every slot would cost more than it saves. ``ch.zk[c]`` (``zm[c]``)
    is the solves' scratch: cleared of its window first (``ch.z_win[c]``, set empty), left zero. ``r``: (n,)
    scratch."""
    n_rows = ch.mcols.shape[3]
    out = ch.zk[c] if which == 0 else ch.zm[c]
    w0 = 2 * which
    too_long = which == 0 and n_rows < r.size
    for i in range(ch.z_win[c, w0], ch.z_win[c, w0 + 1]):
        out[i] = 0.0
    ch.z_win[c, w0], ch.z_win[c, w0 + 1] = 0, 0
    ch.mcol_win[c, which, 2] = -1
    if too_long:
        return
    d = track.seg_size[seg]
    first, last = track.seg_dofs[seg, 0], track.seg_dofs[seg, d - 1]
    base = min(max((first + last) // 2 - n_rows // 2, 0), r.size - n_rows)
    lo, hi = r.size, 0
    for q in range(ch.mcols.shape[2]):
        ch.mcols[c, which, q, :] = 0.0
    for q in range(d):
        for i in range(first, last + 1):
            r[i] = 0.0
        r[track.seg_dofs[seg, q]] = 1.0
        a, b = band_solve_local(track.k_factor if which == 0 else track.m_factor, r, out, first, last, WINDOW_TOL)
        lo, hi = min(lo, a), max(hi, b)
        col = ch.mcols[c, which, q]
        for i in range(a, b):
            if base <= i < base + n_rows:
                col[i - base] = out[i]
            out[i] = 0.0
    fits = base <= lo and hi <= base + n_rows
    ch.mcol_win[c, which, 0], ch.mcol_win[c, which, 1], ch.mcol_win[c, which, 2] = lo, hi, base if fits else -1


@kernel(inline=True)
def _overlap_ratio(ch, n, o, stiffness):
    """κ_no / k_hh,n (``stiffness``) or μ_no / m_hh,n: the hats' overlap relative to the new hat's own."""
    if ch.prev_seg[o] != ch.seg[n]:
        return 0.0
    span = ch.seg_length[n]
    cross = hat_overlap(span, ch.x_c[n], ch.prev_xc[o])
    own = hat_overlap(span, ch.x_c[n], ch.x_c[n])
    return cross[1] / own[1] if stiffness else cross[0] / own[0]


class Projection(NamedTuple):
    """One of the transfer's two projections (:func:`transfer_hats`): the field and the hats' amplitudes
    it moves, the hats' columns K⁻¹k (or M⁻¹m), vectors k (m) and diagonal k_hh (m_hh)."""

    x: np.ndarray  #: y (or w)
    amp: np.ndarray  #: η (or η̇), by slot
    cols: np.ndarray  #: ``Channels.zk`` (``zm``)
    vec: np.ndarray  #: ``Channels.k_local`` (``m_local``)
    diag: np.ndarray  #: ``Channels.hat_stiffness`` (``hat_mass``)
    stiffness: bool  #: K's projection (else M's)


@kernel
def _project_out(track, ch, pr, old, n_old, new, n_new, b):
    """The old hats' part of a projection ``pr``: b_n (module docstring) and x += Σ_o cols_o η_o (a
    column is added over its window, ``Channels.z_win``)."""
    x, amp, cols, vec, diag, stiffness = pr
    for i in range(n_new):
        n = new[i]
        t = 0.0
        for j in range(n_old):
            o = old[j]
            t += (diag[n] * _overlap_ratio(ch, n, o, stiffness) - local_dot(track, ch.seg[n], vec[n], cols[o])) * amp[o]
        b[i] = t
    for j in range(n_old):
        o = old[j]
        a = amp[o]
        col = cols[o]
        w0 = 0 if stiffness else 2
        for r in range(np.uint64(ch.z_win[o, w0]), np.uint64(ch.z_win[o, w0 + 1])):  # (unsigned: vectorised)
            x[r] += col[r] * a
        amp[o] = 0.0


@kernel
def _project_in(track, ch, pr, new, n_new, b, jac, rhs):
    """The new hats' part of ``pr``: S η' = b, x -= Σ_n cols_n η'_n; returns False if S is singular."""
    x, amp, cols, vec, diag, stiffness = pr
    for i in range(n_new):
        n = new[i]
        for j in range(n_new):
            jac[i, j] = (diag[n] if i == j else 0.0) - local_dot(track, ch.seg[n], vec[n], cols[new[j]])
        rhs[i, 0] = b[i]
    if n_new > 0 and not small_solve(jac, rhs, n_new, 1, -1):
        return False
    for i in range(n_new):
        n = new[i]
        a = rhs[i, 0]
        amp[n] = a
        col = cols[n]
        w0 = 0 if stiffness else 2
        for r in range(np.uint64(ch.z_win[n, w0]), np.uint64(ch.z_win[n, w0 + 1])):
            x[r] -= col[r] * a
    return True


@kernel
def transfer_hats(track, ch, st, work, scratch):
    """Move the state (y, w, η, η̇) from the last step's hats to this step's (module docstring).
    Nothing moves for hats that stand still; returns False if a projection's matrix is singular.
    ``scratch``: (n,)."""
    old, new = work.cnt, work.hats
    n_old = 0
    n_new = 0
    moved = False
    for c in range(ch.active.size):
        was = ch.prev_mass[c] > 0.0
        now = ch.active[c] and ch.hat_mass[c] > 0.0
        if was:
            old[n_old] = c
            n_old += 1
        if now:
            new[n_new] = c
            n_new += 1
        if was != now or (now and (ch.prev_seg[c] != ch.seg[c] or ch.prev_xc[c] != ch.x_c[c])):
            moved = True
    if not moved:
        return True
    bk, bm = work.vec[0], work.vec[1]
    pk = Projection(st.y, ch.eta, ch.zk, ch.k_local, ch.hat_stiffness, True)
    pm = Projection(st.w, ch.eta_v, ch.zm, ch.m_local, ch.hat_mass, False)
    _project_out(track, ch, pk, old, n_old, new, n_new, bk)
    _project_out(track, ch, pm, old, n_old, new, n_new, bm)
    for i in range(n_new):
        hat_columns(track, ch, new[i], scratch)
    if not _project_in(track, ch, pk, new, n_new, bk, work.jac, work.rhs):
        return False
    return _project_in(track, ch, pm, new, n_new, bm, work.jac, work.rhs)


@kernel
def hat_row(track, ch, st, c, rhs):
    """The inertial hat of slot c in the step's right-hand side (one case).

    The hat's row of the step is r_η = Δt (mᵀw + m_hh η̇) − Δt²/2 (kᵀy + k_hh η) + Δt²/2 P̄ (w = 1
    under the wheel). Eliminating the hat's increment adds Δt m η̇ − Δt²/2 k η − C r_η q to the
    rail's rows (``channels.hat_terms`` for q and C); the increment is
    Δη = 4C/Δt² r_η − C qᵀΔy, so the contact point deflects by N(x)ᵀ(y + Δy) + η + Δη =
    Tᵀ(y + Δy) + b + 2 C P̄, with b = η + C (4/Δt² r_η(P̄ = 0) + qᵀy) kept in ``ch.hat_b``."""
    dt = track.dt
    half = 0.5 * dt * dt
    seg = ch.seg[c]
    r0 = (dt * (local_dot(track, seg, ch.m_local[c], st.w) + ch.hat_mass[c] * ch.eta_v[c])
          - half * (local_dot(track, seg, ch.k_local[c], st.y) + ch.hat_stiffness[c] * ch.eta[c]))
    cm = ch.compliance[c]
    ch.hat_r[c] = r0
    ch.hat_b[c] = ch.eta[c] + cm * (4.0 / (dt * dt) * r0 + local_dot(track, seg, ch.q_local[c], st.y))
    for q in range(track.seg_size[seg]):
        rhs[track.seg_dofs[seg, q]] += (dt * ch.eta_v[c] * ch.m_local[c, q] - half * ch.eta[c] * ch.k_local[c, q]
                                        - cm * r0 * ch.q_local[c, q])


@kernel
def hat_advance(track, ch, act, m, pbar, z):
    """The inertial hats to the step's end from the rail's increment ``z`` and the step forces:
    Δη = C (4/Δt² r_η + 2 P̄ − qᵀΔy) (:func:`hat_row`), η̇ = 2 Δη/Δt − η̇."""
    dt = track.dt
    for a in range(m):
        c = act[a]
        if ch.hat_mass[c] > 0.0:
            cm = ch.compliance[c]
            d = cm * (4.0 / (dt * dt) * ch.hat_r[c] + 2.0 * pbar[a] - local_dot(track, ch.seg[c], ch.q_local[c], z))
            ch.eta_v[c] = 2.0 * d / dt - ch.eta_v[c]
            ch.eta[c] += d


@kernel
def hat_rhs(track, ch, act, m, st, rhs):
    """The hats' part of the step's right-hand side (one case): a massless hat's
    Δt²/2 C (qᵀy) q, the condensed part of -Δt²/2 K̃ y; an inertial hat's row (:func:`hat_row`)."""
    half = 0.5 * track.dt * track.dt
    for a in range(m):
        c = act[a]
        if ch.hat_mass[c] > 0.0:
            hat_row(track, ch, st, c, rhs)
        elif ch.compliance[c] > 0.0:
            seg = ch.seg[c]
            f = half * ch.compliance[c] * local_dot(track, seg, ch.q_local[c], st.y)
            for q in range(track.seg_size[seg]):
                rhs[track.seg_dofs[seg, q]] += f * ch.q_local[c, q]


@kernel
def free_increment(track, st, ch, act, m, rhs, z):
    """z = A0⁻¹ (Δt M w - Δt²/2 K y + the hats' part), written (A0 = M + Δt²/4 K + Δt/2 C) as
    z = Δt w + A0⁻¹ (-Δt²/2 K (y + Δt/2 w) - Δt²/2 C w + the hats' part) (one case; the hats'
    Woodbury correction follows in ``woodbury.woodbury``)."""
    free_rhs(track, column(st.y), column(st.w), column(rhs), column(z))
    hat_rhs(track, ch, act, m, st, rhs)
    band_solve(track.factor, rhs, z)
    add_velocity_step(track.dt, column(st.w), column(z))
