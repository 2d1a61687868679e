"""Rail mesh and DOF numbering (docs/model.md §3): double slope nodes at sleepers.

Nodes run left to right. Every sleeper span holds ``n_e`` equal elements; each overhang
gets as many equal elements as keeps their length at most span/n_e. The hat segments
(``hat.py``) are the intervals between consecutive sleepers and rail ends. DOFs are numbered node
by node (with each elastic sleeper's DOF right after its rail node and a TIM7 element's
mid-node rotation after its left node), which keeps the half-bandwidth below ten.

Each element class declares its DOF layout (``nodal_dofs``, ``jump_dofs``, ``interior_dofs``,
``local_dofs``: :class:`~solver.model.elements.BeamElement`), which :func:`_number_dofs` numbers. TIM7 node
DOFs: ``u, theta-, theta+, psi`` at interior sleeper nodes (the slope may jump there), ``u, theta, psi``
elsewhere; plus ``psi_mid`` per element. Hermite node DOFs: ``u, u', psi, psi'`` (smooth everywhere).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from ..jit import compiled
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
    #: (n_seg, 2) hat segments: the intervals between consecutive sleepers / rail ends
    segment_bounds: np.ndarray
    segment_first_element: np.ndarray  #: (n_seg,)
    segment_n_elements: np.ndarray  #: (n_seg,)

    @property
    def n_elements(self) -> int:
        return len(self.node_x) - 1

    @property
    def element_length(self) -> np.ndarray:
        return np.diff(self.node_x)

    def locate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Element index and local coordinate of each x (clipped to the rail; :func:`element_at`)."""
        x = np.ascontiguousarray(np.ravel(np.asarray(x, dtype=float)))
        e, xi = np.empty(x.size, dtype=np.int64), np.empty(x.size)
        _locate_many(np.ascontiguousarray(self.node_x), x, e, xi)
        return e, xi

    def segment_of(self, x: float) -> int:
        """Index of the hat segment [x0, x1) holding x (the last segment includes its end;
        :func:`segment_at`)."""
        return int(segment_at(np.ascontiguousarray(self.segment_bounds[:, 0]), float(x)))


@compiled(inline=True)
def count_at_most(a, x):
    """How many of the ascending ``a`` are ≤ x: ``np.searchsorted(a, x, side="right")``, by bisection.
    numba's own searchsorted is generic and compiled with comparisons of complex numbers and NaNs
    (about a second of the step loop's compile)."""
    return _bisect(a, x, True)


@compiled(inline=True)
def count_below(a, x):
    """How many of the ascending ``a`` are < x: ``np.searchsorted(a, x)`` (``side="left"``), by bisection."""
    return _bisect(a, x, False)


@compiled(inline=True)
def _bisect(a, x, inclusive):
    """The first index of the ascending ``a`` past every value < x (and = x if ``inclusive``)."""
    lo, hi = 0, a.size
    while lo < hi:
        mid = (lo + hi) // 2
        if a[mid] < x or (inclusive and a[mid] == x):
            lo = mid + 1
        else:
            hi = mid
    return lo


@compiled(inline=True)
def element_at(node_x, x):
    """(element, local coordinate) of x on the nodes ``node_x``, x clipped to the rail."""
    n_el = node_x.size - 1
    xx = min(max(x, node_x[0]), node_x[n_el])
    e = min(max(count_at_most(node_x, xx) - 1, 0), n_el - 1)
    return e, xx - node_x[e]


@compiled(inline=True)
def segment_at(seg_lo, x):
    """The hat segment holding x, of segments starting at ``seg_lo`` (the last includes its end)."""
    return min(max(count_at_most(seg_lo, x) - 1, 0), seg_lo.size - 1)


@compiled
def _locate_many(node_x, x, e, xi):
    for i in range(x.size):
        e[i], xi[i] = element_at(node_x, x[i])


def _node_positions(
    x_start: float, x_end: float, points: np.ndarray, h: float
) -> tuple[np.ndarray, np.ndarray, list[tuple[float, float, int, int]]]:
    """Nodes of a rail on [x_start, x_end] with support points ``points`` (sorted): each
    interval between consecutive points or rail ends gets ceil(length/h) equal elements
    (exactly n_e in a sleeper span with h = span/n_e). Returns nodes, point nodes, segments."""
    bounds = [x_start, *points.tolist(), x_end]
    nodes: list[np.ndarray] = []
    point_node = []
    segments = []
    first = 0
    for k, (lo, hi) in enumerate(itertools.pairwise(bounds)):
        if k > 0:
            point_node.append(first)
        if hi - lo <= 1e-12:
            continue
        n = max(1, math.ceil((hi - lo) / h - 1e-9))
        nodes.append(np.linspace(lo, hi, n + 1)[:-1])
        segments.append((float(lo), float(hi), first, n))
        first += n
    x = np.concatenate([*nodes, [x_end]])
    pn = np.array(point_node, dtype=int)
    x[pn] = points  # exact positions, no round-off
    return x, pn, segments


