"""The harmonic solve of the one track model (docs/model.md §14): D(ω) Y = F on the band, with the
loaded points' hats by their Schur complement. :mod:`solver.analysis.frequency` reads receptances, transfer
functions, decay rates and characteristic frequencies from it.

* :func:`dynamic_stiffness`: D(ω) = K − ω² M + iω C of the model's own matrices;
* :class:`LoadedPoint` (:func:`loaded_point`): where a harmonic force acts, as a standing wheel's would;
* :class:`HarmonicSolver`: D(ω) in LAPACK band storage, one ``zgbsv`` per frequency for every
  right-hand side; :class:`UnitResponses` its solution under unit forces at the loaded points.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.linalg import lapack

from ..model.track_model import LOWER, UPPER, Sampler, TrackModel
from ..step.hat import PointLoad
from ..validation import instance_of, number_array, real_number

__all__ = ["HarmonicSolver", "LoadedPoint", "UnitResponses", "dynamic_stiffness", "loaded_point", "rail_of"]


def dynamic_stiffness(k: object, m: object, c: object, omega: float) -> object:
    """D(ω) = K − ω² M + iω C (sparse matrices or band arrays alike)."""
    return k - (omega * omega) * m + (1j * omega) * c


# ---------------------------------------------------------------------------------- loaded points
@dataclass(frozen=True)
class LoadedPoint:
    """Where a harmonic force acts: ``load`` (N(x), and q and C = 1/k_hh with the hat) on global DOFs,
    on ``rail``, in the hat segment [start, start + length]."""

    x: float
    rail: int
    load: PointLoad
    start: float
    length: float

    @property
    def has_hat(self) -> bool:
        return self.load.has_hat

    def hat_shape(self, x: np.ndarray) -> np.ndarray:
        """w(x) of this point's hat (zero outside its segment, and everywhere without a hat)."""
        if not self.has_hat:
            return np.zeros(np.shape(x))
        return self.load.hat_shape(np.asarray(x, dtype=float), self.length, self.start)


def _check_model(model: object) -> TrackModel:
    return instance_of("model", model, TrackModel, "a solver.model.track_model.TrackModel (TrackModel(scenario))")


def _on_rail(model: TrackModel, name: str, x: object) -> float:
    """A position [m] named ``name`` on the track: a finite number in [0, track length]."""
    v = real_number(name, x)
    length = model.base.track.length
    if not 0.0 <= v <= length:
        raise ValueError(f"{name}={v:g} m is not on the rail: allowed [0, {length:g}] m")
    return v


def _positions(name: str, x: object) -> np.ndarray:
    """Positions [m]: a TypeError for text or ``None``, before NumPy turns them into a message of its own."""
    arr = number_array(name, x, "positions on the rail [m]") if x is not None else None
    if arr is None:
        raise TypeError(f"{name} must be positions on the rail [m], got None")
    return np.atleast_1d(arr)


def rail_of(model: TrackModel, x: float) -> int:
    """The rail holding x (a jointed track: upper before the gap, lower after it)."""
    length = model.base.track.length
    if not (np.isfinite(x) and 0.0 <= x <= length):
        raise ValueError(f"x={x:g} m is not on the rail: allowed [0, {length:g}] m")
    if model.joint is None:
        return 0
    e0, e1 = model.gap_edges
    if e0 < x < e1:
        raise ValueError(f"x={x:g} m lies in the joint gap ({e0:g} to {e1:g} m): choose a point on a rail")
    return UPPER if x <= e0 else LOWER


def loaded_point(model: TrackModel, x: float) -> LoadedPoint:
    """A force at x as a standing wheel there would apply it (docs/model.md §4, §14)."""
    r = rail_of(model, float(x))
    beam, hats = model.rails[r], model.hats[r]
    pl = hats.at(float(x))
    off = beam.offset
    pl = dataclasses.replace(pl, n_idx=pl.n_idx + off, q_idx=pl.q_idx + off)
    a, b = beam.mesh.segment_bounds[pl.segment]
    return LoadedPoint(float(x), r, pl, float(a), float(b - a))


