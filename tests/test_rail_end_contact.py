"""The rail-end contact solver (solver/analysis/rail_end_contact.py) and its κ(s), α(s).

Oracles: Hertz's elliptical contact (elliptic integrals, written out here independently of
solver/model/hertz.py); Betti's reciprocity for the quarter-space compliance; the ordering of the
three end-face models by how much constraint they leave on the end face; convergence under grid
refinement; the project's own contact law (solver/step/channels.py, solver/step/contact.py) evaluated
for the same wheel and rail position. Grids are coarse to keep this file fast; the shipped
table (solver/data/edge_contact_computed.csv) is computed offline on a finer one.
"""

import itertools
import math

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.optimize import brentq
from scipy.special import ellipe, ellipk

from solver import Contact
from solver.analysis.rail_end_contact import (
    EdgeGeometry,
    GridSpec,
    cell_grid,
    compute_table,
    edge_force,
    end_face_operators,
    surface_influence,
)
from solver.joint import EdgeContactTable, RailJoint, jointed_table2
from solver.model.hertz import hertz_constant
from solver.model.track_model import UPPER, TrackModel
from solver.step import contact
from solver.step.channels import candidates_at

R, RC, E, NU = 0.43, 0.30, 206e9, 0.3
W = 697.5 * 9.81 + 56_050.0
GEOM = EdgeGeometry(R, RC)
COARSE = GridSpec(cells_x=16, cells_y=7)


def hertz(delta: float) -> dict[str, float]:
    """Hertz's ellipse for the cylinder R (axis across the rail) on the crown RC at approach δ
    (Johnson 1985, §4.2): gap A x² + B y², A = 1/2R < B = 1/2RC, so the long semi-axis a is along x.
    e² from B/A = ((a/b)² E(e) − K(e))/(K(e) − E(e)); then A = (p0/E*) b (K − E)/(e² a²) and
    δ = (p0/E*) b K give a² = δ (K − E)/(A e² K)."""
    a_c, b_c = 1 / (2 * R), 1 / (2 * RC)
    e_star = E / (2 * (1 - NU**2))

    def ratio(m):
        return (ellipe(m) / (1 - m) - ellipk(m)) / (ellipk(m) - ellipe(m)) - b_c / a_c

    m = brentq(ratio, 1e-12, 1 - 1e-12)
    k, e = ellipk(m), ellipe(m)
    a = math.sqrt(delta * (k - e) / (a_c * m * k))
    b = a * math.sqrt(1 - m)
    p0 = delta * e_star / (b * k)
    return {"a": a, "b": b, "p0": p0, "P": 2 * math.pi * a * b * p0 / 3}


D_REF = (W / hertz(1.0)["P"]) ** (2 / 3)  # P ∝ δ^{3/2}: δ_ref = (W/k_c)^{2/3}


def semi_axes(patch) -> tuple[float, float, float]:
    """a, b and p0 from the pressure on the grid line nearest the centre in each direction: along a
    line of an elliptical Hertz patch p² is linear in the squared coordinate, p² = c0 − c1 u², so
    the line's half-length is √(c0/c1) and, on the line at offset v, p0² = c0/(1 − v²/b²)."""
    g, p = patch.grid, np.nan_to_num(patch.pressure)
    xc, yc = g.xc + 0.05, g.yc  # the wheel centre at x = −0.05
    ix, iy = int(np.argmin(np.abs(xc))), 0
    fits = []
    for u, line in ((xc, p[:, iy]), (yc, p[ix, :])):
        use = line > 0.3 * line.max()
        c1, c0 = np.polyfit(u[use] ** 2, line[use] ** 2, 1)
        fits.append((c0, -c1))
    a, b = math.sqrt(fits[0][0] / fits[0][1]), math.sqrt(fits[1][0] / fits[1][1])
    return a, b, math.sqrt(fits[0][0] / (1 - yc[iy] ** 2 / b**2))


