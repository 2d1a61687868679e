"""Vehicles above the wheels (docs/model.md §15): bogie frames and car bodies on suspensions.

The model has one rail, so a vehicle here is **one side** of a real vehicle: half the car
body's mass and pitch inertia, half of each bogie frame, one wheel (half a wheelset) per axle,
one primary spring per wheel and one secondary spring per bogie. Kinds:

* ``"bogie"``: a frame on two wheels (primary springs); the car body's share of its weight,
  ``body_mass / 2 · g``, sits on the frame as a constant load (as ``wheels.load`` does on a lone wheel);
* ``"half-car"``: the same bogie with ``body_mass / 2`` on the secondary spring, in bounce only;
* ``"car"``: a car body (bounce and pitch) on two bogies (four wheels).

Displacements point down, like everywhere. A point at distance a ahead (larger x) of a body's
centre moves by z + a φ. The vehicle's DOFs q are its wheels' displacements, then per bogie the
frame's bounce and pitch, then the body's bounce (and pitch). Every spring or dashpot is k v vᵀ
with v a row over q (its extension is v·q), so

    M_v q̈ + C_v q̇ + K_v q = F_g − J P,    F_g = gravity on every mass (+ the bogie's body load),

with J P the contact forces on the wheel DOFs. It is integrated with the rail's trapezoidal rule
(:func:`vehicle_free_increment`, :func:`vehicle_advance`), A_v = M_v + Δt/2 C_v + Δt²/4 K_v
being factorised (inverted, it is at most 10 × 10) once.

Default parameters: the Manchester benchmark passenger vehicle ("vehicle 1": S. Iwnicki,
"Manchester benchmarks for rail vehicle simulation", Vehicle System Dynamics 30 (1998) 295–313,
doi:10.1080/00423119808969454), halved for one side: car body 32 000 kg and 1.97·10⁶ kg m²,
bogie frame 2 615 kg and 1 476 kg m², wheelset 1 813 kg, wheelbase 2.56 m, bogie centres 19 m,
primary vertical 1.2 MN/m and 4 kN s/m per axle box, secondary vertical 430 kN/m and
20 kN s/m per side. (Values as transcribed in the open TTB-2D toolbox of D. Cantero, NTNU.)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..jit import kernel
from ..step.trapezoid import step_matrix
from ..validation import check_choice, check_int, check_nonnegative, check_positive

VEHICLE_KINDS = ("bogie", "half-car", "car")
#: Manchester benchmark wheelset mass, halved (one wheel) [kg]
MANCHESTER_WHEEL_MASS = 1813.0 / 2


@dataclass(frozen=True)
class Vehicle:
    """One side of a vehicle on the wheels ``first_wheel``, ``first_wheel + 1``, … (module docstring).

    The wheels' ``positions`` must match the geometry: offsets (0, wheelbase) for a bogie or half
    car, (0, wheelbase, bogie_distance, bogie_distance + wheelbase) for a car, from the first wheel
    (:meth:`wheel_offsets`); their ``wheels.load`` must be 0 (the vehicle's weight loads them).
    """

    kind: str = "half-car"
    first_wheel: int = 0
    wheelbase: float = 2.56  #: axle distance in a bogie [m]
    bogie_distance: float = 19.0  #: bogie centre distance (``"car"``) [m]
    body_mass: float = 16_000.0  #: half the car body [kg]
    body_pitch_inertia: float = 0.985e6  #: half the car body's [kg m²]
    frame_mass: float = 1307.5  #: half a bogie frame [kg]
    frame_pitch_inertia: float = 738.0  #: half a bogie frame's [kg m²]
    primary_stiffness: float = 1.2e6  #: per wheel [N/m]
    primary_damping: float = 4e3  #: per wheel [N s/m]
    secondary_stiffness: float = 430e3  #: per bogie [N/m]
    secondary_damping: float = 20e3  #: per bogie [N s/m]

    def __post_init__(self) -> None:
        check_choice("vehicle.kind", self.kind, VEHICLE_KINDS)
        check_int("vehicle.first_wheel", self.first_wheel, low=0)
        for f in ("wheelbase", "body_mass", "body_pitch_inertia", "frame_mass", "frame_pitch_inertia",
                  "primary_stiffness", "secondary_stiffness"):
            check_positive(f"vehicle.{f}", getattr(self, f))
        for f in ("primary_damping", "secondary_damping"):
            check_nonnegative(f"vehicle.{f}", getattr(self, f))
        if self.kind == "car" and not self.bogie_distance > self.wheelbase:
            raise ValueError(f"vehicle.bogie_distance={self.bogie_distance:g} m must exceed vehicle.wheelbase="
                             f"{self.wheelbase:g} m (the two bogies' wheels would overlap)")

    @property
    def n_wheels(self) -> int:
        return 4 if self.kind == "car" else 2

    @property
    def n_bogies(self) -> int:
        return 2 if self.kind == "car" else 1

    def wheel_offsets(self) -> tuple[float, ...]:
        """Wheel positions relative to the first wheel [m], increasing."""
        wb = self.wheelbase
        return (0.0, wb, self.bogie_distance, self.bogie_distance + wb) if self.kind == "car" else (0.0, wb)

    def body_names(self) -> tuple[str, ...]:
        """Names of the vehicle's non-wheel DOFs, in order."""
        names = []
        for b in range(self.n_bogies):
            names += [f"frame {b + 1} bounce", f"frame {b + 1} pitch"]
        if self.kind == "half-car":
            names.append("body bounce")
        elif self.kind == "car":
            names += ["body bounce", "body pitch"]
        return tuple(names)

    def body_offsets(self) -> tuple[float, ...]:
        """x of each non-wheel DOF's body centre relative to the first wheel [m]."""
        xs = []
        for b in range(self.n_bogies):
            xs += [b * self.bogie_distance + self.wheelbase / 2] * 2
        n_body = len(self.body_names()) - len(xs)
        return tuple(xs + [self.wheel_offsets()[-1] / 2] * n_body)

    def replace(self, **changes: object) -> Vehicle:
        return dataclasses.replace(self, **changes)


class VehicleMatrices(NamedTuple):
    """M_v (diagonal), K_v, C_v and F_g of one vehicle; DOFs: wheels, then bodies."""

    mass: np.ndarray  #: (n,)
    stiffness: np.ndarray  #: (n, n)
    damping: np.ndarray  #: (n, n)
    force: np.ndarray  #: (n,) gravity (wheels: m_b g; bogie kind: + the body's share on the frame)
    n_wheels: int


def vehicle_matrices(vehicle: Vehicle, wheel_mass: np.ndarray, gravity: float) -> VehicleMatrices:
    """The vehicle's matrices (module docstring); ``wheel_mass`` of its wheels."""
    v = vehicle
    nw, nb = v.n_wheels, v.n_bogies
    names = v.body_names()
    n = nw + len(names)
    mass = np.zeros(n)
    mass[:nw] = wheel_mass
    k, c = np.zeros((n, n)), np.zeros((n, n))

    def spring(row: np.ndarray, stiff: float, damp: float) -> None:
        k[:] += stiff * np.outer(row, row)
        c[:] += damp * np.outer(row, row)

    frame = [nw + 2 * b for b in range(nb)]  # bounce DOF of frame b; pitch follows
    for b in range(nb):
        mass[frame[b]], mass[frame[b] + 1] = v.frame_mass, v.frame_pitch_inertia
        for j, a in ((2 * b, -v.wheelbase / 2), (2 * b + 1, v.wheelbase / 2)):
            row = np.zeros(n)
            row[j], row[frame[b]], row[frame[b] + 1] = 1.0, -1.0, -a
            spring(row, v.primary_stiffness, v.primary_damping)
    force = np.zeros(n)
    if v.kind != "bogie":
        body = nw + 2 * nb
        mass[body] = v.body_mass / 2 if v.kind == "half-car" else v.body_mass
        if v.kind == "car":
            mass[body + 1] = v.body_pitch_inertia
        for b in range(nb):
            row = np.zeros(n)
            row[frame[b]], row[body] = 1.0, -1.0
            if v.kind == "car":
                row[body + 1] = -(b - 0.5) * v.bogie_distance
            spring(row, v.secondary_stiffness, v.secondary_damping)
        force[body] = mass[body] * gravity
    else:
        force[frame[0]] = v.body_mass / 2 * gravity
    for b in range(nb):
        force[frame[b]] += v.frame_mass * gravity
    force[:nw] = np.asarray(wheel_mass) * gravity
    return VehicleMatrices(mass, k, c, force, nw)


def step_matrices(mats: VehicleMatrices, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A_v⁻¹, A_v⁻¹ M_v, A_v⁻¹ K_v and A_v⁻¹ F_g with A_v = M_v + Δt/2 C_v + Δt²/4 K_v (once per run)."""
    a = step_matrix(np.diag(mats.mass), mats.stiffness, mats.damping, dt)
    ainv = np.linalg.inv(a)
    ainv = 0.5 * (ainv + ainv.T)
    return ainv, ainv * mats.mass[None, :], ainv @ mats.stiffness, ainv @ mats.force


def static_wheel_loads(mats: VehicleMatrices) -> tuple[np.ndarray, np.ndarray]:
    """The vehicle's equilibrium on wheels held at u = 0: (body displacements, wheel loads [N]).

    K_bb q_b = F_b, and the wheel loads are F_w − K_wb q_b (every kind is statically determinate,
    so the loads do not depend on where the wheels are)."""
    nw = mats.n_wheels
    kbb, kwb = mats.stiffness[nw:, nw:], mats.stiffness[:nw, nw:]
    qb = np.linalg.solve(kbb, mats.force[nw:])
    return qb, mats.force[:nw] - kwb @ qb


def body_displacement(mats: VehicleMatrices, wheel_u: np.ndarray, loaded: bool = True) -> np.ndarray:
    """Body DOFs in equilibrium with the wheels at ``wheel_u``: K_bb q_b = F_b − K_bw u
    (``loaded=False``: without gravity, the springs unstrained)."""
    nw = mats.n_wheels
    f = mats.force[nw:] if loaded else np.zeros(len(mats.mass) - nw)
    return np.linalg.solve(mats.stiffness[nw:, nw:], f - mats.stiffness[nw:, :nw] @ wheel_u)


def vehicle_energy(mats: VehicleMatrices, q: np.ndarray, w: np.ndarray) -> float:
    """½ wᵀM_v w + ½ qᵀK_v q − F_gᵀ q: kinetic, suspension and gravity energy of the vehicle."""
    return float(0.5 * np.sum(mats.mass * w * w) + 0.5 * q @ mats.stiffness @ q - mats.force @ q)


# ---------------------------------------------------------------- compiled step (kernel)
@kernel
def vehicle_free_increment(track, st, dq):
    """dq = A_v⁻¹ (Δt M_v w − Δt²/2 K_v q + Δt²/2 F_g) of every vehicle: its increment for P̄ = 0."""
    dt = track.dt
    half = 0.5 * dt * dt
    for v in range(track.veh_ptr.size - 1):
        p0, p1 = track.veh_ptr[v], track.veh_ptr[v + 1]
        for a in range(p1 - p0):
            s = half * track.veh_aif[v, a]
            for b in range(p1 - p0):
                r = p0 + b
                i = track.vdof_wheel[r]
                if i >= 0:
                    q, w = st.u[i], st.v[i]
                else:
                    q, w = st.qb[track.vdof_body[r]], st.wb[track.vdof_body[r]]
                s += dt * track.veh_aim[v, a, b] * w - half * track.veh_aik[v, a, b] * q
            dq[p0 + a] = s


@kernel
def vehicle_advance(track, st, dq, wheel_force):
    """Every vehicle to the end of the step: Δq = dq − Δt²/2 A_v⁻¹ J P̄, q += Δq, w = 2Δq/Δt − w."""
    dt = track.dt
    half = 0.5 * dt * dt
    for v in range(track.veh_ptr.size - 1):
        p0, p1 = track.veh_ptr[v], track.veh_ptr[v + 1]
        for a in range(p1 - p0):
            s = dq[p0 + a]
            for b in range(p1 - p0):
                i = track.vdof_wheel[p0 + b]
                if i >= 0:
                    s -= half * track.veh_ainv[v, a, b] * wheel_force[i]
            r = p0 + a
            i = track.vdof_wheel[r]
            if i >= 0:
                st.u[i] += s
                st.v[i] = 2.0 * s / dt - st.v[i]
            else:
                j = track.vdof_body[r]
                st.qb[j] += s
                st.wb[j] = 2.0 * s / dt - st.wb[j]


class Fleet:
    """Every vehicle of a scenario, with the kernel's arrays (``kernel.TrackArrays``' veh_* fields)."""

    def __init__(self, vehicles: tuple[Vehicle, ...], wheel_mass: np.ndarray, gravity: float, dt: float) -> None:
        self.vehicles = tuple(vehicles)
        nw = len(wheel_mass)
        self.matrices = [vehicle_matrices(v, wheel_mass[v.first_wheel: v.first_wheel + v.n_wheels], gravity)
                         for v in self.vehicles]
        sizes = [len(mt.mass) for mt in self.matrices]
        self.ptr = np.cumsum([0, *sizes]).astype(np.int64)
        width = max(sizes, default=1)
        nv = len(self.vehicles)
        self.vdof_wheel = np.full(self.ptr[-1], -1, dtype=np.int64)
        self.vdof_body = np.full(self.ptr[-1], -1, dtype=np.int64)
        self.wheel_vdof = np.full(nw, -1, dtype=np.int64)
        self.wheel_veh = np.full(nw, -1, dtype=np.int64)
        self.ainv, self.aim, self.aik = (np.zeros((nv, width, width)) for _ in range(3))
        self.aif = np.zeros((nv, width))
        self.body_first = []  #: index of each vehicle's first body DOF in State.qb
        nb = 0
        for k, (v, mt) in enumerate(zip(self.vehicles, self.matrices, strict=True)):
            p0 = self.ptr[k]
            for j in range(v.n_wheels):
                self.vdof_wheel[p0 + j] = v.first_wheel + j
                self.wheel_vdof[v.first_wheel + j] = j
                self.wheel_veh[v.first_wheel + j] = k
            n_body = sizes[k] - v.n_wheels
            self.vdof_body[p0 + v.n_wheels: p0 + sizes[k]] = np.arange(nb, nb + n_body)
            self.body_first.append(nb)
            nb += n_body
            n = sizes[k]
            self.ainv[k, :n, :n], self.aim[k, :n, :n], self.aik[k, :n, :n], self.aif[k, :n] = step_matrices(mt, dt)
        self.n_bodies = nb

    def wheels_of(self, k: int) -> slice:
        v = self.vehicles[k]
        return slice(v.first_wheel, v.first_wheel + v.n_wheels)

    def bodies_of(self, k: int) -> slice:
        return slice(self.body_first[k], self.body_first[k] + len(self.matrices[k].mass) - self.vehicles[k].n_wheels)

    def bodies_at(self, wheel_u: np.ndarray, loaded: bool = True) -> np.ndarray:
        """Body DOFs of every vehicle in equilibrium with the wheels (:func:`body_displacement`)."""
        qb = np.zeros(self.n_bodies)
        for k, mt in enumerate(self.matrices):
            qb[self.bodies_of(k)] = body_displacement(mt, wheel_u[self.wheels_of(k)], loaded)
        return qb

    def energy(self, wheel_u: np.ndarray, wheel_v: np.ndarray, qb: np.ndarray, wb: np.ndarray) -> float:
        """Σ :func:`vehicle_energy` (wheels' kinetic and gravity terms included)."""
        e = 0.0
        for k, mt in enumerate(self.matrices):
            q = np.concatenate([wheel_u[self.wheels_of(k)], qb[self.bodies_of(k)]])
            w = np.concatenate([wheel_v[self.wheels_of(k)], wb[self.bodies_of(k)]])
            e += vehicle_energy(mt, q, w)
        return e
