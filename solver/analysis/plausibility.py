"""Warnings for results no railway track produces: usually a unit slip in the input (MPa for Pa,
MN/m for N/m), which the parameter checks cannot tell from an unusual but valid value."""

from __future__ import annotations

import numpy as np

from ..model.params import Scenario
from ..model.scenario import ScenarioLike
from ..model.static_load import static_compressions, static_wheel_loads
from ..run.result import Result
from ..units import to_kn, to_mm

#: a loaded rail deflects by a few millimetres; 20 mm means a support or a modulus is far too soft
MAX_DEFLECTION = 0.02
#: without a declared defect (flat, step, dip, gap, corrugation, lift), the contact force of a rolling
#: wheel stays within a few times its static load (a sudden start from rest: twice)
BASE_FORCE_RATIO = 3.0
#: a defect's impact is judged against twice the rigid-rail bound of :func:`impact_force` (the rail's
#: own rebound and the sleepers are not in the bound)
IMPACT_MARGIN = 2.0


def impact_force(law: str, stiffness: float, mass: float, velocity: float) -> float:
    """The peak contact force [N] of a mass ``mass`` [kg] meeting a rigid rail at ``velocity`` [m/s]
    through the contact spring (energy balance, ½ m v² = the spring's energy at the peak): Hertz
    P = k δ^{3/2} gives δ = (5 m v² / 4k)^{2/5}, P = k δ^{3/2}; a linear spring P = v √(k m).
    No rail mass or track compliance takes part, so a real impact is smaller."""
    if velocity <= 0 or mass <= 0 or stiffness <= 0:
        return 0.0
    if law == "linear":
        return float(velocity * np.sqrt(stiffness * mass))
    delta = (5 * mass * velocity**2 / (4 * stiffness)) ** 0.4
    return float(stiffness * delta**1.5)


def approach_velocity(scenario: ScenarioLike) -> float:
    """The largest vertical speed [m/s] at which the wheel and the rail surface can meet, from the
    defects the scenario declares: a surface that rises at speed V × slope (the steepest slope of a
    flat, a step, a dip, a gap's edge, a corrugation, the roughness profile) plus a fall of the defect's depth under the
    wheel's load, √(2 a h), a = W/m with W the static wheel load (a lifted wheel: the fall alone). 0 without a
    defect."""
    sc = scenario.base
    w = sc.wheels
    accel = float(np.max(static_wheel_loads(sc) / w.mass_array()))
    v = abs(w.speed)

    def fall(h: float) -> float:
        return float(np.sqrt(2 * accel * max(h, 0.0)))

    found = [fall(w.initial_lift)]
    for f in sc.excitation.flats:
        # a new flat's circle meets the round wheel at slope (L/2)/(R − d); a rounded flat's cosine: π d / L
        slope = 0.5 * f.chord / (f.radius - f.depth) if f.kind == "new" else np.pi * f.depth / f.flat_length
        found.append(v * slope + fall(f.depth))
    if sc.excitation.roughness is not None:  # the synthesised profile's steepest slope and its full height
        xs, rs = sc.excitation.roughness.profile(sc.track.length)
        if xs.size > 1:
            found.append(v * float(np.max(np.abs(np.diff(rs) / np.diff(xs)))) + fall(float(np.ptp(rs))))
    cor = sc.excitation.corrugation
    if cor is not None:
        found.append(v * 2 * np.pi * cor.amplitude / cor.wavelength + fall(2 * cor.amplitude))
    j = scenario.joint
    if j is not None:
        radius = float(j.wheel_radius)
        s = abs(j.height_mismatch)
        found.append(v * np.sqrt(2 * s / radius) + fall(s))
        found.append(v * j.gap / (2 * radius) + fall(j.gap**2 / (8 * radius)))
        if j.dip_depth > 0 and j.dip_length > 0:
            found.append(v * np.pi * j.dip_depth / j.dip_length + fall(j.dip_depth))
    return max(found)