@pytest.mark.parametrize("correction", ["none", "hetenyi"])
def test_far_from_the_edge_the_solver_is_hertz(correction):
    """50 mm from the rail end (44 mm clear of the patch): semi-axes, peak pressure and P(δ)
    within 2 % of Hertz, at a quarter, one and two δ_ref; the shipped k_c is Hertz's to 1e-9."""
    assert hertz_constant(R, RC) == pytest.approx(hertz(1.0)["P"], rel=1e-9)
    spec = GridSpec(cells_x=25, cells_y=10, correction=correction)
    for ratio in (0.25, 1.0, 2.0):
        h = hertz(ratio * D_REF)
        patch = edge_force(GEOM, 0.05, [ratio * D_REF], spec)[0]
        a, b, p0 = semi_axes(patch)
        assert patch.load == pytest.approx(h["P"], rel=0.02)
        assert a == pytest.approx(h["a"], rel=0.02)
        assert b == pytest.approx(h["b"], rel=0.02)
        assert p0 == pytest.approx(h["p0"], rel=0.02)
        if correction != "none":
            continue
        p = np.nan_to_num(patch.pressure)  # without an end face: symmetric about the wheel centre
        centre = int(np.argmin(np.abs(patch.grid.xc + 0.05)))
        k = min(centre, p.shape[0] - 1 - centre, 10)
        np.testing.assert_allclose(p[centre - k : centre], p[centre + 1 : centre + k + 1][::-1],
                                   atol=2e-3 * p.max())


def test_quarter_space_compliance_is_reciprocal():
    """Betti: the displacement at cell i from a force on cell j equals that at j from a force on i.
    The Hetényi correction (image, and t on the top face from e on the end face) must keep this;
    a wrong sign or factor in σ_A, σ_B breaks it at O(1). Tolerance: cells within 1 mm of the edge
    (where the corner's singular field is coarsely resolved) are left out; the half-space part is
    itself symmetric to 0.4 % on this grid."""
    grid = cell_grid(GEOM, 0.0, D_REF, GridSpec(cells_x=20, cells_y=8))
    c = np.flatnonzero(grid.candidate.ravel())
    g, img = surface_influence(grid, c, False), surface_influence(grid, c, True)
    sa, sb = end_face_operators(grid, NU)
    assert np.max(np.abs(np.linalg.eigvals(sa @ sb))) < 1.0  # Hetényi's iteration converges
    t = sb @ sla.solve(np.eye(sa.shape[0]) - sa @ sb, sa[:, c])
    area = grid.area.ravel()[c]
    keep = np.repeat(grid.xc, grid.yc.size)[c] < -1e-3
    for part in (img[:, c], (g + img) @ t):
        k = (part / area[None, :])[np.ix_(keep, keep)]
        assert np.linalg.norm(k - k.T) / np.linalg.norm(k + k.T) < 0.01


@pytest.mark.parametrize("s_mm", [5.0, 0.0, -5.0])
def test_a_free_end_face_is_more_compliant(s_mm):
    """At a fixed approach the force falls as the end face is freed: a half-space cut at the
    edge (the face held by the missing material) > the mirror image (no shear on the face, its
    normal stress kept) > Hetényi's quarter space (traction-free face)."""
    loads = [edge_force(GEOM, s_mm * 1e-3, [D_REF], GridSpec(16, 7, correction=c))[0].load
             for c in ("none", "mirror", "hetenyi")]
    assert loads[0] > loads[1] > loads[2] > 0.2 * loads[0]


@pytest.fixture(scope="module")
def coarse_table():
    return compute_table(GEOM, s_mm=(-15, -5, 0, 10, 15, 30, 60), spec=COARSE, n_delta=3)


