"""What every consumer may ask of a scenario, continuous or jointed: :class:`ScenarioLike`.

A continuous track is a :class:`~solver.model.params.Scenario`; a jointed one is a
:class:`~solver.joint.JointScenario` (that scenario and a :class:`~solver.joint.RailJoint`). Both
answer ``.base`` (the continuous part: track, wheels, contact, mesh, run; a ``Scenario`` is its own)
and ``.joint`` (the rail joint, ``None`` on a continuous track), so that no consumer unwraps one
by hand or asks which kind it holds. This module imports nothing from :mod:`solver.joint`, so the
solver's run modules (model, simulation) need no import of the joint package either.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

from .params import Scenario

if TYPE_CHECKING:
    from ..joint.params import RailJoint

__all__ = ["ScenarioLike", "check_scenario"]


@runtime_checkable
class ScenarioLike(Protocol):
    """A continuous or a jointed scenario (:class:`~solver.model.params.Scenario`,
    :class:`~solver.joint.JointScenario`)."""

    @property
    def base(self) -> Scenario:
        """The continuous part (a ``Scenario`` is its own)."""
        ...

    @property
    def joint(self) -> RailJoint | None:
        """The rail joint (``None``: continuous rail)."""
        ...

    @property
    def name(self) -> str: ...

    @property
    def n_steps(self) -> int: ...

    def with_base(self, base: Scenario) -> ScenarioLike:
        """The same scenario (the same joint, if any) on the continuous part ``base``."""
        ...


def check_scenario(scenario: object) -> None:
    """A ``TypeError`` unless ``scenario`` is a :class:`Scenario` or a ``JointScenario``."""
    if not (isinstance(scenario, ScenarioLike) and isinstance(scenario.base, Scenario)):
        hint = " (a preset's name: use solver.koro_table2() or trackviz.scenarios.load(name))" \
            if isinstance(scenario, str) else ""
        raise TypeError(f"scenario must be a solver.Scenario or solver.joint.JointScenario, "
                        f"got {type(scenario).__name__} {scenario!r:.60}{hint}")