def peak_force_bound(scenario: ScenarioLike) -> float:
    """The contact force [N] above which a run is implausible: the larger of
    :data:`BASE_FORCE_RATIO` × the static wheel load W and W + :data:`IMPACT_MARGIN` × the rigid-rail
    impact (:func:`impact_force`) at the :func:`approach_velocity` of the defects declared. 0 when
    no wheel carries a static load (nothing to judge)."""
    sc = scenario.base
    weight = float(np.max(static_wheel_loads(sc)))
    if weight <= 0:
        return 0.0
    hit = impact_force(sc.contact.law, sc.contact.stiffness, float(np.max(sc.wheels.mass_array())),
                       approach_velocity(scenario))
    return max(BASE_FORCE_RATIO * weight, weight + IMPACT_MARGIN * hit)


def plausibility_warnings(res: Result, scenario: ScenarioLike | None = None) -> list[str]:
    """One warning if the rail under a wheel deflects more than 20 mm or a contact force exceeds
    :func:`peak_force_bound` (what the declared defects of ``scenario``, default ``res.scenario``, can
    give; pass a jointed run's ``JointScenario``: its result holds the continuous part only); none for a
    plausible run."""
    if res.n_rows == 0:
        return []
    scenario = res.scenario if scenario is None else scenario
    sc = scenario.base
    weight = float(np.max(static_wheel_loads(sc)))
    bound = peak_force_bound(scenario)
    under = np.abs(res.rail_u_under_wheel[: res.n_rows])  # NaN where no normal contact
    u = float(np.max(under[np.isfinite(under)], initial=0.0))
    p = float(np.nanmax(res.contact_force[: res.n_rows]))
    too_heavy = bound > 0 and p > bound  # (no static load: no ratio to judge)
    if u <= MAX_DEFLECTION and not too_heavy:
        return []
    ratio = (f" ({p / weight:.3g} × the static wheel load; the declared flats, steps, dips and roughness "
             f"can give about {to_kn(bound):.4g} kN at most)") if weight > 0 else ""
    return [f"implausible for a railway track: the rail under a wheel deflects up to {to_mm(u):.3g} mm and the "
            f"contact force reaches {to_kn(p):.4g} kN{ratio}; check the units of the stiffnesses and moduli "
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
#: gravity on earth is 9.81 m/s²; beyond [1, 30] m/s² it was given in cm/s² (981) or in g (1)
GRAVITY_RANGE = (1.0, 30.0)
#: a wheel flat, a rail step or a dip shallower than 0.01 mm is below the rail's roughness: mm given as m
MIN_DEFECT_DEPTH = 1e-5
#: corrugation is 1–100 µm deep; below 0.01 µm (1e-8 m) it was given in m to a µm option, or in µm as m
MIN_CORRUGATION = 1e-8
#: a sleeper weighs 50–350 kg (0 = no sleeper mass); below 10 kg: tonnes given as kg
MIN_SLEEPER_MASS = 10.0
#: railpad and ballast damping is 1e4–1e6 N·s/m (0 = none); below 1000 N·s/m: kN·s/m given as N·s/m
MIN_DAMPING = 1e3


def _outside(name: str, value: float, bounds: tuple[float, float], unit: str, hint: str) -> list[str]:
    lo, hi = bounds
    if lo <= value <= hi:
        return []
    return [f"{name}={value:g} {unit} is far from any railway value ({lo:g}–{hi:g} {unit}): {hint}"]


def static_compression(scenario: ScenarioLike) -> float:
    """The largest static contact compression of the scenario's wheels [m] (Hertz or linear law)."""
    sc = scenario.base
    if sc.contact.stiffness <= 0:
        return 0.0
    return max(float(np.max(static_compressions(sc))), 0.0)


def scenario_warnings(scenario: ScenarioLike) -> list[str]:
    """Warnings for inputs that look like a unit slip (cm² for m², kN for N, GPa for Pa, mm for m).
    They never refuse a run: an unusual track may be meant. Each names the parameter and the
    likely unit."""
    sc = scenario.base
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
                   f"{to_mm(delta):.4g} mm (a steel wheel on a rail: about 0.1 mm): check its unit")
    for name in ("pad_stiffness", "support_stiffness"):
        k = np.asarray(getattr(sc.track, name), dtype=float)
        if np.any(k < MIN_SPRING):
            out.append(f"track.{name}={float(k.min()):g} N/m is below 1e6 N/m: kN/m or MN/m given as N/m?")
    out += _more_unit_warnings(sc)
    joint = scenario.joint
    if joint is not None:
        out += _joint_warnings(joint)
    return out


