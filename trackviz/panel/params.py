"""What the panel's controls describe: :class:`PanelParams`, and the scenario and names built from it.

A :class:`PanelParams` is an immutable snapshot of the controls, taken when a run starts, so a run
never sees a value change half-way (another browser tab may move a slider while it computes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from solver import Contact, Scenario
from solver.model.params import CONTACT_LAWS, ELEMENT_CHOICES
from solver.model.scenario import ScenarioLike

from ..scenarios import Overrides, build

SCENARIOS = ("continuous", "jointed")
#: the vehicle on the wheels (``--vehicle``; "car" gives the ``koro-table2-car`` preset, "bogie" ``koro-table2-bogie``)
VEHICLES = ("none", "bogie", "half-car", "car")
#: the preset (:data:`solver.model.presets.PRESETS`) of each panel scenario
PRESET = {"continuous": "koro-table2", "jointed": "koro-joint"}


@dataclass(frozen=True)
class Bound:
    """A control's allowed range, enforced on the server as well as in the browser (a websocket
    client can send any value)."""

    low: float
    high: float
    unit: str
    label: str  #: how the message names the parameter

    @property
    def limits(self) -> dict[str, float]:
        """``min``/``max`` keywords for the viser control."""
        return {"min": float(self.low), "max": float(self.high)}

    def check(self, value: float) -> None:
        if not self.low <= value <= self.high:
            raise ValueError(f"{self.label} must be between {self.low:g} and {self.high:g}{self.unit}, "
                             f"got {value:g}")


BOUNDS = {
    "speed_kmh": Bound(10.0, 300.0, " km/h", "speed"),
    "gap_mm": Bound(0.0, 20.0, " mm", "joint.gap"),
    "elements_per_span": Bound(1, 12, "", "elements_per_span"),
    "dt_us": Bound(1.0, 1000.0, " µs", "Δt (discretisation.dt)"),
    # the excitations' ranges are the CLI's (trackviz.scenarios._excitation_changes); 0 here means none
    "roughness_seed": Bound(0, 2**31 - 1, "", "roughness seed"),
    "flat_mm": Bound(0.0, 4.0, " mm", "flat depth (0: none)"),
    "corrugation_mm": Bound(0.0, 2000.0, " mm", "corrugation wavelength (0: none)"),
    "corrugation_um": Bound(0.0, 1000.0, " µm", "corrugation amplitude"),
}
#: the shortest corrugation wavelength [mm] other than 0 (none): the CLI's --corrugation range is [1, 2000] mm
MIN_CORRUGATION_MM = 1.0
#: linear contact stiffness [N/m]: Koro et al. (2004) Table 1 (Hertz keeps the preset's k_c in N/m^1.5)
LINEAR_CONTACT_STIFFNESS = 2000e6


@dataclass(frozen=True)
class PanelParams:
    """One run's inputs. Defaults: ``trackviz run koro-table2`` (continuous Table 2 track, 50 km/h)."""

    scenario: str = "continuous"  #: "continuous" (koro-table2) or "jointed" (jointed_table2)
    speed_kmh: float = 50.0
    gap_mm: float = 6.0  #: rail-joint gap (jointed only)
    elements_per_span: int = 3
    element: str = "tim7-hat"
    contact: str = "hertz"  #: "hertz" or "linear"
    dt_us: float = 62.5  #: time step Δt [µs] (62.5 µs = 1/16000 s)
    vehicle: str = "none"  #: one of :data:`VEHICLES` (``--vehicle``)
    roughness_seed: int | None = None  #: ISO 3095 limit roughness from this seed (``--roughness``); None: smooth
    flat_mm: float = 0.0  #: wheel flat depth on wheel 0 (``--flat``); 0: none
    corrugation_mm: float = 0.0  #: corrugation wavelength (``--corrugation``); 0: none
    corrugation_um: float = 10.0  #: corrugation amplitude (``--corrugation-um``, the CLI's default 10 µm)

    @property
    def dt(self) -> float:
        return self.dt_us * 1e-6

    def properties(self) -> dict[str, object]:
        """The values stored in each recording (``/__properties/panel``), with fixed types."""
        return {
            "scenario": str(self.scenario),
            "speed_kmh": float(self.speed_kmh),
            "gap_mm": float(self.gap_mm),
            "n_elements_per_span": int(self.elements_per_span),  # not "elements_per_span": a JSON text elsewhere
            "element": str(self.element),
            "contact": str(self.contact),
            "dt_us": float(self.dt_us),
            "vehicle": str(self.vehicle),
            "flat_mm": float(self.flat_mm),
            "corrugation_mm": float(self.corrugation_mm),
            "corrugation_um": float(self.corrugation_um),
            "name": self.name(),
            # absent, not a number, when the rail is smooth
            **({} if self.roughness_seed is None else {"roughness_seed": int(self.roughness_seed)}),
        }

    def name(self) -> str:
        """File-safe name from the parameters, e.g. ``jointed_v80_gap6_tim7-hat_e3_hertz_dt62.5us``."""
        parts = [self.scenario, f"v{self.speed_kmh:g}"]
        if self.scenario == "jointed":
            parts.append(f"gap{self.gap_mm:g}")
        parts += [self.element, f"e{self.elements_per_span}", self.contact, f"dt{self.dt_us:g}us"]
        if self.vehicle != "none":
            parts.append(self.vehicle)
        if self.roughness_seed is not None:
            parts.append(f"rough{self.roughness_seed}")
        if self.flat_mm:
            parts.append(f"flat{self.flat_mm:g}")
        if self.corrugation_mm:
            parts.append(f"corr{self.corrugation_mm:g}x{self.corrugation_um:g}um")
        stem = "_".join(parts)
        return "".join(c if c.isalnum() or c in "-_." else "-" for c in stem)


