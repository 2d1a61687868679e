"""The moving hat function under a wheel (docs/model.md §4): its shape and its matrices.

For a wheel at x = a + x_c in the hat segment [a, a + L0] (a sleeper span, or the piece
between a sleeper, a tie spring and a rail end) the hat is w = (x - a)/x_c left of the wheel
and (a + L0 - x)/(L0 - x_c) right of it; u ≈ N U + w Δu (ψ unchanged). The hat enters the
shear energy and, in ``tim7-hat``, the kinetic energy (the paper's Eq. (3)):

    q    = GAK ∫ w' [N', -phi] dx          (stiffness coupling of Δu to the rail DOFs)
    k_hh = GAK ∫ w'^2 dx = GAK (1/x_c + 1/(L0 - x_c))
    m    = rho A ∫ w N dx                  (mass coupling, on the deflection DOFs)
    m_hh = rho A ∫ w^2 dx = rho A L0/3

``tim7-hat-static`` leaves the mass out (rho A = 0 here): equilibrium of the hat,
k_hh Δu + qᵀU = P, then condenses exactly into a rank-one change of the rail stiffness
K - q qᵀ/k_hh, a load vector T = N(x) - q/k_hh and a series compliance 1/k_hh under the wheel.
``tim7-hat`` keeps Δu as a DOF with its own mass and velocity (``solver.step.hat_state``). As
x_c -> 0 or L0, 1/k_hh -> 0 and the hat fades out continuously (the slope jump over a sleeper
is carried by the double node).

:func:`hat_load` (compiled, on a rail's :class:`HatData`) builds N and q of one wheel position on
the DOFs of its segment; :meth:`HatBuilder.block` of many positions at once (the step kernel's
load data; :func:`shape_fill` N alone, at the observation points), :meth:`HatBuilder.at` of one as a
:class:`PointLoad`. :func:`hat_value` and :func:`hat_slope` are w and w'.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ..jit import compiled, kernel
from ..model.elements import gauss_legendre
from ..model.elements.shapes import N_U, hermite_at, shear_integral
from ..model.mesh import RailMesh, element_at, segment_at


@compiled
def hat_value(s, span, x_c):
    """w at s = x - a (zero outside the segment [0, span])."""
    if 0.0 <= s <= x_c:
        return s / x_c
    if x_c < s <= span:
        return (span - s) / (span - x_c)
    return 0.0


@compiled
def hat_slope(s, span, x_c):
    """w' at s = x - a (zero outside the segment)."""
    if 0.0 <= s <= x_c:
        return 1.0 / x_c
    if x_c < s <= span:
        return -1.0 / (span - x_c)
    return 0.0


@compiled
def hat_overlap(span, xa, xb):
    """(∫ w_a w_b dx, ∫ w_a' w_b' dx) of two hats on one segment of length ``span``, peaking at xa
    and xb: the pieces between 0, the peaks and ``span`` are linear in both, so Simpson's rule
    (products) and the midpoint rule (slopes) are exact. With xa = xb: (L0/3, 1/x_c + 1/(L0 - x_c))."""
    lo, hi = min(xa, xb), max(xa, xb)
    m = 0.0
    k = 0.0
    p0 = 0.0
    for p1 in (lo, hi, span):
        length = p1 - p0
        if length > 0.0:
            mid = 0.5 * (p0 + p1)
            m += length / 6.0 * (hat_value(p0, span, xa) * hat_value(p0, span, xb)
                                 + 4.0 * hat_value(mid, span, xa) * hat_value(mid, span, xb)
                                 + hat_value(p1, span, xa) * hat_value(p1, span, xb))
            k += length * hat_slope(mid, span, xa) * hat_slope(mid, span, xb)
        p0 = p1
    return m, k


