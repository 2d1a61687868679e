"""Element-level oracles for TIM7 and the Hermite (Thomas & Abbas type) element.

Every expected value here comes from closed-form mechanics stated in the docstrings
(docs/model.md §2–3, §5), never from the solver's own output. Notation: u deflection (down
positive), θ = u', ψ cross-section rotation, γ = u' − ψ shear strain, EI bending stiffness,
GAK = K G A shear stiffness, r = sqrt(I/A) radius of gyration, slenderness L/r.
"""

from __future__ import annotations

import numpy as np
import pytest

from solver.model.assembly import assemble_rail
from solver.model.elements import HermiteElement, Tim7Element, element_matrices
from solver.model.mesh import build_mesh
from solver.model.params import RailSection, Track

RAIL = RailSection()
R_GYR = np.sqrt(RAIL.second_moment / RAIL.area)  # 0.0553 m for the JIS 50 kg N defaults
ELEMENTS = {"tim7": Tim7Element(), "hermite": HermiteElement()}


# ---------------------------------------------------------------------------------------------
# reference shape functions, typed in from docs/model.md §3 (independent of solver/model/elements)
# ---------------------------------------------------------------------------------------------


def ref_hermite(x: np.ndarray, L: float) -> np.ndarray:
    """docs/model.md §3: N1 = (2x+L)(x−L)²/L³, N2 = x(L−x)²/L², N3 = x²(3L−2x)/L³, N4 = x²(x−L)/L²."""
    return np.stack(
        [
            (2 * x + L) * (x - L) ** 2 / L**3,
            x * (L - x) ** 2 / L**2,
            x**2 * (3 * L - 2 * x) / L**3,
            x**2 * (x - L) / L**2,
        ],
        axis=-1,
    )


def ref_lagrange2(x: np.ndarray, L: float) -> np.ndarray:
    """docs/model.md §3: φ1 = (2x−L)(x−L)/L², φ2 = 4x(L−x)/L², φ3 = x(2x−L)/L²."""
    return np.stack([(2 * x - L) * (x - L) / L**2, 4 * x * (L - x) / L**2, x * (2 * x - L) / L**2], axis=-1)


def ref_rotation(name: str, x: np.ndarray, L: float) -> np.ndarray:
    return ref_lagrange2(x, L) if name == "tim7" else ref_hermite(x, L)


def rigid_translation(name: str) -> np.ndarray:
    """u = 1, θ = 0, ψ = 0 in the element's local DOF order."""
    if name == "tim7":  # [u1, θ1, u3, θ3, ψ1, ψ2, ψ3]
        return np.array([1.0, 0, 1, 0, 0, 0, 0])
    return np.array([1.0, 0, 1, 0, 0, 0, 0, 0])  # [u1, u1', u3, u3', ψ1, ψ1', ψ3, ψ3']


def rigid_rotation(name: str, h: float) -> np.ndarray:
    """u = x, θ = 1, ψ = 1 (γ = u' − ψ = 0, ψ' = 0) in the element's local DOF order."""
    if name == "tim7":
        return np.array([0.0, 1, h, 1, 1, 1, 1])
    return np.array([0.0, 1, h, 1, 1, 0, 1, 0])


def matrices(name: str, h: float, rail: RailSection = RAIL) -> tuple[np.ndarray, np.ndarray]:
    return element_matrices(ELEMENTS[name], h, rail.EI, rail.GAK, rail.rhoA, rail.rhoI)


# ---------------------------------------------------------------------------------------------
# shape functions
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["tim7", "hermite"])
@pytest.mark.parametrize("h", [0.058, 0.58, 3.0])
def test_shape_functions_match_model_md_formulas(name, h):
    """N and φ equal the docs/model.md §3 polynomials at arbitrary points of [0, h]."""
    el = ELEMENTS[name]
    x = np.linspace(0.0, h, 37)
    n, _ = el.deflection_shape(x, h)
    phi, _ = el.rotation_shape(x, h)
    np.testing.assert_allclose(n, ref_hermite(x, h), atol=1e-14 * max(1.0, h))
    np.testing.assert_allclose(phi, ref_rotation(name, x, h), atol=1e-14 * max(1.0, h))


