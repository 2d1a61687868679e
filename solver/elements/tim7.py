"""TIM7 (Nickel & Secor): cubic Hermite deflection, quadratic Lagrange rotation, 7 DOFs.

Local DOF order ``[u1, theta1, u3, theta3, psi1, psi2, psi3]`` (theta = du/dx, psi2 at
mid-element). The shear strain u' - psi is quadratic in both terms, so the element does
not lock (docs/model.md §3).
"""

from __future__ import annotations

import numpy as np

from .base import BeamElement
from .hermite_shapes import cubic_hermite


class Tim7Element(BeamElement):
    name = "tim7"
    n_dof = 7
    u_slice = slice(0, 4)
    psi_slice = slice(4, 7)

    def deflection_shape(self, x: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
        return cubic_hermite(x, h)

    def rotation_shape(self, x: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
        x = np.asarray(x, dtype=float)
        phi = np.stack(
            [(2 * x - h) * (x - h) / h**2, 4 * x * (h - x) / h**2, x * (2 * x - h) / h**2], axis=-1
        )
        dphi = np.stack([(4 * x - 3 * h) / h**2, (4 * h - 8 * x) / h**2, (4 * x - h) / h**2], axis=-1)
        return phi, dphi