def _points(model: TrackModel, x: Sequence[float] | np.ndarray, together: bool, name: str = "x") -> list[LoadedPoint]:
    _check_model(model)
    xs = _positions(name, x)
    if xs.ndim != 1 or xs.size == 0:
        raise ValueError(f"{name} must be one or more positions on the rail [m]")
    pts = [loaded_point(model, _on_rail(model, name, v)) for v in xs]
    if together:
        seen: dict[tuple[int, float], float] = {}
        for p in pts:
            key = (p.rail, p.start)
            if p.has_hat and key in seen:
                raise ValueError(
                    f"x={seen[key]:g} m and x={p.x:g} m lie in the same hat segment: tim7-hat takes one loaded "
                    "point per sleeper span (as one wheel per span); use points in different spans or tim7")
            if p.has_hat:
                seen[key] = p.x
    return pts


def _check_frequencies(frequency: Sequence[float] | np.ndarray | float) -> np.ndarray:
    if frequency is None:
        raise TypeError("frequency must be one or more frequencies [Hz], got None")
    f = np.atleast_1d(number_array("frequency", frequency, "one or more frequencies [Hz]"))
    if f.ndim != 1 or f.size == 0 or not np.all(np.isfinite(f)) or np.any(f < 0):
        raise ValueError("frequency must be one or more finite values >= 0 Hz")
    return f


# ---------------------------------------------------------------------------------- the solve
class HarmonicSolver:
    """D(ω) of a :class:`TrackModel` in LAPACK general band storage, solved per frequency.

    K, M and C are put into band form once; each :meth:`solve` forms D(ω) (:func:`dynamic_stiffness`)
    on the band and calls ``zgbsv`` for all right-hand sides together.
    """

    def __init__(self, model: TrackModel) -> None:
        self.model = model
        k, m, c = (sp.coo_matrix(a) for a in (model.stiffness, model.mass, model.damping))
        rows = np.concatenate([k.row, m.row, c.row])
        cols = np.concatenate([k.col, m.col, c.col])
        self.n = model.n_dof
        self.half_bandwidth = b = int(np.max(np.abs(rows - cols))) if rows.size else 0
        self._bands = [self._band(a, b) for a in (k, m, c)]

    def _band(self, a: sp.coo_matrix, b: int) -> np.ndarray:
        """General band storage with b extra rows on top for LU's fill-in: ab[2b + i − j, j] = A[i, j]."""
        ab = np.zeros((3 * b + 1, self.n))
        np.add.at(ab, (2 * b + a.row - a.col, a.col), a.data)
        return ab

    def solve(self, omega: float, rhs: np.ndarray) -> np.ndarray:
        """D(ω)⁻¹ rhs for an (n,) or (n, k) right-hand side."""
        ab = dynamic_stiffness(*self._bands, omega)
        b = self.half_bandwidth
        _, _, x, info = lapack.zgbsv(b, b, ab, np.asarray(rhs, dtype=complex), overwrite_ab=1, overwrite_b=0)
        if info != 0:
            raise np.linalg.LinAlgError(
                f"D(ω) is singular at f = {omega / (2 * np.pi):.6g} Hz (LAPACK zgbsv info={info}): "
                "is the track supported?")
        return x

    def unit_responses(self, omega: float, points: Sequence[LoadedPoint], together: bool) -> UnitResponses:
        """Y and the hat amplitudes under a unit force at each point in turn.

        ``together``: every point's hat is present for every force (standing wheels at all points);
        else each force sees its own point's hat only (each point loaded on its own).
        """
        n, m = self.n, len(points)
        hats = [i for i, p in enumerate(points) if p.has_hat]
        rhs = np.zeros((n, m + len(hats)))
        for j, p in enumerate(points):
            rhs[p.load.n_idx, j] += p.load.n_val
        w2 = omega * omega
        for h, i in enumerate(hats):
            ld = points[i].load
            rhs[ld.q_idx, m + h] += ld.q_val - w2 * ld.m_val if ld.mass > 0 else ld.q_val
        z = self.solve(omega, rhs)
        amp = np.zeros((m, m), dtype=complex)
        if not hats:
            return UnitResponses(omega, z, amp)
        zn, zq = z[:, :m], z[:, m:]
        qt = np.zeros((len(hats), n))
        for h, i in enumerate(hats):
            ld = points[i].load
            qt[h, ld.q_idx] = ld.q_val - w2 * ld.m_val if ld.mass > 0 else ld.q_val
        # bordered system [[D, Q], [Qᵀ, diag(k_hh − ω² m_hh)]] [Y; Δu] = [N F; F], Q = q − ω² m (the
        # hat's stiffness and mass couplings): the hats' Schur complement
        schur = np.diag([1.0 / points[i].load.compliance - w2 * points[i].load.mass for i in hats]) - qt @ zq
        own = np.zeros((len(hats), m))
        own[np.arange(len(hats)), hats] = 1.0
        rhs_h = own - qt @ zn
        if together:
            a = np.linalg.solve(schur, rhs_h)
        else:  # force j sees only its own point's hat
            a = own * (np.diagonal(rhs_h[:, hats]) / np.diagonal(schur))[:, None]
        amp[hats] = a
        return UnitResponses(omega, zn - zq @ a, amp)


