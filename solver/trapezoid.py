"""The trapezoidal rule's step matrix (docs/model.md §6): A = M + Δt²/4 K + Δt/2 C.

The rule advances M ü + C u̇ + K u = F over a step Δt with the mean accelerations and velocities of
its ends, so each step solves A Δu = (…) with the one matrix A: the track's (:class:`solver.model.TrackModel`,
factorised once) and a vehicle's (:func:`solver.vehicle.step_matrices`).
"""

from __future__ import annotations

from typing import TypeVar

__all__ = ["step_matrix"]

Matrix = TypeVar("Matrix")


def step_matrix(mass: Matrix, stiffness: Matrix, damping: Matrix, dt: float) -> Matrix:
    """A = M + Δt²/4 K + Δt/2 C, for dense arrays or sparse matrices alike (all of one shape (n, n))."""
    return mass + (dt * dt / 4) * stiffness + (dt / 2) * damping
