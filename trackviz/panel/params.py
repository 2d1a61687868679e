"""What the panel's controls describe: :class:`PanelParams`, and the scenario and names built from it.

A :class:`PanelParams` is an immutable snapshot of the controls, taken when a run starts, so a run
never sees a value change half-way (another browser tab may move a slider while it computes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from solver import Contact, Scenario
from solver.params import CONTACT_LAWS, ELEMENT_CHOICES
from solver.scenario import ScenarioLike

from ..scenarios import Overrides, build

SCENARIOS = ("continuous", "jointed")
#: the preset (:data:`solver.presets.PRESETS`) of each panel scenario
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
}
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
            "name": self.name(),
        }

    def name(self) -> str:
        """File-safe name from the parameters, e.g. ``jointed_v80_gap6_tim7-hat_e3_hertz_dt62.5us``."""
        parts = [self.scenario, f"v{self.speed_kmh:g}"]
        if self.scenario == "jointed":
            parts.append(f"gap{self.gap_mm:g}")
        parts += [self.element, f"e{self.elements_per_span}", self.contact, f"dt{self.dt_us:g}us"]
        stem = "_".join(parts)
        return "".join(c if c.isalnum() or c in "-_." else "-" for c in stem)


def _check(params: PanelParams) -> None:
    if params.scenario not in SCENARIOS:
        raise ValueError(f"scenario must be one of {', '.join(SCENARIOS)}, got {params.scenario!r}")
    if params.element not in ELEMENT_CHOICES:
        raise ValueError(f"element must be one of {', '.join(ELEMENT_CHOICES)}, got {params.element!r}")
    if params.contact not in CONTACT_LAWS:
        raise ValueError(f"contact law must be one of {', '.join(CONTACT_LAWS)}, got {params.contact!r}")
    for field in ("speed_kmh", "gap_mm", "dt_us"):
        v = getattr(params, field)
        if not isinstance(v, int | float) or not math.isfinite(v):
            raise ValueError(f"{field} must be a finite number, got {v!r}")
    n = params.elements_per_span
    if isinstance(n, float) and n.is_integer():
        n = int(n)
    if isinstance(n, bool) or not isinstance(n, int):
        raise ValueError(f"elements_per_span must be a whole number, got {params.elements_per_span!r}")
    for field, bound in BOUNDS.items():
        bound.check(getattr(params, field))


def build_scenario(params: PanelParams) -> ScenarioLike:
    """The solver's scenario for ``params``, by the CLI's route (:func:`trackviz.scenarios.build`); a
    ``ValueError`` names the bad parameter.

    Continuous: the ``koro-table2`` preset; jointed: ``koro-joint`` (:data:`solver.presets.PRESETS`), with
    the controls as overrides. The scenario is named :meth:`PanelParams.name`.
    """
    _check(params)
    jointed = params.scenario == "jointed"
    linear = Contact(law="linear", stiffness=LINEAR_CONTACT_STIFFNESS)
    ov = Overrides(speed_kmh=float(params.speed_kmh), gap_mm=float(params.gap_mm) if jointed else None,
                   element=params.element, elements_per_span=int(params.elements_per_span), dt=float(params.dt),
                   contact=linear if params.contact == "linear" else None, name=params.name())
    return build(PRESET[params.scenario], ov)


def base_scenario(sc: ScenarioLike) -> Scenario:
    """The continuous-track part (track, wheels, run) of either kind of scenario."""
    return sc.base