@pytest.mark.parametrize("name", ["tim7", "hermite"])
def test_shape_functions_are_the_identity_at_their_dofs(name):
    """Kronecker property: the deflection DOFs are (u(0), u'(0), u(h), u'(h)); the rotation DOFs are
    (ψ(0), ψ(h/2), ψ(h)) for TIM7 and (ψ(0), ψ'(0), ψ(h), ψ'(h)) for Hermite. Evaluating the value /
    derivative functionals on the shape functions must give the identity matrix."""
    el = ELEMENTS[name]
    h = 0.37
    ends = np.array([0.0, h])
    n, dn = el.deflection_shape(ends, h)
    # rows: functionals u(0), u'(0), u(h), u'(h); columns: shape functions
    np.testing.assert_allclose(np.array([n[0], dn[0], n[1], dn[1]]), np.eye(4), atol=1e-13)
    if name == "tim7":
        phi, _ = el.rotation_shape(np.array([0.0, h / 2, h]), h)
        np.testing.assert_allclose(phi, np.eye(3), atol=1e-13)
    else:
        phi, dphi = el.rotation_shape(ends, h)
        np.testing.assert_allclose(np.array([phi[0], dphi[0], phi[1], dphi[1]]), np.eye(4), atol=1e-13)


@pytest.mark.parametrize("name", ["tim7", "hermite"])
def test_shape_function_derivatives_match_finite_differences(name):
    """N' and φ' equal central differences (N(x+ε) − N(x−ε))/2ε; for cubics the central difference
    error is ε²/6 · N''' (N''' = const ~ 12/h³ · h), i.e. ~1e-12 relative at ε = 1e-6 h, so 1e-7 is safe."""
    el = ELEMENTS[name]
    h = 0.58
    x = np.linspace(0.01 * h, 0.99 * h, 23)
    eps = 1e-6 * h
    dn = el.deflection_shape(x, h)[1]
    dphi = el.rotation_shape(x, h)[1]
    fd_n = (el.deflection_shape(x + eps, h)[0] - el.deflection_shape(x - eps, h)[0]) / (2 * eps)
    fd_phi = (el.rotation_shape(x + eps, h)[0] - el.rotation_shape(x - eps, h)[0]) / (2 * eps)
    np.testing.assert_allclose(dn, fd_n, atol=1e-7 * np.abs(dn).max())
    np.testing.assert_allclose(dphi, fd_phi, atol=1e-7 * np.abs(dphi).max())


@pytest.mark.parametrize("name", ["tim7", "hermite"])
def test_shape_functions_reproduce_polynomials(name):
    """Completeness: the deflection space holds every cubic (u = a + bx + cx² + dx³ with DOFs u, u' at the
    ends), TIM7's rotation space every quadratic, Hermite's every cubic."""
    el = ELEMENTS[name]
    h = 0.7
    x = np.linspace(0, h, 19)
    c = np.array([0.3, -1.2, 2.5, -0.8])
    f = lambda s: c[0] + c[1] * s + c[2] * s**2 + c[3] * s**3  # noqa: E731
    df = lambda s: c[1] + 2 * c[2] * s + 3 * c[3] * s**2  # noqa: E731
    dofs = np.array([f(0), df(0), f(h), df(h)])
    n, dn = el.deflection_shape(x, h)
    np.testing.assert_allclose(n @ dofs, f(x), atol=1e-13)
    np.testing.assert_allclose(dn @ dofs, df(x), atol=1e-12)
    phi, dphi = el.rotation_shape(x, h)
    if name == "tim7":
        g = lambda s: 0.4 - 2.0 * s + 1.5 * s**2  # noqa: E731
        dg = lambda s: -2.0 + 3.0 * s  # noqa: E731
        pdofs = np.array([g(0), g(h / 2), g(h)])
    else:
        g, dg = f, df
        pdofs = dofs
    np.testing.assert_allclose(phi @ pdofs, g(x), atol=1e-13)
    np.testing.assert_allclose(dphi @ pdofs, dg(x), atol=1e-12)


@pytest.mark.parametrize("name", ["tim7", "hermite"])
def test_shear_strain_integral_matches_dense_quadrature(name):
    """∫_lo^hi (u' − ψ) dx per DOF, against a 4000-cell composite midpoint rule on the docs/model.md §3 polynomials
    (midpoint error h_cell²/24 · max|B''| ~ 1e-8 relative)."""
    el = ELEMENTS[name]
    h = 0.29
    for lo, hi in [(0.0, h), (0.0, 0.3 * h), (0.3 * h, h), (0.1 * h, 0.75 * h)]:
        edges = np.linspace(lo, hi, 4001)
        xm = 0.5 * (edges[1:] + edges[:-1])
        dx = np.diff(edges)
        eps = 1e-7
        dn = (ref_hermite(xm + eps, h) - ref_hermite(xm - eps, h)) / (2 * eps)
        b = np.concatenate([dn, -ref_rotation(name, xm, h)], axis=1)
        expected = dx @ b
        np.testing.assert_allclose(el.shear_strain_integral(lo, hi, h), expected, atol=1e-7 * h)


