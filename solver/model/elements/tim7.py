"""TIM7 (Nickel & Secor): cubic Hermite deflection, quadratic Lagrange rotation, 7 DOFs.

Local DOF order ``[u1, theta1, u3, theta3, psi1, psi2, psi3]`` (theta = du/dx, psi2 at
mid-element). The shear strain u' - psi is quadratic in both terms, so the element does
not lock (docs/model.md §3). Shape functions: :mod:`solver.model.elements.shapes`.
"""

from __future__ import annotations

from .base import BeamElement
from .shapes import TIM7


class Tim7Element(BeamElement):
    name = "tim7"
    kind = TIM7
    n_dof = 7
    nodal_dofs = ("u", "theta", "psi")
    #: the slope may jump at a support: two slopes there, theta- (left element) and theta+ (right element)
    jump_dofs = ("theta",)
    interior_dofs = ("psi_mid",)
    dofnames = ("u1", "theta1", "u3", "theta3", "psi1", "psi2", "psi3")
    local_dofs = (("left", "u"), ("left", "theta+"), ("right", "u"), ("right", "theta-"), ("left", "psi"),
                  ("interior", "psi_mid"), ("right", "psi"))
