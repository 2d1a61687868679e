"""Parameters of a rail joint, with documented defaults (docs/model.md §8–9).

Defaults the paper does not give, and why:

* Joint bar (two JIS 50N fishplates as one beam): steel E = 206 GPa, G = 77.3 GPa, K = 0.34
  (as the rail), length 0.54 m (a 4-bolt bar, JIS E 1102 class length), second moment
  I_rail/3 (the paper: the rail's I is about three times that of the two bars together),
  area 50 cm² (two bars of about 13 kg each over 0.54 m: 2 × 13 / (7880 × 0.54) m²).
* Tie springs ("bolts", docs/model.md §8): 4, each 10 GN/m, where the bar bears on the rails: at
  each rail end and at each bar end. Rail bolts sit in oversized (clearance) holes, so their
  shanks carry no vertical shear; the vertical load passes through the wedged fishing
  surfaces. Under a wheel at a rail end the bar works as a beam loaded at its middle by the
  rail ends and reacted at its own ends (the classical joint-bar analysis), and two springs at
  the ends of each rail's fishing contact are its trapezoidal lumping. Springs at the bolt
  holes instead (``Bolts(offsets=(-0.195, -0.065, 0.065, 0.195))``) leave each rail end a
  62 mm unsupported Timoshenko cantilever whose shear gives a 0.08 mm step between the rail
  ends under the wheel. 10 GN/m is the order of a clamped steel line contact about 0.1 m long
  on four surfaces (two plates, head and foot); it lies on the plateau where the paper grid's
  peak forces hardly depend on it (10 → 100 GN/m raises them by < 3 %; 1 GN/m lowers the 150 km/h,
  14 mm peak by 19 %).
* Joint position: suspended (midway between the two sleepers at the track's middle),
  Japanese practice.
* κ(s), α(s): ``solver/data/edge_contact_computed.csv``, worked out from contact mechanics by
  :mod:`solver.analysis.rail_end_contact` (the Table 2 wheel on a JIS 50 kg N crown, Hetényi's quarter
  space; ``trackviz edge-table`` recomputes it). The law is P = κ k_c δ_ref^{3/2} (δ/δ_ref)^α with
  δ_ref the static Hertz compression under the wheel load, so κ is the stiffness factor at the
  static load and P is unit-consistent for any α. The earlier stand-in, designed to split a
  closed joint's patch, is ``EdgeContactTable.assumed()`` (``edge_contact_assumed.csv``).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from ..limits import MAX_GAP
from ..model.paper_tracks import koro_table2
from ..model.params import RunControl, Scenario
from ..model.static_load import static_compressions, static_wheel_loads
from ..units import mm, to_mm
from ..validation import check_choice, check_int, check_nonnegative, check_positive, check_range, number_array

LOCATIONS = ("suspended", "supported")


@dataclass(frozen=True)
class EdgeContactTable:
    """κ(s), α(s) of the modified Hertz law; s [m] from the rail edge (negative: over the gap).

    Linear interpolation; κ = 1, α = 3/2 beyond the last point; no contact below the first.
    The law is P = κ k_c δ_ref^{3/2} (δ/δ_ref)^α with δ_ref the static Hertz compression of the
    wheel, so κ is the stiffness factor at the static load: a table written for another
    normalisation (e.g. Kataoka's, with δ in mm) gives a different law whenever α ≠ 3/2.
    """

    s: tuple[float, ...]
    kappa: tuple[float, ...]
    alpha: tuple[float, ...]

    def __post_init__(self) -> None:
        s, k, a = (number_array(f"joint.edge_table.{n}", getattr(self, n), "a sequence of numbers")
                   for n in ("s", "kappa", "alpha"))
        if not (s.ndim == k.ndim == a.ndim == 1 and s.size == k.size == a.size >= 2):
            raise ValueError("joint.edge_table: s, kappa and alpha must be equal-length sequences of >= 2 values")
        for name, v in (("s", s), ("kappa", k), ("alpha", a)):
            if not np.all(np.isfinite(v)):
                raise ValueError(f"joint.edge_table.{name} contains NaN or inf")
        if np.any(np.diff(s) <= 0):
            raise ValueError("joint.edge_table.s must be strictly increasing (sorted, no repeats)")
        if np.any(k <= 0):
            raise ValueError("joint.edge_table.kappa must be > 0 everywhere")
        if np.any((a < 1.0) | (a > 3.0)):
            raise ValueError("joint.edge_table.alpha is out of range: allowed [1, 3]")
        if s[0] >= 0:
            raise ValueError("joint.edge_table.s must start below 0 (over the gap)")
        for name, v in (("s", s), ("kappa", k), ("alpha", a)):
            object.__setattr__(self, name, tuple(v.tolist()))

    @property
    def s_min(self) -> float:
        return self.s[0]

    def at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """κ(s), α(s) (κ = 1, α = 1.5 beyond the table's end)."""
        k = np.interp(s, self.s, self.kappa, right=1.0)
        a = np.interp(s, self.s, self.alpha, right=1.5)
        return k, a

    @classmethod
    def from_csv(cls, text: str) -> EdgeContactTable:
        """Columns s_mm, kappa, alpha (lines starting with # are comments)."""
        rows = [r for r in csv.reader(io.StringIO(text)) if r and not r[0].lstrip().startswith("#")]
        if not rows:
            raise ValueError("joint.edge_table: the CSV is empty (expected a header s_mm,kappa,alpha and >= 2 rows)")
        head = [h.strip() for h in rows[0]]
        if head != ["s_mm", "kappa", "alpha"]:
            raise ValueError(f"joint.edge_table: CSV header must be s_mm,kappa,alpha, got {','.join(head)}")
        for line, r in enumerate(rows[1:], start=2):
            if len(r) != 3:
                raise ValueError(f"joint.edge_table: CSV data row {line} has {len(r)} values, expected 3 "
                                 "(s_mm,kappa,alpha)")
        try:
            data = np.array([[float(v) for v in r] for r in rows[1:]]).reshape(-1, 3)
        except ValueError as err:
            raise ValueError(f"joint.edge_table: not a number in the CSV ({err})") from None
        return cls(tuple(mm(data[:, 0])), tuple(data[:, 1]), tuple(data[:, 2]))

    @classmethod
    def from_file(cls, path: str | Path) -> EdgeContactTable:
        """A CSV (s_mm,kappa,alpha) or TOML file (arrays s_mm, kappa, alpha)."""
        p = Path(path)
        if p.suffix.lower() == ".toml":
            d = tomllib.loads(p.read_text())
            missing = [k for k in ("s_mm", "kappa", "alpha") if not isinstance(d.get(k), list)]
            if missing:
                raise ValueError(f"joint.edge_table: the TOML file needs the arrays s_mm, kappa, alpha "
                                 f"(missing or not arrays: {', '.join(missing)})")
            s_mm = number_array("joint.edge_table.s_mm", d["s_mm"], "a sequence of numbers")
            return cls(tuple(mm(s_mm)), tuple(d["kappa"]), tuple(d["alpha"]))
        return cls.from_csv(p.read_text())

    @classmethod
    def default(cls) -> EdgeContactTable:
        """The computed table (``solver/data/edge_contact_computed.csv``, module docstring)."""
        return cls.from_csv(resources.files("solver").joinpath("data/edge_contact_computed.csv").read_text())

    @classmethod
    def assumed(cls) -> EdgeContactTable:
        """The earlier stand-in table (``solver/data/edge_contact_assumed.csv``), for comparison."""
        return cls.from_csv(resources.files("solver").joinpath("data/edge_contact_assumed.csv").read_text())


@dataclass(frozen=True)
class JointBar:
    """The two fishplates as one Timoshenko beam (defaults: module docstring)."""

    length: float = 0.54
    E: float = 206e9
    G: float = 77.3e9
    shear_coefficient: float = 0.34
    density: float = 7880.0
    area: float = 50e-4
    second_moment: float = 1960e-8 / 3
    elements: int = 8

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if f.name == "elements":
                check_int("joint.bar.elements", self.elements, low=2, high=64)
            else:
                check_positive(f"joint.bar.{f.name}", getattr(self, f.name))
        check_range("joint.bar.shear_coefficient", self.shear_coefficient, low=0.0, high=1.0, low_open=True)
        for name in ("E", "G"):  # as for the rail: beyond these the step matrix loses its digits
            check_range(f"joint.bar.{name}", getattr(self, name), low=0.0, high=1e13, low_open=True)


@dataclass(frozen=True)
class Bolts:
    """Tie springs between the joint bar and the rails (the "bolts" of docs/model.md §8).

    ``offsets`` [m] from the joint centre (< 0 on the upper rail, > 0 on the lower); ``None``
    puts them where the bar bears on the rails: each rail end and each bar end (module docstring).
    """

    offsets: tuple[float, ...] | None = None
    stiffness: float = 1e10  #: per tie spring [N/m]

    def __post_init__(self) -> None:
        if self.offsets is not None:
            off = number_array("joint.bolts.offsets", self.offsets, "offsets [m] from the joint centre")
            if off.ndim != 1 or off.size < 2 or not np.all(np.isfinite(off)):
                raise ValueError("joint.bolts.offsets must be >= 2 finite offsets [m] (leave it unset for the bearing "
                                 "points)")
            if not (np.any(off < 0) and np.any(off > 0)):
                raise ValueError("joint.bolts.offsets need at least one bolt on each side of the joint (< 0 and > 0)")
            if np.unique(off).size != off.size:
                raise ValueError(f"joint.bolts.offsets must be distinct, got {self.offsets!r} "
                                 "(for a stiffer tie spring raise joint.bolts.stiffness)")
            object.__setattr__(self, "offsets", tuple(off.tolist()))
        check_positive("joint.bolts.stiffness", self.stiffness)


@dataclass(frozen=True)
class RailJoint:
    """A rail joint: gap, position, joint bar, bolts and rail-end geometry.

    ``height_mismatch``: the lower (entered) rail's surface above the upper one's at the
    joint [m] (> 0: a step up, < 0: a step down). ``dip_depth``/``dip_length``: a cosine dip of
    the rail surface centred on the joint (a dipped joint). ``position``: x of the joint
    centre; ``None`` puts it midway between the two middle sleepers (suspended) or over the
    middle sleeper (supported).
    """

    gap: float = 0.006
    location: str = "suspended"
    position: float | None = None
    bar: JointBar = field(default_factory=JointBar)
    bolts: Bolts = field(default_factory=Bolts)
    height_mismatch: float = 0.0
    dip_depth: float = 0.0
    dip_length: float = 0.0
    wheel_radius: float = 0.43
    edge_table: EdgeContactTable = field(default_factory=EdgeContactTable.default)

    def __post_init__(self) -> None:
        check_range("joint.gap", self.gap, low=0.0, high=MAX_GAP)
        check_choice("joint.location", self.location, LOCATIONS)
        if self.position is not None:
            check_range("joint.position", self.position)
        check_range("joint.height_mismatch", self.height_mismatch, low=-0.005, high=0.005)
        check_range("joint.dip_depth", self.dip_depth, low=0.0, high=0.01)
        check_nonnegative("joint.dip_length", self.dip_length)
        check_range("joint.wheel_radius", self.wheel_radius, low=0.1, high=1.0)
        if self.dip_depth > 0 and self.dip_length <= self.gap:
            raise ValueError("joint.dip_length must exceed the gap when joint.dip_depth > 0")
        sharpest = math.pi * math.sqrt(2 * self.dip_depth * self.wheel_radius)  # curvature 2π²D/ℓ² = 1/R
        if self.dip_depth > 0 and self.dip_length < sharpest:
            raise ValueError(
                f"joint.dip_length={self.dip_length:g} m makes a dip sharper than the wheel (curvature 2π²D/ℓ² > 1/R): "
                f"allowed >= π√(2 D R) = {sharpest:g} m for dip_depth={self.dip_depth:g} m"
            )
        if self.gap > -2 * self.edge_table.s_min:
            raise ValueError(
                f"joint.gap={self.gap:g} m is larger than the wheel can span with this edge table "
                f"(contact reaches {to_mm(-self.edge_table.s_min):g} mm over the gap): allowed "
                f"[0, {-2 * self.edge_table.s_min:g}] m"
            )
        if self.bolts.offsets is not None:
            off = np.abs(np.asarray(self.bolts.offsets))
            if np.any(off >= self.bar.length / 2):
                raise ValueError(
                    f"joint.bar.length={self.bar.length:g} m is shorter than the bolt pattern "
                    f"(outermost bolt at {off.max():g} m from the centre): allowed > {2 * off.max():g} m"
                )
            if np.any(off <= self.gap / 2):
                raise ValueError(
                    f"joint.bolts.offsets: every bolt must lie on a rail, beyond half the gap ({self.gap / 2:g} m)"
                )
        if self.bar.length <= self.gap:
            raise ValueError(f"joint.bar.length={self.bar.length:g} m must exceed the gap ({self.gap:g} m)")

    def tie_springs(self) -> tuple[np.ndarray, np.ndarray]:
        """Offsets of the tie springs from the joint centre [m] and whether each is on the lower rail."""
        if self.bolts.offsets is None:
            half_bar, half_gap = self.bar.length / 2, self.gap / 2
            return np.array([-half_bar, -half_gap, half_gap, half_bar]), np.array([False, False, True, True])
        off = np.asarray(self.bolts.offsets, dtype=float)
        return off, off > 0

    def surface_offset(self, x: np.ndarray, on_lower: bool, centre: float) -> np.ndarray:
        """Rail-surface height added to the contact compression at x (dip, and the step on the lower rail)."""
        x = np.asarray(x, dtype=float)
        r = np.zeros_like(x)
        if self.dip_depth > 0:
            inside = np.abs(x - centre) < self.dip_length / 2
            r = np.where(inside, -0.5 * self.dip_depth * (1 + np.cos(2 * np.pi * (x - centre) / self.dip_length)), 0.0)
        return r + (self.height_mismatch if on_lower else 0.0)


@dataclass(frozen=True)
class JointScenario:
    """A continuous-track :class:`Scenario` (track, wheels, contact, mesh, run) plus a joint."""

    base: Scenario = field(default_factory=lambda: jointed_table2().base)
    joint: RailJoint = field(default_factory=RailJoint)

    def __post_init__(self) -> None:
        if not isinstance(self.base, Scenario):
            raise TypeError(f"JointScenario.base must be a solver.Scenario, got {type(self.base).__name__}")
        if not isinstance(self.joint, RailJoint):
            raise TypeError(f"JointScenario.joint must be a solver.joint.RailJoint, got {type(self.joint).__name__}")
        a = self.base.track.sleeper_positions
        xj = self.joint_centre
        if not (a[1] < xj < a[-2]):
            raise ValueError(f"joint.position={xj:g} m must lie between the second and the second-last sleeper")
        if self.joint.location == "supported" and not np.any(np.isclose(a, xj, atol=1e-9)):
            raise ValueError("joint.position must be over a sleeper for a supported joint")
        if self.joint.location == "suspended":
            near = np.min(np.abs(a - xj))
            if near < self.joint.gap / 2 + 1e-3:
                raise ValueError("joint.position: a suspended joint's rail ends must not sit on a sleeper")
        if self.base.contact.law != "hertz":
            raise ValueError("contact.law must be 'hertz' on a jointed track (the modified Hertz law of the joint)")
        loads = static_wheel_loads(self.base)
        if np.any(loads <= 0):
            raise ValueError("wheels.load: a jointed track needs a positive wheel weight + load (it scales the "
                             "modified Hertz law); allowed > 0 N")
        j = self.joint
        if j.dip_length > self.base.track.length:
            raise ValueError(f"joint.dip_length={j.dip_length:g} m is longer than the track: allowed "
                             f"<= {self.base.track.length:g} m")
        # the wheel meets a raised rail end (or leaves a lowered one) √(2R(|h| + δ)) before (after)
        # its edge: that must lie inside the κ/α table, which gives no force beyond s_min
        k_c = self.base.contact.stiffness
        delta = float(np.max(static_compressions(self.base)))
        reach = j.edge_table.s_min**2 / (2 * j.wheel_radius)
        if delta >= reach:
            w_max = float(np.max(loads))
            raise ValueError(
                f"contact.stiffness={k_c:g}: the static Hertz compression {delta:.3g} m is deeper than the edge "
                f"table reaches ({reach:.3g} m at s_min): allowed > {w_max / reach**1.5:.3g} N/m^1.5"
            )
        h_max = reach - delta
        if abs(j.height_mismatch) > h_max:
            raise ValueError(
                f"joint.height_mismatch={j.height_mismatch:g} m: the wheel would meet the step beyond the edge "
                f"table's reach (s >= {to_mm(j.edge_table.s_min):g} mm): allowed |h| <= s_min²/(2R) - δ_static = "
                f"{h_max:.4g} m; extend joint.edge_table to more negative s for a larger step"
            )
        bar = self.joint.bar.length
        if xj - bar / 2 <= 0 or xj + bar / 2 >= self.base.track.length:
            raise ValueError(f"joint.bar.length={bar:g} m reaches beyond the rail ends")  # and so would a tie spring

    @property
    def name(self) -> str:
        return self.base.name

    @property
    def n_steps(self) -> int:
        return self.base.n_steps

    @property
    def joint_centre(self) -> float:
        if self.joint.position is not None:
            return float(self.joint.position)
        a = self.base.track.sleeper_positions
        mid = (len(a) - 1) // 2
        return float(a[mid] if self.joint.location == "supported" else 0.5 * (a[mid] + a[mid + 1]))

    def with_base(self, base: Scenario) -> JointScenario:
        """The same joint on the continuous part ``base``."""
        return dataclasses.replace(self, base=base)

    def replace(self, **parts: object) -> JointScenario:
        return dataclasses.replace(self, **parts)


def jointed_table2(
    speed_kmh: float = 50.0, gap_mm: float = 6.0, elements_per_span: int = 3, element: str = "tim7-hat"
) -> JointScenario:
    """Section 4: the Table 2 track with a suspended joint in the middle; the wheel starts 4 spans
    before the joint and runs to 3 spans past it."""
    base = koro_table2(elements_per_span=elements_per_span, element=element, speed_kmh=speed_kmh)
    a = base.track.sleeper_positions
    mid = (len(a) - 1) // 2
    xj = 0.5 * (a[mid] + a[mid + 1])
    span = base.track.span
    base = base.replace(
        wheels=dataclasses.replace(base.wheels, positions=(xj - 4 * span,)),
        run=RunControl(end_position=xj + 3 * span),
        name=f"joint-{speed_kmh:g}kmh-{gap_mm:g}mm",
    )
    return JointScenario(base=base, joint=RailJoint(gap=mm(gap_mm)))
