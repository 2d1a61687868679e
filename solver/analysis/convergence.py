"""The discretisation error of a result: Δt and mesh refined apart, each extrapolated (docs/verification.md).

A value (a peak force, say) is computed at the scenario's Δt and mesh, at Δt/2 and Δt/4 on the same
mesh, and at 2× and 4× the elements per span with the same Δt: :data:`REFINEMENTS`, the fewest runs
that show an observed order for each (three values of each: :func:`solver.analysis.richardson.richardson`).
The Δt error and the mesh error are estimated apart and added (the cross term, of the order of
their product, is neglected); the error bar is the sum of their bars.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass

from ..limits import MAX_ELEMENTS_PER_SPAN
from ..model.scenario import ScenarioLike
from .richardson import Richardson, richardson

#: the refinements, by name: (Δt divided by, elements per span multiplied by)
REFINEMENTS: dict[str, tuple[int, int]] = {"dt2": (2, 1), "dt4": (4, 1), "mesh2": (1, 2), "mesh4": (1, 4)}


def refine(scenario: ScenarioLike, dt_divisor: int = 1, mesh_factor: int = 1) -> ScenarioLike:
    """``scenario`` (continuous or jointed) with Δt / ``dt_divisor`` and ``mesh_factor`` × the elements
    per span, everything else unchanged. ValueError beyond :data:`~solver.model.params.MAX_ELEMENTS_PER_SPAN`."""
    base = scenario.base
    d = base.discretisation
    n = d.elements_per_span * mesh_factor
    if n > MAX_ELEMENTS_PER_SPAN:
        raise ValueError(f"convergence: {mesh_factor} x {d.elements_per_span} elements per span exceeds the "
                         f"allowed {MAX_ELEMENTS_PER_SPAN}: allowed discretisation.elements_per_span <= "
                         f"{MAX_ELEMENTS_PER_SPAN // 4} for the mesh check")
    new = base.replace(discretisation=dataclasses.replace(d, elements_per_span=n, dt=d.dt / dt_divisor))
    return scenario.with_base(new)


def refinements(scenario: ScenarioLike) -> dict[str, ScenarioLike]:
    """The scenarios of :data:`REFINEMENTS`, by name (those the mesh limit allows)."""
    out = {}
    for name, (div, fac) in REFINEMENTS.items():
        try:
            out[name] = refine(scenario, div, fac)
        except ValueError:
            continue
    return out


@dataclass(frozen=True)
class Convergence:
    """A value's Δt and mesh errors (:func:`estimate`)."""

    value: float
    dt: Richardson
    mesh: Richardson

    @property
    def error(self) -> float:
        """Estimated limit − value (Δt error + mesh error; NaN if either is absent)."""
        return self.dt.error + self.mesh.error

    @property
    def limit(self) -> float:
        return self.value + self.error

    @property
    def bar(self) -> float:
        """Half-width of the value's error bar: the sum of the two bars (each an estimate's, or a bound
        where there is no observed order: :attr:`solver.analysis.richardson.Richardson.bar`; NaN if a run failed)."""
        return self.dt.bar + self.mesh.bar

    def describe(self, unit: str = "kN", scale: float = 1e-3) -> str:
        """``Δt error +1.23 kN (order 1.9), mesh error +0.05 kN (order 3.1); limit 110.4 ± 1.6 kN``."""
        parts = []
        for what, r in (("Δt", self.dt), ("mesh", self.mesh)):
            if math.isfinite(r.error):
                order = f"order {r.order:.2f}" if math.isfinite(r.order) else r.note
                parts.append(f"{what} error {r.error * scale:+.3g} {unit} ({order})")
            else:
                parts.append(f"{what} error: none ({r.note})")
        if math.isfinite(self.limit):
            lim = f"limit {self.limit * scale:.2f} ± {self.bar * scale:.2f} {unit}"
        else:
            lim = f"no limit; error bar ± {self.bar * scale:.2f} {unit}" if math.isfinite(self.bar) else "no error bar"
        return ", ".join(parts) + "; " + lim


def estimate(value: float, refined: Mapping[str, float]) -> Convergence:
    """The :class:`Convergence` of ``value`` from its values in the :data:`REFINEMENTS` runs
    (``refined`` by name; a missing or failed one is NaN: that estimate is absent)."""
    get = {k: float(refined.get(k, math.nan)) for k in REFINEMENTS}
    parts = []
    for a, b in (("dt2", "dt4"), ("mesh2", "mesh4")):
        r = richardson(value, get[a], get[b])
        missing = [k for k in (a, b) if k not in refined]
        if missing:  # not run (e.g. the mesh limit), rather than failed
            r = dataclasses.replace(r, note=f"{', '.join(missing)} not run (at most {MAX_ELEMENTS_PER_SPAN} elements "
                                            "per span)")
        parts.append(r)
    return Convergence(value, *parts)
