"""Beam elements: shape functions and element matrices (docs/model.md §3, §5)."""

from .base import BeamElement, element_matrices, gauss_legendre
from .hermite import HermiteElement
from .tim7 import Tim7Element

ELEMENTS: dict[str, BeamElement] = {"tim7": Tim7Element(), "hermite": HermiteElement()}

__all__ = ["ELEMENTS", "BeamElement", "HermiteElement", "Tim7Element", "element_matrices", "gauss_legendre"]
