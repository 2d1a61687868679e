"""The trapezoidal rule's step matrix (docs/model.md §6): A = M + Δt²/4 K + Δt/2 C.

The rule advances M ü + C u̇ + K u = F over a step Δt with the mean accelerations and velocities of
its ends, so each step solves A Δu = (…) with the one matrix A: the track's
(:class:`solver.model.track_model.TrackModel`,
factorised once) and a vehicle's (:func:`solver.model.vehicle.step_matrices`).

One step M of the track solves, in increment form with Δy = y_M - y_M-1,

    A_M Δy = Δt M w_M-1 - Δt²/2 K̃_M y_M-1 + Δt²/2 Σ_c T_c P̄_c,   w_M = 2 Δy/Δt - w_M-1,

with A_M = M + Δt²/4 K̃_M + Δt/2 C and K̃_M the stiffness with the condensed hats of the step's
contact channels. The compiled functions here are its parts without the contact: the free step's
right-hand side (:func:`free_rhs`, :func:`add_velocity_step`; the hats' correction follows in
:mod:`solver.step.woodbury`), the state update (:func:`advance_state`: y += Δy, w = 2 Δy/Δt - w) and the
wheels' exact constant-force recursion u_b,M = u_b + Δt v_b + Δt²/2 f/m_b, v_b,M = v_b + Δt f/m_b
(:func:`wheel_recursion`). State values below ``linalg.TINY`` are flushed to zero (``linalg.flush``).
"""

from __future__ import annotations

from typing import TypeVar

import numpy as np

from ..jit import compiled, kernel
from ..jit_views import flat
from .linalg import add_multiple, band_product, flush, subtract_coo_product

__all__ = ["add_velocity_step", "advance_state", "free_rhs", "step_matrix", "wheel_recursion"]

Matrix = TypeVar("Matrix")


def step_matrix(mass: Matrix, stiffness: Matrix, damping: Matrix, dt: float) -> Matrix:
    """A = M + Δt²/4 K + Δt/2 C, for dense arrays or sparse matrices alike (all of one shape (n, n))."""
    return mass + (dt * dt / 4) * stiffness + (dt / 2) * damping


@kernel
def free_rhs(track, y, vel, rhs, v):
    """rhs = -(Δt²/2 K (y + Δt/2 w) + Δt²/2 C w) for the columns of (n, B) arrays (B cases; ``vel``:
    the velocities w; ``v``: (n, B) scratch). Δt²/2 K is held in band rows (``track.k_band``,
    :func:`band_product`) and a COO list of its few entries outside them."""
    dt = track.dt
    n, nb = y.shape
    kb = track.k_band
    if nb == 1:  # one case: each row's sum in registers
        v1 = flat(v)
        add_multiple(flat(y), 0.5 * dt, flat(vel), v1)
        band_product(kb, v1, flat(rhs))
    else:  # B cases: each row's sums over the cases at once
        add_multiple(y, 0.5 * dt, vel, v)
        h = (kb.shape[1] - 1) // 2
        u = np.uint64
        n4 = nb - nb % 4
        for r in range(n):
            ur = u(r)
            k0, k1 = max(0, h - r), min(kb.shape[1], n + h - r)
            for b0 in range(0, n4, 4):  # four cases at a time, their sums in registers
                ub = u(b0)
                a0 = a1 = a2 = a3 = 0.0
                for k in range(k0, k1):
                    f = kb[ur, u(k)]
                    q = u(r - h + k)
                    a0 -= f * v[q, ub]
                    a1 -= f * v[q, ub + u(1)]
                    a2 -= f * v[q, ub + u(2)]
                    a3 -= f * v[q, ub + u(3)]
                rhs[ur, ub], rhs[ur, ub + u(1)], rhs[ur, ub + u(2)], rhs[ur, ub + u(3)] = a0, a1, a2, a3
            for b in range(n4, nb):
                a0 = 0.0
                for k in range(k0, k1):
                    a0 -= kb[ur, u(k)] * v[u(r - h + k), b]
                rhs[ur, b] = a0
    subtract_coo_product(track.k_row, track.k_col, track.k_half, v, rhs)  # K's entries outside its band rows
    subtract_coo_product(track.c_row, track.c_col, track.c_half, vel, rhs)


@compiled(inline=True)
def add_velocity_step(dt, vel, z):
    """z += Δt w (``vel``: the velocities w; columns of (n, B) arrays): the free increment from A0⁻¹ (...)."""
    add_multiple(z, dt, vel, z)


@compiled(inline=True)
def _advance_one(dt, y, vel, y_prev, z, live):
    """:func:`advance_state` for one case (contiguous vectors). Compiled, so that the reference engine (which
    interprets the kernels) does not update the state element by element in Python."""
    finite = True
    for r in range(y.size):
        x = y[r] + z[r]
        finite &= (x - x) == 0.0  # False for inf and nan; a logical AND has no floating-point chain
    if not finite:
        live[0] = False
        return 1
    for r in range(y.size):
        yn = flush(y[r] + z[r])
        vel[r] = flush(2.0 * (yn - y[r]) / dt - vel[r])
        y_prev[r] = y[r]
        y[r] = yn
    return 0


@kernel
def advance_state(track, y, vel, y_prev, z, live, probe):
    """y and the velocities w (``vel``; columns of (n, B) arrays) to the end of the step: y += z,
    w = 2 z/Δt - w, for the columns with ``live[b]``; a column whose new state is not finite is left as it was and its
    ``live[b]`` cleared. Returns the number of such columns (``probe``: (B,) scratch)."""
    n, nb = y.shape
    if nb == 1:
        return (_advance_one(track.dt, flat(y), flat(vel), flat(y_prev), flat(z), live)
                if live[0] else 0)
    bad = 0
    for b in range(nb):
        probe[b] = 0.0  # 0 while every y + z of the column is finite (inf * 0 and nan * 0 are nan)
    for r in range(n):
        for b in range(nb):
            probe[b] += (y[r, b] + z[r, b]) * 0.0
    for b in range(nb):
        if live[b] and probe[b] != 0.0:
            live[b] = False
            bad += 1
    dt = track.dt
    for r in range(n):
        for b in range(nb):  # (selects, not branches: the loop over the cases vectorises)
            on, yo = live[b], y[r, b]
            yn = flush(yo + z[r, b])
            wn = flush(2.0 * (yn - yo) / dt - vel[r, b])
            vel[r, b] = wn if on else vel[r, b]
            y_prev[r, b] = yo if on else y_prev[r, b]
            y[r, b] = yn if on else yo
    return bad


@compiled
def wheel_recursion(u, v, force, mass, dt):
    """Exact integration of m ü = f over a step with f constant (Eq. (10) as a recursion)."""
    acc = force / mass
    return u + dt * v + 0.5 * dt * dt * acc, v + dt * acc