@compiled
def hat_values(s, span, x_c, out):
    """out[r, g] = w(s[g] - a_r) for rows r of hats (span[r], x_c[r]) on grid offsets s[r, g]."""
    for r in range(s.shape[0]):
        for g in range(s.shape[1]):
            out[r, g] = hat_value(s[r, g], span[r], x_c[r])


@dataclass(frozen=True)
class PointLoad:
    """Sparse load/observation vector of a wheel and, with the hat, its condensed terms.

    ``n_idx, n_val``: N(x) on the deflection DOFs. ``q_idx, q_val``: the hat coupling q
    (empty without a hat), ``m_val``: the hat's mass coupling on the same DOFs. ``compliance``:
    1/k_hh (0 without a hat); ``mass``: m_hh = rho A L0/3 (0 for a massless hat).
    """

    x: float
    n_idx: np.ndarray
    n_val: np.ndarray
    q_idx: np.ndarray
    q_val: np.ndarray
    compliance: float
    segment: int  #: hat segment index (``RailMesh.segment_bounds``)
    x_c: float
    m_val: np.ndarray = field(default_factory=lambda: np.zeros(0))
    mass: float = 0.0

    @property
    def has_hat(self) -> bool:
        return self.compliance > 0.0

    def hat_shape(self, x: np.ndarray, span_length: float, a: float) -> np.ndarray:
        """w(x) of this hat (zero outside its span)."""
        s = np.atleast_2d(np.asarray(x, dtype=float) - a)
        out = np.zeros_like(s)
        hat_values(s, np.array([span_length]), np.array([self.x_c]), out)
        return out.reshape(np.shape(x))


class HatBlock(NamedTuple):
    """Load data of many wheel positions, each on the DOF basis of its hat segment."""

    segment: np.ndarray  #: (r,) segment of each position
    n_local: np.ndarray  #: (r, d) N(x) on the segment's basis (``HatBuilder.basis``)
    q_local: np.ndarray  #: (r, d) the hat coupling q (0 without a hat)
    compliance: np.ndarray  #: (r,) 1/k_hh (0 without a hat)
    x_c: np.ndarray  #: (r,) position inside the segment
    m_local: np.ndarray  #: (r, d) the hat's mass coupling m (0 without a hat or its mass)
    mass: np.ndarray  #: (r,) m_hh


@kernel(inline=True)
def series_compliance(ch, c):
    """The compliance in series with slot c's contact spring: the massless hat's 1/k_hh (its
    deflection under the wheel follows the force at once), 0 for an inertial hat (its amplitude is
    a DOF of the step) and without a hat; at the observation point (``channels.observation_positions``)."""
    return ch.obs_compliance[c] if ch.hat_mass[c] == 0.0 else 0.0


class HatData(NamedTuple):
    """One rail's mesh as the compiled :func:`hat_load` reads it."""

    kind: int  #: ``elements.shapes.TIM7`` / ``HERMITE``
    GAK: float
    with_hat: bool
    on_sleeper: float  #: ``HatBuilder.ON_SLEEPER``
    node_x: np.ndarray  #: (n_nodes,)
    seg_lo: np.ndarray  #: (n_seg,) segment bounds
    seg_hi: np.ndarray
    seg_first: np.ndarray  #: (n_seg,) first element
    seg_count: np.ndarray  #: (n_seg,) elements
    seg_h: np.ndarray  #: (n_seg,) element length (equal in a segment)
    elem_local: np.ndarray  #: (n_seg, max elements, element DOFs) local basis index of every element DOF
    full: np.ndarray  #: (n_seg, element DOFs) ∫ B over a whole element of the segment
    xg: np.ndarray  #: Gauss points and weights on [0, 1] (``BeamElement.shear_quadrature_order``)
    wg: np.ndarray
    rho_a: float  #: rho A of the hat's mass (0: the massless hat, ``tim7-hat-static``)
    mg: np.ndarray  #: 3-point Gauss points and weights on [0, 1] (exact for ∫ w N: degree 4)
    mw: np.ndarray


