"""Jointed track (issue 3): geometry, equilibrium, the closed-joint limit, trends, bad input.

Oracles: circle-over-edge geometry of rigid rails; Newton's third law and the mirror symmetry
of a symmetric suspended joint; the continuous-rail solver of issue 2 as the g -> 0 limit.
"""

import dataclasses
import itertools

import numpy as np
import pytest

from solver import Contact, RunControl, Wheels, simulate
from solver.joint import Bolts, EdgeContactTable, JointBar, RailJoint, jointed_table2, simulate_joint
from solver.model.track_model import LOWER, UPPER, TrackModel
from solver.run.stepper import Stepper

R = 0.43
W = 697.5 * 9.81 + 56_050.0
BOLT_HOLES = (-0.195, -0.065, 0.065, 0.195)  #: tie springs at a 4-bolt bar's bolt holes


def standing(sc, x: float, duration: float, **run):
    return sc.replace(base=sc.base.replace(
        wheels=Wheels(positions=(x,), speed=0.0), run=RunControl(duration=duration, end_position=None, **run)))


def rigid_rail_stepper(gap_mm: float) -> Stepper:
    """A stepper at rest (y = 0: rails undeformed) with the wheel at the joint centre."""
    sc = jointed_table2(gap_mm=gap_mm)
    sc = sc.replace(joint=RailJoint(gap=gap_mm * 1e-3))
    return Stepper(TrackModel(standing(sc, sc.joint_centre, 1e-3, start="rest")))


@pytest.mark.parametrize("gap_mm", [3.0, 6.0, 14.0, 20.0])
def test_wheel_centre_dips_by_the_circle_over_the_gap(gap_mm):
    """On rigid rails a wheel touching both edges at mid-gap has its centre R - √(R² - (g/2)²)
    below its height on the rail (the two edge compressions are zero there), and both contacts
    are edge contacts."""
    g = gap_mm * 1e-3
    st = rigid_rail_stepper(gap_mm)
    xj = st.model.centre
    dip = R - np.sqrt(R**2 - (g / 2) ** 2)
    st.wheel_u[:] = dip
    chans = st.channels_at(np.array([xj]))
    assert sorted((c.rail, c.mode) for c in chans) == [(UPPER, "edge"), (LOWER, "edge")]
    for c in chans:
        assert abs(c.compression) < 1e-15
    st.wheel_u[:] = dip + 1e-5  # pressed 10 µm further: compression 10 µm × cos(angle)
    cos = np.sqrt(R**2 - (g / 2) ** 2) / R
    for c in st.channels_at(np.array([xj])):
        assert c.compression == pytest.approx(1e-5 * cos, rel=1e-3)


def rigid_joint(gap_mm: float, before: float, after: float):
    """A supported joint on a nearly rigid track: pads 1e13 N/m on fixed sleepers, rail and joint bar
    with E = 1e13 Pa, tie springs 1e13 N/m, k_c = 1e15 N/m^1.5 (the static compression is 0.16 µm),
    the wheel rolling at 2 km/h from ``before`` m before the joint centre to ``after`` m after it."""
    sc = jointed_table2(speed_kmh=2.0, gap_mm=gap_mm)
    sc = sc.replace(joint=RailJoint(gap=gap_mm * 1e-3, location="supported"))
    b, xj = sc.base, sc.joint_centre
    stiff = {"E": 1e13, "G": 1e13 / 2.6}
    track = dataclasses.replace(b.track, pad_stiffness=1e13, support_stiffness=np.inf, sleeper_mass=0.0,
                                support_damping=0.0)
    base = b.replace(track=track, rail=dataclasses.replace(b.rail, **stiff), contact=Contact(stiffness=1e15),
                     wheels=dataclasses.replace(b.wheels, positions=(xj - before,)),
                     run=RunControl(end_position=xj + after))
    joint = dataclasses.replace(sc.joint, bar=dataclasses.replace(sc.joint.bar, **stiff), bolts=Bolts(stiffness=1e13))
    return sc.replace(base=base, joint=joint)


