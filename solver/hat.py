"""The moving hat function under a wheel (docs/model.md §4), condensed as a quasi-static DOF.

For a wheel at x = a + x_c in the hat segment [a, a + L0] (a sleeper span, or the piece
between a sleeper, a tie spring and a rail end) the hat is w = (x - a)/x_c left of the wheel
and (a + L0 - x)/(L0 - x_c) right of it; u ≈ N U + w Δu. The hat enters the shear energy
only (its inertia is neglected: carrying its amplitude and velocity from step to step
diverges on fine meshes, docs/model.md §4). With

    q    = GAK ∫ w' [N', -phi] dx          (coupling of Δu to the rail DOFs)
    k_hh = GAK ∫ w'^2 dx = GAK (1/x_c + 1/(L0 - x_c))

equilibrium of the hat, k_hh Δu + qᵀU = P, condenses exactly into a rank-one change of the
rail stiffness K - q qᵀ/k_hh, a load vector T = N(x) - q/k_hh and a series compliance 1/k_hh
under the wheel: u(x_wheel) = Tᵀ U + P/k_hh. As x_c -> 0 or L0, 1/k_hh -> 0 and the hat fades
out continuously (the slope jump over a sleeper is carried by the double node).

:meth:`HatBuilder.block` builds N and q of many wheel positions at once on the DOFs of their
segments (the step kernel's load data); :meth:`HatBuilder.at` is one position as a
:class:`PointLoad`. :func:`hat_value` and :func:`hat_slope` are w and w'.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .elements import gauss_legendre
from .mesh import RailMesh


@njit(cache=True, error_model="numpy")
def hat_value(s, span, x_c):
    """w at s = x - a (zero outside the segment [0, span])."""
    if 0.0 <= s <= x_c:
        return s / x_c
    if x_c < s <= span:
        return (span - s) / (span - x_c)
    return 0.0


@njit(cache=True, error_model="numpy")
def hat_slope(s, span, x_c):
    """w' at s = x - a (zero outside the segment)."""
    if 0.0 <= s <= x_c:
        return 1.0 / x_c
    if x_c < s <= span:
        return -1.0 / (span - x_c)
    return 0.0


@njit(cache=True, error_model="numpy")
def hat_values(s, span, x_c, out):
    """out[r, g] = w(s[g] - a_r) for rows r of hats (span[r], x_c[r]) on grid offsets s[r, g]."""
    for r in range(s.shape[0]):
        for g in range(s.shape[1]):
            out[r, g] = hat_value(s[r, g], span[r], x_c[r])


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
    segment: int  #: hat segment index (``RailMesh.segment_bounds``)
    x_c: float

    @property
    def has_hat(self) -> bool:
        return self.compliance > 0.0

    def hat_shape(self, x: np.ndarray, span_length: float, a: float) -> np.ndarray:
        """w(x) of this hat (zero outside its span)."""
        s = np.atleast_2d(np.asarray(x, dtype=float) - a)
        out = np.zeros_like(s)
        hat_values(s, np.array([span_length]), np.array([self.x_c]), out)
        return out.reshape(np.shape(x))


@dataclass(frozen=True)
class HatBlock:
    """Load data of many wheel positions, each on the DOF basis of its hat segment."""

    segment: np.ndarray  #: (r,) segment of each position
    n_local: np.ndarray  #: (r, d) N(x) on the segment's basis (``HatBuilder.basis``)
    q_local: np.ndarray  #: (r, d) the hat coupling q (0 without a hat)
    compliance: np.ndarray  #: (r,) 1/k_hh (0 without a hat)
    x_c: np.ndarray  #: (r,) position inside the segment


