"""Jointed track (Koro et al. 2004, Section 4; docs/model.md §8): two rails, a gap, a joint bar
tied to both rails by bolts, and contact at the rail edges."""

from .params import Bolts, EdgeContactTable, JointBar, JointScenario, RailJoint, jointed_table2
from .simulation import JointSimulation, simulate_joint
from .study import (
    PAPER_GAPS_MM,
    PAPER_SPEEDS_KMH,
    StudyRow,
    convergence,
    refined,
    run_case,
    run_cases,
    study_cases,
    summarise,
    with_convergence,
)

__all__ = [
    "PAPER_GAPS_MM",
    "PAPER_SPEEDS_KMH",
    "Bolts",
    "EdgeContactTable",
    "JointBar",
    "JointScenario",
    "JointSimulation",
    "RailJoint",
    "StudyRow",
    "convergence",
    "jointed_table2",
    "refined",
    "run_case",
    "run_cases",
    "simulate_joint",
    "study_cases",
    "summarise",
    "with_convergence",
]
