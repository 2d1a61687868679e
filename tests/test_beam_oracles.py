"""Beam-level oracles: simply supported Timoshenko beam eigenfrequencies and a static point load inside
an element (tim7-hat vs tim7 vs hermite), plus the moving-hat coupling terms.

Expected values come from closed-form Timoshenko / Euler–Bernoulli mechanics derived in the docstrings
(docs/model.md §2–5), never from the solver's own output. Conventions: u down positive, ψ cross-section
rotation, γ = u' − ψ, shear force V = GAK γ, the load P acts downwards (in +u).

A simply supported beam is ``Track(n_sleepers=2, span=L, overhang=0, support_stiffness=inf)`` (one span,
no sleeper DOFs) with u = 0 imposed at the two sleeper nodes; ψ and θ stay free (zero moment EIψ' = 0 is
natural).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import pytest
import scipy.linalg as sla

from solver.model.assembly import assemble_rail
from solver.model.mesh import RailMesh, build_mesh
from solver.model.params import RailSection, Track
from solver.step.hat import HatBuilder, PointLoad

RAIL = RailSection()
SPAN = 0.58  # m, the sleeper spacing of Koro et al. Table 2


def ss_beam(element: str, n_e: int, L: float) -> tuple[RailMesh, np.ndarray, np.ndarray, np.ndarray]:
    """Mesh, dense K and M of the free rail, and the free DOFs of the simply supported beam."""
    track = Track(n_sleepers=2, span=L, overhang=0.0, support_stiffness=np.inf)
    mesh = build_mesh(track, element, n_e)
    k, m = (a.toarray() for a in assemble_rail(mesh, RAIL))
    free = np.setdiff1d(np.arange(mesh.n_dof), mesh.u_dof[mesh.sleeper_node])
    return mesh, k, m, free


# =============================================================================================
# 1. Eigenfrequencies
# =============================================================================================


def timoshenko_ss_omega2(k: float, rail: RailSection = RAIL) -> tuple[float, float]:
    """Both roots ω² of the simply supported Timoshenko beam for wavenumber k = nπ/L.

    Strong form of docs/model.md §2 (no load): GAK(u'' − ψ') = ρA ü,  EIψ'' + GAK(u' − ψ) = ρI ψ̈.
    u = U sin kx, ψ = Ψ cos kx satisfy u = 0 and EIψ' = 0 at x = 0, L; substituting, with λ = ω²:
        (GAK k² − ρA λ) U − GAK k Ψ = 0
        −GAK k U + (EI k² + GAK − ρI λ) Ψ = 0
    det = 0:  ρAρI λ² − (ρA EI k² + ρA GAK + ρI GAK k²) λ + EI GAK k⁴ = 0.
    Returns (lower, upper) root. The lower root is the flexural branch, the upper the shear branch. The lower
    root is computed as c/(a·upper) (product of the roots), avoiding the cancellation in −b − √(b² − 4ac) for
    small k."""
    a = rail.rhoA * rail.rhoI
    b = -(rail.rhoA * rail.EI * k**2 + rail.rhoA * rail.GAK + rail.rhoI * rail.GAK * k**2)
    c = rail.EI * rail.GAK * k**4
    d = np.sqrt(b * b - 4 * a * c)
    upper = (-b + d) / (2 * a)
    return c / (a * upper), upper


def mode_amplitude_ratio(k: float, lam: float, rail: RailSection = RAIL) -> float:
    """Ψ/U from the first row of the 2×2 system: Ψ/U = (GAK k² − ρA λ)/(GAK k)."""
    return (rail.GAK * k**2 - rail.rhoA * lam) / (rail.GAK * k)


def analytic_mode_vector(mesh: RailMesh, k: float, ratio: float) -> np.ndarray:
    """Nodal DOFs of u = sin kx, ψ = ratio·cos kx (θ = u', Hermite ψ' = −ratio·k sin kx; TIM7 ψ_mid)."""
    v = np.zeros(mesh.n_dof)
    for e in range(mesh.n_elements):
        x0, h = mesh.node_x[e], mesh.element_length[e]
        x1 = x0 + h
        u = [np.sin(k * x0), k * np.cos(k * x0), np.sin(k * x1), k * np.cos(k * x1)]
        if mesh.element.name == "tim7":
            psi = [ratio * np.cos(k * x) for x in (x0, x0 + h / 2, x1)]
        else:
            psi = [
                ratio * np.cos(k * x0),
                -ratio * k * np.sin(k * x0),
                ratio * np.cos(k * x1),
                -ratio * k * np.sin(k * x1),
            ]
        v[mesh.elem_dofs[e]] = u + psi
    return v


def test_frequency_equation_self_checks():
    """The oracle itself: both roots make the 2×2 determinant vanish, and for kr → 0 (r = √(I/A)) the lower root
    tends to the Euler–Bernoulli ω² = k⁴EI/ρA with the classical first-order correction
    ω_T/ω_EB ≈ 1 − (kr)²(1 + E/(KG))/2 (rotary inertia + shear)."""
    r = np.sqrt(RAIL.second_moment / RAIL.area)
    for k in (0.1, 1.0, 10.0, 50.0):
        for lam in timoshenko_ss_omega2(k):
            m = np.array(
                [
                    [RAIL.GAK * k**2 - RAIL.rhoA * lam, -RAIL.GAK * k],
                    [-RAIL.GAK * k, RAIL.EI * k**2 + RAIL.GAK - RAIL.rhoI * lam],
                ]
            )
            assert abs(np.linalg.det(m)) < 1e-9 * np.abs(m).max() ** 2
    for k in (0.01, 0.03):
        lo, _ = timoshenko_ss_omega2(k)
        ratio = np.sqrt(lo / (k**4 * RAIL.EI / RAIL.rhoA))
        approx = 1 - (k * r) ** 2 * (1 + RAIL.E / (RAIL.shear_coefficient * RAIL.G)) / 2
        assert ratio == pytest.approx(approx, abs=10 * (k * r) ** 4 * 100)


def fe_modes(element: str, n_e: int, L: float):
    mesh, k, m, free = ss_beam(element, n_e, L)
    kr, mr = k[np.ix_(free, free)], m[np.ix_(free, free)]
    w2, vecs = sla.eigh(kr, mr)
    return mesh, free, mr, w2, vecs


# mesh choices: 0.58 m (one sleeper span, Timoshenko effects large: ω_T/ω_EB = 0.75 … 0.23 for modes 1–5) with
# 8 elements; 2.9 m (five spans, ω_T/ω_EB = 0.985 … 0.75) with 10 elements.
EIGEN_CASES = [(SPAN, 8), (5 * SPAN, 10)]


@pytest.mark.parametrize("element", ["tim7", "hermite"])
@pytest.mark.parametrize(("L", "n_e"), EIGEN_CASES)
def test_ss_timoshenko_first_five_flexural_modes(element, L, n_e):
    """First 5 flexural modes (lower root, n = 1..5) of the FE model within 0.5 % of the frequency equation.
    Each analytic mode (u = sin kx, ψ = (Ψ/U) cos kx) is matched to the FE eigenvector carrying its largest
    M-weighted projection (≥ 99.9 % of its M-norm — the shape is right too, and interleaved shear-branch modes
    are not mistaken for it). The consistent-mass Rayleigh–Ritz frequencies may only be high (min–max)."""
    mesh, free, mr, w2, vecs = fe_modes(element, n_e, L)
    for n in range(1, 6):
        k = n * np.pi / L
        lam, _ = timoshenko_ss_omega2(k)
        v = analytic_mode_vector(mesh, k, mode_amplitude_ratio(k, lam))[free]
        c = vecs.T @ (mr @ v)
        i = int(np.argmax(np.abs(c)))
        assert c[i] ** 2 / (v @ mr @ v) > 0.999, f"mode {n}: shape not found"
        rel = np.sqrt(w2[i] / lam) - 1
        assert -1e-9 < rel < 5e-3, f"mode {n}: ω error {rel:.2e}"


@pytest.mark.parametrize("element", ["tim7", "hermite"])
def test_ss_timoshenko_whole_low_spectrum_no_spurious_modes(element):
    """L = 0.58 m, 8 elements: the sorted lowest 7 FE eigenvalues match the sorted analytic spectrum, which
    besides the flexural branch holds the n = 0 shear mode (u = 0, ψ = 1: ω² = GAK/ρI, 33 014 rad/s) and the
    shear-branch roots: within 0.5 % and none missing or extra (ordering of the two branches included)."""
    _, _, _, w2, _ = fe_modes(element, 8, SPAN)
    analytic = [RAIL.GAK / RAIL.rhoI]
    for n in range(1, 30):
        analytic += list(timoshenko_ss_omega2(n * np.pi / SPAN))
    analytic = np.sort(analytic)[:7]
    rel = np.sqrt(w2[:7] / analytic) - 1
    assert np.all(rel > -1e-9)
    assert np.all(rel < 5e-3), rel


@pytest.mark.parametrize("element", ["tim7", "hermite"])
def test_ss_slender_beam_euler_bernoulli_limit(element):
    """L = 100 m (L/r = 1808), 40 elements: ω_n = (nπ/L)² √(EI/ρA) (Euler–Bernoulli, no shear or rotary inertia)
    within 5e-4 for n = 1..5 (the Timoshenko correction is 1.3e-5 … 3.3e-4 there, the discretisation error ≤ 2e-5)."""
    L = 100.0
    mesh, free, mr, w2, vecs = fe_modes(element, 40, L)
    for n in range(1, 6):
        k = n * np.pi / L
        w_eb = k**2 * np.sqrt(RAIL.EI / RAIL.rhoA)
        v = analytic_mode_vector(mesh, k, k)[free]  # EB: ψ = u' = k cos kx
        c = vecs.T @ (mr @ v)
        i = int(np.argmax(np.abs(c)))
        assert c[i] ** 2 / (v @ mr @ v) > 0.999
        assert np.sqrt(w2[i]) / w_eb == pytest.approx(1.0, abs=5e-4)


# =============================================================================================
# 2. Static point load inside an element
# =============================================================================================


@dataclass
class StaticSolution:
    mesh: RailMesh
    U: np.ndarray  #: rail DOFs
    du: float  #: hat amplitude Δu (0 without hat)
    load: PointLoad
    a: float

    def slope(self, x: float) -> float:
        """u'(x) = N'(x) U + w'(x) Δu (the hat w lives on the single span [0, L])."""
        mesh = self.mesh
        e, xi = mesh.locate(np.array([x]))
        dn = mesh.element.deflection_shape(xi, mesh.element_length[e[0]])[1][0]
        s = float(dn @ self.U[mesh.elem_dofs[e[0], mesh.element.u_slice]])
        if self.load.has_hat:
            L0 = mesh.sleeper_x[1] - mesh.sleeper_x[0]
            s += self.du * (1 / self.load.x_c if x < self.a else -1 / (L0 - self.load.x_c))
        return s

    def base_shear_strain(self, x: np.ndarray) -> np.ndarray:
        """γ_h = N'U − φΨ of the rail DOFs alone (the hat part w'Δu excluded)."""
        mesh = self.mesh
        el = mesh.element
        e, xi = mesh.locate(x)
        out = np.empty(len(x))
        for i, (ei, xii) in enumerate(zip(e, xi, strict=True)):
            b = el.shear_strain_operator(np.array([xii]), mesh.element_length[ei])[0]
            out[i] = b @ self.U[mesh.elem_dofs[ei]]
        return out

    @property
    def deflection_under_load(self) -> float:
        return float(self.load.n_val @ self.U[self.load.n_idx]) + self.du


