"""trackviz solver: vertical vehicle–track vibration after Koro, Abe, Ishida & Suzuki (2004).

Koro K., Abe K., Ishida M., Suzuki T., "Timoshenko beam finite element for vehicle–track
vibration analysis and its application to jointed railway track", Proc. IMechE Part F 218
(2004) 159–172. The solver never imports a visualisation package.
"""

# ruff: noqa: E402  (the cache check runs before any compiled function is imported)
from . import jit_cache

jit_cache.check()

from .model.params import Contact, Discretisation, RailSection, RunControl, Scenario, Track, Wheels
from .model.presets import PRESETS, koro_table1, koro_table2
from .run.result import Result
from .run.simulation import CancelToken, OutputTooLarge, Simulation, simulate
from .run.stepper import ContactSolveError, Stepper, StepState
from .units import kmh, mm, to_kmh, to_mm

__all__ = [
    "PRESETS",
    "CancelToken",
    "Contact",
    "ContactSolveError",
    "Discretisation",
    "OutputTooLarge",
    "RailSection",
    "Result",
    "RunControl",
    "Scenario",
    "Simulation",
    "StepState",
    "Stepper",
    "Track",
    "Wheels",
    "kmh",
    "koro_table1",
    "koro_table2",
    "mm",
    "simulate",
    "to_kmh",
    "to_mm",
]
