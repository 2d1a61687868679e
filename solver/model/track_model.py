"""The one track model (docs/model.md §10): beams, Voigt couplings, hat segments, rail edges.

A scenario becomes one or more Timoshenko beams, each its own DOF block of one global vector:

* a continuous track (:class:`~solver.model.params.Scenario`) is one rail;
* a jointed track (:class:`~solver.joint.JointScenario`) is ``[upper rail | joint sleeper (a
  supported joint only) | joint bar | lower rail]``, numbered in that order to keep the band
  narrow. The upper rail (the one the wheel leaves) ends at x_J - g/2, the lower one starts at
  x_J + g/2.

Every elastic link is a two-node Voigt unit k, η on a sparse row v of the state (its
deflection is v·y; the other end is a DOF or the ground): railpads, sleeper supports, tie
springs between a rail and the joint bar, and the half pads of a supported joint. Each kind is
a component module of ``solver/model/components/`` that adds its own units. Its stiffness
and damping enter K and C as k v vᵀ and η v vᵀ; its step force is :func:`voigt`. Tie springs
sit at nodes of both meshes; on the rails they end the hat segments (docs/model.md §8).

Each rail end at a joint is an *edge*: the wheel may touch it (``solver/step/channels.py``).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..step.contact import LAW_KINDS
from ..step.hat import HatBuilder, hat_values
from ..step.linalg import BandedCholesky
from ..step.trapezoid import step_matrix
from ..step.voigt import voigt
from .assembly import assemble_rail
from .components import COMPONENTS, PAD, SUPPORT, UnitList
from .mesh import RailMesh, build_rail_mesh
from .params import RailSection, Scenario
from .scenario import ScenarioLike, check_scenario
from .static_load import lone_wheel_weights, static_compressions, static_wheel_loads
from .vehicle import Fleet

UPPER, LOWER = 0, 1


@dataclass(frozen=True)
class Beam:
    """One Timoshenko beam of the track, placed at ``offset`` in the global unknowns."""

    name: str
    mesh: RailMesh
    offset: int
    sleepers: np.ndarray  #: indices into the track's sleepers (rails only)

    @property
    def dofs(self) -> slice:
        return slice(self.offset, self.offset + self.mesh.n_dof)

    def row(self, x: float, derivative: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Global DOFs and values of u(x) (or u'(x)) on this beam."""
        e, xi = self.mesh.locate(np.array([x]))
        el = self.mesh.element
        n, dn = el.deflection_shape(xi, float(self.mesh.element_length[e[0]]))
        return self.mesh.elem_dofs[e[0], el.u_slice] + self.offset, (dn if derivative else n)[0]


@dataclass(frozen=True)
class Edge:
    """A rail end at a joint: where the wheel may touch the rail's edge (docs/model.md §8)."""

    rail: int
    x: float
    direction: float  #: +1 where the rail lies left of the edge (upper), -1 right of it (lower)
    offset: float  #: rail-surface height at the edge (step, dip, irregularity) [m]
    u_row: tuple[np.ndarray, np.ndarray]  #: global DOFs and values of u(x_E)
    slope_row: tuple[np.ndarray, np.ndarray]  #: the same DOFs, values of u'(x_E)


