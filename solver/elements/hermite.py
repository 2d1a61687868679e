"""Thomas & Abbas type element: cubic Hermite for both u and psi, DOFs (u, u', psi, psi') per node.

Local DOF order ``[u1, u1', u3, u3', psi1, psi1', psi3, psi3']``. The slope u' is
continuous everywhere, including at sleepers (docs/model.md §5).
"""

from __future__ import annotations

import numpy as np

from .base import BeamElement
from .hermite_shapes import cubic_hermite


class HermiteElement(BeamElement):
    name = "hermite"
    n_dof = 8
    u_slice = slice(0, 4)
    psi_slice = slice(4, 8)

    def deflection_shape(self, x: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
        return cubic_hermite(x, h)

    def rotation_shape(self, x: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
        return cubic_hermite(x, h)