def solve_point_load(variant: str, n_e: int, a: float, L: float = SPAN, P: float = 1e5) -> StaticSolution:
    """Static SS beam with P at x = a. tim7-hat: the hat DOF is kept as an explicit unknown (not condensed):
    [[K, q], [qᵀ, k_hh]] [U; Δu] = [N(a)ᵀ P; P], k_hh = 1/compliance."""
    base = "hermite" if variant == "hermite" else "tim7"
    mesh, k, _, free = ss_beam(base, n_e, L)
    pl = HatBuilder(mesh, RAIL.GAK, with_hat=variant == "tim7-hat").at(a)
    n = mesh.n_dof
    f = np.zeros(n)
    np.add.at(f, pl.n_idx, P * pl.n_val)
    if pl.has_hat:
        A = np.zeros((n + 1, n + 1))
        A[:n, :n] = k
        A[pl.q_idx, n] += pl.q_val
        A[n, pl.q_idx] += pl.q_val
        A[n, n] = 1 / pl.compliance
        f = np.append(f, P)
        free = np.append(free, n)
    else:
        A = k
    x = np.zeros(len(f))
    x[free] = np.linalg.solve(A[np.ix_(free, free)], f[free])
    return StaticSolution(mesh, x[:n], float(x[n]) if pl.has_hat else 0.0, pl, a)


