"""Thomas & Abbas type element: cubic Hermite for both u and psi, DOFs (u, u', psi, psi') per node.

Local DOF order ``[u1, u1', u3, u3', psi1, psi1', psi3, psi3']``. The slope u' is
continuous everywhere, including at sleepers (docs/model.md §5). Shape functions:
:mod:`solver.model.elements.shapes`.
"""

from __future__ import annotations

from .base import BeamElement
from .shapes import HERMITE


class HermiteElement(BeamElement):
    name = "hermite"
    kind = HERMITE
    n_dof = 8
    nodal_dofs = ("u", "theta", "psi", "dpsi")
    dofnames = ("u1", "theta1", "u3", "theta3", "psi1", "dpsi1", "psi3", "dpsi3")
    local_dofs = (("left", "u"), ("left", "theta"), ("right", "u"), ("right", "theta"), ("left", "psi"),
                  ("left", "dpsi"), ("right", "psi"), ("right", "dpsi"))