@kernel
def hat_load(hd, x, nloc, qloc, mloc, w, part):
    """N, the hat coupling q and the hat's mass coupling m of a wheel at ``x`` on its segment's
    basis, into ``nloc``, ``qloc`` and ``mloc`` (rows of the basis width); returns (segment,
    1/k_hh, x_c, m_hh). The coupling is the integral of w' B, piecewise: 1/x_c left of the wheel,
    -1/(L0 - x_c) right of it (m: :func:`hat_mass`). ``w`` ((4, 4)), ``part`` ((3, element
    DOFs)): scratch."""
    j = shape_load(hd, x, nloc, w)
    a = hd.seg_lo[j]
    span = hd.seg_hi[j] - a
    xc = x - a
    for d in range(qloc.size):
        qloc[d] = 0.0
        mloc[d] = 0.0
    if not (hd.with_hat and xc > hd.on_sleeper * span and span - xc > hd.on_sleeper * span):
        return j, 0.0, xc, 0.0
    h = hd.seg_h[j]
    n_e = hd.seg_count[j]
    kh = min(int(xc // h), n_e - 1)  # the element holding the wheel
    d_right = span - xc
    wl, wr = hat_slope(0.0, span, xc), hat_slope(span, span, xc)  # w' left and right of the wheel
    # ∫ B over the wheel's element left and right of the wheel; each piece's length is taken from
    # the distance to its own end of the segment, so that qᵀ(ψ = x - a) = GAK L0/2 holds to round-off
    # however close the wheel is to either end
    left, right, b = part[0], part[1], part[2]
    ell = xc - kh * h
    rho = d_right - (n_e - 1 - kh) * h
    shear_integral(hd.kind, 0.0, ell, h, hd.xg, hd.wg, w, b, left)
    shear_integral(hd.kind, h - rho, rho, h, hd.xg, hd.wg, w, b, right)
    nd = b.size
    for k in range(n_e):
        for d in range(nd):
            f = hd.full[j, d]
            v = wl * f if k < kh else (wr * f if k > kh else wl * left[d] + wr * right[d])
            qloc[hd.elem_local[j, k, d]] += v
    for d in range(qloc.size):
        qloc[d] *= hd.GAK
    lam = 0.0
    if hd.rho_a > 0.0:
        hat_mass(hd, j, xc, mloc, w)
        lam = hd.rho_a * hat_overlap(span, xc, xc)[0]
    return j, 1.0 / (hd.GAK * (wl - wr)), xc, lam


@kernel
def shape_load(hd, x, nloc, w):
    """N(x) of a wheel at ``x`` on its segment's basis into ``nloc`` (a row of the basis width, the
    rest zero); returns the segment. ``w`` ((4, 4)): scratch."""
    e, xi = element_at(hd.node_x, x)
    he = hd.node_x[e + 1] - hd.node_x[e]
    j = segment_at(hd.seg_lo, x)
    for d in range(nloc.size):
        nloc[d] = 0.0
    k_in = min(max(e - hd.seg_first[j], 0), hd.seg_count[j] - 1)
    hermite_at(xi, he, w[0], w[1])
    for d in range(N_U):
        nloc[hd.elem_local[j, k_in, d]] = w[0, d]
    return j


@kernel
def hat_mass(hd, j, xc, mloc, w):
    """mloc += rho A ∫ w N dx over segment j for a hat peaking at x_c (on the segment's basis):
    each element by 3-point Gauss, the wheel's element in its two pieces (w is linear on each, so
    the rule is exact). ``w``: (4, 4) scratch."""
    a = hd.seg_lo[j]
    span = hd.seg_hi[j] - a
    h = hd.seg_h[j]
    n_e = hd.seg_count[j]
    kh = min(int(xc // h), n_e - 1)
    for k in range(n_e):
        s0 = k * h
        cut = xc - s0 if k == kh else h  # the wheel's element in two pieces
        for piece in range(2 if k == kh else 1):
            lo, length = (0.0, cut) if piece == 0 else (cut, h - cut)
            if length <= 0.0:
                continue
            for g in range(hd.mg.size):
                xe = lo + length * hd.mg[g]
                f = hd.rho_a * hd.mw[g] * length * hat_value(s0 + xe, span, xc)
                hermite_at(xe, h, w[0], w[1])
                for d in range(N_U):
                    mloc[hd.elem_local[j, k, d]] += f * w[0, d]


@compiled(nrt=False)
def hat_block(hd, x, out, w, part):
    """:func:`hat_load` of every position x[r] into row r of ``out`` (:class:`HatBlock`). Compiled without
    reference counting (as the step loops, ``kernel.Loop``): a view per row would otherwise cost
    more than the row's shape functions."""
    for r in range(x.size):
        out.segment[r], out.compliance[r], out.x_c[r], out.mass[r] = hat_load(
            hd, x[r], out.n_local[r], out.q_local[r], out.m_local[r], w, part)


class HatArrays(NamedTuple):
    """The channel data :func:`hat_fill` writes: (K, n_wheels, n_rails[, width]) arrays."""

    seg: np.ndarray  #: global segment (``TrackModel.segment_bounds``)
    n_local: np.ndarray
    q_local: np.ndarray
    compliance: np.ndarray
    x_c: np.ndarray
    start: np.ndarray  #: the segment's bounds: its start and length
    length: np.ndarray
    m_local: np.ndarray
    mass: np.ndarray


@compiled(nrt=False)
def hat_fill(hd, x, on, rail, seg_first, out, w, part):
    """:func:`hat_load` of the wheels at x (K, n_wheels) that are over rail ``rail`` (``on``)
    into their rows of ``out`` (:class:`HatArrays`; ``seg_first``: the rail's first global
    segment), in place; the rows of the other wheels are cleared (segment -1, zeros), so that
    ``out`` may hold a previous block's data. ``w``, ``part``: scratch."""
    for k in range(x.shape[0]):
        for i in range(x.shape[1]):
            if on[k, i]:
                j, c, xc, lam = hat_load(hd, x[k, i], out.n_local[k, i, rail], out.q_local[k, i, rail],
                                         out.m_local[k, i, rail], w, part)
                out.seg[k, i, rail] = j + seg_first
                out.compliance[k, i, rail] = c
                out.mass[k, i, rail] = lam
                out.x_c[k, i, rail] = xc
                out.start[k, i, rail] = hd.seg_lo[j]
                out.length[k, i, rail] = hd.seg_hi[j] - hd.seg_lo[j]
            else:
                for d in range(out.n_local.shape[3]):
                    out.n_local[k, i, rail, d] = 0.0
                    out.q_local[k, i, rail, d] = 0.0
                    out.m_local[k, i, rail, d] = 0.0
                out.seg[k, i, rail] = -1
                out.compliance[k, i, rail] = 0.0
                out.mass[k, i, rail] = 0.0
                out.x_c[k, i, rail] = 0.0
                out.start[k, i, rail] = 0.0
                out.length[k, i, rail] = 0.0


@compiled(nrt=False)
def shape_fill(hd, x, on, rail, seg_first, seg, n_local, w):
    """N alone (:func:`shape_load`) of the wheels at x (K, n_wheels) over rail ``rail`` (``on``): their
    global segments into ``seg`` and N on the segment's basis into ``n_local`` ((K, n_wheels, n_rails[,
    width]), :class:`HatArrays`' ``seg`` and ``n_local``) at ``[:, :, rail]``, as :func:`hat_fill` writes
    them without the hat's terms; the other wheels' rows are cleared (segment -1, zeros). ``w``: scratch."""
    for k in range(x.shape[0]):
        for i in range(x.shape[1]):
            if on[k, i]:
                seg[k, i, rail] = shape_load(hd, x[k, i], n_local[k, i, rail], w) + seg_first
            else:
                for d in range(n_local.shape[3]):
                    n_local[k, i, rail, d] = 0.0
                seg[k, i, rail] = -1


class HatBuilder:
    """Hat data on ``mesh``; ``with_hat`` selects a hat (else only N), ``rho_a`` its mass per
    length (``tim7-hat``; 0: the massless hat of ``tim7-hat-static``).

    Each hat segment has a DOF basis (the sorted unique DOFs of its elements, ``basis[j]``),
    padded to a common width ``width`` for the kernel.
    """

    #: x_c closer than this fraction of a segment to its end counts as on the sleeper
    ON_SLEEPER = 1e-12

    def __init__(self, mesh: RailMesh, GAK: float, with_hat: bool, rho_a: float = 0.0) -> None:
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
        el = mesh.element
        elem_local = np.zeros((len(self.basis), int(count.max()), el.n_dof), dtype=np.int64)
        for j, loc in enumerate(local):
            elem_local[j, : len(loc)] = loc
        seg_h = np.array([float(mesh.element_length[f]) for f in first])
        full = np.array([el.shear_strain_integral(0.0, h, h) for h in seg_h])
        sb = mesh.segment_bounds
        self.data = HatData(el.kind, float(GAK), bool(with_hat), self.ON_SLEEPER, np.ascontiguousarray(mesh.node_x),
                            np.ascontiguousarray(sb[:, 0]), np.ascontiguousarray(sb[:, 1]), first.astype(np.int64),
                            count.astype(np.int64), seg_h, elem_local, full, *gauss_legendre(el.shear_quadrature_order),
                            float(rho_a) if with_hat else 0.0, *gauss_legendre(3))

    def segment_of(self, x: np.ndarray) -> np.ndarray:
        """Hat segment of each x (the last segment includes its end; ``mesh.segment_at``)."""
        return np.array([self.mesh.segment_of(v) for v in np.ravel(x)], dtype=np.int64).reshape(np.shape(x))

    def block(self, x: np.ndarray) -> HatBlock:
        """N, q and 1/k_hh of wheels at positions ``x`` (any shape, flattened)."""
        x = np.ascontiguousarray(np.ravel(np.asarray(x, dtype=float)))
        r = x.size
        seg = np.empty(r, dtype=np.int64)
        nloc, qloc, mloc = np.empty((r, self.width)), np.empty((r, self.width)), np.empty((r, self.width))
        cmpl, xc, lam = np.empty(r), np.empty(r), np.empty(r)
        out = HatBlock(seg, nloc, qloc, cmpl, xc, mloc, lam)
        hat_block(self.data, x, out, *self.scratch())
        return out

    def fill(self, x: np.ndarray, on: np.ndarray, rail: int, seg_first: int, out: HatArrays) -> None:
        """:func:`hat_fill`: the rows of the wheels at x (K, n_wheels) over this rail (``on``)."""
        hat_fill(self.data, x, on, rail, seg_first, out, *self.scratch())

    def shape_fill(self, x: np.ndarray, on: np.ndarray, rail: int, seg_first: int, seg: np.ndarray,
                   n_local: np.ndarray) -> None:
        """:func:`shape_fill`: the segments and N alone of the wheels at x (K, n_wheels) over this rail (``on``)."""
        shape_fill(self.data, x, on, rail, seg_first, seg, n_local, self.scratch()[0])

    def scratch(self) -> tuple[np.ndarray, np.ndarray]:
        """The scratch of :func:`hat_load`."""
        return np.empty((4, 4)), np.empty((3, self.data.full.shape[1]))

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
        m_val = blk.m_local[0, : len(basis)].copy() if c > 0.0 else empty_v
        return PointLoad(float(x), basis[nz], nv[nz].copy(), q_idx, q_val, c, j, float(blk.x_c[0]), m_val,
                         float(blk.mass[0]) if c > 0.0 else 0.0)