def timoshenko_ss_point_load(a: float, L: float = SPAN, P: float = 1e5) -> float:
    """u(a) under P at a, SS Timoshenko beam, b = L − a. Reactions R0 = Pb/L, R1 = Pa/L; V = Pb/L on (0, a),
    −Pa/L on (a, L). Bending part (EB): P a² b²/(3EIL). Shear part ∫_0^a γ = ∫_0^a V/GAK = P a b/(GAK L)."""
    b = L - a
    return P * a**2 * b**2 / (3 * RAIL.EI * L) + P * a * b / (RAIL.GAK * L)


def eb_ss_point_load(x: float, a: float, L: float = SPAN, P: float = 1e5) -> tuple[float, float]:
    """Euler–Bernoulli u(x), u'(x) under P at a (b = L − a):
    x ≤ a: u = Pb x (L² − b² − x²)/(6EIL),  u' = Pb (L² − b² − 3x²)/(6EIL);
    x ≥ a: the mirror image with s = L − x, a ↔ b."""
    b = L - a
    c = P / (6 * RAIL.EI * L)
    if x <= a:
        return c * b * x * (L**2 - b**2 - x**2), c * b * (L**2 - b**2 - 3 * x**2)
    s = L - x
    return c * a * s * (L**2 - a**2 - s**2), -c * a * (L**2 - a**2 - 3 * s**2)


