"""The constant bundles of a model for the compiled step loop (docs/model.md §11): the kernel's
:class:`~solver.step.kernel.TrackArrays` (:func:`track_arrays`: Δt²/2 K in band rows, :func:`band_rows`; A0's
factor by rows of its envelope, ``linalg.band_factor``; the damper entries, rail edges, vehicles and
the observation) and the operators of the field histories (:func:`field_ops`, ``rows.FieldOps``)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..model.track_model import PAD, SUPPORT, TrackModel
from .channels import law_kind
from .kernel import TrackArrays
from .linalg import band_factor
from .rows import PROFILE_WIDTH, FieldOps

__all__ = ["band_rows", "field_ops", "field_widths", "track_arrays"]


def field_widths(model: TrackModel) -> tuple[int, ...]:
    """The widths of the :class:`FieldRows` arrays of ``model``."""
    ns, ng = len(model.base.track.sleeper_positions), len(model.grid)
    return ns, ns, ns, ng, ng, len(model.bar_grid) if model.bar_grid is not None else 0


def field_ops(model: TrackModel) -> FieldOps:
    """The constant operators of ``model``'s field histories (``rows.FieldOps``): the samplers'
    rows (``model.Sampler``, each row's entries in the same order) stacked in the grid's order into
    one sparse P = [S_u; S_ψ; S_bar], each rail's grid points for its hats, and the Voigt units'
    sleepers."""
    n = model.n_dof

    def widened(a: sp.csr_matrix) -> sp.csr_matrix:  # the same rows over all n DOFs
        return sp.csr_matrix((a.data, a.indices, a.indptr), shape=(a.shape[0], n))

    rail_cols = [np.nonzero(model.grid_rail == r)[0] for r in range(len(model.rails))]
    stacked = np.concatenate(rail_cols)  # the samplers' rows, rail after rail
    grid_order = np.empty_like(stacked)
    grid_order[stacked] = np.arange(stacked.size)
    blocks = [sp.vstack([widened(getattr(smp, f)) for smp in model.samplers], format="csr")[grid_order]
              for f in ("su", "spsi")]
    if model.bar_sampler is not None:
        blocks.append(widened(model.bar_sampler.su))
    p = sp.vstack(blocks, format="csr")
    counts = np.diff(p.indptr)
    if counts.max(initial=0) > PROFILE_WIDTH:  # pragma: no cover - every element's u has N_U DOFs, ψ as many or fewer
        raise ValueError(f"a grid sampler row has {counts.max()} entries, more than {PROFILE_WIDTH}")
    rows = np.repeat(np.arange(p.shape[0]), counts)
    k = np.arange(p.nnz) - p.indptr[rows]  # each entry's place in its row, in the row's order
    ind = np.zeros((p.shape[0], PROFILE_WIDTH), dtype=np.int64)  # padding: 0 y[0], which adds nothing
    val = np.zeros((p.shape[0], PROFILE_WIDTH))
    ind[rows, k], val[rows, k] = p.indices, p.data
    cp = model.couplings
    return FieldOps(
        prof_ind=ind, prof_val=val,
        rail_ptr=np.cumsum([0] + [c.size for c in rail_cols]).astype(np.int64),
        rail_col=stacked.astype(np.int64), rail_x=np.ascontiguousarray(model.grid[stacked], dtype=float),
        cp_k=np.ascontiguousarray(cp.k, dtype=float), cp_c=np.ascontiguousarray(cp.c, dtype=float),
        cp_pad=np.where(cp.kind == PAD, cp.sleeper, -1).astype(np.int64),
        cp_support=np.where(cp.kind == SUPPORT, cp.sleeper, -1).astype(np.int64),
        fixed=np.ascontiguousarray(model.sleeper_dof < 0),
    )


def track_arrays(model: TrackModel) -> TrackArrays:
    """The constant arrays of ``model`` for the kernel."""
    dt = model.dt
    half = 0.5 * dt * dt
    cc = sp.coo_matrix(model.damping)
    nz = cc.data != 0.0
    width = model.width
    n_e = len(model.edges)
    e_seg, e_u, e_t = np.zeros(n_e, dtype=np.int64), np.zeros((n_e, width)), np.zeros((n_e, width))
    for r, e in enumerate(model.edges):
        seg = model.segment_first[r] + int(model.hats[r].segment_of(np.array([e.x]))[0])
        basis = model.segment_dofs[seg, : model.segment_size[seg]]
        loc = np.searchsorted(basis, e.u_row[0])
        if not np.array_equal(basis[np.minimum(loc, len(basis) - 1)], e.u_row[0]):  # pragma: no cover
            raise RuntimeError("a rail edge's DOFs are not in its segment")
        e_seg[r], e_u[r, loc], e_t[r, loc] = seg, e.u_row[1], e.slope_row[1]
    k_band, k_row, k_col, k_half = band_rows(model.stiffness, half)
    tf = model.transfer_factors
    k_fac, m_fac = (band_factor(f.factor) for f in tf) if tf is not None else (band_factor(_NO_FACTOR),) * 2
    fl = model.fleet
    if len(model.rails) > 2:  # pragma: no cover - channels.classify holds the rails' edge slopes in two scalars
        raise ValueError(f"a track has one or two rails, got {len(model.rails)}")
    return TrackArrays(
        dt=dt, law=law_kind(model), radius=model.wheel_radius, n_rails=len(model.rails),
        k_band=k_band, k_row=k_row, k_col=k_col, k_half=k_half,
        c_row=cc.row[nz].astype(np.int64), c_col=cc.col[nz].astype(np.int64), c_half=half * cc.data[nz],
        factor=band_factor(model.step_factor.factor),
        seg_dofs=model.segment_dofs, seg_size=model.segment_size,
        wheel_mass=np.ascontiguousarray(model.wheel_mass, dtype=float),
        wheel_weight=np.ascontiguousarray(model.wheel_weight, dtype=float),
        edge_x=np.array([e.x for e in model.edges], dtype=float),
        edge_dir=np.array([e.direction for e in model.edges], dtype=float),
        edge_off=np.array([e.offset for e in model.edges], dtype=float),
        edge_seg=e_seg, edge_u=e_u, edge_t=e_t,
        veh_ptr=fl.ptr, vdof_wheel=fl.vdof_wheel, vdof_body=fl.vdof_body, wheel_vdof=fl.wheel_vdof,
        wheel_veh=fl.wheel_veh, veh_ainv=fl.ainv, veh_aim=fl.aim, veh_aik=fl.aik, veh_aif=fl.aif,
        obs_ptr=model.observation.indptr.astype(np.int64), obs_ind=model.observation.indices.astype(np.int64),
        obs_val=model.observation.data.astype(float),
        k_factor=k_fac, m_factor=m_fac,
    )


#: the transfer factors of a model without an inertial hat (never read)
_NO_FACTOR = np.ones((1, 1))


def band_rows(a: sp.spmatrix, scale: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``scale * a`` as band rows and the entries outside them: ((n, 2h + 1) rows with
    ``rows[r, k] = scale * a[r, r - h + k]``, and COO row, column, value of the rest). The half-width
    h is the cheapest: a few long couplings (a joint bar's) go to the COO list instead of
    widening every row."""
    c = sp.coo_matrix(a)
    c.sum_duplicates()
    n = a.shape[0]
    d = np.abs(c.row - c.col)
    widths = np.unique(np.concatenate([[0], d]))
    # an entry in the list costs about 16 in the rows (measured: a gathered scalar multiply-add
    # against a vectorised one), so the rows take every entry but a few far ones
    h = int(min(widths, key=lambda hw: n * (2 * hw + 1) + 16 * int(np.sum(d > hw))))
    inside = d <= h
    rows = np.zeros((n, 2 * h + 1))
    rows[c.row[inside], c.col[inside] - c.row[inside] + h] = scale * c.data[inside]
    out = ~inside
    return rows, c.row[out].astype(np.int64), c.col[out].astype(np.int64), scale * c.data[out]