class HatBuilder:
    """Hat data on ``mesh``; ``with_hat`` selects `tim7-hat` (else only N).

    Each hat segment has a DOF basis (the sorted unique DOFs of its elements, ``basis[j]``),
    padded to a common width ``width`` for the kernel.
    """

    #: x_c closer than this fraction of a segment to its end counts as on the sleeper
    ON_SLEEPER = 1e-12

    def __init__(self, mesh: RailMesh, GAK: float, with_hat: bool) -> None:
        self.mesh = mesh
        self.GAK = GAK
        self.with_hat = with_hat
        first, count = mesh.segment_first_element, mesh.segment_n_elements
        self.basis: list[np.ndarray] = []
        local = []
        for j in range(len(mesh.segment_bounds)):
            d = mesh.elem_dofs[first[j] : first[j] + count[j]]
            b = np.unique(d).astype(np.int64)
            self.basis.append(b)
            local.append(np.searchsorted(b, d))
        self.width = max(len(b) for b in self.basis)
        #: (n_seg, max elements, element DOFs) local basis index of every element DOF
        self.elem_local = np.zeros((len(self.basis), int(count.max()), mesh.elem_dofs.shape[1]), dtype=np.int64)
        for j, loc in enumerate(local):
            self.elem_local[j, : len(loc)] = loc
        self.element_h = np.array([float(mesh.element_length[f]) for f in first])
        el = mesh.element
        self.full = [el.shear_strain_integral(0.0, h, h) for h in self.element_h]

    def segment_of(self, x: np.ndarray) -> np.ndarray:
        """Hat segment of each x (the last segment includes its end)."""
        sb = self.mesh.segment_bounds
        return np.clip(np.searchsorted(sb[:, 0], x, side="right") - 1, 0, len(sb) - 1)

    def block(self, x: np.ndarray) -> HatBlock:
        """N, q and 1/k_hh of wheels at positions ``x`` (any shape, flattened)."""
        mesh, el = self.mesh, self.mesh.element
        x = np.ravel(np.asarray(x, dtype=float))
        r = x.size
        e, xi = mesh.locate(x)
        he = mesh.element_length[e]
        nv = np.empty((r, el.u_slice.stop - el.u_slice.start))
        for hh in np.unique(he):
            sel = he == hh
            nv[sel] = el.deflection_shape(xi[sel], float(hh))[0]
        j = self.segment_of(x)
        sb = mesh.segment_bounds
        a, L0 = sb[j, 0], sb[j, 1] - sb[j, 0]
        xc = x - a
        k_in = np.clip(e - mesh.segment_first_element[j], 0, mesh.segment_n_elements[j] - 1)
        nloc = np.zeros((r, self.width))
        nloc[np.arange(r)[:, None], self.elem_local[j, k_in][:, el.u_slice]] = nv
        qloc = np.zeros((r, self.width))
        cmpl = np.zeros(r)
        if self.with_hat:
            hat = (xc > self.ON_SLEEPER * L0) & (L0 - xc > self.ON_SLEEPER * L0)
            for jj in np.unique(j[hat]):
                hr = np.nonzero(hat & (j == jj))[0]
                qloc[hr], cmpl[hr] = self._coupling(int(jj), xc[hr], L0[hr])
        return HatBlock(j.astype(np.int64), nloc, qloc, cmpl, xc)

    def _coupling(self, j: int, xc: np.ndarray, L0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """q on segment j's basis and 1/k_hh of hats at x_c (the integrals of w' B, piecewise)."""
        h, full, n_e = self.element_h[j], self.full[j], int(self.mesh.segment_n_elements[j])
        kh = np.minimum((xc // h).astype(np.int64), n_e - 1)  # element holding the wheel
        wl, wr = 1.0 / xc, -1.0 / (L0 - xc)
        part = self._shear_integral(xc - kh * h, h)
        coef = np.where(np.arange(n_e)[None, :] < kh[:, None], wl[:, None], wr[:, None])
        vals = coef[:, :, None] * full[None, None, :]
        ar = np.arange(xc.size)
        vals[ar, kh] = wl[:, None] * part + wr[:, None] * (full[None, :] - part)
        q = np.zeros((xc.size, self.width))
        loc = np.broadcast_to(self.elem_local[j, :n_e], vals.shape)
        np.add.at(q, (np.broadcast_to(ar[:, None, None], vals.shape), loc), vals)
        return self.GAK * q, 1.0 / (self.GAK * (wl - wr))

    def _shear_integral(self, xi: np.ndarray, h: float) -> np.ndarray:
        """∫_0^ξ B(x) dx for many ξ (``BeamElement.shear_strain_integral``, vectorised)."""
        el = self.mesh.element
        xg, wg = gauss_legendre(el.quadrature_order)
        b = el.shear_strain_operator((xi[:, None] * xg[None, :]).ravel(), h).reshape(xi.size, xg.size, el.n_dof)
        out = xi[:, None] * np.einsum("g,rgd->rd", wg, b)
        out[xi <= 0.0] = 0.0
        return out

    def at(self, x: float) -> PointLoad:
        """The load of one wheel at ``x``, on the mesh's DOFs."""
        blk = self.block(np.array([x]))
        j = int(blk.segment[0])
        basis = self.basis[j]
        nv, qv = blk.n_local[0, : len(basis)], blk.q_local[0, : len(basis)]
        c = float(blk.compliance[0])
        nz = nv != 0.0
        empty_i, empty_v = np.empty(0, dtype=np.int64), np.empty(0)
        q_idx, q_val = (basis, qv.copy()) if c > 0.0 else (empty_i, empty_v)
        return PointLoad(float(x), basis[nz], nv[nz].copy(), q_idx, q_val, c, j, float(blk.x_c[0]))
