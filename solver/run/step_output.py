"""What a :class:`~solver.run.stepper.Stepper` hands out: the state after a step (:class:`StepState`), the
rows one advance recorded (:class:`Chunk`, with the field histories' arrays :class:`FieldRows`), and
one contact channel (:class:`ChannelView`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..model.track_model import TrackModel
from ..step.channels import MODE_NAMES
from ..step.rows import Rows


@dataclass
class StepState:
    """What an observer sees after a step (arrays are copies)."""

    step: int
    time: float
    wheel_x: np.ndarray
    contact_force: np.ndarray  #: P(δ_M) at t_M, summed over the rails [N]
    step_force: np.ndarray  #: P̄ over the step [N]
    compression: np.ndarray  #: δ_M, the largest over the rails [m]
    wheel_u: np.ndarray  #: [m], down
    wheel_v: np.ndarray  #: [m/s]
    rail_u_under_wheel: np.ndarray  #: u_rail at the contact point [m] (NaN without a normal contact)
    hat_amplitude: np.ndarray  #: Δu of each wheel's hat (0 without) [m]
    rail_force: np.ndarray  #: (n_wheels, n_rails) contact force on each rail [N]
    rail_compression: np.ndarray  #: (n_wheels, n_rails), NaN where there is no channel
    modes: tuple[tuple[str, ...], ...]  #: per wheel, per rail: "normal", "edge" or "" ("plane": no longer produced)


@dataclass(frozen=True)
class ChannelView:
    """One contact channel as seen from Python: wheel, rail, kind and kinematic compression [m]."""

    wheel: int
    rail: int
    mode: str
    compression: float


@dataclass
class Chunk:
    """The rows one :meth:`Stepper.advance` recorded (steps divisible by ``every``)."""

    rows: Rows
    wheel_x: np.ndarray  #: (R, n_wheels)
    error: Exception | None = None

    @property
    def n_rows(self) -> int:
        return len(self.rows.step)


class FieldRows(NamedTuple):
    """Arrays the step loop writes the field histories of its recorded rows into (``rows.record``),
    each (R, ...) float64 and C-contiguous: the ``Result`` arrays of the same names (``bar_u``: (R, 0)
    without a joint bar)."""

    sleeper_u: np.ndarray  #: (R, n_sleepers)
    pad_force: np.ndarray
    support_force: np.ndarray
    rail_u: np.ndarray  #: (R, n_grid)
    rail_psi: np.ndarray
    bar_u: np.ndarray  #: (R, n_bar)


def max_compression(delta: np.ndarray) -> np.ndarray:
    """The largest compression over the rails (last axis); -inf where a wheel has no channel."""
    return np.max(np.where(np.isfinite(delta), delta, -np.inf), axis=-1)


def chunk_states(m: TrackModel, ch: Chunk) -> list[StepState]:
    """The recorded rows of a chunk as :class:`StepState` objects."""
    r = ch.rows
    nw, nr = len(m.wheel_x0), len(m.rails)
    out = []
    for k in range(ch.n_rows):
        force, delta = r.force[k].reshape(nw, nr), r.delta[k].reshape(nw, nr)
        out.append(StepState(
            step=int(r.step[k]), time=int(r.step[k]) * m.dt, wheel_x=ch.wheel_x[k], contact_force=force.sum(axis=1),
            step_force=r.step_force[k], compression=max_compression(delta), wheel_u=r.wheel_u[k],
            wheel_v=r.wheel_v[k], rail_u_under_wheel=r.rail_u_under_wheel[k],
            hat_amplitude=r.hat_amplitude[k].reshape(nw, nr).sum(axis=1), rail_force=force, rail_compression=delta,
            modes=tuple(tuple(MODE_NAMES[x] for x in row) for row in r.mode[k].reshape(nw, nr)),
        ))
    return out