@pytest.mark.parametrize("gap_mm", [3.0, 6.0, 14.0, 20.0])
def test_wheel_rolling_over_a_gap_on_rigid_rails_dips_by_the_circle(gap_mm):
    """The kinematic check through the whole stepper (normal → edge → edge → normal channels): a
    wheel rolling slowly over the gap of a nearly rigid track drops by R − √(R² − g²/4) at mid-gap.
    Tolerance: the wheel's displacement at the start, u_b(0) (static compression plus the track's
    residual deflection, 0.3–0.4 µm), bounds what the non-rigid parts add or take away."""
    g = gap_mm * 1e-3
    res = simulate_joint(rigid_joint(gap_mm, before=0.03, after=0.03))
    u = res.wheel_u[:, 0]
    dip = R - np.sqrt(R**2 - (g / 2) ** 2)
    assert res.status == "finished"
    assert abs((u.max() - u[0]) - dip) < u[0]
    assert abs(res.wheel_x[np.argmax(u), 0] - res.extra["joint"]["centre"]) < 1e-3  # the lowest point at mid-gap


@pytest.mark.parametrize("theta", [2e-3, -2e-3])
def test_contact_kind_follows_the_wheel_centre_side_of_the_edge(theta):
    """Rail end tilted by θ (θ > 0: u grows towards the end, the end sloping away; θ < 0: raised).
    Whatever θ, the contact is normal while the wheel centre is over the rail and at the edge once
    it is past the end, also within θR of the edge, where the old a·v test chose the tilted plane
    (θ > 0) or the edge (θ < 0). At the edge the two kinds measure the same compression: the
    vertical one under a centre above E equals R − |v| (continuity, to θε + ε²/2R at ε = 0.1 nm)."""
    st = rigid_rail_stepper(6.0)
    m = st.model
    x_e = m.gap_edges[UPPER]
    part = m.rails[UPPER]
    t_idx, t_val = part.row(x_e, derivative=True)
    st.y[t_idx[np.argmax(t_val)]] = theta  # slope DOF of the end node
    st.wheel_u[:] = 5e-5  # pressed 50 µm into the undeformed rail

    def upper(past: float):
        return next(c for c in st.channels_at(np.array([x_e + past])) if c.rail == UPPER)

    band = abs(theta) * R
    modes = {past: upper(past).mode for past in (-1e-3, -0.5 * band, 0.5 * band, 1.5 * band)}
    assert modes == {-1e-3: "normal", -0.5 * band: "normal", 0.5 * band: "edge", 1.5 * band: "edge"}
    eps = 1e-10
    before, after = upper(-eps), upper(eps)
    assert (before.mode, after.mode) == ("normal", "edge")
    assert abs(before.compression - after.compression) < 1e-12
    assert after.compression == pytest.approx(5e-5, rel=1e-3)


@pytest.mark.slow
@pytest.mark.parametrize("location", ["suspended", "supported"])
def test_standing_wheel_over_the_gap_is_in_equilibrium_and_symmetric(location):
    """A wheel left at rest at mid-gap settles: the supports carry its weight and load, the two
    rails' forces add up to it, and the symmetric joint shares it equally (mirror symmetry)."""
    sc = jointed_table2(gap_mm=6).replace(joint=RailJoint(gap=0.006, location=location))
    res = simulate_joint(standing(sc, sc.joint_centre, 0.4, start="rest", output_every=20))
    f = res.rail_contact_force[-1, 0]
    assert res.support_force[-1].sum() == pytest.approx(W, rel=2e-3)
    assert f.sum() == pytest.approx(W, rel=2e-3)
    assert f[UPPER] == pytest.approx(f[LOWER], rel=1e-4)
    np.testing.assert_allclose(res.rail_contact_force[:, 0].sum(axis=1), res.contact_force[:, 0], rtol=1e-12)


def dense_splice(length: float = 0.5, n_bolts: int = 26) -> RailJoint:
    """g = 0 and a massless bar with the rail's own section, bolted about every 2 cm over 0.5 m
    (an even count keeps every bolt off the joint centre)."""
    offs = tuple(np.linspace(-length / 2 + 0.01, length / 2 - 0.01, n_bolts))
    bar = JointBar(E=206e9, G=77.3e9, area=64.05e-4, second_moment=1960e-8, density=1e-3, length=length, elements=32)
    return RailJoint(gap=0.0, bar=bar, bolts=Bolts(offsets=offs, stiffness=1e11))