class TrackModel:
    """Everything constant over a run of ``scenario`` (a continuous or jointed track), built once."""

    def __init__(self, scenario: ScenarioLike) -> None:
        check_scenario(scenario)
        self.scenario = scenario
        self.base: Scenario = scenario.base  # a JointScenario's continuous part
        self.joint = scenario.joint
        sc = self.base
        d, track = sc.discretisation, sc.track
        self.dt = d.dt
        self._place_beams()
        n = self.n_dof
        blocks = {"K": [], "M": []}
        ms = track.sleeper_mass_array()
        for beam in self.beams:
            section = sc.rail if beam.name != "joint bar" else self._bar_section()
            k, m = assemble_rail(beam.mesh, section)
            blocks["K"].append(_embed(k, beam.offset, n))
            blocks["M"].append(_embed(m, beam.offset, n))
        sdof = self.sleeper_dof
        el = sdof >= 0
        blocks["M"].append(sp.coo_matrix((ms[el], (sdof[el], sdof[el])), shape=(n, n)))
        units = UnitList()
        for component in COMPONENTS:  # railpads, supports, tie springs (solver/model/components/)
            component.add(self, units)
        self.couplings = units.couplings(n)
        self.mass = sp.csr_matrix(sum(blocks["M"][1:], blocks["M"][0]))
        self.stiffness = sp.csr_matrix(sum(blocks["K"][1:], blocks["K"][0]) + self.couplings.matrix(self.couplings.k))
        self.damping = self.couplings.matrix(self.couplings.c)
        dt = self.dt
        #: A0 = M + Δt²/4 K + Δt/2 C (the step matrix without the hats), factorised once
        self.step_factor = BandedCholesky(step_matrix(self.mass, self.stiffness, self.damping, dt))
        rho_a = sc.rail.rhoA if d.hat_inertia else 0.0
        self.hats = tuple(HatBuilder(r.mesh, sc.rail.GAK, with_hat=d.moving_hat, rho_a=rho_a) for r in self.rails)
        #: K and M factorised once for the inertial hat's basis transfer (``solver.step.hat_state``)
        self.transfer_factors = (BandedCholesky(self.stiffness), BandedCholesky(self.mass)) if d.hat_inertia else None
        self._segments()
        self.edges = self._edges()
        w = sc.wheels
        self.wheel_x0 = np.asarray(w.positions, dtype=float)
        self.wheel_mass = w.mass_array()
        self.wheel_weight = lone_wheel_weights(w, sc.run.gravity)  #: m_b g + P_b (the lone wheels' applied force)
        #: the vehicles above the wheels (``solver.model.vehicle``), their step matrices factorised once
        self.fleet = Fleet(sc.vehicles, self.wheel_mass, sc.run.gravity, self.dt)
        #: static load of every wheel [N]: m_b g + P_b for a lone wheel, its vehicle's share otherwise
        self.static_wheel_load = static_wheel_loads(sc)
        self.static_compression = static_compressions(sc)  #: the contact compression under it [m]
        self.law_kind = LAW_KINDS[sc.contact.law]
        self.wheel_radius = float(self.joint.wheel_radius) if self.joint is not None else 0.43
        self._grid_setup()

    def with_time_step(self, dt: float) -> TrackModel:
        """This model stepping at ``dt`` instead: the same matrices, mesh and wheels (shared, not
        copied), its own step matrix A0 and vehicles' step matrices, factorised for ``dt`` (the
        sub-steps of a landing, :class:`solver.run.stepper.Stepper`)."""
        if not (np.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be a finite time step > 0 s, got {dt!r}")
        m = copy.copy(self)
        m.dt = float(dt)
        m.step_factor = BandedCholesky(step_matrix(self.mass, self.stiffness, self.damping, m.dt))
        m.fleet = Fleet(self.base.vehicles, self.wheel_mass, self.base.run.gravity, m.dt)
        return m

    # ------------------------------------------------------------------ layout
    def _place_beams(self) -> None:
        sc, jt = self.base, self.joint
        d, track = sc.discretisation, sc.track
        a = track.sleeper_positions
        elastic = np.isfinite(track.support_stiffness_array())
        h_max = sc.element_length

        def rail_mesh(x0: float, x1: float, idx: np.ndarray, brk: np.ndarray | None = None) -> RailMesh:
            return build_rail_mesh(x0, x1, a[idx], elastic[idx], d.base_element, d.elements_per_span, h_max, brk)

        self.joint_sleeper = -1
        self.joint_sleeper_dof = -1
        if jt is None:
            self.centre = None
            mesh = rail_mesh(0.0, track.length, np.arange(len(a)))
            self.beams = (Beam("rail", mesh, 0, np.arange(len(a))),)
            self.rails = self.beams
            self.bar = None
            self.n_dof = mesh.n_dof
            self.sleeper_dof = mesh.sleeper_dof.copy()
            return
        self.centre = xj = self.scenario.joint_centre
        self.gap_edges = (xj - jt.gap / 2, xj + jt.gap / 2)
        upper_s = np.nonzero(a < xj - 1e-9)[0]
        lower_s = np.nonzero(a > xj + 1e-9)[0]
        if jt.location == "supported":
            self.joint_sleeper = int(np.argmin(np.abs(a - xj)))
        tie_off, tie_lower = jt.tie_springs()
        self.tie_x, self.tie_lower = xj + tie_off, tie_lower
        mesh_u = rail_mesh(0.0, self.gap_edges[0], upper_s, self.tie_x[~tie_lower])
        mesh_l = rail_mesh(self.gap_edges[1], track.length, lower_s, self.tie_x[tie_lower])
        bar = jt.bar
        b0, b1 = xj - bar.length / 2, xj + bar.length / 2
        mesh_b = build_rail_mesh(b0, b1, np.array([b0, b1]), np.array([False, False]), d.base_element,
                                 bar.elements, bar.length / bar.elements, self.tie_x)
        off_js = mesh_u.n_dof
        n_js = 1 if self.joint_sleeper >= 0 and elastic[self.joint_sleeper] else 0
        self.joint_sleeper_dof = off_js if n_js else -1
        off_b = off_js + n_js
        off_l = off_b + mesh_b.n_dof
        self.n_dof = off_l + mesh_l.n_dof
        self.rails = (Beam("upper rail", mesh_u, 0, upper_s), Beam("lower rail", mesh_l, off_l, lower_s))
        self.bar = Beam("joint bar", mesh_b, off_b, np.empty(0, dtype=int))
        self.beams = (*self.rails, self.bar)
        self.sleeper_dof = np.full(len(a), -1)
        for rail in self.rails:
            sd = rail.mesh.sleeper_dof
            self.sleeper_dof[rail.sleepers] = np.where(sd >= 0, sd + rail.offset, -1)
        if self.joint_sleeper >= 0:
            self.sleeper_dof[self.joint_sleeper] = self.joint_sleeper_dof

    def _bar_section(self) -> RailSection:
        b = self.joint.bar
        return RailSection(b.E, b.G, b.shear_coefficient, b.density, b.area, b.second_moment)

    def _segments(self) -> None:
        """Global hat segments: every rail's segments, with their DOF bases in global numbering."""
        self.segment_rail = np.concatenate([np.full(len(r.mesh.segment_bounds), i) for i, r in enumerate(self.rails)])
        self.segment_first = np.cumsum([0] + [len(r.mesh.segment_bounds) for r in self.rails])[:-1]
        self.segment_bounds = np.concatenate([r.mesh.segment_bounds for r in self.rails])
        self.width = max(4, *(h.width for h in self.hats))
        bases = [b + r.offset for r, h in zip(self.rails, self.hats, strict=True) for b in h.basis]
        self.segment_dofs = np.zeros((len(bases), self.width), dtype=np.int64)
        for j, b in enumerate(bases):
            self.segment_dofs[j, : len(b)] = b
            self.segment_dofs[j, len(b):] = b[-1]
        self.segment_size = np.array([len(b) for b in bases], dtype=np.int64)

    def _edges(self) -> tuple[Edge, ...]:
        if self.joint is None:
            return ()
        jt, contact = self.joint, self.base.contact
        out = []
        for r, (rail, x_e) in enumerate(zip(self.rails, self.gap_edges, strict=True)):
            off = float(jt.surface_offset(x_e, r == LOWER, self.centre) + contact.irregularity_at(x_e)
                        + self.base.excitation.rail_surface(x_e, self.base.track.length))
            out.append(Edge(r, x_e, 1.0 if r == UPPER else -1.0, off, rail.row(x_e), rail.row(x_e, derivative=True)))
        return tuple(out)

    @property
    def mesh(self) -> RailMesh:
        """The (first) rail's mesh."""
        return self.rails[0].mesh

    # ------------------------------------------------------------------ positions
    def wheel_positions(self, t: float | np.ndarray) -> np.ndarray:
        """Wheel positions at time(s) t: (n_wheels,) or (len(t), n_wheels)."""
        t = np.asarray(t, dtype=float)
        return self.wheel_x0 + self.base.wheels.speed * t[..., None]

    def surface_offset(self, x: np.ndarray, rail: int) -> np.ndarray:
        """Rail-surface height added to the compression at x on a rail (irregularity; at a joint
        also the dip and the lower rail's step)."""
        r = self.base.contact.irregularity_at(x) + self.base.excitation.rail_surface(x, self.base.track.length)
        if self.joint is not None:
            r = r + self.joint.surface_offset(x, rail == LOWER, self.centre)
        return r

    def wheel_flat_depth(self, x: np.ndarray, t: np.ndarray | None = None) -> np.ndarray:
        """Depth of every wheel's flats at its contact point, for wheels at x (K, n_wheels) [m] at the
        times t (K,) [s] (``solver.model.wheel_flat``: the distance rolled is x − x₀, or a flat's own
        speed · t)."""
        return self.base.excitation.flat_depth(x, self.wheel_x0, t)

    # ------------------------------------------------------------------ outputs
    def _grid_setup(self) -> None:
        run, track = self.base.run, self.base.track
        if run.x_grid is not None:
            x = np.asarray(run.x_grid, dtype=float)
        else:
            x = np.linspace(0.0, track.length, round(track.length / track.span * run.grid_points_per_span) + 1)
        if self.joint is not None:  # no profile over the gap; both rail ends belong to it
            e0, e1 = self.gap_edges
            x = np.unique(np.concatenate([x[(x <= e0) | (x >= e1)], [e0, e1]]))
            self.grid_rail = (x >= e1).astype(int)
        else:
            self.grid_rail = np.zeros(len(x), dtype=int)
        self.grid = x
        self.samplers = [Sampler.on(r, x[self.grid_rail == i]) for i, r in enumerate(self.rails)]
        self.bar_grid = self.bar.mesh.node_x.copy() if self.bar is not None else None
        self.bar_sampler = Sampler.on(self.bar, self.bar_grid) if self.bar is not None else None

    @property
    def observation(self) -> sp.csr_matrix:
        """O with O y = (every coupling's elongation, every sleeper's displacement): what the
        sleeper outputs need of a state (a fixed sleeper's row is empty)."""
        if getattr(self, "_observation", None) is None:
            n, ns = self.n_dof, len(self.sleeper_dof)
            on = np.nonzero(self.sleeper_dof >= 0)[0]
            sl = sp.csr_matrix((np.ones(on.size), (on, self.sleeper_dof[on])), shape=(ns, n))
            self._observation = sp.csr_matrix(sp.vstack([self.couplings.rows, sl]))
            self._observation.sort_indices()
        return self._observation

    def sleeper_outputs(self, y: np.ndarray, y_prev: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Displacement, railpad and support step forces of every sleeper, for rows of states (R, n)."""
        o = self.observation
        return self.sleeper_outputs_observed(y @ o.T, y_prev @ o.T)

    def sleeper_outputs_observed(self, obs: np.ndarray, obs_prev: np.ndarray) -> tuple[np.ndarray, ...]:
        """:meth:`sleeper_outputs` from the observed rows O y and O y_prev (:attr:`observation`;
        the step loop records them, ``rows.record``)."""
        cp, ns = self.couplings, self.base.track.n_sleepers
        nc = len(cp.k)
        f = voigt.py_func(cp.k, cp.c, obs[:, :nc], obs_prev[:, :nc], self.dt)  # (on arrays: not compiled)
        if getattr(self, "_sums", None) is None:  # each sleeper's pads and supports, summed
            cols = np.arange(nc)
            self._sums = [sp.csr_matrix((np.ones(int(k.sum())), (cp.sleeper[k], cols[k])), shape=(ns, nc))
                          for k in (cp.kind == PAD, cp.kind == SUPPORT)]
        pad, sup = ((s @ f.T).T for s in self._sums)
        fixed = self.sleeper_dof < 0  # fixed to the ground: the pad force is the support force
        return obs[:, nc:], pad, np.where(fixed[None, :], pad, sup)

    def rail_profile(self, y: np.ndarray, hats: HatRows) -> tuple[np.ndarray, np.ndarray]:
        """Rail deflection (with the hats) and rotation on the grid, for rows of states (R, n)."""
        u = np.zeros((y.shape[0], len(self.grid)))
        psi = np.zeros_like(u)
        for r, smp in enumerate(self.samplers):
            sel = self.grid_rail == r
            ur = smp.deflection(y)
            for i in range(hats.amplitude.shape[1]):
                rows = np.nonzero((hats.amplitude[:, i] != 0.0) & (hats.rail[:, i] == r))[0]
                if rows.size:
                    s = smp.x[None, :] - hats.start[rows, i][:, None]
                    w = np.empty_like(s)
                    hat_values(s, hats.length[rows, i], hats.x_c[rows, i], w)
                    ur[rows] += hats.amplitude[rows, i][:, None] * w
            u[:, sel] = ur
            psi[:, sel] = smp.rotation(y)
        return u, psi

    def bar_profile(self, y: np.ndarray) -> np.ndarray | None:
        return None if self.bar_sampler is None else self.bar_sampler.deflection(y)


@dataclass(frozen=True)
class HatRows:
    """The active hats of recorded rows, per channel slot: (R, n_slots) arrays."""

    rail: np.ndarray
    amplitude: np.ndarray  #: Δu (0: no hat)
    start: np.ndarray  #: segment start a
    length: np.ndarray  #: segment length L0
    x_c: np.ndarray


@dataclass(frozen=True)
class Sampler:
    """u(x) = S_u y and psi(x) = S_psi y on a fixed x grid of one beam (global DOFs)."""

    x: np.ndarray
    su: sp.csr_matrix
    spsi: sp.csr_matrix

    @classmethod
    def on(cls, beam: Beam, x: np.ndarray, n_dof: int | None = None) -> Sampler:
        mesh, el = beam.mesh, beam.mesh.element
        e, xi = mesh.locate(x)
        h = mesh.element_length[e]
        nu = np.empty((len(x), el.u_slice.stop - el.u_slice.start))
        npsi = np.empty((len(x), el.psi_slice.stop - el.psi_slice.start))
        for hh in np.unique(h):
            sel = h == hh
            nu[sel] = el.deflection_shape(xi[sel], float(hh))[0]
            npsi[sel] = el.rotation_shape(xi[sel], float(hh))[0]
        du = mesh.elem_dofs[e][:, el.u_slice] + beam.offset
        dp = mesh.elem_dofs[e][:, el.psi_slice] + beam.offset
        rows = np.arange(len(x))
        n = n_dof if n_dof is not None else beam.offset + mesh.n_dof
        su = sp.csr_matrix((nu.ravel(), (np.repeat(rows, du.shape[1]), du.ravel())), shape=(len(x), n))
        spsi = sp.csr_matrix((npsi.ravel(), (np.repeat(rows, dp.shape[1]), dp.ravel())), shape=(len(x), n))
        return cls(np.asarray(x, dtype=float), su, spsi)

    def deflection(self, y: np.ndarray) -> np.ndarray:
        """u on the grid for rows of states y (R, n), without the hats."""
        return np.asarray(self.su @ y[..., : self.su.shape[1]].T).T.copy()

    def rotation(self, y: np.ndarray) -> np.ndarray:
        return np.asarray(self.spsi @ y[..., : self.spsi.shape[1]].T).T.copy()


def _embed(m: sp.spmatrix, offset: int, n: int) -> sp.coo_matrix:
    m = sp.coo_matrix(m)
    return sp.coo_matrix((m.data, (m.row + offset, m.col + offset)), shape=(n, n))
