"""Shape functions of the beam elements, compiled (docs/model.md §3): the one implementation.

Every caller uses these: the element classes' numpy methods (:class:`~solver.model.elements.BeamElement`,
element matrices, samplers, loads) through :func:`shape_values`, and the moving hat's load data
(``solver.step.hat.hat_load``) directly. Both elements have the deflection DOFs first (a cubic
Hermite, DOFs f(0), f'(0), f(h), f'(h)) and the rotation DOFs after them: TIM7 a quadratic
Lagrange (ψ at 0, h/2, h), the Hermite element a cubic Hermite again.
"""

from __future__ import annotations

import numpy as np

from ...jit import compiled

TIM7, HERMITE = 0, 1
N_U = 4  #: deflection DOFs of every element (local DOFs 0..3)


@compiled(inline=True)
def hermite_at(x, h, n, dn):
    """N1..N4 and their x-derivatives at x in [0, h] into n[:4], dn[:4]."""
    n[0] = (2 * x + h) * (x - h) ** 2 / h**3
    n[1] = x * (h - x) ** 2 / h**2
    n[2] = x**2 * (3 * h - 2 * x) / h**3
    n[3] = x**2 * (x - h) / h**2
    dn[0] = 6 * x * (x - h) / h**3
    dn[1] = (h - x) * (h - 3 * x) / h**2
    dn[2] = 6 * x * (h - x) / h**3
    dn[3] = x * (3 * x - 2 * h) / h**2


@compiled(inline=True)
def lagrange2_at(x, h, phi, dphi):
    """Quadratic Lagrange φ1..φ3 (nodes 0, h/2, h) and their x-derivatives into phi[:3], dphi[:3]."""
    phi[0] = (2 * x - h) * (x - h) / h**2
    phi[1] = 4 * x * (h - x) / h**2
    phi[2] = x * (2 * x - h) / h**2
    dphi[0] = (4 * x - 3 * h) / h**2
    dphi[1] = (4 * h - 8 * x) / h**2
    dphi[2] = (4 * x - h) / h**2


@compiled(inline=True)
def rotation_at(kind, x, h, phi, dphi):
    """The rotation shape functions of element ``kind`` and their derivatives at x."""
    if kind == TIM7:
        lagrange2_at(x, h, phi, dphi)
    else:
        hermite_at(x, h, phi, dphi)


@compiled(inline=True)
def shear_row(kind, x, h, w, b):
    """B(x) with γ = u' - ψ = B q into b[:n_dof]; ``w``: (4, 4) scratch (N, N', φ, φ')."""
    hermite_at(x, h, w[0], w[1])
    rotation_at(kind, x, h, w[2], w[3])
    for d in range(N_U):
        b[d] = w[1, d]
    for d in range(b.size - N_U):
        b[N_U + d] = -w[2, d]


@compiled(inline=True)
def shear_integral(kind, lo, length, h, xg, wg, w, b, out):
    """out = ∫ B(x) dx over [lo, lo + length] by Gauss–Legendre (points ``xg``, weights ``wg`` on
    [0, 1]; exact for B's polynomials); zero if length <= 0. The length is given, not a difference
    of two ends, so that a short piece beside a wheel keeps its relative accuracy. ``w``, ``b``: scratch."""
    for d in range(out.size):
        out[d] = 0.0
    if length <= 0.0:
        return
    for g in range(xg.size):
        shear_row(kind, lo + length * xg[g], h, w, b)
        for d in range(out.size):
            out[d] += wg[g] * b[d]
    for d in range(out.size):
        out[d] *= length


@compiled
def _fill(kind, part, x, h, v, dv, lo, xg, wg):
    w = np.empty((4, 4))
    for i in range(x.size):
        if part == 0:
            hermite_at(x[i], h, v[i], dv[i])
        elif part == 1:
            rotation_at(kind, x[i], h, v[i], dv[i])
        elif part == 2:
            shear_row(kind, x[i], h, w, v[i])
        else:
            shear_integral(kind, lo, x[i] - lo, h, xg, wg, w, dv[i], v[i])


_NO_POINTS = np.zeros(0)


def shape_values(kind: int, part: int, x: np.ndarray, h: float, width: int,
                 lo: float = 0.0, gauss: tuple[np.ndarray, np.ndarray] = (_NO_POINTS, _NO_POINTS)
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Many x at once, each row of shape x.shape + (width,): ``part`` 0 → (N, N'), 1 → (φ, φ'),
    2 → (B, scratch), 3 → (∫_lo^x B dx, scratch) with ``gauss`` the points and weights on [0, 1]
    (the second array of parts 2 and 3 holds no result)."""
    x = np.asarray(x, dtype=float)
    flat = np.ascontiguousarray(x.ravel())
    v, dv = np.empty((flat.size, width)), np.empty((flat.size, width))
    _fill(kind, part, flat, float(h), v, dv, float(lo), *gauss)
    return v.reshape(*x.shape, width), dv.reshape(*x.shape, width)