# ---------------------------------------------------------------------------------------------
# element matrices: rigid-body motions, mass, symmetry
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["tim7", "hermite"])
@pytest.mark.parametrize("h", [0.01, 0.145, 0.58, 5.0])
def test_rigid_body_motions_have_zero_strain_energy(name, h):
    """Translation (u = 1) and rotation (u = x, θ = 1, ψ = 1) have ψ' = 0 and γ = u' − ψ = 0, so the strain
    energy ½ qᵀ K q = ½∫EIψ'² + ½∫GAK γ² vanishes; K q = 0 exactly for both. And these are the only zero-energy
    modes: K has rank n_dof − 2 (no spurious mechanism)."""
    k, _ = matrices(name, h)
    scale = np.abs(k).max()
    for q in (rigid_translation(name), rigid_rotation(name, h)):
        assert abs(q @ k @ q) <= 1e-12 * scale * (q @ q)
        np.testing.assert_allclose(k @ q, 0.0, atol=1e-12 * scale * np.linalg.norm(q))
    ev = np.linalg.eigvalsh(k)
    assert np.sum(np.abs(ev) < 1e-10 * ev.max()) == 2
    assert ev.min() > -1e-10 * ev.max()


@pytest.mark.parametrize("name", ["tim7", "hermite"])
def test_element_matrices_symmetric_and_mass_exact_for_rigid_motions(name):
    """M, K symmetric; M positive definite. Kinetic-energy identities for rigid motions of an element of
    length h (u = 1: qᵀMq = ρA h; u = x, ψ = 1: qᵀMq = ρA h³/3 + ρI h)."""
    h = 0.4
    k, m = matrices(name, h)
    np.testing.assert_allclose(k, k.T, rtol=0, atol=1e-12 * np.abs(k).max())
    np.testing.assert_allclose(m, m.T, rtol=0, atol=1e-14 * np.abs(m).max())
    assert np.linalg.eigvalsh(m).min() > 0
    t = rigid_translation(name)
    r = rigid_rotation(name, h)
    assert t @ m @ t == pytest.approx(RAIL.rhoA * h, rel=1e-13)
    assert r @ m @ r == pytest.approx(RAIL.rhoA * h**3 / 3 + RAIL.rhoI * h, rel=1e-13)


# ---------------------------------------------------------------------------------------------
# cantilever with a tip load, one element
# ---------------------------------------------------------------------------------------------


def cantilever_one_element(name: str, L: float, P: float, rail: RailSection = RAIL) -> np.ndarray:
    """Clamp at x = 0 (u1 = 0, ψ1 = 0; the slope θ1 = u'(0) = γ(0) stays free: a Timoshenko clamp fixes the
    cross-section, not the centre-line slope), tip load P on u3. Returns the local DOF vector."""
    el = ELEMENTS[name]
    k, _ = element_matrices(el, L, rail.EI, rail.GAK, rail.rhoA, rail.rhoI)
    fixed = [0, 4]  # u1 and ψ1 in both DOF orders
    free = [i for i in range(el.n_dof) if i not in fixed]
    f = np.zeros(el.n_dof)
    f[2] = P
    q = np.zeros(el.n_dof)
    q[free] = np.linalg.solve(k[np.ix_(free, free)], f[free])
    return q