@pytest.mark.slow
@pytest.mark.parametrize("speed", [50.0, 150.0])
def test_closed_stiff_joint_reproduces_the_continuous_rail(speed):
    """g -> 0 with a dense splice of the rail's own section: the contact force follows the
    continuous-rail solver. Tolerance: the splice's static stiffness at the joint differs from
    the continuous rail by 3.5 % (bolt forces shear the rail ends), and the κ table splits the
    patch over the closed joint only approximately; so RMS <= 2 % of W over the run, <= 3 % a
    span away from the joint, and no impact: the peak stays within 10 % of the continuous one."""
    sc = jointed_table2(speed_kmh=speed, gap_mm=0).replace(joint=dense_splice())
    rj, rc = simulate_joint(sc), simulate(sc.base)
    d = rj.contact_force[:, 0] - rc.contact_force[:, 0]
    far = np.abs(rj.wheel_x[:, 0] - sc.joint_centre) > sc.base.track.span
    assert np.sqrt(np.mean(d**2)) < 0.02 * W
    assert np.max(np.abs(d[far])) < 0.03 * W
    assert rj.contact_force.max() < 1.10 * rc.contact_force.max()


def test_rails_share_the_load_and_the_wheel_changes_rails_smoothly():
    """Passing the joint the force moves from the upper to the lower rail: first only the upper
    carries, then both (two-point contact), then only the lower; neither force jumps. Bound: the
    P1 ringing after the transfer (about ±15 kN at 2.5 kHz) changes a force by at most
    2π·15 kN·2.5 kHz·Δt ≈ 15 kN per step; a jump from a wrong load vector was 47 kN (0.75 W)."""
    res = simulate_joint(jointed_table2(speed_kmh=100, gap_mm=6))
    f = res.rail_contact_force[:, 0]
    both = (f[:, 0] > 0) & (f[:, 1] > 0)
    first_both, last_both = np.argmax(both), len(both) - 1 - np.argmax(both[::-1])
    assert both.any()
    assert np.all(f[:first_both, 1] == 0) and np.all(f[last_both + 1 :, 0] == 0)
    assert np.max(np.abs(np.diff(f, axis=0))) < 0.3 * W


@pytest.mark.slow
def test_a_step_up_to_the_lower_rail_increases_the_impact():
    """A 1 mm step up at the joint (the lower rail higher) must raise the lower rail's peak force."""
    sc = jointed_table2(speed_kmh=100, gap_mm=6)
    flat = simulate_joint(sc).rail_contact_force[:, 0, LOWER].max()
    step = simulate_joint(sc.replace(joint=RailJoint(gap=0.006, height_mismatch=1e-3)))
    assert step.rail_contact_force[:, 0, LOWER].max() > 1.3 * flat


@pytest.mark.slow
@pytest.mark.parametrize("speed", [50.0, 150.0])
def test_peak_force_on_the_lower_rail_grows_with_the_gap(speed):
    """The paper's conclusion (Section 4): at a fixed speed the peak force on the lower rail grows
    with the gap, and at the largest gap it is the impact just past the lower rail's edge (within
    20 mm of the joint centre), not the joint's slower flexibility response. Margin: the rise from
    3 to 14 mm must exceed 0.05 W (3.1 kN), more than twice what refining (twice the elements per
    span, Δt/2) moves any of these peaks at 50 km/h (1.3 kN). Measured with the computed edge table
    and the Hertz k_c: 6.2 kN at 50 km/h, 33 kN at 150 km/h (README)."""
    peaks, where = [], []
    for g in (3.0, 6.0, 14.0):
        sc = jointed_table2(speed_kmh=speed, gap_mm=g)
        res = simulate_joint(sc)
        f = res.rail_contact_force[:, 0, LOWER]
        peaks.append(f.max())
        where.append(res.wheel_x[np.argmax(f), 0] - sc.joint_centre)
    assert peaks[0] < peaks[1] < peaks[2]
    assert peaks[2] - peaks[0] > 0.05 * W
    assert 0.007 < where[2] < 0.020