def build_mesh(track: Track, element: str, elements_per_span: int) -> RailMesh:
    """Mesh the rail of ``track`` with ``element`` ("tim7" or "hermite")."""
    return build_rail_mesh(
        0.0, track.length, track.sleeper_positions, np.isfinite(track.support_stiffness_array()),
        element, elements_per_span, track.element_length(elements_per_span),
    )


def build_rail_mesh(
    x_start: float, x_end: float, sleeper_x: np.ndarray, elastic: np.ndarray, element: str,
    elements_per_span: int, max_element: float, breaks: np.ndarray | None = None,
) -> RailMesh:
    """Mesh one rail on [x_start, x_end] over sleepers ``sleeper_x`` (``elastic[j]`` False
    for a sleeper fixed to the ground, which gets no DOF). ``breaks`` are extra points where
    a concentrated force acts (bolts of a joint bar): they get a node, a double slope (TIM7)
    and a hat-segment boundary, like a sleeper without a railpad."""
    el = ELEMENTS[element]
    a = np.asarray(sleeper_x, dtype=float)
    brk = np.empty(0) if breaks is None else np.asarray(breaks, dtype=float)
    points = np.sort(np.concatenate([a, brk]))
    x, point_node, segments = _node_positions(x_start, x_end, points, max_element)
    sleeper_node = point_node[np.searchsorted(points, a)]
    n_nodes = len(x)
    sleeper_at = np.full(n_nodes, -1)
    sleeper_at[sleeper_node] = np.arange(len(a))
    support = np.zeros(n_nodes, dtype=bool)
    support[point_node] = True

    dofs, sleeper_dof, n_dof = _number_dofs(el, support, sleeper_at, elastic)
    l, r = np.arange(n_nodes - 1), np.arange(1, n_nodes)
    at = {"left": l, "right": r, "interior": l}
    cols = [dofs[name][at[where]] for where, name in el.local_dofs]
    return RailMesh(
        element=el,
        node_x=x,
        elem_dofs=np.stack(cols, axis=1),
        u_dof=dofs["u"],
        sleeper_x=a,
        sleeper_node=sleeper_node,
        sleeper_dof=sleeper_dof,
        span_first_element=sleeper_node[:-1].copy(),
        elements_per_span=elements_per_span,
        n_dof=n_dof,
        segment_bounds=np.array([sg[:2] for sg in segments], dtype=float).reshape(-1, 2),
        segment_first_element=np.array([sg[2] for sg in segments], dtype=int),
        segment_n_elements=np.array([sg[3] for sg in segments], dtype=int),
    )


def _number_dofs(
    el: BeamElement, support: np.ndarray, sleeper_at: np.ndarray, elastic: np.ndarray
) -> tuple[dict[str, np.ndarray], np.ndarray, int]:
    """Number the DOFs of ``el``'s layout node by node (``el.nodal_dofs``, a jump DOF twice at an interior
    support node), each elastic sleeper's DOF right after its rail node, then the interior DOFs of the
    element to the node's right. Returns name -> DOF per node (``name-``/``name+``: a jump DOF's sides,
    the same DOF where it does not jump; interior names: per element), the sleeper DOFs, the count."""
    n_nodes = len(support)
    dofs = {name: np.empty(n_nodes, dtype=int) for name in el.nodal_dofs}
    sides = {name: (np.empty(n_nodes, dtype=int), np.empty(n_nodes, dtype=int)) for name in el.nodal_dofs}
    interior = {name: np.empty(max(n_nodes - 1, 0), dtype=int) for name in el.interior_dofs}
    sleeper_dof = np.full(len(elastic), -1)
    nxt = 0
    for k in range(n_nodes):
        split = bool(support[k]) and 0 < k < n_nodes - 1
        for name in el.nodal_dofs:
            minus, plus = sides[name]
            dofs[name][k] = minus[k] = nxt
            nxt += 1
            if split and name in el.jump_dofs:
                nxt += 1
            plus[k] = nxt - 1
        j = sleeper_at[k]
        if j >= 0 and elastic[j]:
            sleeper_dof[j] = nxt
            nxt += 1
        if k < n_nodes - 1:
            for name in el.interior_dofs:
                interior[name][k] = nxt
                nxt += 1
    out = {**dofs, **interior}
    for name, (minus, plus) in sides.items():
        out[name + "-"], out[name + "+"] = minus, plus
    return out, sleeper_dof, nxt