MESHES = (1, 2, 4, 8)
VARIANTS = ("tim7-hat", "tim7", "hermite")
# positions (fractions of L) that are on no element node of 1, 2, 4, 8 elements (nodes at multiples of L/8)
LOAD_FRACTIONS = (1 / 3, 0.3, 0.45, 0.7, 0.93)


def relative_errors(frac: float) -> dict[str, np.ndarray]:
    a = frac * SPAN
    exact = timoshenko_ss_point_load(a)
    return {
        v: np.array([abs(solve_point_load(v, n, a).deflection_under_load / exact - 1) for n in MESHES])
        for v in VARIANTS
    }


def loglog_slope(errs: np.ndarray) -> float:
    """Convergence rate p in err ~ h^p, least-squares over the meshes (h ∝ 1/n_e)."""
    return float(-np.polyfit(np.log(MESHES), np.log(errs), 1)[0])


@pytest.mark.parametrize("frac", LOAD_FRACTIONS)
def test_point_load_tim7_hat_most_accurate_on_every_mesh(frac):
    """At 1, 2, 4, 8 elements, |u_h(a)/u(a) − 1| of tim7-hat is below that of tim7 and of hermite, for loads off
    the nodes. Measured factor min(err_tim7, err_hermite)/err_tim7-hat: 1.3 at one element (27 at a = 0.93L),
    4.4–50 at two, 17–34 at four, 61–69 at eight; asserted ≥ 1.2 at one element and ≥ 4 from two on."""
    errs = relative_errors(frac)
    factor = np.minimum(errs["tim7"], errs["hermite"]) / errs["tim7-hat"]
    assert factor[0] > 1.2
    assert np.all(factor[1:] > 4.0)