@pytest.mark.parametrize("name", ["tim7", "hermite"])
@pytest.mark.parametrize("slenderness", [1.0, 3.0, 10.0, 100.0])
def test_cantilever_tip_load_one_element_is_exact(name, slenderness):
    """Timoshenko cantilever, clamp at 0, tip load P (shear force V = P, moment M = P(L − x)):
    EIψ' = P(L − x) → ψ = P(Lx − x²/2)/EI;  γ = V/GAK = P/GAK;  u = ∫(ψ + γ) = P(Lx²/2 − x³/6)/EI + Px/GAK.
    Tip: u(L) = PL³/(3EI) + PL/(GAK), ψ(L) = PL²/(2EI), θ(L) = PL²/(2EI) + P/GAK.
    u is cubic and ψ quadratic, so one TIM7 element (cubic u, quadratic ψ) and one Hermite element (cubic u and
    ψ) contain the exact solution and Galerkin must return it to round-off, for any slenderness L/r."""
    L = slenderness * R_GYR
    P = 1e5
    q = cantilever_one_element(name, L, P)
    EI, GAK = RAIL.EI, RAIL.GAK
    u_tip = P * L**3 / (3 * EI) + P * L / GAK
    psi_tip = P * L**2 / (2 * EI)
    assert q[2] == pytest.approx(u_tip, rel=1e-10)
    assert q[3] == pytest.approx(psi_tip + P / GAK, rel=1e-10)  # slope θ(L) = ψ(L) + γ
    assert q[1] == pytest.approx(P / GAK, rel=1e-10)  # slope at the clamp = shear strain
    assert q[6] == pytest.approx(psi_tip, rel=1e-10)  # ψ3 is local DOF 6 in both orders


@pytest.mark.parametrize("name", ["tim7", "hermite"])
@pytest.mark.parametrize("slenderness", [1e3, 3e3, 1e4])
def test_cantilever_no_shear_locking_thin_limit(name, slenderness):
    """Thin limit (L/r = 1e3–1e4, L = 55–553 m with the rail section): the Timoshenko tip deflection tends to
    the Euler–Bernoulli value PL³/(3EI), the relative shear part being 3EI/(GAK L²) = 3 (E/KG)(r/L)² ≤ 2.4e-5.
    A locking element would return a deflection far below PL³/(3EI) (→ 0 as L/r grows). One element must
    give EB to within the shear part plus round-off (condition number of K grows like (L/r)², ~1e12 at 1e4)."""
    L = slenderness * R_GYR
    P = 1e3
    q = cantilever_one_element(name, L, P)
    eb = P * L**3 / (3 * RAIL.EI)
    shear_part = 3 * RAIL.EI / (RAIL.GAK * L**2)
    assert q[2] / eb - 1 == pytest.approx(shear_part, abs=1e-7)
    assert abs(q[2] / eb - 1) < 3e-5


def ss_uniform_midspan(name: str, L: float, n_e: int, q0: float = 1.0) -> float:
    """Simply supported beam (u = 0 at both ends, ψ and θ free) with the consistent uniform load vector."""
    track = Track(n_sleepers=2, span=L, overhang=0.0, support_stiffness=np.inf)
    mesh = build_mesh(track, name, n_e)
    k = assemble_rail(mesh, RAIL)[0].toarray()
    el = mesh.element
    f = np.zeros(mesh.n_dof)
    xg, wg = np.polynomial.legendre.leggauss(6)
    xg, wg = 0.5 * (xg + 1), 0.5 * wg
    for e in range(mesh.n_elements):
        h = mesh.element_length[e]
        np.add.at(f, mesh.elem_dofs[e, el.u_slice], q0 * h * (wg @ ref_hermite(h * xg, h)))
    free = np.setdiff1d(np.arange(mesh.n_dof), mesh.u_dof[mesh.sleeper_node])
    U = np.zeros(mesh.n_dof)
    U[free] = np.linalg.solve(k[np.ix_(free, free)], f[free])
    e, xi = mesh.locate(np.array([L / 2]))
    return float(ref_hermite(xi, mesh.element_length[e[0]])[0] @ U[mesh.elem_dofs[e[0], el.u_slice]])


@pytest.mark.parametrize("name", ["tim7", "hermite"])
@pytest.mark.parametrize("slenderness", [1e3, 1e4])
def test_simply_supported_uniform_load_no_locking(name, slenderness):
    """SS beam, uniform load q0: u(L/2) = 5 q0 L⁴/(384 EI) + q0 L²/(8 GAK) (EB part + shear part ∫γ, γ = V/GAK,
    V = q0(L/2 − x)). Thin limit L/r = 1e3, 1e4.
    • one element: θ(0) = −θ(L) = q0L³/(24EI) exactly (the nodal slopes of an EB Hermite element are exact),
      and u(L/2) is the Hermite interpolant N2(L/2)θ(0) + N4(L/2)θ(L) = (L/8)(2 q0L³/24EI) = q0L⁴/(96EI):
      ratio 384/(5·96) = 0.8, NOT → 0 (a locking element would give → 0);
    • 2 and 4 elements: within 1e-3 of the closed form (TIM7 nodal values are in fact exact)."""
    L = slenderness * R_GYR
    exact = 5 * L**4 / (384 * RAIL.EI) + L**2 / (8 * RAIL.GAK)
    assert ss_uniform_midspan(name, L, 1) / exact == pytest.approx(0.8, abs=1e-3)
    for n_e in (2, 4):
        assert ss_uniform_midspan(name, L, n_e) / exact == pytest.approx(1.0, abs=1e-3)