@dataclass(frozen=True)
class UnitResponses:
    """The solution at one frequency under a unit force at each loaded point j (column j)."""

    omega: float
    y: np.ndarray  #: (n_dof, m) Y_j
    hat: np.ndarray  #: (m, m) hat amplitude of point h under the force at point j (0 without a hat)


class _Readout:
    """Linear readouts of :class:`UnitResponses`: at the loaded points, on a rail profile, at sleepers."""

    def __init__(self, model: TrackModel, points: Sequence[LoadedPoint]) -> None:
        self.model, self.points = model, list(points)
        n = model.n_dof
        rows = np.concatenate([np.full(p.load.n_idx.size, i) for i, p in enumerate(points)])
        cols = np.concatenate([p.load.n_idx for p in points])
        vals = np.concatenate([p.load.n_val for p in points])
        self.n_rows = sp.csr_matrix((vals, (rows, cols)), shape=(len(points), n))

    def at_points(self, r: UnitResponses) -> np.ndarray:
        """(m, m): the contact-point deflection u_c at point i under the force at point j."""
        return self.n_rows @ r.y + r.hat

    def profile(self, x: np.ndarray) -> tuple[sp.csr_matrix, np.ndarray]:
        """Sampling matrix and hat values (len(x), m) for the rail profile at x (on each x's rail)."""
        m = self.model
        x = np.asarray(x, dtype=float)
        rail = np.array([rail_of(m, float(v)) for v in x], dtype=int)
        su = sp.lil_matrix((x.size, m.n_dof))
        w = np.zeros((x.size, len(self.points)))
        for r, beam in enumerate(m.rails):
            sel = np.nonzero(rail == r)[0]
            if sel.size == 0:
                continue
            su[sel] = Sampler.on(beam, x[sel], n_dof=m.n_dof).su
            for j, p in enumerate(self.points):
                if p.rail == r:
                    w[sel, j] = p.hat_shape(x[sel])
        return sp.csr_matrix(su), w


def _sweep(model: TrackModel, points: list[LoadedPoint], frequency: np.ndarray, together: bool, read) -> np.ndarray:
    solver = HarmonicSolver(model)
    out = [read(solver.unit_responses(2 * np.pi * f, points, together)) for f in frequency]
    return np.stack(out)