def _more_unit_warnings(sc: Scenario) -> list[str]:
    """Gravity, sleeper mass, damping, flats and corrugation (issue 24's unit slips)."""
    out = []
    g = sc.run.gravity
    if g > 0 and not GRAVITY_RANGE[0] <= g <= GRAVITY_RANGE[1]:
        out.append(f"run.gravity={g:g} m/s² is far from 9.81 m/s²: cm/s² (981) or g (1) given as m/s²?")
    m = np.asarray(sc.track.sleeper_mass, dtype=float)
    if np.any((m > 0) & (m < MIN_SLEEPER_MASS)):
        out.append(f"track.sleeper_mass={float(m[m > 0].min()):g} kg is below {MIN_SLEEPER_MASS:g} kg (a sleeper: "
                   "50–350 kg): tonnes given as kg? (80 kg = 80, not 0.08)")
    for name in ("pad_damping", "support_damping"):
        c = np.asarray(getattr(sc.track, name), dtype=float)
        if np.any((c > 0) & (c < MIN_DAMPING)):
            out.append(f"track.{name}={float(c[c > 0].min()):g} N·s/m is below {MIN_DAMPING:g} N·s/m: kN·s/m given "
                       "as N·s/m? (98 kN·s/m = 98e3)")
    for k, f in enumerate(sc.excitation.flats):
        if f.depth < MIN_DEFECT_DEPTH:
            out.append(f"excitation.flats[{k}].depth={f.depth:g} m ({to_mm(f.depth):g} mm) is below 0.01 mm: a depth "
                       "in m given in mm? (`--flat` is in mm: --flat 1 is a 1 mm flat)")
    cor = sc.excitation.corrugation
    if cor is not None and 0 < cor.amplitude < MIN_CORRUGATION:
        out.append(f"excitation.corrugation.amplitude={cor.amplitude:g} m ({cor.amplitude * 1e6:g} µm) is below "
                   "0.01 µm: an amplitude in m given in µm? (`--corrugation-um` is in µm: 10 is 10 µm)")
    return out


def _joint_warnings(j: object) -> list[str]:
    out = []
    if 0 < j.gap < MIN_GAP:
        out.append(f"joint.gap={j.gap:g} m ({to_mm(j.gap):g} mm) is below 0.1 mm: a gap in mm given as m? "
                   "(`--gap` is in mm: --gap 14 is a 14 mm gap)")
    if j.bar.E < MIN_STEEL_E:
        out.append(f"joint.bar.E={j.bar.E:g} Pa is below 1 GPa: GPa given as Pa? (206 GPa = 206e9 Pa)")
    if j.bolts.stiffness < MIN_SPRING:
        out.append(f"joint.bolts.stiffness={j.bolts.stiffness:g} N/m is below 1e6 N/m: kN/m or MN/m given as N/m?")
    for name, value in (("height_mismatch", j.height_mismatch), ("dip_depth", j.dip_depth)):
        if 0 < abs(value) < MIN_DEFECT_DEPTH:
            option = "--step-mm" if name == "height_mismatch" else "--dip-mm"
            out.append(f"joint.{name}={value:g} m ({to_mm(value):g} mm) is below 0.01 mm: a height in m given in mm? "
                       f"(`{option}` is in mm: {option} 1 is 1 mm)")
    kappa = max(j.edge_table.kappa)
    if kappa > MAX_KAPPA:
        out.append(f"joint.edge_table: κ up to {kappa:g}, a stiffness factor near 1: per cent given as a factor?")
    return out
