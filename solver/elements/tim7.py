"""TIM7 (Nickel & Secor): cubic Hermite deflection, quadratic Lagrange rotation, 7 DOFs.

Local DOF order ``[u1, theta1, u3, theta3, psi1, psi2, psi3]`` (theta = du/dx, psi2 at
mid-element). The shear strain u' - psi is quadratic in both terms, so the element does
not lock (docs/model.md §3). Shape functions: :mod:`solver.elements.shapes`.
"""

from __future__ import annotations

from .base import BeamElement
from .shapes import TIM7


class Tim7Element(BeamElement):
    name = "tim7"
    kind = TIM7
    n_dof = 7