def test_point_load_convergence_rates():
    """Load at a = L/3 (in the element at local position h/3 or 2h/3 for every dyadic mesh).
    Rates (least-squares log–log slopes over 1, 2, 4, 8 elements), derived:
    • tim7-hat: O(h³). The shear force is exact with the hat (see test_hat_carries_the_exact_shear) so the only
      error is the bending part, the Hermite interpolation error of a C² piecewise cubic whose third derivative
      jumps by P/EI inside the element: ~ P h³/EI. Measured: 3.00 (errors 1.13e-1, 1.41e-2, 1.77e-3, 2.21e-4).
    • tim7, hermite: O(h). A C¹ deflection cannot follow the jump of V = GAK γ, which is L²-projected onto the
      continuous shear-strain space: ‖V − V_h‖² ~ h, and the deflection under the load, being the energy of that
      error (self-adjoint point functional), is ~ h. Measured: 1.27 (tim7) and 1.09 (hermite), successive
      ratios tending to 2 (pre-asymptotic on 1–2 elements)."""
    errs = relative_errors(1 / 3)
    s_hat, s_tim7, s_herm = (loglog_slope(errs[v]) for v in VARIANTS)
    assert s_hat == pytest.approx(3.0, abs=0.1)
    assert np.all(errs["tim7-hat"][:-1] / errs["tim7-hat"][1:] > 7.5)
    for s in (s_tim7, s_herm):
        assert 0.9 < s < 1.5
    for v in ("tim7", "hermite"):  # last refinement: ratio close to 2 (rate 1)
        assert 1.8 < errs[v][-2] / errs[v][-1] < 2.4
    # the gap widens with refinement: at 8 elements tim7-hat is > 50× more accurate
    assert errs["tim7-hat"][-1] * 50 < min(errs["tim7"][-1], errs["hermite"][-1])


