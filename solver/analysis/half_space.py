"""Closed forms of an elastic half-space under uniform pressure on surface rectangles, and the influence
matrices of a contact's cells built from them (used by ``solver.analysis.rail_end_contact``, whose module docstring
derives them): Love's surface displacement (A. E. H. Love, Phil. Trans. R. Soc. A 228 (1929) 377–420;
K. L. Johnson, *Contact Mechanics* 1985, eq. 3.25), Boussinesq's interior stress parallel to the surface
and interior displacements, each as a corner function summed over a rectangle's corners (:func:`corner_sum`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np


# ---------------------------------------------------------------- closed-form kernels
def love_corner(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """∫∫ dx dy/√(x² + y²): the corner function of Love's displacement under uniform pressure
    on a rectangle, x asinh(y/|x|) + y asinh(x/|y|) (the x ln|x| + y ln|y| terms of the usual
    form cancel in the corner sum)."""
    ax, ay = np.abs(x), np.abs(y)
    tx = np.where(ax > 0, x * np.arcsinh(y / np.where(ax > 0, ax, 1.0)), 0.0)
    ty = np.where(ay > 0, y * np.arcsinh(x / np.where(ay > 0, ay, 1.0)), 0.0)
    return tx + ty


def boussinesq_corner(x: np.ndarray, y: np.ndarray, z: np.ndarray, nu: float) -> np.ndarray:
    """2π × the corner function of σ_xx (tension positive) at depth z > 0 under unit pressure on
    a rectangle of a half-space's surface (module docstring); x, y from the corner to the point."""
    rho = np.sqrt(x * x + y * y + z * z)
    return (-2 * nu * np.arctan(x * y / (z * rho))
            - (1 - 2 * nu) * np.arctan(x * y * (rho - z) / (x * x * rho + y * y * z))
            + z * x * y / (rho * (x * x + z * z)))


def corner_sum(f: Callable[..., np.ndarray], x_lo: np.ndarray, x_hi: np.ndarray, y_lo: np.ndarray,
                y_hi: np.ndarray, *args: object) -> np.ndarray:
    """Σ± f over a rectangle's corners; x_lo = x − (lower edge), x_hi = x − (upper edge)."""
    return f(x_lo, y_lo, *args) - f(x_lo, y_hi, *args) - f(x_hi, y_lo, *args) + f(x_hi, y_hi, *args)



# ---------------------------------------------------------------- the contact's cells
class Grid(NamedTuple):
    """Top-face cells (x edges ≤ 0 ascending, y edges ≥ 0 ascending), end-face z edges ≥ 0,
    and the candidate cells (those the wheel may touch) as a (n_x, n_y) mask."""

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    candidate: np.ndarray

    @property
    def xc(self) -> np.ndarray:
        return 0.5 * (self.x[1:] + self.x[:-1])

    @property
    def yc(self) -> np.ndarray:
        return 0.5 * (self.y[1:] + self.y[:-1])

    @property
    def area(self) -> np.ndarray:
        """(n_x, n_y) cell areas [m²]."""
        return np.outer(np.diff(self.x), np.diff(self.y))


# ---------------------------------------------------------------- influence matrices
def surface_influence(grid: Grid, rows: np.ndarray, mirror_x: bool) -> np.ndarray:
    """∫∫ dA/r from every top cell (with its mirror image in y; and in x = 0 if ``mirror_x``)
    at the centres of the flat cell indices ``rows``: (len(rows), n_cells). Times
    (1 − ν²)/(π E) it is the half-space's surface displacement per unit pressure."""
    x, y = grid.x, grid.y
    xc, yc = grid.xc, grid.yc
    nx, ny = xc.size, yc.size
    ix, iy = np.divmod(rows, ny)
    out = np.empty((rows.size, nx, ny))
    xl, xh = (x[:-1], x[1:]) if not mirror_x else (-x[1:], -x[:-1])
    for k, (i, j) in enumerate(zip(ix, iy, strict=True)):
        ax_lo, ax_hi = (xc[i] - xl)[:, None], (xc[i] - xh)[:, None]
        direct = corner_sum(love_corner, ax_lo, ax_hi, (yc[j] - y[:-1])[None, :], (yc[j] - y[1:])[None, :])
        image = corner_sum(love_corner, ax_lo, ax_hi, (yc[j] + y[1:])[None, :], (yc[j] + y[:-1])[None, :])
        out[k] = direct + image
    return out.reshape(rows.size, nx * ny)