@pytest.mark.slow
def test_tie_springs_at_the_bearing_points_close_the_step_between_the_rail_ends():
    """A wheel standing 2 mm before the upper rail's end. With the tie springs where the bar bears
    on the rails (the default: rail ends, bar ends) the two rail ends can differ by no more than
    the two inner springs' compressions plus the bar's shear over the gap, 2W/k + W g/(K G A_bar).
    With the springs at the bolt holes the loaded end is a 60 mm Timoshenko cantilever, and its
    shear alone, W ℓ/(K G A_rail), exceeds that bound (measured: 7 µm against 54 µm)."""
    g = 0.006

    def step(bolts: Bolts) -> float:
        sc = jointed_table2(gap_mm=6).replace(joint=RailJoint(gap=g, bolts=bolts))
        m = TrackModel(sc)
        res = simulate_joint(standing(sc, m.gap_edges[UPPER] - 0.002, 0.4, start="rest", output_every=50))
        i = [int(np.argmin(np.abs(res.x_grid - x))) for x in m.gap_edges]
        return float(res.rail_u[-1, i[UPPER]] - res.rail_u[-1, i[LOWER]])

    bar = JointBar()
    k_tie = Bolts().stiffness
    bound = 2 * W / k_tie + W * g / (bar.shear_coefficient * bar.G * bar.area)
    overhang = 0.065 - g / 2 - 0.002
    assert 0 < step(Bolts()) < bound
    assert step(Bolts(offsets=BOLT_HOLES)) > W * overhang / (0.34 * 77.3e9 * 64.05e-4) > bound


@pytest.mark.slow
def test_deflection_at_the_joint_converges_under_mesh_refinement():
    """A wheel standing 20 mm before the upper rail's end: the rail under it is converged with
    tim7-hat at 3 elements per span (the tie springs are mesh nodes and end the hat segments), and
    tim7 and hermite approach that value from below as the mesh is refined (their error under a
    point load inside an element is O(h))."""
    def u(element: str, n_e: int) -> float:
        sc = jointed_table2(gap_mm=6, elements_per_span=n_e, element=element)
        res = simulate_joint(standing(sc, TrackModel(sc).gap_edges[UPPER] - 0.02, 0.4, start="rest", output_every=100))
        return float(res.rail_u_under_wheel[-1, 0])

    ref = u("tim7-hat", 24)
    assert u("tim7-hat", 3) == pytest.approx(ref, rel=1e-4)
    for element in ("tim7", "hermite"):
        coarse, fine = ref - u(element, 6), ref - u(element, 24)
        assert 0 < fine < 0.6 * coarse


@pytest.mark.slow
def test_contact_cut_by_the_edge_table_is_reported():
    """Contact closes and opens with the geometry, from zero force. With only the two outer tie
    springs the joint sags so far that the lower rail's edge stands above the wheel before the
    table's reach: its force starts at the table's limit s_min, at several times W in one step,
    and the run says so. The default joint gives no such warning."""
    sc = jointed_table2(speed_kmh=50, gap_mm=6)
    assert simulate_joint(sc).extra["warnings"] == []
    sparse = sc.replace(base=sc.base.replace(run=RunControl(end_position=sc.base.run.end_position, output_every=100)))
    assert simulate_joint(sparse).extra["warnings"] == []  # sparse output must not invent a cut
    sag = simulate_joint(sc.replace(joint=RailJoint(gap=0.006, bolts=Bolts(offsets=(-0.195, 0.195)))))
    warning, *rest = sag.extra["warnings"]
    assert "lower rail" in warning and "-45 mm" in warning
    # the sag lifts the lower rail's edge like an undeclared step: 5.5 W exceeds what the declared
    # 6 mm gap can give (solver.analysis.plausibility.peak_force_bound), and the result is judged implausible too
    assert len(rest) <= 1 and all("implausible" in w for w in rest)
    f = sag.rail_contact_force[:, 0, LOWER]
    k = int(np.argmax(f > 0))
    assert sag.wheel_x[k, 0] - (sc.joint_centre + 0.003) == pytest.approx(-0.045, abs=1e-3) and f[k] > 2 * W


