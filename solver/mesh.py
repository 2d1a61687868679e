"""Rail mesh and DOF numbering (MODEL.md §3): double slope nodes at sleepers.

Nodes run left to right. Every sleeper span holds ``n_e`` equal elements; each overhang
gets as many elements as keeps the element length at most span/n_e. DOFs are numbered node
by node (with each elastic sleeper's DOF right after its rail node and a TIM7 element's
mid-node rotation after its left node), which keeps the half-bandwidth below ten.

TIM7 node DOFs: ``u, theta-, theta+, psi`` at interior sleeper nodes (the slope may jump
there), ``u, theta, psi`` elsewhere; plus ``psi_mid`` per element.
Hermite node DOFs: ``u, u', psi, psi'`` (smooth everywhere).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .elements import ELEMENTS, BeamElement
from .params import Track


@dataclass(frozen=True)
class RailMesh:
    element: BeamElement
    node_x: np.ndarray  #: (n_nodes,)
    elem_dofs: np.ndarray  #: (n_el, n_dof_el) global DOF of each local DOF
    u_dof: np.ndarray  #: (n_nodes,) deflection DOF of each node
    sleeper_x: np.ndarray  #: (n_s,)
    sleeper_node: np.ndarray  #: (n_s,) rail node above each sleeper
    sleeper_dof: np.ndarray  #: (n_s,) sleeper DOF, -1 where the sleeper is fixed to the ground
    span_first_element: np.ndarray  #: (n_s - 1,) first element of each sleeper span
    elements_per_span: int
    n_dof: int

    @property
    def n_elements(self) -> int:
        return len(self.node_x) - 1

    @property
    def element_length(self) -> np.ndarray:
        return np.diff(self.node_x)

    def locate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Element index and local coordinate of each x (clipped to the rail)."""
        x = np.clip(np.asarray(x, dtype=float), self.node_x[0], self.node_x[-1])
        e = np.clip(np.searchsorted(self.node_x, x, side="right") - 1, 0, self.n_elements - 1)
        return e, x - self.node_x[e]

    def span_of(self, x: float) -> int:
        """Index j of the sleeper span [a_j, a_j+1) holding x (the last span includes its end)."""
        j = int(np.searchsorted(self.sleeper_x, x, side="right") - 1)
        return min(max(j, 0), len(self.sleeper_x) - 2)


def _node_positions(track: Track, n_e: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    a = track.sleeper_positions
    h = track.span / n_e
    n_oh = math.ceil(track.overhang / h - 1e-9) if track.overhang > 0 else 0
    left = np.linspace(0.0, a[0], n_oh + 1)[:-1] if n_oh else np.empty(0)
    spans = (a[:-1, None] + h * np.arange(n_e)[None, :]).ravel()
    right = np.linspace(a[-1], track.length, n_oh + 1) if n_oh else np.array([a[-1]])
    x = np.concatenate([left, spans, right])
    sleeper_node = n_oh + n_e * np.arange(track.n_sleepers)
    span_first = n_oh + n_e * np.arange(track.n_sleepers - 1)
    x[sleeper_node] = a  # exact positions, no round-off
    return x, sleeper_node, span_first


def build_mesh(track: Track, element: str, elements_per_span: int) -> RailMesh:
    """Mesh the rail of ``track`` with ``element`` ("tim7" or "hermite")."""
    el = ELEMENTS[element]
    x, sleeper_node, span_first = _node_positions(track, elements_per_span)
    n_nodes = len(x)
    sleeper_at = np.full(n_nodes, -1)
    sleeper_at[sleeper_node] = np.arange(track.n_sleepers)
    elastic = np.isfinite(track.support_stiffness_array())

    nxt = 0

    def new() -> int:
        nonlocal nxt
        nxt += 1
        return nxt - 1

    u = np.empty(n_nodes, dtype=int)
    sleeper_dof = np.full(track.n_sleepers, -1)
    # per node: slope DOF seen by the element on its left / right, rotation DOF(s)
    th_left = np.empty(n_nodes, dtype=int)
    th_right = np.empty(n_nodes, dtype=int)
    psi = np.empty(n_nodes, dtype=int)
    dpsi = np.empty(n_nodes, dtype=int)
    psi_mid = np.empty(max(n_nodes - 1, 0), dtype=int)
    for k in range(n_nodes):
        u[k] = new()
        double = element == "tim7" and sleeper_at[k] >= 0 and 0 < k < n_nodes - 1
        th_left[k] = new()
        th_right[k] = new() if double else th_left[k]
        psi[k] = new()
        if element == "hermite":
            dpsi[k] = new()
        j = sleeper_at[k]
        if j >= 0 and elastic[j]:
            sleeper_dof[j] = new()
        if element == "tim7" and k < n_nodes - 1:
            psi_mid[k] = new()

    l, r = np.arange(n_nodes - 1), np.arange(1, n_nodes)
    if element == "tim7":
        cols = [u[l], th_right[l], u[r], th_left[r], psi[l], psi_mid, psi[r]]
    else:
        cols = [u[l], th_right[l], u[r], th_left[r], psi[l], dpsi[l], psi[r], dpsi[r]]
    return RailMesh(
        element=el,
        node_x=x,
        elem_dofs=np.stack(cols, axis=1),
        u_dof=u,
        sleeper_x=track.sleeper_positions,
        sleeper_node=sleeper_node,
        sleeper_dof=sleeper_dof,
        span_first_element=span_first,
        elements_per_span=elements_per_span,
        n_dof=nxt,
    )