def face_stress(loaded: tuple[np.ndarray, np.ndarray], y: np.ndarray, points: tuple[np.ndarray, np.ndarray],
                nu: float) -> np.ndarray:
    """σ (tension positive) normal to the plane perpendicular to a half-space's surface through
    its edge line, per unit pressure on each cell of one face and on its mirror images (in that
    plane, and in y = 0), at the cell centres of the other face.

    ``loaded = (u_edges, y)``: the loaded face's cells, u ≥ 0 the distance from the edge line;
    ``points = (depth, y_centres)``: the points' depth below the loaded surface and their y.
    Returns (n_points, n_loaded) with points and cells flattened (u or depth major, y minor)."""
    u, yl = loaded
    depth, yp = points
    ul, uh = -u[:-1], -u[1:]  # x − (lower edge) at x = 0 (the plane of the edge)
    ylo, yhi = yp[:, None] - yl[None, :-1], yp[:, None] - yl[None, 1:]
    ylo_m, yhi_m = yp[:, None] + yl[None, 1:], yp[:, None] + yl[None, :-1]
    out = np.empty((depth.size, yp.size, u.size - 1, yl.size - 1))
    for k, d in enumerate(depth):
        a = (ul[:, None, None], uh[:, None, None])
        s = (corner_sum(boussinesq_corner, *a, ylo[None], yhi[None], d, nu)
             + corner_sum(boussinesq_corner, *a, ylo_m[None], yhi_m[None], d, nu))
        out[k] = np.transpose(s, (1, 0, 2))
    return (2.0 / (2 * math.pi)) * out.reshape(depth.size * yp.size, (u.size - 1) * (yl.size - 1))


def depth_displacement_corner(x: np.ndarray, y: np.ndarray, z: np.ndarray, nu: float) -> np.ndarray:
    """4πG × the corner function of the vertical displacement at depth z > 0 under unit pressure on
    a rectangle of a half-space's surface: u_z = (2(1 − ν) ∂ψ₁/∂z − z ∂²ψ₁/∂z²)/(4πG)."""
    rho = np.sqrt(x * x + y * y + z * z)
    at = np.arctan(x * y / (z * rho))
    phi = x * np.arcsinh(y / np.sqrt(x * x + z * z)) + y * np.arcsinh(x / np.sqrt(y * y + z * z)) - z * at
    return 2 * (1 - nu) * phi + z * at


def tangential_displacement_corner(x: np.ndarray, y: np.ndarray, d: float, nu: float) -> np.ndarray:
    """4πG × the corner function of the displacement along x at depth d >= 0 under unit pressure
    on a rectangle of a half-space's surface: u_x = −((1 − 2ν) ∂ψ₁/∂x + d ∂²ψ₁/∂x∂d)/(4πG)."""
    rho = np.sqrt(x * x + y * y + d * d)
    c = np.sqrt(x * x + d * d)
    with np.errstate(divide="ignore", invalid="ignore"):
        ash = np.where(c > 0, np.arcsinh(y / np.where(c > 0, c, 1.0)), 0.0)
        den = x * x * rho + y * y * d
        tan = np.where(den > 0, x * np.arctan(x * y * (rho - d) / np.where(den > 0, den, 1.0)), 0.0)
        lg = y * np.log(np.where(rho + d > 0, rho + d, 1.0))
    return -((1 - 2 * nu) * (lg + d * ash + tan) + d * ash)
