"""The track's components are modules the model only asks to add their units (solver/model/components/): a
railpad with another law is a component of its own, and nothing else in the model changes."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from conftest import run_for, short_track

import solver.model.track_model
from solver import koro_table2
from solver.model.components import COMPONENTS, PAD, Railpads, UnitList
from solver.model.track_model import TrackModel


@dataclass(frozen=True)
class StiffPads(Railpads):
    """A stand-in for a new railpad law: twice the stiffness of the scenario's pads."""

    def add(self, model: TrackModel, units: UnitList) -> None:
        mark = len(units.k)
        super().add(model, units)
        units.k[mark:] = [2.0 * k for k in units.k[mark:]]


def test_a_railpad_law_of_its_own_replaces_the_railpads_alone(monkeypatch) -> None:
    """Swapping the railpad component for another law gives the model of a track whose pads have that law
    (K, C and the pad units equal those of the track with 2 k_p), with the supports untouched."""
    sc = koro_table2().replace(track=short_track(), run=run_for(0.01))
    stiff = sc.replace(track=replace(sc.track, pad_stiffness=2 * sc.track.pad_stiffness))
    want = TrackModel(stiff)
    monkeypatch.setattr(solver.model.track_model, "COMPONENTS", tuple(StiffPads() if isinstance(c, Railpads) else c
                                                          for c in COMPONENTS))
    got = TrackModel(sc)
    assert abs(got.stiffness - want.stiffness).max() == 0.0
    assert abs(got.damping - want.damping).max() == 0.0
    pads = got.couplings.kind == PAD
    np.testing.assert_array_equal(got.couplings.k[pads], 2 * sc.track.pad_stiffness)
    np.testing.assert_array_equal(got.couplings.k[~pads], want.couplings.k[~pads])


def test_the_exact_track_reads_the_components_laws() -> None:
    """The pad–sleeper–support unit of the exact track is the series of the railpad's and the support's
    dynamic stiffness with the sleeper's inertia: k_p (k_g − ω² m_s)/(k_p + k_g − ω² m_s)."""
    from solver.analysis.exact import support_dynamic_stiffness
    from solver.model.components import Supports

    t = short_track()
    w = np.array([0.0, 2 * np.pi * 100.0, 2 * np.pi * 1000.0])
    kp = t.pad_stiffness + 1j * w * t.pad_damping
    kg = t.support_stiffness + 1j * w * t.support_damping - w**2 * t.sleeper_mass
    np.testing.assert_allclose(support_dynamic_stiffness(t, w)[:, 0], kp * kg / (kp + kg), rtol=1e-14)
    np.testing.assert_allclose(Railpads.dynamic_stiffness(t, w)[:, 0], kp, rtol=1e-15)
    np.testing.assert_allclose(Supports.dynamic_stiffness(t, w)[:, 0], kg + w**2 * t.sleeper_mass, rtol=1e-15)