def test_kappa_and_alpha_tend_to_hertz_away_from_the_edge(coarse_table):
    """κ → 1 and α → 3/2 as the wheel moves onto the rail: from s = 10 mm on, the distance from
    Hertz shrinks monotonically, and 60 mm from the edge it is below 1 %. At 10 mm (the patch's
    front 4 mm from the end face) the free end face still softens the contact by less than 15 %."""
    fits = {round(f.s * 1e3): f for f in coarse_table.fits}
    far = [fits[s] for s in (10, 15, 30, 60)]
    assert all(abs(1 - b.kappa) < abs(1 - a.kappa) for a, b in itertools.pairwise(far))
    assert all(abs(1.5 - b.alpha) < abs(1.5 - a.alpha) for a, b in itertools.pairwise(far))
    assert abs(fits[60].kappa - 1) < 0.01 and abs(fits[60].alpha - 1.5) < 0.01
    for s in (10, 15):
        assert 0.85 < fits[s].kappa < 1.0 and abs(fits[s].alpha - 1.5) < 0.05
    assert max(f.max_error for f in coarse_table.fits) < 0.02  # the power law fits P(δ) to 2 %


def test_force_grows_with_the_approach_and_as_the_wheel_moves_onto_the_rail(coarse_table):
    """At every s, P grows with δ; at every δ (as the stepper measures it), P grows with s: more
    rail under the wheel carries more. κ grows with s."""
    p = coarse_table.vertical_loads
    assert np.all(np.diff(p, axis=1) > 0)
    assert np.all(np.diff(p, axis=0) > 0)
    assert np.all(np.diff([f.kappa for f in coarse_table.fits]) > 0)


@pytest.mark.slow
def test_kappa_alpha_converge_under_grid_refinement():
    """The fitted κ, α at two grids (cells along × across half the patch region): 12 × 5 and
    24 × 10 agree to 2 % in κ and 0.02 in α, over the gap, at the edge and on the rail."""
    s = (-10, 0, 5)
    a = compute_table(GEOM, s_mm=s, spec=GridSpec(12, 5), n_delta=3)
    b = compute_table(GEOM, s_mm=s, spec=GridSpec(24, 10), n_delta=3)
    for fa, fb in zip(a.fits, b.fits, strict=True):
        assert fa.kappa == pytest.approx(fb.kappa, rel=0.02)
        assert fa.alpha == pytest.approx(fb.alpha, abs=0.02)


def test_round_trip_through_the_project_contact_law(coarse_table):
    """The fitted table, loaded as the joint's edge table, evaluated by the channels (κ, α and the
    law's coefficient at the wheel's position) and the contact law (P(δ), and at the edge its
    vertical part P/g′(δ)), gives the contact solver's vertical force at the same wheel position
    and δ. Tolerance: the power law's fit error on this grid (below 2 %)."""
    t = coarse_table
    table = EdgeContactTable(tuple(f.s for f in t.fits), tuple(f.kappa for f in t.fits),
                             tuple(f.alpha for f in t.fits))
    sc = jointed_table2(gap_mm=6.0)
    sc = sc.replace(base=sc.base.replace(contact=Contact(law="hertz", stiffness=t.k_c)),
                    joint=RailJoint(gap=0.006, edge_table=table))
    model = TrackModel(sc)
    assert model.wheel_weight[0] == pytest.approx(t.wheel_load)
    x_edge = model.edges[UPPER].x
    for k, fit in enumerate(t.fits):
        cand = candidates_at(model, np.array([[x_edge - fit.s]]))
        slot = UPPER  # wheel 0 on the upper rail
        assert cand.edge_distance[0, slot] == pytest.approx(fit.s)
        coef, alpha = cand.coef[0, slot], cand.alpha[0, slot]
        for delta, vertical in zip(t.deltas[k], t.vertical_loads[k], strict=True):
            p = contact.force(contact.POWER, coef, alpha, delta)
            if fit.s < 0:  # edge contact: the stepper applies the vertical part P/g′(δ)
                p /= contact.edge_kinematic(R, fit.s**2, delta)[1]
            assert p == pytest.approx(vertical, rel=0.02)
