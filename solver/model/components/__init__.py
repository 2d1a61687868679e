"""The track's elastic components, one module each (docs/model.md §1, §8, §10): the railpads
(:mod:`.railpad`), the sleeper supports (:mod:`.support`) and the tie springs between a rail and the joint
bar (:mod:`.tie_spring`), on what they share (:mod:`.base`: the Voigt units, their assembly, the
:class:`Component` protocol). The model assembles every component of :data:`COMPONENTS`, in order."""

from .base import PAD, SUPPORT, TIE, Component, Couplings, UnitList, voigt
from .railpad import Railpads
from .support import Supports
from .tie_spring import TieSprings

#: the components every track model assembles, in this order
COMPONENTS: tuple[Component, ...] = (Railpads(), Supports(), TieSprings())

__all__ = ["COMPONENTS", "PAD", "SUPPORT", "TIE", "Component", "Couplings", "Railpads", "Supports", "TieSprings",
           "UnitList", "voigt"]