def _whole(field: str, value: object) -> int:
    """``value`` as an int if it is a whole number (a float control sends 4.0), else a ``ValueError``."""
    if isinstance(value, float) and value.is_integer():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{field} must be a whole number, got {value!r}")
    return value


def _check(params: PanelParams) -> None:
    if params.scenario not in SCENARIOS:
        raise ValueError(f"scenario must be one of {', '.join(SCENARIOS)}, got {params.scenario!r}")
    if params.element not in ELEMENT_CHOICES:
        raise ValueError(f"element must be one of {', '.join(ELEMENT_CHOICES)}, got {params.element!r}")
    if params.contact not in CONTACT_LAWS:
        raise ValueError(f"contact law must be one of {', '.join(CONTACT_LAWS)}, got {params.contact!r}")
    if params.vehicle not in VEHICLES:
        raise ValueError(f"vehicle must be one of {', '.join(VEHICLES)}, got {params.vehicle!r}")
    for field in ("speed_kmh", "gap_mm", "dt_us", "flat_mm", "corrugation_mm", "corrugation_um"):
        v = getattr(params, field)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ValueError(f"{field} must be a finite number, got {v!r}")
    _whole("elements_per_span", params.elements_per_span)
    if params.roughness_seed is not None:
        _whole("roughness seed", params.roughness_seed)
    for field, bound in BOUNDS.items():
        if getattr(params, field) is not None:
            bound.check(getattr(params, field))
    if 0.0 < params.corrugation_mm < MIN_CORRUGATION_MM:
        raise ValueError(f"corrugation wavelength must be 0 (none) or between {MIN_CORRUGATION_MM:g} and "
                         f"{BOUNDS['corrugation_mm'].high:g} mm, got {params.corrugation_mm:g}")


def build_scenario(params: PanelParams) -> ScenarioLike:
    """The solver's scenario for ``params``, by the CLI's route (:func:`trackviz.scenarios.build`); a
    ``ValueError`` names the bad parameter.

    Continuous: the ``koro-table2`` preset; jointed: ``koro-joint`` (:data:`solver.model.presets.PRESETS`), with
    the controls as overrides (the vehicle and the excitations as the CLI's ``--vehicle``, ``--roughness``,
    ``--flat``, ``--corrugation``/``--corrugation-um``). The scenario is named :meth:`PanelParams.name`.
    """
    _check(params)
    jointed = params.scenario == "jointed"
    linear = Contact(law="linear", stiffness=LINEAR_CONTACT_STIFFNESS)
    ov = Overrides(speed_kmh=float(params.speed_kmh), gap_mm=float(params.gap_mm) if jointed else None,
                   element=params.element, elements_per_span=int(params.elements_per_span), dt=float(params.dt),
                   contact=linear if params.contact == "linear" else None, name=params.name(),
                   vehicle=None if params.vehicle == "none" else params.vehicle,
                   roughness_seed=None if params.roughness_seed is None else _whole("roughness seed",
                                                                                    params.roughness_seed),
                   flat_mm=float(params.flat_mm) or None,
                   corrugation_mm=float(params.corrugation_mm) or None,
                   corrugation_um=float(params.corrugation_um) if params.corrugation_mm else None)
    return build(PRESET[params.scenario], ov)


def base_scenario(sc: ScenarioLike) -> Scenario:
    """The continuous-track part (track, wheels, run) of either kind of scenario."""
    return sc.base