def test_edge_table_files(tmp_path):
    csv = tmp_path / "t.csv"
    csv.write_text("# comment\ns_mm,kappa,alpha\n-20,0.5,1.3\n0,0.8,1.4\n10,1,1.5\n")
    toml = tmp_path / "t.toml"
    toml.write_text("s_mm = [-20, 0, 10]\nkappa = [0.5, 0.8, 1.0]\nalpha = [1.3, 1.4, 1.5]\n")
    a, b = EdgeContactTable.from_file(csv), EdgeContactTable.from_file(toml)
    assert a == b
    k, al = a.at(np.array([-0.01, 0.02]))
    np.testing.assert_allclose(k, [0.65, 1.0])
    np.testing.assert_allclose(al, [1.35, 1.5])
    d = EdgeContactTable.default()  # beyond its last point (80 mm onto the rail): Hertz
    assert d.at(np.array([0.1]))[0][0] == 1.0 and d.s_min == pytest.approx(-0.045)


BAD = [
    (lambda: RailJoint(gap=-0.001), "joint.gap"),
    (lambda: RailJoint(gap=0.06), "joint.gap"),
    (lambda: RailJoint(gap=0.03, edge_table=EdgeContactTable((-0.01, 0.01), (1, 1), (1.5, 1.5))), "joint.gap"),
    (lambda: RailJoint(bar=JointBar(length=0.3), bolts=Bolts(offsets=BOLT_HOLES)), "joint.bar.length"),
    (lambda: RailJoint(gap=0.02, bar=JointBar(length=0.02)), "joint.bar.length"),
    (lambda: RailJoint(gap=0.02, bolts=Bolts(offsets=(-0.005, 0.1))), "joint.bolts.offsets"),
    (lambda: EdgeContactTable((0.01, -0.01), (1, 1), (1.5, 1.5)), "joint.edge_table.s"),
    (lambda: EdgeContactTable((-0.01, 0.01), (-0.5, 1), (1.5, 1.5)), "joint.edge_table.kappa"),
    (lambda: EdgeContactTable((-0.01, 0.01), (np.nan, 1), (1.5, 1.5)), "joint.edge_table.kappa"),
    (lambda: EdgeContactTable((-0.01, 0.01), (1, 1), (1.5, 9.0)), "joint.edge_table.alpha"),
    (lambda: RailJoint(location="welded"), "joint.location"),
    (lambda: RailJoint(height_mismatch=0.02), "joint.height_mismatch"),
    (lambda: RailJoint(dip_depth=0.002, dip_length=0.0), "joint.dip_length"),
    (lambda: jointed_table2().replace(joint=RailJoint(location="supported", position=6.3)), "joint.position"),
    (lambda: jointed_table2().replace(base=jointed_table2().base.replace(contact=Contact(law="linear", stiffness=2e9))),
     "contact.law"),
    (lambda: jointed_table2().replace(joint=RailJoint(bar=JointBar(length=13.0))), "joint.bar.length"),
    (lambda: jointed_table2().replace(joint=RailJoint(height_mismatch=0.003)), "joint.height_mismatch"),
    (lambda: jointed_table2().replace(joint=RailJoint(height_mismatch=-0.003)), "joint.height_mismatch"),
    (lambda: RailJoint(dip_depth=0.01, dip_length=0.05), "joint.dip_length"),
    (lambda: jointed_table2().replace(joint=RailJoint(dip_depth=1e-3, dip_length=1e9)), "joint.dip_length"),
    (lambda: Bolts(offsets=(-0.065, -0.065, 0.065)), "joint.bolts.offsets"),
    (lambda: RailJoint(wheel_radius=-1.0, dip_depth=1e-3, dip_length=0.5), "joint.wheel_radius"),
    (lambda: jointed_table2().replace(base=jointed_table2().base.replace(contact=Contact(stiffness=1e8))),
     "contact.stiffness"),
    (lambda: Bolts(stiffness="1e9"), "joint.bolts.stiffness"),
    (lambda: JointBar(length="0.6"), "joint.bar.length"),
    (lambda: EdgeContactTable((-0.01, 0.01), ("a", 1), (1.5, 1.5)), "joint.edge_table.kappa"),
    (lambda: EdgeContactTable.from_csv(""), "joint.edge_table"),
    (lambda: EdgeContactTable.from_csv("s_mm,kappa,alpha\n-20,0.5\n0,1,1.5\n"), "joint.edge_table"),
]


