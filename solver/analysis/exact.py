"""The exact receptance of a continuous track (docs/model.md §14): the dynamic-stiffness method.

Between consecutive nodes (the rail ends, the sleepers and the points where a force acts or a response is
read) the rail is a uniform Rayleigh–Timoshenko segment, solved exactly: for Y e^{iωt} the equations of
docs/model.md §2 have the waves e^{λx} with

    GAK EI λ⁴ + (GAK ρI + ρA EI) ω² λ² + ρA ω² (ρI ω² − GAK) = 0,    Ψ/U = (GAK λ² + ρA ω²)/(GAK λ),

and the segment's dynamic stiffness maps its end displacements (u₀, ψ₀, u_L, ψ_L) to the end forces
(−Q(0), −M(0), Q(L), M(L)), Q = GAK(u′ − ψ), M = EI ψ′ (:func:`segment_dynamic_stiffness`). Each
pad–sleeper–support unit adds :func:`support_dynamic_stiffness` at its node. The assembled system is
banded (two unknowns per node) and solved per frequency for all load points at once.

It is the reference the FE receptance (``solver.analysis.frequency``) converges to; the jointed track has no
exact counterpart here.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.linalg import lapack

from ..model.components import Railpads, Supports
from ..model.params import RailSection, Track
from .frequency import Receptance

_BAND = 3  #: half-bandwidth of the assembled system (two unknowns per node, one segment per node pair)


def segment_dynamic_stiffness(length: float, omega: np.ndarray, rail: RailSection) -> np.ndarray:
    """(n_f, 4, 4) exact dynamic stiffness of a rail segment, DOFs (u₀, ψ₀, u_L, ψ_L), at each ω.

    ω = 0 gives the static Timoshenko stiffness (Φ = 12 EI/(GAK L²)). Just above 0 the two evanescent
    waves become nearly equal and the wave basis loses digits (about (λL)⁻³: 1e6 at 0.01 Hz).
    """
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    EI, GAK, rhoA, rhoI, L = rail.EI, rail.GAK, rail.rhoA, rail.rhoI, float(length)
    out = np.empty((w.size, 4, 4), dtype=complex)
    zero = w == 0.0
    if np.any(zero):
        phi = 12 * EI / (GAK * L * L)
        out[zero] = EI / ((1 + phi) * L**3) * np.array([
            [12, 6 * L, -12, 6 * L],
            [6 * L, (4 + phi) * L * L, -6 * L, (2 - phi) * L * L],
            [-12, -6 * L, 12, -6 * L],
            [6 * L, (2 - phi) * L * L, -6 * L, (4 + phi) * L * L]])
    wd = w[~zero]
    if wd.size == 0:
        return out
    w2 = wd * wd
    a, b, c = GAK * EI, (GAK * rhoI + rhoA * EI) * w2, rhoA * w2 * (rhoI * w2 - GAK)
    q = -0.5 * (b + np.sqrt((b * b - 4 * a * c).astype(complex)))  # b > 0: no cancellation
    root = np.sqrt(np.stack([q / a, c / q], axis=1))
    lam = np.concatenate([root, -root], axis=1)  # (n_f, 4)
    ratio = (GAK * lam**2 + rhoA * w2[:, None]) / (GAK * lam)
    start = np.where(lam.real > 0, L, 0.0)  # each wave normalised at the end it decays from
    e0, e1 = np.exp(-lam * start), np.exp(lam * (L - start))
    disp = np.stack([e0, ratio * e0, e1, ratio * e1], axis=1)  # (n_f, 4 end values, 4 waves)
    shear, moment = GAK * (lam - ratio), EI * ratio * lam
    force = np.stack([-shear * e0, -moment * e0, shear * e1, moment * e1], axis=1)
    # K disp = force  ->  dispᵀ Kᵀ = forceᵀ
    out[~zero] = np.swapaxes(np.linalg.solve(np.swapaxes(disp, 1, 2), np.swapaxes(force, 1, 2)), 1, 2)
    return out


def support_dynamic_stiffness(track: Track, omega: np.ndarray) -> np.ndarray:
    """(n_f, n_sleepers) k_j(ω) = k_p (k_g − ω² m_s)/(k_p + k_g − ω² m_s), with k_p = k_s + iω η_s the
    railpad and k_g = k_b + iω η_b the support; k_p alone for a sleeper fixed to the ground (k_b = ∞)."""
    w = np.atleast_1d(np.asarray(omega, dtype=float))[:, None]
    kp = Railpads.dynamic_stiffness(track, omega)  # (the components' own laws: solver/model/components/)
    fixed = np.isinf(track.support_stiffness_array())
    kg = Supports.dynamic_stiffness(track, omega) - w * w * track.sleeper_mass_array()
    return np.where(fixed, kp, kp * kg / np.where(fixed, 1.0, kp + kg))


def exact_transfer(track: Track, rail: RailSection, x_force: Sequence[float] | np.ndarray,
                   x: Sequence[float] | np.ndarray, frequency: Sequence[float] | np.ndarray) -> np.ndarray:
    """(n_f, n_x, n_force) u(x_i)/F(x_force_j) [m/N] of the exact continuous track."""
    xf = np.atleast_1d(np.asarray(x_force, dtype=float))
    xr = np.atleast_1d(np.asarray(x, dtype=float))
    f = np.atleast_1d(np.asarray(frequency, dtype=float))
    for v in np.concatenate([xf, xr]):
        if not (np.isfinite(v) and 0.0 <= v <= track.length):
            raise ValueError(f"x={v:g} m is not on the rail: allowed [0, {track.length:g}] m")
    if f.size == 0 or not np.all(np.isfinite(f)) or np.any(f < 0):
        raise ValueError("frequency must be one or more finite values >= 0 Hz")
    nodes = np.unique(np.concatenate([[0.0, track.length], track.sleeper_positions, xf, xr]))
    nodes = nodes[np.r_[True, np.diff(nodes) > 1e-12 * max(track.length, 1.0)]]
    node_of = lambda v: np.argmin(np.abs(nodes[None, :] - np.asarray(v)[:, None]), axis=1)  # noqa: E731
    n = 2 * nodes.size
    omega = 2 * np.pi * f
    lengths = np.diff(nodes)
    keys, inverse = np.unique(np.round(lengths, 12), return_inverse=True)
    seg = np.stack([segment_dynamic_stiffness(float(lengths[inverse == i][0]), omega, rail)
                    for i in range(keys.size)], axis=1)[:, inverse]  # (n_f, n_seg, 4, 4)
    dof = 2 * np.arange(lengths.size)[:, None] + np.arange(4)[None, :]  # (n_seg, 4)
    rows = np.broadcast_to(dof[:, :, None], (lengths.size, 4, 4)).ravel()
    cols = np.broadcast_to(dof[:, None, :], (lengths.size, 4, 4)).ravel()
    sup = 2 * node_of(track.sleeper_positions)
    k_sup = support_dynamic_stiffness(track, omega)
    rhs = np.zeros((n, xf.size), dtype=complex)
    rhs[2 * node_of(xf), np.arange(xf.size)] = 1.0
    resp = 2 * node_of(xr)
    out = np.empty((f.size, xr.size, xf.size), dtype=complex)
    for k in range(f.size):
        ab = np.zeros((3 * _BAND + 1, n), dtype=complex)
        np.add.at(ab, (2 * _BAND + rows - cols, cols), seg[k].ravel())
        np.add.at(ab, (np.full(sup.size, 2 * _BAND), sup), k_sup[k])
        _, _, sol, info = lapack.zgbsv(_BAND, _BAND, ab, rhs)
        if info != 0:
            raise np.linalg.LinAlgError(f"the exact track's system is singular at f = {f[k]:.6g} Hz (info={info})")
        out[k] = sol[resp]
    return out


def exact_receptance(track: Track, rail: RailSection, x: Sequence[float] | np.ndarray | float,
                     frequency: Sequence[float] | np.ndarray) -> Receptance:
    """The exact point receptance u(x)/F(x) [m/N] at each x."""
    xs = np.atleast_1d(np.asarray(x, dtype=float))
    h = exact_transfer(track, rail, xs, xs, frequency)
    return Receptance(np.atleast_1d(np.asarray(frequency, dtype=float)), xs,
                      np.diagonal(h, axis1=1, axis2=2).copy())


__all__ = ["exact_receptance", "exact_transfer", "segment_dynamic_stiffness", "support_dynamic_stiffness"]
