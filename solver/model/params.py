"""Validated input parameters (docs/model.md §1, §9). SI units; u points down.

Each dataclass checks its own fields on construction; :class:`Scenario` checks the
combinations (wheels on the supported part of the rail for the whole run, …). Every
``ValueError`` names the parameter and the allowed range.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..limits import MAX_ELEMENTS_PER_SPAN, MAX_LANDING_SUBSTEPS, MAX_SPEED
from ..units import kmh
from ..validation import (
    check_choice,
    check_int,
    check_name,
    check_nonnegative,
    check_positive,
    check_range,
    few,
    number_array,
    per_item_array,
)
from .excitation import Excitation
from .hertz import HERTZ_K_TABLE2, NAMED_STIFFNESS
from .vehicle import Vehicle

ELEMENT_CHOICES = ("tim7-hat", "tim7-hat-static", "tim7", "hermite")
#: the elements with a moving hat under each wheel (docs/model.md §4)
HAT_ELEMENTS = ("tim7-hat", "tim7-hat-static")
CONTACT_LAWS = ("hertz", "linear")
START_CHOICES = ("static", "rest")
#: track.n_sleepers × discretisation.elements_per_span above this (about 1e6 unknowns, a few GB) is refused
MAX_ELEMENTS = 250_000
MAX_SLEEPERS = 100_000

PerSleeper = float | Sequence[float]


@dataclass(frozen=True)
class RailSection:
    """Rail as a Rayleigh–Timoshenko beam. Defaults: Koro et al. (2004) Table 1 (JIS 50 kg N)."""

    E: float = 206e9  #: Young's modulus [Pa]
    G: float = 77.3e9  #: shear modulus [Pa]
    shear_coefficient: float = 0.34  #: Timoshenko shear coefficient K [-]
    density: float = 7880.0  #: rho [kg/m^3]
    area: float = 64.05e-4  #: A [m^2]
    second_moment: float = 1960e-8  #: I [m^4]

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            check_positive(f"rail.{f.name}", getattr(self, f.name))
        # beyond these the step matrix loses its digits (a unit slip, not a material)
        check_range("rail.shear_coefficient", self.shear_coefficient, low=0.0, high=1.0, low_open=True)
        for name in ("E", "G"):
            check_range(f"rail.{name}", getattr(self, name), low=0.0, high=1e13, low_open=True)

    @property
    def EI(self) -> float:
        return self.E * self.second_moment

    @property
    def GAK(self) -> float:
        return self.G * self.area * self.shear_coefficient

    @property
    def rhoA(self) -> float:
        return self.density * self.area

    @property
    def rhoI(self) -> float:
        return self.density * self.second_moment


@dataclass(frozen=True)
class Track:
    """Discretely supported track: railpads, sleepers, sleeper supports (per sleeper).

    Scalars apply to every sleeper; a sequence gives one value per sleeper, so a hanging
    sleeper (``support_stiffness[j] ≈ 0``) or a stiff one can be modelled. An infinite
    ``support_stiffness`` fixes that sleeper to the ground (the railpad then acts on rigid
    ground and the sleeper mass is irrelevant).
    """

    n_sleepers: int = 21
    span: float = 0.58  #: sleeper spacing [m]
    overhang: float = 0.29  #: rail beyond each end sleeper [m]
    pad_stiffness: PerSleeper = 60e6  #: k_s [N/m]
    pad_damping: PerSleeper = 98e3  #: eta_s [N s/m]
    sleeper_mass: PerSleeper = 80.0  #: m_s [kg]
    support_stiffness: PerSleeper = 60e6  #: k_b [N/m] (inf: sleeper fixed)
    support_damping: PerSleeper = 42e3  #: eta_b [N s/m]

    def __post_init__(self) -> None:
        check_int("track.n_sleepers", self.n_sleepers, low=2, high=MAX_SLEEPERS)
        check_positive("track.span", self.span)
        check_nonnegative("track.overhang", self.overhang)
        self.pad_stiffness_array()
        self.pad_damping_array()
        self.sleeper_mass_array()
        if not np.any(self.support_stiffness_array() > 0):
            raise ValueError("track.support_stiffness is 0 under every sleeper: the track has no support "
                             "(allowed: > 0 under at least one sleeper; 0 models a hanging sleeper)")
        self.support_damping_array()

    def _array(self, name: str, positive: bool = False, allow_inf: bool = False) -> np.ndarray:
        return per_item_array(
            f"track.{name}", getattr(self, name), self.n_sleepers, positive=positive, allow_inf=allow_inf
        )

    def pad_stiffness_array(self) -> np.ndarray:
        return self._array("pad_stiffness", positive=True)

    def pad_damping_array(self) -> np.ndarray:
        return self._array("pad_damping")

    def sleeper_mass_array(self) -> np.ndarray:
        return self._array("sleeper_mass")

    def support_stiffness_array(self) -> np.ndarray:
        return self._array("support_stiffness", allow_inf=True)

    def support_damping_array(self) -> np.ndarray:
        return self._array("support_damping")

    @property
    def length(self) -> float:
        """Rail length [m]."""
        return 2 * self.overhang + (self.n_sleepers - 1) * self.span

    @property
    def sleeper_positions(self) -> np.ndarray:
        return self.overhang + self.span * np.arange(self.n_sleepers)

    def element_length(self, elements_per_span: int) -> float:
        """h = span / n_e: the length of the elements in a sleeper span [m] (docs/model.md §3)."""
        return self.span / elements_per_span


@dataclass(frozen=True)
class Wheels:
    """Unsprung wheel masses moving at a common speed.

    ``positions`` are the wheels' x at t = 0 (from the rail's left end, m); ``mass`` and
    ``load`` (the static load P_b from the car body) may be scalars or one per wheel.
    ``initial_lift`` lifts the wheels above the rail at t = 0 (only with ``start="rest"``).
    Defaults: Koro et al. (2004) Table 2.
    """

    positions: tuple[float, ...] = (2.03,)
    speed: float = kmh(50.0)  #: c [m/s]
    mass: float | Sequence[float] = 697.5  #: m_b [kg]
    load: float | Sequence[float] = 56_050.0  #: P_b [N]
    initial_lift: float = 0.0  #: [m], upwards

    def __post_init__(self) -> None:
        pos = np.atleast_1d(number_array("wheels.positions", self.positions, "x values [m]"))
        if pos.ndim != 1 or pos.size < 1:
            raise ValueError("wheels.positions must be a non-empty sequence of x values [m]")
        object.__setattr__(self, "positions", tuple(float(p) for p in pos))
        for i, p in enumerate(pos):
            check_range(f"wheels.positions[{i}]", p)
        check_range("wheels.speed", self.speed, low=0.0, high=MAX_SPEED * 1.0000001)
        per_item_array("wheels.mass", self.mass, self.n, positive=True)
        per_item_array("wheels.load", self.load, self.n)
        check_nonnegative("wheels.initial_lift", self.initial_lift)

    @property
    def n(self) -> int:
        return len(self.positions)

    def mass_array(self) -> np.ndarray:
        return per_item_array("wheels.mass", self.mass, self.n, positive=True)

    def load_array(self) -> np.ndarray:
        return per_item_array("wheels.load", self.load, self.n)


@dataclass(frozen=True)
class Contact:
    """Wheel–rail contact law (docs/model.md §7).

    ``law="hertz"``: P = k_c δ^{3/2} for δ > 0, else 0 (``stiffness`` in N/m^1.5).
    ``law="linear"``: P = k_c δ, bilateral (the paper's verification case; N/m).
    ``irregularity``: optional ``(x, r)`` table of the rail-surface height r(x) [m] (positive
    = raised), linearly interpolated and zero outside; it adds to the compression δ.
    Default k_c: Hertz theory for the paper's wheel (R = 0.43 m, E = 206 GPa, ν = 0.3) on a JIS
    50 kg N rail crown (R_c = 300 mm), ``solver/model/hertz.py``. A Hertz ``stiffness`` may be given by
    name: ``"hertz"`` (that value) or ``"jenkins"`` (Jenkins et al. 1974's empirical fit for worn
    profiles, 26 % stiffer); the field then holds the number.
    """

    law: str = "hertz"
    stiffness: float = HERTZ_K_TABLE2
    irregularity: tuple[tuple[float, ...], tuple[float, ...]] | None = None

    def __post_init__(self) -> None:
        check_choice("contact.law", self.law, CONTACT_LAWS)
        if isinstance(self.stiffness, str):
            if self.law != "hertz" or self.stiffness not in NAMED_STIFFNESS:
                names = ", ".join(f"{k!r}" for k in NAMED_STIFFNESS)
                raise ValueError(f"contact.stiffness={self.stiffness!r}: a name is allowed for the hertz law only "
                                 f"({names}); otherwise give a number [N/m^1.5 or N/m]")
            object.__setattr__(self, "stiffness", NAMED_STIFFNESS[self.stiffness])
        check_range("contact.stiffness", self.stiffness, low=0.0, high=1e15, low_open=True)
        if self.irregularity is not None:
            table = number_array("contact.irregularity", self.irregularity, "a table (x, r) of numbers [m]")
            if table.ndim != 2 or table.shape[0] != 2:
                raise ValueError("contact.irregularity must be two equal-length sequences (x, r) of >= 2 values")
            x, r = table
            if x.size < 2:
                raise ValueError("contact.irregularity must be two equal-length sequences (x, r) of >= 2 values")
            if not (np.all(np.isfinite(x)) and np.all(np.isfinite(r))):
                raise ValueError("contact.irregularity contains NaN or inf")
            if np.any(np.diff(x) <= 0):
                raise ValueError("contact.irregularity x values must be strictly increasing")
            object.__setattr__(self, "irregularity", (tuple(x.tolist()), tuple(r.tolist())))

    def irregularity_at(self, x: np.ndarray) -> np.ndarray:
        if self.irregularity is None:
            return np.zeros_like(np.asarray(x, dtype=float))
        xs, rs = self.irregularity
        return np.interp(x, xs, rs, left=0.0, right=0.0)


@dataclass(frozen=True)
class Discretisation:
    """Element formulation (docs/model.md §5), elements per sleeper span and time step."""

    element: str = "tim7-hat"
    elements_per_span: int = 3
    dt: float = 1 / 16000  #: Δt [s]
    #: sub-steps of Δt from a wheel's loss of contact to one contact-resonance period after its
    #: landing (docs/model.md §8, "Sub-steps around a landing"); 1: none
    landing_substeps: int = 16

    def __post_init__(self) -> None:
        check_choice("discretisation.element", self.element, ELEMENT_CHOICES)
        check_int("discretisation.elements_per_span", self.elements_per_span, low=1, high=MAX_ELEMENTS_PER_SPAN)
        check_range("discretisation.dt", self.dt, low=0.0, high=1e-2, low_open=True)
        check_int("discretisation.landing_substeps", self.landing_substeps, low=1, high=MAX_LANDING_SUBSTEPS)

    @property
    def base_element(self) -> str:
        return "hermite" if self.element == "hermite" else "tim7"

    @property
    def moving_hat(self) -> bool:
        """A moving hat under each wheel (``tim7-hat`` or ``tim7-hat-static``)."""
        return self.element in HAT_ELEMENTS

    @property
    def refinement_note(self) -> str:
        """Why refining this element's mesh cannot reveal its dynamic error ("" when it can)."""
        if self.element == "tim7-hat-static":
            return ("tim7-hat-static's massless hat does not converge in dynamics inside a span (docs/model.md §14), "
                    "so refining its mesh cannot show that error: compare with tim7-hat")
        return ""

    @property
    def hat_inertia(self) -> bool:
        """The hat carries its consistent mass (``tim7-hat``; ``tim7-hat-static`` is massless)."""
        return self.element == "tim7-hat"


@dataclass(frozen=True)
class RunControl:
    """How long to run, what to record, how to start.

    Give either ``duration`` [s] or ``end_position`` (x of the first wheel at the end, m).
    ``output_every`` records every k-th step; the rail profile is sampled at
    ``grid_points_per_span`` points per span (or at ``x_grid`` if given).
    """

    duration: float | None = None
    end_position: float | None = 9.57
    output_every: int = 1
    start: str = "static"
    grid_points_per_span: int = 8
    x_grid: tuple[float, ...] | None = None
    gravity: float = 9.81

    def __post_init__(self) -> None:
        if (self.duration is None) == (self.end_position is None):
            raise ValueError("run: give exactly one of run.duration [s] or run.end_position [m]")
        if self.duration is not None:
            check_range("run.duration", self.duration, low=0.0, low_open=True)
        if self.end_position is not None:
            check_range("run.end_position", self.end_position)
        check_int("run.output_every", self.output_every, low=1)
        check_choice("run.start", self.start, START_CHOICES)
        check_int("run.grid_points_per_span", self.grid_points_per_span, low=1, high=256)
        check_nonnegative("run.gravity", self.gravity)
        if self.x_grid is not None:
            g = number_array("run.x_grid", self.x_grid, "x values [m]")
            if g.ndim != 1 or g.size < 1 or not np.all(np.isfinite(g)):
                raise ValueError("run.x_grid must be a non-empty sequence of finite x values [m]")
            if np.any(np.diff(g) <= 0):
                k = int(np.argmax(np.diff(g) <= 0))
                raise ValueError(f"run.x_grid must increase (x values [m] along the rail, each once): x_grid[{k + 1}]"
                                 f"={g[k + 1]:g} m follows {g[k]:g} m; sort them")
            object.__setattr__(self, "x_grid", tuple(g.tolist()))


@dataclass(frozen=True)
class Scenario:
    """Everything a run needs. Cross-checks the parts against each other."""

    rail: RailSection = field(default_factory=RailSection)
    track: Track = field(default_factory=Track)
    wheels: Wheels = field(default_factory=Wheels)
    contact: Contact = field(default_factory=Contact)
    discretisation: Discretisation = field(default_factory=Discretisation)
    run: RunControl = field(default_factory=RunControl)
    name: str = "scenario"
    vehicles: tuple[Vehicle, ...] = ()  #: vehicles above the wheels (``solver.model.vehicle``); others are lone wheels
    excitation: Excitation = field(default_factory=Excitation)

    def __post_init__(self) -> None:
        for part, kind in (("rail", RailSection), ("track", Track), ("wheels", Wheels), ("contact", Contact),
                           ("discretisation", Discretisation), ("run", RunControl), ("excitation", Excitation)):
            value = getattr(self, part)
            if not isinstance(value, kind):
                raise TypeError(f"Scenario.{part} must be a solver.{kind.__name__}, got {type(value).__name__}")
        if not isinstance(self.name, str) or not self.name.strip():
            raise ValueError(f"name={self.name!r} must be a non-empty text (the scenario's name)")
        check_name("name", self.name)
        elements = self.track.n_sleepers * self.discretisation.elements_per_span
        if elements > MAX_ELEMENTS:
            raise ValueError(
                f"track.n_sleepers × discretisation.elements_per_span = {elements} rail elements is too large: "
                f"allowed <= {MAX_ELEMENTS} (about 1e6 unknowns, a few GB)"
            )
        a = self.track.sleeper_positions
        lo, hi = a[0], a[-1]
        start = np.asarray(self.wheels.positions)
        for i, s in enumerate(start):
            if not (lo <= s <= hi):
                raise ValueError(
                    f"wheels.positions[{i}]={s:g} m is outside the supported rail: allowed [{lo:g}, {hi:g}] m "
                    "(first to last sleeper)"
                )
        end = start + self.wheels.speed * self.duration
        for i, e in enumerate(end):
            if not (lo <= e <= hi + 1e-12):
                raise ValueError(
                    f"wheel {i} would reach x={e:g} m, beyond the last sleeper at {hi:g} m: "
                    "shorten run.duration / run.end_position or add sleepers"
                )
        if self.discretisation.moving_hat and self.wheels.n > 1:
            gaps = np.diff(np.sort(start))
            if np.any(gaps < self.track.span * (1 - 1e-12)):
                raise ValueError(
                    f"wheels.positions: wheels closer than one sleeper span ({self.track.span:g} m) are not "
                    "supported by the moving-hat element (one hat per span); space them further apart"
                )
        self._check_vehicles()
        for k, f in enumerate(self.excitation.flats):
            if f.wheel >= self.wheels.n:
                raise ValueError(f"excitation.flats[{k}].wheel={f.wheel}: allowed 0..{self.wheels.n - 1}")
        if self.run.x_grid is not None:
            g = np.asarray(self.run.x_grid)
            if g.min() < 0 or g.max() > self.track.length:
                raise ValueError(f"run.x_grid must lie on the rail: allowed [0, {self.track.length:g}] m")
        if self.run.start == "static" and self.wheels.initial_lift > 0:
            raise ValueError("wheels.initial_lift > 0 needs run.start='rest' (a lifted wheel has no static state)")
        if self.n_steps > 50_000_000:
            raise ValueError(f"run: {self.n_steps} steps is too many (allowed up to 50,000,000)")

    def _check_vehicles(self) -> None:
        """Each vehicle on its own wheels, placed as its geometry says, with no extra load on them."""
        vs = tuple(self.vehicles) if isinstance(self.vehicles, list | tuple) else None
        if vs is None or not all(isinstance(v, Vehicle) for v in vs):
            raise TypeError("Scenario.vehicles must be a sequence of solver.model.vehicle.Vehicle")
        object.__setattr__(self, "vehicles", vs)
        used: set[int] = set()
        pos, loads = np.asarray(self.wheels.positions), self.wheels.load_array()
        for k, v in enumerate(vs):
            idx = list(range(v.first_wheel, v.first_wheel + v.n_wheels))
            if idx[-1] >= self.wheels.n:
                raise ValueError(f"vehicles[{k}] ({v.kind}) needs wheels {idx[0]}..{idx[-1]}, but wheels.positions "
                                 f"has {self.wheels.n}: allowed first_wheel <= {self.wheels.n - v.n_wheels}")
            if used & set(idx):
                raise ValueError(f"vehicles[{k}]: wheels {idx} already belong to another vehicle")
            used |= set(idx)
            want = pos[idx[0]] + np.asarray(v.wheel_offsets())
            if np.any(np.abs(pos[idx] - want) > 1e-6):
                raise ValueError(f"vehicles[{k}] ({v.kind}): wheels.positions[{idx[0]}:{idx[-1] + 1}] must be "
                                 f"{', '.join(f'{x:g}' for x in want)} m (first wheel + the vehicle's offsets "
                                 f"{v.wheel_offsets()} m)")
            if np.any(loads[idx] != 0):
                raise ValueError(f"vehicles[{k}]: wheels.load must be 0 for the wheels a vehicle carries "
                                 "(the vehicle's weight loads them)")

    @property
    def duration(self) -> float:
        if self.run.duration is not None:
            return float(self.run.duration)
        if self.wheels.speed <= 0:
            raise ValueError("run.end_position needs wheels.speed > 0; give run.duration for a standing wheel")
        d = (float(self.run.end_position) - self.wheels.positions[0]) / self.wheels.speed
        if d <= 0:
            raise ValueError(
                f"run.end_position={self.run.end_position:g} m must be ahead of the first wheel "
                f"(at {self.wheels.positions[0]:g} m)"
            )
        return d

    @property
    def element_length(self) -> float:
        """The length of the elements in a sleeper span [m] (:meth:`Track.element_length`)."""
        return self.track.element_length(self.discretisation.elements_per_span)

    @property
    def n_steps(self) -> int:
        return max(1, math.ceil(self.duration / self.discretisation.dt - 1e-9))

    @property
    def base(self) -> Scenario:
        """The continuous part: the scenario itself (:class:`solver.model.scenario.ScenarioLike`)."""
        return self

    @property
    def joint(self) -> None:
        """No rail joint (a :class:`~solver.joint.JointScenario` has one)."""
        return None

    def with_base(self, base: Scenario) -> Scenario:
        """This scenario with its continuous part replaced: ``base`` itself."""
        return base

    def replace(self, **parts: object) -> Scenario:
        """A copy with some parts replaced, e.g. ``replace(wheels=..., name=...)``."""
        return dataclasses.replace(self, **parts)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> Scenario:
        def tup(v: object) -> object:
            return tuple(tup(x) for x in v) if isinstance(v, list | tuple) else v

        parts = {
            "rail": RailSection,
            "track": Track,
            "wheels": Wheels,
            "contact": Contact,
            "discretisation": Discretisation,
            "run": RunControl,
            "excitation": Excitation,
        }
        unknown = set(d) - {*parts, "name", "vehicles"}
        if unknown:
            raise ValueError(f"scenario: unknown table(s) {few(sorted(unknown))}; allowed: {', '.join(parts)}")
        kw: dict = {}
        for key, part in parts.items():
            given = d.get(key, {})
            if not isinstance(given, dict):
                raise ValueError(f"{key} must be a table of {part.__name__} fields, got {given!r}")
            names = {f.name for f in dataclasses.fields(part)}
            bad = set(given) - names
            if bad:
                allowed = ", ".join(sorted(names))
                raise ValueError(f"{key}: unknown field(s) {', '.join(sorted(bad))}; allowed: {allowed}")
            kw[key] = part(**{f: tup(v) for f, v in given.items()})
        vehicles = d.get("vehicles", ())
        if not isinstance(vehicles, list | tuple) or not all(isinstance(v, dict) for v in vehicles):
            raise ValueError("vehicles must be a list of tables of Vehicle fields ([[vehicles]] in TOML)")
        names = {f.name for f in dataclasses.fields(Vehicle)}
        for k, v in enumerate(vehicles):
            bad = set(v) - names
            if bad:
                raise ValueError(f"vehicles[{k}]: unknown field(s) {', '.join(sorted(bad))}; "
                                 f"allowed: {', '.join(sorted(names))}")
        return cls(**kw, name=d.get("name", "scenario"), vehicles=tuple(Vehicle(**v) for v in vehicles))