@pytest.mark.parametrize(("make", "name"), BAD, ids=[n for _, n in BAD])
def test_bad_joint_input_names_the_parameter(make, name):
    with pytest.raises(ValueError, match=name.replace(".", r"\.")):
        make()


def test_static_start_needs_the_wheel_away_from_the_joint():
    sc = jointed_table2()
    with pytest.raises(ValueError, match=r"run\.start"):
        simulate_joint(standing(sc, sc.joint_centre, 1e-3))


@pytest.mark.slow
def test_a_dipped_joint_raises_the_force_by_the_wheels_centripetal_demand():
    """A cosine dip of depth D and length ℓ has curvature 2π²D/ℓ² at its bottom; a wheel following
    it at speed c needs m_b c² 2π²D/ℓ² more than its weight there (29 kN at 50 km/h for 1 mm over
    0.3 m). The rail's own deflection absorbs part of it, so assert at least half of that rise."""
    c, depth, length = 50 / 3.6, 1e-3, 0.3
    sc = jointed_table2(speed_kmh=50, gap_mm=6)
    flat = simulate_joint(sc).rail_contact_force[:, 0, LOWER].max()
    dipped = simulate_joint(sc.replace(joint=RailJoint(gap=0.006, dip_depth=depth, dip_length=length)))
    demand = 697.5 * c**2 * 2 * np.pi**2 * depth / length**2
    assert dipped.rail_contact_force[:, 0, LOWER].max() - flat > 0.5 * demand


def test_rest_start_touches_a_raised_rail_without_force():
    """From rest with no lift the wheel just touches the rail surface, raised or not: P(0) = 0."""
    sc = jointed_table2()
    sc = standing(sc, sc.joint_centre - 1.0, 1e-3, start="rest")
    raised = sc.replace(base=sc.base.replace(contact=Contact(irregularity=((0.0, 20.0), (5e-5, 5e-5)))))
    for s in (sc, raised):
        res = simulate_joint(s)
        assert res.contact_force[0, 0] == 0.0 and res.compression[0, 0] == pytest.approx(0.0, abs=1e-15)


@pytest.mark.parametrize("n_e", [3, 12])
def test_edge_test_uses_the_true_end_slope_with_the_hat(n_e):
    """At a free rail end the shear strain vanishes, so the slope u'(E) equals the rotation ψ(E).
    With the wheel's hat on the end segment, u'(E) = N'(E) y + w'(E) Δu must reproduce ψ(E).
    (The tie springs sit at the bolt holes here, so that the end is free.)"""
    sc = jointed_table2(gap_mm=6, elements_per_span=n_e)
    sc = sc.replace(joint=RailJoint(gap=0.006, bolts=Bolts(offsets=BOLT_HOLES)))
    x_e = TrackModel(sc).gap_edges[UPPER]
    st = Stepper(TrackModel(standing(sc, x_e - 0.010, 1e-3)))
    m, part = st.model, st.model.rails[UPPER]
    t_idx, t_val = m.edges[UPPER].slope_row
    e, xi = part.mesh.locate(np.array([x_e]))
    phi = part.mesh.element.rotation_shape(xi, float(part.mesh.element_length[e[0]]))[0][0]
    psi = phi @ st.y[part.mesh.elem_dofs[e[0], part.mesh.element.psi_slice]]
    slope = st.edge_slope(UPPER)
    assert slope == pytest.approx(psi, rel=1e-10)
    assert abs(t_val @ st.y[t_idx] - psi) > 0.1 * abs(psi)  # without the hat term it is 19 % off


