"""A scenario turned into numbers: mesh, constant matrices, factorised step matrix, sampling."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .assembly import TrackMatrices, assemble_track
from .banded import BandedCholesky
from .contact import ContactLaw, make_contact_law
from .hat import HatBuilder, PointLoad
from .mesh import RailMesh, build_mesh
from .params import Scenario


@dataclass
class Sampler:
    """u(x) = S_u y (+ hats) and psi(x) = S_psi y on a fixed x grid."""

    x: np.ndarray
    su: sp.csr_matrix
    spsi: sp.csr_matrix

    @classmethod
    def on(cls, mesh: RailMesh, x: np.ndarray) -> Sampler:
        e, xi = mesh.locate(x)
        el = mesh.element
        rows_u, cols_u, vals_u, vals_p = [], [], [], []
        h = mesh.element_length[e]
        for hh in np.unique(h):
            sel = np.nonzero(h == hh)[0]
            n, _ = el.deflection_shape(xi[sel], float(hh))
            phi, _ = el.rotation_shape(xi[sel], float(hh))
            rows_u.append(sel)
            cols_u.append(e[sel])
            vals_u.append(n)
            vals_p.append(phi)
        rows = np.concatenate(rows_u)
        elems = np.concatenate(cols_u)
        nu = np.concatenate(vals_u)
        npsi = np.concatenate(vals_p)
        du = mesh.elem_dofs[elems][:, el.u_slice]
        dp = mesh.elem_dofs[elems][:, el.psi_slice]
        shape = (len(x), mesh.n_dof)
        su = sp.coo_matrix((nu.ravel(), (np.repeat(rows, du.shape[1]), du.ravel())), shape=shape).tocsr()
        spsi = sp.coo_matrix((npsi.ravel(), (np.repeat(rows, dp.shape[1]), dp.ravel())), shape=shape).tocsr()
        return cls(np.asarray(x, dtype=float), su, spsi)

    def deflection(
        self, y: np.ndarray, hats: list[PointLoad], hat_amplitudes: np.ndarray, segment_bounds: np.ndarray
    ) -> np.ndarray:
        u = self.su @ y
        for load, amp in zip(hats, hat_amplitudes, strict=True):
            if load.has_hat:
                a, b = segment_bounds[load.segment]
                u += amp * load.hat_shape(self.x, b - a, a)
        return u

    def rotation(self, y: np.ndarray) -> np.ndarray:
        return self.spsi @ y


class TrackModel:
    """Assembled model of ``scenario``: everything constant over a run, built once."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = sc = scenario
        d = sc.discretisation
        self.dt = d.dt
        self.mesh: RailMesh = build_mesh(sc.track, d.base_element, d.elements_per_span)
        self.matrices: TrackMatrices = assemble_track(self.mesh, sc.rail, sc.track)
        m, k, c = self.matrices.mass, self.matrices.stiffness, self.matrices.damping
        dt = self.dt
        #: A0 = M + Δt²/4 K + Δt/2 C (the step matrix without the hats), factorised once
        self.step_factor = BandedCholesky(m + (dt * dt / 4) * k + (dt / 2) * c)
        self.hats = HatBuilder(self.mesh, sc.rail.GAK, with_hat=d.moving_hat)
        self.law: ContactLaw = make_contact_law(sc.contact.law, sc.contact.stiffness)
        w = sc.wheels
        self.wheel_x0 = np.asarray(w.positions, dtype=float)
        self.wheel_mass = w.mass_array()
        self.wheel_weight = w.mass_array() * sc.run.gravity + w.load_array()  #: m_b g + P_b
        self.sampler = Sampler.on(self.mesh, self.grid())
        t = sc.track
        self.k_pad, self.c_pad = t.pad_stiffness_array(), t.pad_damping_array()
        self.k_sup, self.c_sup = t.support_stiffness_array(), t.support_damping_array()

    def grid(self) -> np.ndarray:
        run, track = self.scenario.run, self.scenario.track
        if run.x_grid is not None:
            return np.asarray(run.x_grid)
        n = round(track.length / track.span * run.grid_points_per_span)
        return np.linspace(0.0, track.length, n + 1)

    def wheel_positions(self, t: float) -> np.ndarray:
        return self.wheel_x0 + self.scenario.wheels.speed * t

    def loads_at(self, x: np.ndarray) -> list[PointLoad]:
        return [self.hats.at(float(xi)) for xi in x]

    def irregularity(self, x: np.ndarray) -> np.ndarray:
        return self.scenario.contact.irregularity_at(x)

    def pad_deflection(self, y: np.ndarray) -> np.ndarray:
        """Δ_j = u_rail(a_j) - u_s,j (railpad compression)."""
        mesh = self.mesh
        rail = y[mesh.u_dof[mesh.sleeper_node]]
        return rail - self.sleeper_displacement(y)

    def sleeper_displacement(self, y: np.ndarray) -> np.ndarray:
        dof = self.mesh.sleeper_dof
        return np.where(dof >= 0, y[np.maximum(dof, 0)], 0.0)

    def voigt(self, k: np.ndarray, c: np.ndarray, new: np.ndarray, old: np.ndarray) -> np.ndarray:
        """Step force of a Voigt unit, Eqs. (16)–(17): k (Δ_M + Δ_M-1)/2 + η (Δ_M - Δ_M-1)/Δt."""
        kk = np.where(np.isfinite(k), k, 0.0)
        return 0.5 * kk * (new + old) + c * (new - old) / self.dt


def tdot(load: PointLoad, v: np.ndarray) -> np.ndarray:
    """Tᵀ v for the condensed load vector T = N - C q; v may be (n,) or (n, k)."""
    out = load.n_val @ v[load.n_idx]
    if load.has_hat:
        out = out - load.compliance * (load.q_val @ v[load.q_idx])
    return out
