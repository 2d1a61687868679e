"""The moving hat function under a wheel (MODEL.md §4), condensed as a quasi-static DOF.

For a wheel at x = a + x_c in the sleeper span [a, a + L0] the hat is
w = (x - a)/x_c left of the wheel and (a + L0 - x)/(L0 - x_c) right of it; u ≈ N U + w Δu.
The hat enters the shear energy only (its inertia is neglected: the measured pitfall of
MODEL.md §4 is that carrying its amplitude and velocity from step to step diverges on
fine meshes). With

    q    = GAK ∫ w' [N', -phi] dx          (coupling of Δu to the rail DOFs)
    k_hh = GAK ∫ w'^2 dx = GAK (1/x_c + 1/(L0 - x_c))

equilibrium of the hat, k_hh Δu + qᵀU = P, condenses exactly into a rank-one change of
the rail stiffness K - q qᵀ/k_hh, a load vector T = N(x) - q/k_hh and a series compliance
1/k_hh under the wheel: u(x_wheel) = Tᵀ U + P/k_hh. As x_c -> 0 or L0, 1/k_hh -> 0 and
the hat fades out continuously (the slope jump over a sleeper is carried by the double
node), so no special case is needed beyond x_c exactly on a sleeper.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .mesh import RailMesh


@dataclass(frozen=True)
class PointLoad:
    """Sparse load/observation vector of a wheel and, with the hat, its condensed terms.

    ``n_idx, n_val``: N(x) on the deflection DOFs. ``q_idx, q_val``: the hat coupling q
    (empty without a hat). ``compliance``: 1/k_hh (0 without a hat).
    """

    x: float
    n_idx: np.ndarray
    n_val: np.ndarray
    q_idx: np.ndarray
    q_val: np.ndarray
    compliance: float
    span: int
    x_c: float

    @property
    def has_hat(self) -> bool:
        return self.compliance > 0.0

    def hat_shape(self, x: np.ndarray, span_length: float, a: float) -> np.ndarray:
        """w(x) of this hat (zero outside its span)."""
        s = np.asarray(x, dtype=float) - a
        w = np.zeros_like(s)
        left = (s >= 0) & (s <= self.x_c)
        right = (s > self.x_c) & (s <= span_length)
        w[left] = s[left] / self.x_c
        w[right] = (span_length - s[right]) / (span_length - self.x_c)
        return w


def deflection_row(mesh: RailMesh, x: float) -> tuple[np.ndarray, np.ndarray]:
    """Global DOFs and values of N(x): u(x) = N(x) U."""
    e, xi = mesh.locate(np.array([x]))
    el = mesh.element
    n, _ = el.deflection_shape(xi, float(mesh.element_length[e[0]]))
    return mesh.elem_dofs[e[0], el.u_slice].copy(), n[0]


class HatBuilder:
    """Builds :class:`PointLoad` for wheels on ``mesh``; ``with_hat`` selects `tim7-hat`."""

    #: x_c closer than this fraction of a span to a sleeper counts as on the sleeper
    ON_SLEEPER = 1e-12

    def __init__(self, mesh: RailMesh, GAK: float, with_hat: bool) -> None:
        self.mesh = mesh
        self.GAK = GAK
        self.with_hat = with_hat
        n_e = mesh.elements_per_span
        self._span_elems = mesh.span_first_element[:, None] + np.arange(n_e)[None, :]
        # unique DOFs of each span and the local index of every element DOF in it
        self._span_dofs = []
        self._span_local = []
        for elems in self._span_elems:
            d = mesh.elem_dofs[elems]
            uniq, inv = np.unique(d, return_inverse=True)
            self._span_dofs.append(uniq)
            self._span_local.append(inv.reshape(d.shape))
        h = mesh.element_length[mesh.span_first_element[0]]
        self._h = float(h)
        self._full = mesh.element.shear_strain_integral(0.0, self._h, self._h)

    def at(self, x: float) -> PointLoad:
        mesh = self.mesh
        n_idx, n_val = deflection_row(mesh, x)
        j = mesh.span_of(x)
        a, b = mesh.sleeper_x[j], mesh.sleeper_x[j + 1]
        L0 = b - a
        x_c = float(x - a)
        empty_i, empty_v = np.empty(0, dtype=int), np.empty(0)
        if not self.with_hat or x_c <= self.ON_SLEEPER * L0 or L0 - x_c <= self.ON_SLEEPER * L0:
            return PointLoad(x, n_idx, n_val, empty_i, empty_v, 0.0, j, x_c)
        h = self._h
        n_e = mesh.elements_per_span
        k = min(int(x_c // h), n_e - 1)  # element holding the wheel
        xi = x_c - k * h
        wl, wr = 1.0 / x_c, -1.0 / (L0 - x_c)
        coef = np.where(np.arange(n_e) < k, wl, wr)
        vals = coef[:, None] * self._full[None, :]
        part = self.mesh.element.shear_strain_integral(0.0, xi, h)
        vals[k] = wl * part + wr * (self._full - part)
        q = np.bincount(self._span_local[j].ravel(), weights=vals.ravel(), minlength=len(self._span_dofs[j]))
        k_hh = self.GAK * (wl - wr)
        return PointLoad(x, n_idx, n_val, self._span_dofs[j], self.GAK * q, 1.0 / k_hh, j, x_c)