def _undamped_drop(x_of_model, steps: int = 320, joint: RailJoint | None = None, lift: float = 2e-5):
    """A standing wheel released ``lift`` above the rail at x, every dashpot off: (largest energy
    drift, the kinds of its contacts, how many steps changed a kind, and per rail the steps in which
    that rail's channel lost or regained its force)."""
    from solver import Track

    sc = jointed_table2(gap_mm=6)
    if joint is not None:
        sc = sc.replace(joint=joint)
    t = sc.base.track
    track = Track(n_sleepers=t.n_sleepers, span=t.span, overhang=t.overhang, pad_stiffness=t.pad_stiffness,
                  pad_damping=0.0, sleeper_mass=t.sleeper_mass, support_stiffness=t.support_stiffness,
                  support_damping=0.0)
    x = x_of_model(TrackModel(sc))
    sc = sc.replace(base=sc.base.replace(track=track, wheels=Wheels(positions=(x,), speed=0.0, initial_lift=lift),
                                          run=RunControl(duration=steps / 16000, end_position=None, start="rest")))
    st = Stepper(TrackModel(sc))
    e0, drift, kinds, loaded = st.energy(), 0.0, [], []
    for _ in range(steps):
        s = st.step()
        drift = max(drift, abs(st.energy() - e0))
        kinds.append(s.modes[0])
        loaded.append(s.rail_force[0] > 0.0)
    events = np.sum(np.diff(np.array(loaded), axis=0), axis=0)
    return drift, set(kinds), sum(a != b for a, b in itertools.pairwise(kinds)), events


DROPS = {  # where (the wheel centre), the joint, the lift, the steps
    "on the rail": (lambda m: m.gap_edges[UPPER] - 0.002, None, 2e-5, 320),
    "over the gap": (lambda m: m.centre, None, 2e-5, 320),
    # the end tilts by 0.5-1.2 mrad under the wheel: the old a·v test switched plane <-> edge here
    "just past the edge": (lambda m: m.gap_edges[UPPER] + 0.0005, None, 2e-5, 320),
    "past the edge, tie springs at the bolt holes": (lambda m: m.gap_edges[UPPER] + 0.0005, RailJoint(
        gap=0.006, bolts=Bolts(offsets=BOLT_HOLES)), 2e-5, 320),
    "past the edge, bouncing": (lambda m: m.gap_edges[UPPER] + 0.0005, None, 2e-4, 640),
}


@pytest.mark.parametrize("where", list(DROPS))
def test_joint_conserves_energy_through_its_contacts(where):
    """Undamped, standing wheel dropped 20 µm (0.2 mm: it bounces, each rail's edge contact is lost
    and regained): through landing, edge contacts on one or both rails and contact lost and
    regained, the discrete energy is conserved to 1e-9 of the scale W · lift (1.3 J at 20 µm). A
    standing wheel's contacts never change kind (their kind follows the wheel's position), so the
    contact potential is one function of the state. Before, the kind followed the end's slope: just
    past the edge it switched plane <-> edge twice, and the energy jumped by 1.4 % of the scale at
    each switch (the plane's vertical compression differed from the edge's R − |v| by Rθ²/2 there,
    docs/model.md §8)."""
    pick, joint, lift, steps = DROPS[where]
    drift, modes, switches, events = _undamped_drop(pick, steps, joint, lift)
    assert drift < 1e-9 * W * lift
    assert switches == 0 and len(modes) == 1
    assert np.all(events >= 1)  # every channel carried load
    if lift > 1e-4:
        assert np.all(events >= 3)  # landed, lost and regained on both rails


