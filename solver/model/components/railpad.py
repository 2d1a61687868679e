"""The railpads (docs/model.md §1, §8): a Voigt unit k_p, η_p per sleeper between the rail node above it
and the sleeper (the ground where the sleeper is fixed), and at a supported joint half a pad under each
rail end. The pad's law lives here only: its units for the time-domain model (:meth:`Railpads.add`) and
its dynamic stiffness for the exact frequency-domain track (:meth:`Railpads.dynamic_stiffness`,
``solver.analysis.exact``); its parameters are ``Track.pad_stiffness`` and ``Track.pad_damping``
(``solver/model/params.py``). docs/model.md §10 lists what a new pad law touches."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from .base import PAD, UnitList

if TYPE_CHECKING:
    from ..params import Track
    from ..track_model import TrackModel

__all__ = ["Railpads"]


@dataclass(frozen=True)
class Railpads:
    """A railpad k_p, η_p per sleeper from the rail node above it to the sleeper (to the ground where
    the sleeper is fixed); at a supported joint half a pad under each rail end (docs/model.md §8)."""

    kind: ClassVar[int] = PAD

    @staticmethod
    def dynamic_stiffness(track: Track, omega: np.ndarray) -> np.ndarray:
        """(n_f, n_sleepers) k_p(ω) = k_p + iω η_p [N/m] of every sleeper's railpad at the angular frequencies
        ``omega`` [rad/s]: the Fourier transform of the Voigt unit's force k_p Δ + η_p Δ̇."""
        w = np.atleast_1d(np.asarray(omega, dtype=float))[:, None]
        return track.pad_stiffness_array() + 1j * w * track.pad_damping_array()

    def add(self, model: TrackModel, units: UnitList) -> None:
        t = model.base.track
        ks, cs = t.pad_stiffness_array(), t.pad_damping_array()
        for beam in model.rails:
            mesh = beam.mesh
            for local, j in enumerate(beam.sleepers):
                rail_dof = int(mesh.u_dof[mesh.sleeper_node[local]]) + beam.offset
                s = int(model.sleeper_dof[j])
                idx, val = ([rail_dof, s], [1.0, -1.0]) if s >= 0 else ([rail_dof], [1.0])
                units.add(idx, val, ks[j], cs[j], PAD, j)
        j = model.joint_sleeper
        if j < 0:
            return
        s = model.joint_sleeper_dof
        for rail, x_e in zip(model.rails, model.gap_edges, strict=True):
            r_idx, r_val = rail.row(x_e)
            idx = np.concatenate([r_idx, [s]]) if s >= 0 else r_idx
            val = np.concatenate([r_val, [-1.0]]) if s >= 0 else r_val
            units.add(idx, val, ks[j] / 2, cs[j] / 2, PAD, j)