def test_tim7_uniform_load_midspan_nodal_value_exact():
    """Measured superconvergence, checked at a thick and a thin beam: with ≥ 2 TIM7 elements the mid-span
    node deflection equals the closed form 5q0L⁴/(384EI) + q0L²/(8GAK) to ~1e-11."""
    for slenderness in (3.0, 10.0, 100.0):
        L = slenderness * R_GYR
        exact = 5 * L**4 / (384 * RAIL.EI) + L**2 / (8 * RAIL.GAK)
        for n_e in (2, 4):
            assert ss_uniform_midspan("tim7", L, n_e) == pytest.approx(exact, rel=1e-9)


# ---------------------------------------------------------------------------------------------
# assembled free rail: rigid modes survive assembly with double slope nodes
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["tim7", "hermite"])
@pytest.mark.parametrize("n_e", [1, 3])
def test_assembled_free_rail_has_exactly_two_rigid_modes(name, n_e):
    """A free 4-sleeper rail with overhangs (TIM7: double θ at the two interior sleeper nodes). A kink of u at a
    double node with ψ continuous costs shear energy, so the doubling adds no mechanism: the assembled rail
    stiffness has exactly two zero eigenvalues (translation and rotation), whose vectors are u = 1 and
    (u = x, θ = 1, ψ = 1). Mass identity: translation → ρA × rail length. (Rigid sleepers: no sleeper DOFs.)"""
    track = Track(n_sleepers=4, span=0.58, overhang=0.29, support_stiffness=np.inf)
    mesh = build_mesh(track, name, n_e)
    k, m = (a.toarray() for a in assemble_rail(mesh, RAIL))
    ev = np.linalg.eigvalsh(k)
    assert np.sum(np.abs(ev) < 1e-9 * ev.max()) == 2
    # translation / rotation vectors built from the per-element local vectors
    t = np.zeros(mesh.n_dof)
    r = np.zeros(mesh.n_dof)
    for e in range(mesh.n_elements):
        x0, h = mesh.node_x[e], mesh.element_length[e]
        t[mesh.elem_dofs[e]] = rigid_translation(name)
        loc = rigid_rotation(name, h)
        loc[0] += x0
        loc[2] += x0
        r[mesh.elem_dofs[e]] = loc
    scale = np.abs(k).max()
    np.testing.assert_allclose(k @ t, 0, atol=1e-10 * scale)
    np.testing.assert_allclose(k @ r, 0, atol=1e-10 * scale * track.length)
    # 1e-10, not 1e-13: assemble_rail groups elements by length rounded to 1e-12 m (relative ~3e-12 here)
    assert t @ m @ t == pytest.approx(RAIL.rhoA * track.length, rel=1e-10)


def test_count_at_most_and_below_are_numpys_searchsorted_on_the_right_and_left():
    """The mesh's bisections (``mesh.count_at_most``, in the step loop's element and segment lookups;
    ``mesh.count_below``, in the recorded profile's hats) against numpy's ``searchsorted`` on the right and
    on the left: ties (a node on a sleeper), both ends and beyond them."""
    from solver.model.mesh import count_at_most, count_below

    rng = np.random.default_rng(7)
    for n in (1, 2, 5, 64):
        a = np.sort(np.round(rng.uniform(0.0, 3.0, n), 1))  # rounded: repeated values
        probes = np.concatenate([a, a - 1e-9, a + 1e-9, [-1.0, 0.0, 3.0, 4.0], rng.uniform(-0.5, 3.5, 50)])
        want = np.searchsorted(a, probes, side="right")
        assert [count_at_most(a, float(x)) for x in probes] == want.tolist()
        assert [count_at_most.py_func(a, float(x)) for x in probes] == want.tolist()
        want = np.searchsorted(a, probes, side="left")
        assert [count_below(a, float(x)) for x in probes] == want.tolist()
        assert [count_below.py_func(a, float(x)) for x in probes] == want.tolist()
