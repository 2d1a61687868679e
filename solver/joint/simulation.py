"""A jointed track runs like any other: :class:`JointSimulation` is :class:`solver.Simulation`
(the model's beams, couplings and contact channels carry the joint, ``solver/model/track_model.py``).
The warnings here are the joint's own: contact cut by the κ/α table's reach."""

from __future__ import annotations

from ..analysis.edge_reach import edge_table_reach_warnings
from ..run.result import Result
from ..run.simulation import Simulation
from .params import JointScenario

__all__ = ["JointSimulation", "edge_table_reach_warnings", "simulate_joint"]

#: the simulation of a jointed scenario (the one :class:`~solver.Simulation`)
JointSimulation = Simulation


def simulate_joint(scenario: JointScenario, engine: str = "fast", **kwargs: object) -> Result:
    """Shorthand for ``Simulation(scenario, engine).run(**kwargs)``."""
    return Simulation(scenario, engine).run(**kwargs)  # type: ignore[arg-type]
