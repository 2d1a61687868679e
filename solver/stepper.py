"""Time stepping: Abe's trapezoidal scheme with wheels, sleepers and contact (MODEL.md §6–7).

One step M solves, in increment form with Δy = y_M - y_M-1,

    A_M Δy = Δt M w_M-1 - Δt²/2 K̃_M y_M-1 + Δt²/2 Σ_i T_i P̄_i
    w_M = 2 Δy/Δt - w_M-1

with A_M = M + Δt²/4 K̃_M + Δt/2 C the trapezoidal step matrix (rail, railpads, sleepers,
supports — the Voigt forms (16)–(17) are exactly the trapezoidal rule) and K̃_M the
stiffness with the condensed hats at the wheel positions of t_M. A_M differs from the
constant A_0 by one rank-one term per hat, so A_0 is factorised once and each step uses
one multi-column banded solve and the Woodbury identity. The wheels move by the exact
constant-force recursion (Eq. (10) without its convolution sum), which is the same rule:

    u_b,M = u_b,M-1 + Δt v_b,M-1 + Δt²/2 (W - P̄)/m_b,   v_b,M = v_b,M-1 + Δt (W - P̄)/m_b

with W = m_b g + P_b. Everything is affine in the step forces P̄, so the contact reduces to
n_wheels nonlinear equations in the compressions δ_M, solved by Newton (``contact.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model import TrackModel, tdot
from .step_algebra import ContactSolveError, condensed_increment, solve_compressions, static_displacement  # noqa: F401 (re-export)


@dataclass
class StepState:
    """What an observer sees after a step (arrays are the stepper's own: copy to keep)."""

    step: int
    time: float
    wheel_x: np.ndarray
    contact_force: np.ndarray  #: P(δ_M) at t_M [N]
    step_force: np.ndarray  #: P̄ over the step [N]
    compression: np.ndarray  #: δ_M [m]
    wheel_u: np.ndarray  #: [m], down
    wheel_v: np.ndarray  #: [m/s]
    rail_u_under_wheel: np.ndarray  #: u_rail at the contact point [m]
    hat_amplitude: np.ndarray  #: Δu of each wheel's hat (0 without) [m]


class Stepper:
    """Advances a :class:`TrackModel` one step at a time.

    Contract (like scipy's ODE solvers): ``step()`` advances ``step_index``/``time`` and the
    state, and returns the new :class:`StepState`; on failure it raises
    :class:`ContactSolveError` (or ``FloatingPointError`` for a non-finite state) and
    leaves the previous state untouched.
    """

    def __init__(self, model: TrackModel, start: str | None = None) -> None:
        self.model = model
        sc = model.scenario
        n = model.mesh.n_dof
        nw = sc.wheels.n
        self.step_index = 0
        self.y = np.zeros(n)
        self.w = np.zeros(n)
        self.y_prev = self.y.copy()
        self.wheel_u = np.zeros(nw)
        self.wheel_v = np.zeros(nw)
        self.compression = np.zeros(nw)
        self.step_force = np.zeros(nw)
        self.newton_iterations = 0
        x = model.wheel_positions(0.0)
        self.loads = model.loads_at(x)
        if (start or sc.run.start) == "static":
            self._static_start(x)
        else:
            self.compression[:] = -sc.wheels.initial_lift
            self.wheel_u[:] = self.compression - model.irregularity(x)
        self.y_prev = self.y.copy()
        self.state = self._state(x)

    @property
    def time(self) -> float:
        return self.step_index * self.model.dt

    # ------------------------------------------------------------------ start
    def _static_start(self, x: np.ndarray) -> None:
        """K̃ y = Σ T_i W_i with every wheel carrying its weight and load."""
        m = self.model
        W = m.wheel_weight
        self.y = static_displacement(m.matrices.stiffness, self.loads, W)
        delta = m.law.inverse_force(W)
        self.compression[:] = delta
        self.step_force[:] = W
        uc = self._rail_under_wheel(self.y, m.law.force(delta))
        self.wheel_u[:] = uc + delta - m.irregularity(x)

    # ------------------------------------------------------------------ helpers
    def _rail_under_wheel(self, y: np.ndarray, p_end: np.ndarray) -> np.ndarray:
        return np.array([tdot(ld, y) + ld.compliance * p for ld, p in zip(self.loads, p_end, strict=True)])

    def hat_amplitudes(self, y: np.ndarray, p_end: np.ndarray) -> np.ndarray:
        """Δu = (P - qᵀy)/k_hh for each wheel (0 without a hat)."""
        return np.array(
            [ld.compliance * (p - ld.q_val @ y[ld.q_idx]) if ld.has_hat else 0.0
             for ld, p in zip(self.loads, p_end, strict=True)]
        )

    def _state(self, x: np.ndarray) -> StepState:
        p_end = self.model.law.force(self.compression)
        return StepState(
            step=self.step_index,
            time=self.time,
            wheel_x=x,
            contact_force=p_end,
            step_force=self.step_force.copy(),
            compression=self.compression.copy(),
            wheel_u=self.wheel_u.copy(),
            wheel_v=self.wheel_v.copy(),
            rail_u_under_wheel=self._rail_under_wheel(self.y, p_end),
            hat_amplitude=self.hat_amplitudes(self.y, p_end),
        )

    # ------------------------------------------------------------------ step
    def step(self) -> StepState:
        m = self.model
        dt = m.dt
        t_new = (self.step_index + 1) * dt
        x = m.wheel_positions(t_new)
        loads = m.loads_at(x)
        y, w = self.y, self.w
        dy0, zt, tz = condensed_increment(m.step_factor, m.matrices.mass, m.matrices.stiffness, dt, y, w, loads)
        ty = np.array([tdot(ld, y + dy0) for ld in loads])
        half = 0.5 * dt * dt
        mb, W = m.wheel_mass, m.wheel_weight
        r0 = self.wheel_u + dt * self.wheel_v + half * W / mb - ty + m.irregularity(x)
        s = half * tz + np.diag(half / mb)
        compliance = np.array([ld.compliance for ld in loads])
        delta, pbar, iters = solve_compressions(m.law, self.compression, r0, s, compliance, step=self.step_index + 1)
        self.newton_iterations += iters

        y_new = y + dy0 + half * (zt @ pbar)
        if not np.all(np.isfinite(y_new)):
            raise FloatingPointError(f"non-finite state at step {self.step_index + 1}")
        self.w = 2.0 * (y_new - y) / dt - w
        self.y_prev, self.y = y, y_new
        acc = (W - pbar) / mb
        self.wheel_u = self.wheel_u + dt * self.wheel_v + half * acc
        self.wheel_v = self.wheel_v + dt * acc
        self.compression = delta
        self.step_force = pbar
        self.loads = loads
        self.step_index += 1
        self.state = self._state(x)
        return self.state

    # ------------------------------------------------------------------ energy
    def energy(self) -> float:
        """Discrete total energy (conserved exactly for standing wheels and no dashpots)."""
        m = self.model
        y, w = self.y, self.w
        e = 0.5 * w @ (m.matrices.mass @ w) + 0.5 * y @ (m.matrices.stiffness @ y)
        p = m.law.force(self.compression)
        for ld, pi in zip(self.loads, p, strict=True):
            if ld.has_hat:
                e -= 0.5 * ld.compliance * (ld.q_val @ y[ld.q_idx]) ** 2
                e += 0.5 * ld.compliance * pi * pi
        e += np.sum(0.5 * m.wheel_mass * self.wheel_v**2 - m.wheel_weight * self.wheel_u)
        e += np.sum(m.law.energy(self.compression))
        return float(e)


