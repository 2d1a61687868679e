"""What the paper's three joint-impact trends hinge on: the joint's unstated parameters varied one at a
time over physically plausible ranges (docs/verification.md, "Joint sensitivity").

Each :class:`Parameter` has levels (the default among them, marked) that change a jointed scenario;
:func:`plan` makes, for the paper's six cases (50, 150 km/h × 3, 6, 14 mm), the baseline and every
non-default level, and :func:`trends` reduces six lower-rail peaks to the paper's three trends:

1. ``gap_rise_50`` = P(50 km/h, 14 mm) / P(50 km/h, 3 mm): the paper's peak rises from about 65 to
   about 150 kN (≈ 2.3); counted as reproduced from :data:`TREND_TARGETS` on;
2. ``speed_rise_3`` = P(150 km/h, 3 mm) / P(50 km/h, 3 mm): the paper ≈ 1.5;
3. ``speed_ratio_14`` = P(150 km/h, 14 mm) / P(50 km/h, 14 mm): the paper about speed-independent (≈ 1).

The defaults do not change: this is a study of the model, not a fit of it. The levels' sources are
each level's ``why`` (and docs/verification.md).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..validation import check_range
from .params import Bolts, EdgeContactTable, JointScenario
from .study import PAPER_GAPS_MM, PAPER_SPEEDS_KMH

#: the paper's cases, speed-major: (speed km/h, gap mm)
CASES: tuple[tuple[float, float], ...] = tuple((v, g) for v in PAPER_SPEEDS_KMH for g in PAPER_GAPS_MM)
#: the paper's value of each trend and the value from which it counts as reproduced (docs/verification.md):
#: (name, paper, threshold, "above" | "within": the ratio must exceed the threshold, or lie within it of 1)
TREND_TARGETS: tuple[tuple[str, float, float, str], ...] = (
    ("gap_rise_50", 150.0 / 65.0, 1.5, "above"),
    ("speed_rise_3", 1.5, 1.25, "above"),
    ("speed_ratio_14", 1.0, 0.1, "within"),
)
BOLT_HOLES = (-0.195, -0.065, 0.065, 0.195)  #: a JIS 4-hole bar's bolt holes from the joint centre [m]


@dataclass(frozen=True)
class Level:
    """One value of a parameter: ``apply`` makes the scenario with it."""

    label: str  #: e.g. "1 GN/m"
    apply: Callable[[JointScenario], JointScenario]
    default: bool = False


@dataclass(frozen=True)
class Parameter:
    key: str  #: short name (CSV, recording paths)
    title: str  #: what is varied, with its unit
    levels: tuple[Level, ...]
    why: str  #: the range's source or physical argument

    @property
    def varied(self) -> tuple[Level, ...]:
        return tuple(lv for lv in self.levels if not lv.default)


# --- how a level changes a scenario ---------------------------------------------------------------------
def _joint(sc: JointScenario, **kw: object) -> JointScenario:
    return sc.replace(joint=dataclasses.replace(sc.joint, **kw))


def _bar(**kw: object) -> Callable[[JointScenario], JointScenario]:
    return lambda sc: _joint(sc, bar=dataclasses.replace(sc.joint.bar, **kw))


def _scale_bar(field: str, factor: float) -> Callable[[JointScenario], JointScenario]:
    def apply(sc: JointScenario) -> JointScenario:
        return _joint(sc, bar=dataclasses.replace(sc.joint.bar, **{field: getattr(sc.joint.bar, field) * factor}))

    return apply


def joint_sleepers(sc: JointScenario) -> np.ndarray:
    """The sleepers that carry the joint: the two either side of a suspended joint, the one under a
    supported joint and its two neighbours."""
    a = np.asarray(sc.base.track.sleeper_positions)
    order = np.argsort(np.abs(a - sc.joint_centre))
    return np.sort(order[: 3 if sc.joint.location == "supported" else 2])


def _scale_sleepers(field: str, factor: float) -> Callable[[JointScenario], JointScenario]:
    def apply(sc: JointScenario) -> JointScenario:
        t = sc.base.track
        values = getattr(t, f"{field}_array")().astype(float)
        values[joint_sleepers(sc)] *= factor
        return sc.replace(base=sc.base.replace(track=dataclasses.replace(t, **{field: tuple(values.tolist())})))

    return apply


def held_table(table: EdgeContactTable, s_hold: float = -0.015) -> EdgeContactTable:
    """``table`` with κ and α held at their value at ``s_hold`` for every s below it, down to the
    table's first point: the paper's rule (κ, α extrapolated to −15 mm and held to −45 mm)."""
    check_range("sensitivity.s_hold", s_hold, low=table.s_min, high=0.0, low_open=True)
    k, a = table.at(np.array([s_hold]))
    s = np.array(table.s)
    above = s > s_hold
    new_s = (table.s_min, s_hold, *s[above].tolist())
    return EdgeContactTable(new_s, (float(k[0]), float(k[0]), *np.array(table.kappa)[above].tolist()),
                            (float(a[0]), float(a[0]), *np.array(table.alpha)[above].tolist()))


def _wheel_mass(mass: float) -> Callable[[JointScenario], JointScenario]:
    return lambda sc: sc.replace(base=sc.base.replace(wheels=dataclasses.replace(sc.base.wheels, mass=mass)))


def _same(sc: JointScenario) -> JointScenario:
    return sc


def parameters() -> tuple[Parameter, ...]:
    """The parameters and their levels (docs/verification.md, "Joint sensitivity", gives each range's reason)."""
    return (
        Parameter("tie_stiffness", "tie-spring stiffness [GN/m]", (
            Level("1", lambda sc: _joint(sc, bolts=dataclasses.replace(sc.joint.bolts, stiffness=1e9))),
            Level("10", _same, default=True),
            Level("100", lambda sc: _joint(sc, bolts=dataclasses.replace(sc.joint.bolts, stiffness=1e11)))),
            "a clamped steel line contact ~0.1 m long on four surfaces is ~10 GN/m; a decade either way"),
        Parameter("tie_positions", "tie-spring positions", (
            Level("bearing points", _same, default=True),
            Level("bolt holes",
                  lambda sc: _joint(sc, bolts=Bolts(offsets=BOLT_HOLES, stiffness=sc.joint.bolts.stiffness)))),
            "the bar bears on the rail ends and its own ends (default), or is held at the 4 bolt holes of a JIS bar"),
        Parameter("bar_EI", "joint bar second moment [× I_rail]", (
            Level("1/4", _bar(second_moment=1960e-8 / 4)),
            Level("1/3", _same, default=True),
            Level("1/2", _bar(second_moment=1960e-8 / 2))),
            "the paper: the rail's I is 'about three times' the bars'; read as 2 to 4 times"),
        Parameter("bar_mass", "joint bar mass [× default]", (
            Level("0.8", _scale_bar("density", 0.8)),
            Level("1", _same, default=True),
            Level("1.22", _scale_bar("density", 61.0 / 50.0))),
            "two bars of about 13 kg give 61 cm² of steel over 0.54 m (docs/model.md), against the 50 cm² used; "
            "a lighter bar 20 % below"),
        Parameter("location", "joint position", (
            Level("suspended", _same, default=True),
            Level("supported", lambda sc: _joint(sc, location="supported", position=None))),
            "between two sleepers (Japanese practice, the default) or over one"),
        Parameter("joint_pads", "railpad stiffness under the joint sleepers [× 60 MN/m]", (
            Level("0.5", _scale_sleepers("pad_stiffness", 0.5)),
            Level("1", _same, default=True),
            Level("4", _scale_sleepers("pad_stiffness", 4.0))),
            "a softer pad, or a hard or worn one (railpads range over an order of magnitude, ~30 to ~500 MN/m)"),
        Parameter("joint_support", "support stiffness under the joint sleepers [× 60 MN/m]", (
            Level("0.25", _scale_sleepers("support_stiffness", 0.25)),
            Level("1", _same, default=True),
            Level("2", _scale_sleepers("support_stiffness", 2.0))),
            "ballast under joints settles (voided, 'hanging' sleepers) or is freshly tamped and stiffer"),
        Parameter("edge_table", "κ(s), α(s) table", (
            Level("computed", _same, default=True),
            Level("assumed", lambda sc: _joint(sc, edge_table=EdgeContactTable.assumed())),
            Level("held from -15 mm", lambda sc: _joint(sc, edge_table=held_table(sc.joint.edge_table)))),
            "computed from contact mechanics (default), the earlier stand-in, and the paper's rule: the −15 mm "
            "value held to −45 mm"),
        Parameter("step", "rail-end step, lower rail higher by [mm]", (
            Level("-0.5", lambda sc: _joint(sc, height_mismatch=-0.5e-3)),
            Level("0", _same, default=True),
            Level("+0.5", lambda sc: _joint(sc, height_mismatch=0.5e-3))),
            "two rails of different head wear or a battered end: a few tenths of a mm"),
        Parameter("dip", "dipped joint: depth over 0.6 m [mm]", (
            Level("0", _same, default=True),
            Level("0.5", lambda sc: _joint(sc, dip_depth=0.5e-3, dip_length=0.6)),
            Level("1.5", lambda sc: _joint(sc, dip_depth=1.5e-3, dip_length=0.6))),
            "a dipped joint: largest slope πD/ℓ = 2.6 and 7.9 mrad (joint dip angles of the order of 10 mrad)"),
        Parameter("unsprung_mass", "unsprung mass per wheel [kg]", (
            Level("500", _wheel_mass(500.0)),
            Level("697.5", _same, default=True),
            Level("1000", _wheel_mass(1000.0))),
            "half a wheelset with its axle boxes (a trailer, ~500 kg) up to a nose-suspended motor's share (~1 t); "
            "Table 2: 697.5 kg"),
    )


QUICK_KEYS = ("tie_positions", "edge_table", "unsprung_mass")  #: the ``--quick`` parameters


# --- planning and reduction -----------------------------------------------------------------------------
@dataclass(frozen=True)
class Variant:
    """A set of levels (one per parameter named; the others at their defaults)."""

    key: str  #: "baseline", "tie_positions=bolt holes", or several joined with " + "
    levels: tuple[tuple[str, str], ...]  #: (parameter key, level label) pairs

    def apply(self, sc: JointScenario, by_key: Mapping[str, Parameter]) -> JointScenario:
        for pk, lab in self.levels:
            level = next(lv for lv in by_key[pk].levels if lv.label == lab)
            sc = level.apply(sc)
        return sc


BASELINE = Variant("baseline", ())


def one_at_a_time(params: Sequence[Parameter], only_first: bool = False) -> list[Variant]:
    """The baseline and every non-default level of ``params`` (``only_first``: one per parameter)."""
    out = [BASELINE]
    for p in params:
        for lv in p.varied[:1] if only_first else p.varied:
            out.append(Variant(f"{p.key}={lv.label}", ((p.key, lv.label),)))
    return out


def combined(levels: Sequence[tuple[str, str]]) -> Variant:
    return Variant(" + ".join(f"{k}={lab}" for k, lab in levels), tuple(levels))


def plan(variants: Sequence[Variant], params: Sequence[Parameter],
         make: Callable[[float, float], JointScenario]) -> list[tuple[Variant, float, float, JointScenario]]:
    """(variant, speed, gap, scenario) of every variant × the paper's six cases (``make(v, g)``: a case)."""
    by_key = {p.key: p for p in params}
    return [(var, v, g, var.apply(make(v, g), by_key)) for var in variants for v, g in CASES]


def trends(peaks: Mapping[tuple[float, float], float]) -> dict[str, float]:
    """The three trends (module docstring) of six lower-rail peaks by (speed, gap); NaN where a peak is absent."""
    def p(v: float, g: float) -> float:
        return float(peaks.get((v, g), math.nan))

    return {"gap_rise_50": p(50, 14) / p(50, 3), "speed_rise_3": p(150, 3) / p(50, 3),
            "speed_ratio_14": p(150, 14) / p(50, 14)}


def reproduced(trend: Mapping[str, float]) -> dict[str, bool]:
    """Which trends reach the paper's (:data:`TREND_TARGETS`)."""
    out = {}
    for name, _paper, threshold, how in TREND_TARGETS:
        t = trend[name]
        out[name] = bool(t >= threshold) if how == "above" else bool(abs(t - 1.0) <= threshold)
    return out


def distance(trend: Mapping[str, float]) -> float:
    """How far the three trends are from the paper's: the sum of |log(trend / paper)|."""
    return float(sum(abs(math.log(trend[name] / paper)) for name, paper, _t, _h in TREND_TARGETS))


def best_levels(trend_of: Mapping[str, Mapping[str, float]], params: Sequence[Parameter],
                score: Callable[[Mapping[str, float]], float]) -> list[tuple[str, str]]:
    """Per parameter, the non-default level whose one-at-a-time trends score lower than the
    baseline's (``score``: lower is nearer the paper) and lowest among its levels; parameters whose
    every level scores worse are left at their defaults. ``trend_of`` by variant key."""
    base = score(trend_of["baseline"])
    out = []
    for p in params:
        scored = [(score(trend_of[f"{p.key}={lv.label}"]), lv.label) for lv in p.varied
                  if f"{p.key}={lv.label}" in trend_of]
        scored = [s for s in scored if math.isfinite(s[0])]
        if scored and min(scored)[0] < base:
            out.append((p.key, min(scored)[1]))
    return out