@pytest.mark.parametrize("element", ["tim7-hat", "tim7"])
def test_moving_wheel_energy_balance_across_the_joint(element: str):
    """A moving load is not conservative: the contact geometry (hats, surface, edge offset, law)
    moves with the wheel. The discrete balance, undamped, a wheel at 50 km/h over the 6 mm joint
    (normal → edge on the upper rail, the edge → normal on the lower, two-point contact, the upper
    contact lost): within each step the energy with that step's geometry and law changes by exactly
    the work of the geometry's motion, Σ P̄ (h' − g(δ_old)) (h' the step's affine compression of the
    start state, g(δ_old) the last step's compression in it; docs/model.md §8, "Energy"), to 1e-9 of
    W·20 µm; between steps the hats' transfer (an orthogonal projection) never adds energy, and the
    rest is the law's motion Σ (Φ(δ; κ', α') − Φ(δ; κ, α)). Without a hat (``tim7``) the load T sits at the
    step's middle and the observation O at its end (docs/model.md §7), and the balance gains the moving
    load's work Σ P̄ (T − O)ᵀΔy; with the inertial hat (``tim7-hat``), whose amplitude η (a DOF of the
    middle's basis) is seen at the end with the weight w = w_{M−½}(x_M), Σ P̄ [(T − O)ᵀΔy + (1 − w)(C qᵀΔy + Δη)]."""
    from solver.step import kernel as K
    from solver.step.channels import candidates, kinematic_compression, rail_deflection
    from solver.step.contact import edge_kinematic
    from solver.step.contact import energy as phi

    sc = jointed_table2(speed_kmh=50.0, gap_mm=6.0)
    b, xj = sc.base, sc.joint_centre
    sc = sc.replace(base=b.replace(track=dataclasses.replace(b.track, pad_damping=0.0, support_damping=0.0),
                                   wheels=dataclasses.replace(b.wheels, positions=(xj - 0.06,)),
                                   run=RunControl(end_position=xj + 0.06),
                                   discretisation=dataclasses.replace(b.discretisation, element=element)))
    st = Stepper(TrackModel(sc))
    m, tr, ch, s, scr = st.model, st.track, st.ch, st.st, st._loop.scratch
    worst, transfers, kinds, prev = 0.0, [], [], None
    e_end = st.energy(step_law=True)
    for step in range(1, sc.base.n_steps + 1):
        K.begin_step(tr, candidates(m, np.array([step])), ch, s, 0, scr)  # what the step does first (idempotent)
        e_start = st.energy(step_law=True)
        if prev is not None:
            law = sum(phi(tr.law, ch.coef[c], ch.alpha[c], ch.delta[c] if np.isfinite(ch.delta[c])
                          else kinematic_compression(tr, ch, s, c)) for c in np.nonzero(ch.active)[0])
            law -= sum(phi(tr.law, prev[1][c], prev[2][c], prev[3][c]) for c in np.nonzero(prev[0])[0])
            transfers.append(e_start - e_end - law)
        start = {int(c): (s.u[c // tr.n_rails] - rail_deflection(tr, ch, s, c) + ch.offset[c], ch.delta[c], ch.dx2[c])
                 for c in np.nonzero(ch.active)[0]}
        y_start, eta_start = s.y.copy(), ch.eta.copy()
        st.step()
        e_end = st.energy(step_law=True)
        work = 0.0
        for a in range(len(start)):
            c = int(scr.act[a])
            h_start, d_old, dx2 = start[c]
            h_old = edge_kinematic(tr.radius, dx2, d_old)[0] if np.isfinite(d_old) else h_start  # (new: δ_old = δ')
            dofs = tr.seg_dofs[ch.seg[c], : tr.seg_size[ch.seg[c]]]
            moved = (ch.t_local[c, : len(dofs)] - ch.t_obs[c, : len(dofs)]) @ (s.y[dofs] - y_start[dofs])
            if ch.hat_mass[c] > 0.0:
                dq = ch.q_local[c, : len(dofs)] @ (s.y[dofs] - y_start[dofs])
                moved += (1.0 - ch.obs_weight[c]) * (ch.compliance[c] * dq + ch.eta[c] - eta_start[c])
            work += scr.pbar[a] * (h_start - h_old + moved)
        assert np.isfinite(e_start) and np.isfinite(e_end)
        worst = max(worst, abs(e_end - e_start - work))
        kinds.append(st.state.modes[0])
        prev = (ch.active.copy(), ch.coef.copy(), ch.alpha.copy(), ch.delta.copy())
    assert worst < 1e-9 * W * 2e-5
    assert max(transfers) < 1e-12 * W * 2e-5
    assert min(transfers) < -1e-3 * W * 2e-5 or element == "tim7"  # the hats' transfer happened (none without)
    assert {("normal", "edge"), ("edge", "edge"), ("edge", "normal")} <= set(kinds)
    assert any("" in k for k in kinds[len(kinds) // 2:])  # the upper rail's channel ended
