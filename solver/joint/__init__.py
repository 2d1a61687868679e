"""Jointed track (Koro et al. 2004, Section 4; MODEL.md §8): two rails, a gap, a joint bar
tied to both rails by bolts, and contact at the rail edges."""

from .params import Bolts, EdgeContactTable, JointBar, JointScenario, RailJoint, jointed_table2
from .simulation import JointSimulation, simulate_joint

__all__ = [
    "Bolts",
    "EdgeContactTable",
    "JointBar",
    "JointScenario",
    "JointSimulation",
    "RailJoint",
    "jointed_table2",
    "simulate_joint",
]
