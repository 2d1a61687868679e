"""Warnings for results no railway track produces: usually a unit slip in the input (MPa for Pa,
MN/m for N/m), which the parameter checks cannot tell from an unusual but valid value."""

from __future__ import annotations

import numpy as np

from .result import Result
from .static_load import static_wheel_loads

#: a loaded rail deflects by a few millimetres; 20 mm means a support or a modulus is far too soft
MAX_DEFLECTION = 0.02
#: even a wheel flat or a battered joint stays below a few times the static load
MAX_FORCE_RATIO = 20.0


def plausibility_warnings(res: Result) -> list[str]:
    """One warning if the rail under a wheel deflects more than 20 mm or a contact force exceeds
    20 × the static wheel load (m g + P, or the vehicle's share); none for a plausible run."""
    if res.n_rows == 0:
        return []
    sc = res.scenario
    weight = float(np.max(static_wheel_loads(sc)))
    under = np.abs(res.rail_u_under_wheel[: res.n_rows])  # NaN where no normal contact
    u = float(np.max(under[np.isfinite(under)], initial=0.0))
    p = float(np.nanmax(res.contact_force[: res.n_rows]))
    too_heavy = weight > 0 and p > MAX_FORCE_RATIO * weight  # (no static load: no ratio to judge)
    if u <= MAX_DEFLECTION and not too_heavy:
        return []
    ratio = f" ({p / weight:.3g} × the static wheel load)" if weight > 0 else ""
    return [f"implausible for a railway track: the rail under a wheel deflects up to {u * 1e3:.3g} mm and the "
            f"contact force reaches {p / 1e3:.4g} kN{ratio}; check the units of the stiffnesses and moduli "
            "(SI: N/m, Pa) and the irregularity (m)"]


# --- before a run: values that look like a unit slip --------------------------------------------------------
#: ranges covering every rail section in use (light 30 kg/m to heavy 75 kg/m rails): area [m²], I [m⁴]
RAIL_AREA = (2e-3, 1.2e-2)
RAIL_SECOND_MOMENT = (2e-6, 1e-4)
#: a steel or iron member's Young's modulus is ~100–220 GPa; below 1 GPa it was given in GPa or MPa
MIN_STEEL_E = 1e9
#: a static contact compression above this is not a steel wheel on a steel rail (Hertz: ~0.05–0.2 mm)
MAX_STATIC_COMPRESSION = 2e-3
#: railpads, ballast, tie springs: 1e6 N/m and more; smaller is kN/m or MN/m given as N/m
MIN_SPRING = 1e6
#: a wheel load below 1 kN given with a wheel mass of hundreds of kg: kN given as N
MIN_WHEEL_LOAD = 1e3
#: a joint gap below 0.1 mm: mm (or the CLI's mm) given as m
MIN_GAP = 1e-4
#: κ is a factor near 1; tens are per cent
MAX_KAPPA = 5.0


def _outside(name: str, value: float, bounds: tuple[float, float], unit: str, hint: str) -> list[str]:
    lo, hi = bounds
    if lo <= value <= hi:
        return []
    return [f"{name}={value:g} {unit} is far from any railway value ({lo:g}–{hi:g} {unit}): {hint}"]


def static_compression(scenario: object) -> float:
    """The largest static contact compression of the scenario's wheels [m] (Hertz or linear law)."""
    sc = getattr(scenario, "base", scenario)
    weight = float(np.max(static_wheel_loads(sc)))
    k = sc.contact.stiffness
    if weight <= 0 or k <= 0:
        return 0.0
    return weight / k if sc.contact.law == "linear" else (weight / k) ** (2 / 3)


def scenario_warnings(scenario: object) -> list[str]:
    """Warnings for inputs that look like a unit slip (cm² for m², kN for N, GPa for Pa, mm for m).
    They never refuse a run: an unusual track may be meant. Each names the parameter and the
    likely unit."""
    sc = getattr(scenario, "base", scenario)
    out = _outside("rail.area", sc.rail.area, RAIL_AREA, "m²", "cm² given as m²? (64.05 cm² = 64.05e-4 m²)")
    out += _outside("rail.second_moment", sc.rail.second_moment, RAIL_SECOND_MOMENT, "m⁴",
                    "cm⁴ given as m⁴? (1960 cm⁴ = 1960e-8 m⁴)")
    if sc.rail.E < MIN_STEEL_E:
        out.append(f"rail.E={sc.rail.E:g} Pa is below 1 GPa: GPa or MPa given as Pa? (206 GPa = 206e9 Pa)")
    load = sc.wheels.load_array()
    if np.any((load > 0) & (load < MIN_WHEEL_LOAD)):
        out.append(f"wheels.load={float(load.max()):g} N is below 1 kN: kN given as N? (56.05 kN = 56050 N)")
    delta = static_compression(sc)
    if delta > MAX_STATIC_COMPRESSION:
        unit = "N/m" if sc.contact.law == "linear" else "N/m^1.5"
        out.append(f"contact.stiffness={sc.contact.stiffness:g} {unit} gives a static contact compression of "
                   f"{delta * 1e3:.4g} mm (a steel wheel on a rail: about 0.1 mm): check its unit")
    for name in ("pad_stiffness", "support_stiffness"):
        k = np.asarray(getattr(sc.track, name), dtype=float)
        if np.any(k < MIN_SPRING):
            out.append(f"track.{name}={float(k.min()):g} N/m is below 1e6 N/m: kN/m or MN/m given as N/m?")
    joint = getattr(scenario, "joint", None)
    if joint is not None:
        out += _joint_warnings(joint)
    return out


def _joint_warnings(j: object) -> list[str]:
    out = []
    if 0 < j.gap < MIN_GAP:
        out.append(f"joint.gap={j.gap:g} m ({j.gap * 1e3:g} mm) is below 0.1 mm: a gap in mm given as m? "
                   "(`--gap` is in mm: --gap 14 is a 14 mm gap)")
    if j.bar.E < MIN_STEEL_E:
        out.append(f"joint.bar.E={j.bar.E:g} Pa is below 1 GPa: GPa given as Pa? (206 GPa = 206e9 Pa)")
    if j.bolts.stiffness < MIN_SPRING:
        out.append(f"joint.bolts.stiffness={j.bolts.stiffness:g} N/m is below 1e6 N/m: kN/m or MN/m given as N/m?")
    kappa = max(j.edge_table.kappa)
    if kappa > MAX_KAPPA:
        out.append(f"joint.edge_table: κ up to {kappa:g}, a stiffness factor near 1: per cent given as a factor?")
    return out