@pytest.mark.parametrize("frac", LOAD_FRACTIONS)
@pytest.mark.parametrize("n_e", MESHES)
def test_hat_carries_the_exact_shear(frac, n_e):
    """Theorem for the SS beam with the hat, derived. Exact: V = GAK γ is piecewise constant, Pb/L on (0, a) and
    −Pa/L on (a, L). FE: the derivatives of admissible deflections, D = {u'_h : u_h(0) = u_h(L) = 0}, are
    {g + c w' : g a C⁰ piecewise quadratic (N' of the C¹ cubic Hermite field), ∫(g + c w') = 0}. V − V_h is
    (C⁰ piecewise quadratic) + α w' + const, i.e. an element of D plus a constant. Galerkin orthogonality of the
    δu-equations, ∫(V − V_h) δu' = 0 for all δu' ∈ D, and ∫δu' = 0 (so constants are orthogonal to D) make the
    D-part vanish: V − V_h = const. The ψ-equation with δψ = 1 (admissible) gives ∫GAK γ_h = 0 = ∫GAK γ, so the
    constant is 0: V_h ≡ V. Then the rail part γ_h = N'U − φΨ = V/GAK − w'Δu is C⁰ and piecewise constant,
    i.e. constant, with zero mean: γ_h ≡ 0. Consequences checked here, each to round-off:
    • the hat amplitude is the exact shear deflection: Δu = P a b/(GAK L);
    • the rail-DOF shear strain vanishes everywhere: γ_h ≡ 0;
    • the slope jump under the load is exact: u'(a⁺) − u'(a⁻) = γ(a⁺) − γ(a⁻) (ψ continuous)
      = (−Pa/L − Pb/L)/GAK = −P/GAK (u down, P down);
    • what remains is Euler–Bernoulli with cubic Hermite u (ψ = u'), whose nodal values and slopes are exact
      (the EB Green's functions of nodal DOFs are piecewise cubics with breaks at nodes only), so
      u_h(a) = H[u_EB](a) + P a b/(GAK L), H the cubic Hermite interpolant of the exact EB deflection on the
      element holding a. This is why the tim7-hat error is O(h³)."""
    P = 1e5
    L = SPAN
    a = frac * L
    b = L - a
    sol = solve_point_load("tim7-hat", n_e, a, P=P)
    shear_defl = P * a * b / (RAIL.GAK * L)
    assert sol.du == pytest.approx(shear_defl, rel=1e-9)
    x = np.linspace(0.0, L, 101)
    assert np.abs(sol.base_shear_strain(x)).max() < 1e-9 * P / RAIL.GAK
    eps = 1e-9 * L
    jump = sol.slope(a + eps) - sol.slope(a - eps)
    assert jump == pytest.approx(-P / RAIL.GAK, rel=1e-6)
    # Hermite interpolant of the exact EB solution, typed in (not the solver's shape functions)
    h = L / n_e
    k = int(a // h)
    x0, x1 = k * h, (k + 1) * h
    (u0, d0), (u1, d1) = eb_ss_point_load(x0, a), eb_ss_point_load(x1, a)
    t = (a - x0) / h
    interp = (
        (1 - 3 * t**2 + 2 * t**3) * u0
        + h * (t - 2 * t**2 + t**3) * d0
        + (3 * t**2 - 2 * t**3) * u1
        + h * (t**3 - t**2) * d1
    )
    assert sol.deflection_under_load == pytest.approx(interp + shear_defl, rel=1e-9)


@pytest.mark.parametrize("variant", ["tim7", "hermite"])
@pytest.mark.parametrize("n_e", MESHES)
def test_no_slope_jump_without_hat(variant, n_e):
    """Without the hat the deflection is C¹ inside a span (cubic Hermite, one slope DOF per interior node), so
    u'(a⁺) − u'(a⁻) = 0 — the exact value is −P/GAK, which these elements cannot represent."""
    P = 1e5
    sol = solve_point_load(variant, n_e, SPAN / 3, P=P)
    eps = 1e-9 * SPAN
    jump = sol.slope(SPAN / 3 + eps) - sol.slope(SPAN / 3 - eps)
    assert abs(jump) < 1e-6 * P / RAIL.GAK


# =============================================================================================
# 3. Hat coupling terms
# =============================================================================================


def dense_hat_coupling(mesh: RailMesh, x_load: float) -> tuple[np.ndarray, float]:
    """q_i = GAK ∫ w' (N'_i − φ_i) dx over the wheel's sleeper span by brute force: every global basis function
    (U = e_i) is evaluated through the mesh on a fine grid whose breakpoints are all nodes and the load
    point, 16 cells per piece, 4-point Gauss per cell; w' = 1/x_c left of the load, −1/(L0 − x_c) right.
    k_hh = GAK ∫ w'² = GAK (1/x_c + 1/(L0 − x_c))."""
    j = int(np.searchsorted(mesh.sleeper_x, x_load, side="right") - 1)  # the sleeper span holding the load
    a0, a1 = mesh.sleeper_x[j], mesh.sleeper_x[j + 1]
    x_c, L0 = x_load - a0, a1 - a0
    brk = np.unique(np.concatenate([mesh.node_x[(mesh.node_x >= a0) & (mesh.node_x <= a1)], [x_load]]))
    g, wg = np.polynomial.legendre.leggauss(4)
    xs, ws = [], []
    for lo, hi in itertools.pairwise(brk):
        edges = np.linspace(lo, hi, 17)
        for c0, c1 in itertools.pairwise(edges):
            xs.append(0.5 * (c0 + c1) + 0.5 * (c1 - c0) * g)
            ws.append(0.5 * (c1 - c0) * wg)
    xq, wq = np.concatenate(xs), np.concatenate(ws)
    wprime = np.where(xq < x_load, 1 / x_c, -1 / (L0 - x_c))
    # element of each point from its own position (points are strictly inside cells, never on a node)
    e = np.searchsorted(mesh.node_x, xq, side="right") - 1
    q = np.zeros(mesh.n_dof)
    el = mesh.element
    for ei in np.unique(e):
        sel = e == ei
        b = el.shear_strain_operator(xq[sel] - mesh.node_x[ei], mesh.element_length[ei])
        np.add.at(q, mesh.elem_dofs[ei], (wq[sel] * wprime[sel]) @ b)
    return RAIL.GAK * q, RAIL.GAK * (1 / x_c + 1 / (L0 - x_c))


def scatter(pl: PointLoad, n: int) -> np.ndarray:
    q = np.zeros(n)
    np.add.at(q, pl.q_idx, pl.q_val)
    return q


@pytest.mark.parametrize("n_e", [1, 2, 3, 5])
@pytest.mark.parametrize("x_rel", [0.01, 0.31, 0.5, 0.77, 0.999])
def test_hat_coupling_matches_dense_quadrature(n_e, x_rel):
    """HatBuilder's q and compliance = 1/k_hh on a 4-sleeper rail with overhangs (load in the middle span, so
    the span's end elements use the doubled θ⁺/θ⁻ DOFs) agree with the brute-force integral; q has no entries
    outside the span's DOFs."""
    track = Track(n_sleepers=4, span=SPAN, overhang=0.29, support_stiffness=np.inf)
    mesh = build_mesh(track, "tim7", n_e)
    x = track.sleeper_positions[1] + x_rel * SPAN
    pl = HatBuilder(mesh, RAIL.GAK, with_hat=True).at(x)
    q_ref, k_hh = dense_hat_coupling(mesh, x)
    q = scatter(pl, mesh.n_dof)
    np.testing.assert_allclose(q, q_ref, atol=1e-9 * np.abs(q_ref).max())
    assert pl.compliance == pytest.approx(1 / k_hh, rel=1e-12)
    # compliance in closed form: x_c (L0 − x_c)/(GAK L0)
    assert pl.compliance == pytest.approx(x_rel * (1 - x_rel) * SPAN / RAIL.GAK, rel=1e-9)


def test_hat_fades_out_at_a_sleeper():
    """Limit x_c → 0 (load approaching sleeper a_j from inside the span), derived from
    q = GAK[(1/x_c)∫_0^{x_c} B − (1/(L0 − x_c))∫_{x_c}^{L0} B], B = [N', −φ]:
    • compliance 1/k_hh = x_c(L0 − x_c)/(GAK L0) → 0 linearly;
    • q does NOT vanish: q → q₀ = GAK[B(a_j⁺) − (1/L0)∫_span B] with |q − q₀| = O(x_c);
    • what matters, the condensed terms q·compliance (load-vector change) and q qᵀ·compliance (stiffness
      change) → 0 linearly, so tim7-hat → tim7 continuously; exactly on the sleeper HatBuilder returns no hat.
    Same at the right end (x_c → L0) with q → GAK[(1/L0)∫B − B(a_{j+1}⁻)]."""
    track = Track(n_sleepers=3, span=SPAN, overhang=0.29, support_stiffness=np.inf)
    mesh = build_mesh(track, "tim7", 3)
    hb = HatBuilder(mesh, RAIL.GAK, with_hat=True)
    a0, a1 = track.sleeper_positions[0], track.sleeper_positions[1]
    el = mesh.element
    h = SPAN / 3
    first = mesh.span_first_element[0]
    # B(a0+) and B(a1-) and ∫_span B, from the elements' own shape functions
    b_left = np.zeros(mesh.n_dof)
    b_right = np.zeros(mesh.n_dof)
    b_int = np.zeros(mesh.n_dof)
    np.add.at(b_left, mesh.elem_dofs[first], el.shear_strain_operator(np.array([0.0]), h)[0])
    np.add.at(b_right, mesh.elem_dofs[first + 2], el.shear_strain_operator(np.array([h]), h)[0])
    for e in range(first, first + 3):
        np.add.at(b_int, mesh.elem_dofs[e], el.shear_strain_integral(0.0, h, h))
    q0_left = RAIL.GAK * (b_left - b_int / SPAN)
    q0_right = RAIL.GAK * (b_int / SPAN - b_right)
    scale = np.abs(q0_left).max()
    for eps in (1e-3, 1e-5, 1e-7):
        for x, q0 in ((a0 + eps * SPAN, q0_left), (a1 - eps * SPAN, q0_right)):
            pl = hb.at(x)
            q = scatter(pl, mesh.n_dof)
            assert pl.compliance == pytest.approx(eps * (1 - eps) * SPAN / RAIL.GAK, rel=1e-6)
            assert np.abs(q - q0).max() < 50 * eps * scale
            assert np.abs(q * pl.compliance).max() < 2 * eps * scale * SPAN / RAIL.GAK
    for x in (a0, a1):
        pl = hb.at(x)
        assert not pl.has_hat and pl.compliance == 0.0 and pl.q_idx.size == 0


@pytest.mark.parametrize("element", ["tim7", "hermite"])
def test_hat_coupling_is_exact_to_round_off_at_both_ends_of_a_span(element):
    """For the shear mode u = 0, ψ = x − a (γ = −(x − a), interpolated exactly by both elements),
    qᵀU = −GAK ∫ w' (x − a) dx = GAK ∫ w dx = GAK L0/2 for every wheel position (w(a) = w(a + L0) = 0),
    while the single terms of q grow as 1/x_c or 1/(L0 − x_c). So the identity measures the relative
    error of q at the span's ends, where the integrals over the short piece beside the wheel must not come
    from a difference of two long ones (which lost 3e-5 of q at L0 − x_c = 1e-11 L0)."""
    track = Track(n_sleepers=3, span=SPAN, overhang=0.29, support_stiffness=np.inf)
    mesh = build_mesh(track, element, 3)
    hb = HatBuilder(mesh, RAIL.GAK, with_hat=True)
    a = track.sleeper_positions[0]
    el = mesh.element
    shear_mode = np.zeros(mesh.n_dof)
    for e in range(mesh.span_first_element[0], mesh.span_first_element[0] + 3):
        x0, h = mesh.node_x[e], mesh.element_length[e]
        psi = [x0 - a, x0 + h / 2 - a, x0 + h - a] if element == "tim7" else [x0 - a, 1.0, x0 + h - a, 1.0]
        shear_mode[mesh.elem_dofs[e, el.psi_slice]] = psi
    for eps in (1e-11, 1e-9, 1e-6, 1e-3, 0.37):
        for x in (a + eps * SPAN, a + (1 - eps) * SPAN):
            q = scatter(hb.at(x), mesh.n_dof)
            err = abs(q @ shear_mode - RAIL.GAK * SPAN / 2)
            assert err < 1e-13 * np.abs(q) @ np.abs(shear_mode), (eps, x)


def test_deflection_under_load_continuous_through_a_sleeper():
    """Two spans on railpads k = 60 MN/m (springs to rigid ground, added here to the rail K), free overhangs.
    The static deflection under the load with the hat (explicit Δu unknown) at a_1 ± ε tends to the no-hat
    (plain tim7) deflection at a_1 linearly in ε — the hat fades out and the double node takes over; no jump
    when the wheel crosses the sleeper."""
    track = Track(n_sleepers=3, span=SPAN, overhang=0.29, support_stiffness=np.inf)
    mesh = build_mesh(track, "tim7", 3)
    k = assemble_rail(mesh, RAIL)[0].toarray()
    k[mesh.u_dof[mesh.sleeper_node], mesh.u_dof[mesh.sleeper_node]] += 60e6
    P = 1e5
    n = mesh.n_dof

    def deflection(x: float, with_hat: bool) -> float:
        pl = HatBuilder(mesh, RAIL.GAK, with_hat=with_hat).at(x)
        A = np.zeros((n + 1, n + 1))
        A[:n, :n] = k
        f = np.zeros(n + 1)
        np.add.at(f, pl.n_idx, P * pl.n_val)
        if pl.has_hat:
            A[pl.q_idx, n] += pl.q_val
            A[n, pl.q_idx] += pl.q_val
            A[n, n] = 1 / pl.compliance
            f[n] = P
        else:
            A[n, n] = 1.0
        y = np.linalg.solve(A, f)
        return float(pl.n_val @ y[pl.n_idx] + (y[n] if pl.has_hat else 0.0))

    a1 = track.sleeper_positions[1]
    ref = deflection(a1, with_hat=False)
    assert deflection(a1, with_hat=True) == ref
    for eps in (1e-3, 1e-5):
        for x in (a1 - eps * SPAN, a1 + eps * SPAN):
            assert abs(deflection(x, with_hat=True) / ref - 1) < 20 * eps
