"""The track in the frequency domain (solver/analysis/frequency.py, docs/model.md §14) against an exact solution.

**The oracle** (written here, independent of the solver): the dynamic-stiffness method for a uniform
Rayleigh–Timoshenko rail on discrete pad–sleeper–support units. Between two nodes (rail ends, sleepers,
the load and response points) the rail obeys docs/model.md §2 exactly; for Y e^{iωt},

    GAK (u'' − ψ') + ρA ω² u = 0,     EI ψ'' + GAK (u' − ψ) + ρI ω² ψ = 0.

With u, ψ ∝ e^{λx}: GAK EI λ⁴ + (GAK ρI + ρA EI) ω² λ² + ρA ω² (ρI ω² − GAK) = 0, four roots ±λ₁, ±λ₂,
and Ψ/U = (GAK λ² + ρA ω²)/(GAK λ) from the first equation. Integrating the weak form by parts, the
generalised end forces conjugate to (u₀, ψ₀, u_L, ψ_L) are (−Q(0), −M(0), Q(L), M(L)) with shear
Q = GAK(u' − ψ) and moment M = EI ψ'; the segment's dynamic stiffness is that force map times the inverse of
the end-displacement map of the four waves (each normalised at the end it decays from). At ω = 0 the
segment is the exact static Timoshenko stiffness (Φ = 12 EI/(GAK L²)). A support j adds at its node

    k_j(ω) = k_p (k_g − ω² m_s)/(k_p + k_g − ω² m_s),  k_p = k_s + iω η_s,  k_g = k_b + iω η_b

(k_p alone for a fixed sleeper, k_b = ∞). Free rail ends need nothing. The global system is small and dense.

The FE model must converge to this. It does for ``tim7`` and ``hermite`` everywhere, and for ``tim7-hat``
wherever no hat is built (over a sleeper). At a load inside a span the ``tim7-hat`` receptance does not
converge: its hat is massless (docs/model.md §4), so C = x_c(L0 − x_c)/(GAK L0), the shear compliance
of the whole span, acts without the span's inertia. See ``test_massless_hat_does_not_converge_in_span``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from solver import Discretisation, koro_table2
from solver.analysis.frequency import (
    characteristic_frequencies,
    decay_rate,
    decay_rate_sum,
    loaded_point,
    operating_shape,
    pinned_pinned_frequency,
    receptance,
    receptance_matrix,
    transfer_receptance,
)
from solver.model.params import RailSection, Track
from solver.model.track_model import TrackModel
from solver.run.stepper import Stepper
from solver.step.channels import empty_channels
from solver.step.hat_state import free_increment
from solver.step.kernel import State
from solver.step.linalg import band_solve
from solver.step.track_arrays import track_arrays

ELEMENTS = ("tim7-hat", "tim7-hat-static", "tim7", "hermite")
RAIL = RailSection()


# ============================================================================ the exact solution
def segment_stiffness(length: float, omega: float, rail: RailSection = RAIL) -> np.ndarray:
    """Exact 4×4 dynamic stiffness of a uniform Timoshenko segment, DOFs (u₀, ψ₀, u_L, ψ_L)."""
    EI, GAK, rhoA, rhoI, L = rail.EI, rail.GAK, rail.rhoA, rail.rhoI, length
    if omega == 0.0:
        phi = 12 * EI / (GAK * L * L)
        return EI / ((1 + phi) * L**3) * np.array([
            [12, 6 * L, -12, 6 * L],
            [6 * L, (4 + phi) * L * L, -6 * L, (2 - phi) * L * L],
            [-12, -6 * L, 12, -6 * L],
            [6 * L, (2 - phi) * L * L, -6 * L, (4 + phi) * L * L]], dtype=complex)
    w2 = omega * omega
    a, b, c = GAK * EI, (GAK * rhoI + rhoA * EI) * w2, rhoA * w2 * (rhoI * w2 - GAK)
    q = -0.5 * (b + np.sqrt(complex(b * b - 4 * a * c)))
    root = np.sqrt(np.array([q / a, c / q]))
    lam = np.concatenate([root, -root])
    ratio = (GAK * lam**2 + rhoA * w2) / (GAK * lam)
    s = np.where(lam.real > 0, L, 0.0)
    e0, e1 = np.exp(-lam * s), np.exp(lam * (L - s))
    disp = np.array([e0, ratio * e0, e1, ratio * e1])
    shear, moment = GAK * (lam - ratio), EI * ratio * lam
    force = np.array([-shear * e0, -moment * e0, shear * e1, moment * e1])
    return np.linalg.solve(disp.T, force.T).T


def support_stiffness(omega: float, units: tuple[np.ndarray, ...]) -> np.ndarray:
    """k_j(ω) of every pad–sleeper–support unit (k_s, η_s, m_s, k_b, η_b arrays), seen from the rail."""
    ks, cs, ms, kb, cb = units
    kp = ks + 1j * omega * cs
    fixed = np.isinf(kb)
    kg = np.where(fixed, 0.0, kb) + 1j * omega * cb - omega**2 * ms
    return np.where(fixed, kp, kp * kg / np.where(fixed, 1.0, kp + kg))


def exact_receptance(track: Track, x_force: float, x_resp, freqs, rail: RailSection = RAIL) -> np.ndarray:
    """u(x_resp)/F(x_force) [m/N], (n_f, n_resp), of the exact discretely supported Timoshenko rail."""
    a = track.sleeper_positions
    xr = np.atleast_1d(np.asarray(x_resp, dtype=float))
    nodes = np.unique(np.concatenate([[0.0, track.length], a, [x_force], xr]))
    nodes = nodes[np.r_[True, np.diff(nodes) > 1e-12]]
    n = nodes.size
    at = lambda x: int(np.argmin(np.abs(nodes - x)))  # noqa: E731
    sleeper_nodes = [at(v) for v in a]
    resp = [2 * at(v) for v in xr]
    units = (track.pad_stiffness_array(), track.pad_damping_array(), track.sleeper_mass_array(),
             track.support_stiffness_array(), track.support_damping_array())
    out = np.empty((len(freqs), xr.size), dtype=complex)
    for k, f in enumerate(freqs):
        w = 2 * np.pi * float(f)
        glob = np.zeros((2 * n, 2 * n), dtype=complex)
        cache: dict[float, np.ndarray] = {}
        for e in range(n - 1):
            L = float(nodes[e + 1] - nodes[e])
            key = round(L, 12)
            if key not in cache:
                cache[key] = segment_stiffness(L, w, rail)
            glob[2 * e:2 * e + 4, 2 * e:2 * e + 4] += cache[key]
        glob[2 * np.array(sleeper_nodes), 2 * np.array(sleeper_nodes)] += support_stiffness(w, units)
        rhs = np.zeros(2 * n, dtype=complex)
        rhs[2 * at(x_force)] = 1.0
        out[k] = np.linalg.solve(glob, rhs)[resp]
    return out


def exact_peak(track: Track, x: float, lo: float, hi: float) -> float:
    """The frequency of the largest |u/F| at x in [lo, hi] (grid, then golden section)."""
    f = np.linspace(lo, hi, 81)
    mag = np.abs(exact_receptance(track, x, [x], f)[:, 0])
    i = int(np.clip(np.argmax(mag), 1, f.size - 2))
    a, b = f[i - 1], f[i + 1]
    g = (math.sqrt(5) - 1) / 2
    while b - a > 1e-6 * a:
        c, d = b - g * (b - a), a + g * (b - a)
        fc, fd = (abs(exact_receptance(track, x, [x], [v])[0, 0]) for v in (c, d))
        if fc > fd:
            b = d
        else:
            a = c
    return 0.5 * (a + b)


# ============================================================================ scenarios
def table2(element: str = "tim7", n_e: int = 3, overhang: float = 0.0, dt: float = 1 / 16000, **track):
    """The Table 2 track (21 sleepers); by default the rail ends at the end sleepers (overhang 0)."""
    sc = koro_table2()
    tr = dataclasses.replace(sc.track, overhang=overhang, **track)
    a = tr.sleeper_positions
    return sc.replace(track=tr, wheels=dataclasses.replace(sc.wheels, positions=(float(a[10] + 0.29),)),
                      run=dataclasses.replace(sc.run, end_position=float(a[16])),
                      discretisation=Discretisation(element, n_e, dt))


TRACK0 = table2().track
A0 = TRACK0.sleeper_positions
X_SLEEPER, X_MID = float(A0[10]), float(A0[10] + 0.29)


def rel(a, b) -> np.ndarray:
    return np.abs(np.asarray(a) - np.asarray(b)) / np.abs(np.asarray(b))


@pytest.fixture(scope="module")
def f_pp() -> float:
    """The exact pinned–pinned peak at mid-span of the 21-sleeper track."""
    return exact_peak(TRACK0, X_MID, 900.0, 1100.0)


# ============================================================================ the oracle itself
def test_oracle_pinned_pinned_near_the_simply_supported_span(f_pp):
    """The mid-span peak of the exact track lies near a simply supported span's first frequency (the wave
    with nodes at the sleepers), and so does solver.analysis.frequency.pinned_pinned_frequency (closed form)."""
    f_ss = pinned_pinned_frequency(RAIL, 0.58)
    assert abs(f_pp / f_ss - 1) < 0.02
    # Euler–Bernoulli bound: shear and rotary inertia lower the frequency
    assert f_ss < (np.pi / 0.58) ** 2 * math.sqrt(RAIL.EI / RAIL.rhoA) / (2 * np.pi)


# ============================================================================ static limit
@pytest.mark.parametrize("element", ELEMENTS)
@pytest.mark.parametrize("x", [X_SLEEPER, X_MID, float(A0[4] + 0.1)])
def test_static_limit_is_the_static_start(element, x):
    """H(0) × W equals the rail deflection under the wheel of the time-domain static start (Stepper)."""
    sc = table2(element, 3)
    sc = sc.replace(wheels=dataclasses.replace(sc.wheels, positions=(x,)))
    m = TrackModel(sc)
    u_static = Stepper(m).state.rail_u_under_wheel[0]
    h0 = receptance(m, [x], [0.0]).value[0, 0]
    assert abs(h0.imag) == 0.0
    assert h0.real * m.wheel_weight[0] == pytest.approx(u_static, rel=1e-10)


@pytest.mark.parametrize("element,n_e,x", [("tim7", 1, X_SLEEPER), ("tim7", 3, X_SLEEPER), ("tim7-hat", 2, X_MID),
                                           ("tim7-hat", 4, X_MID)])
def test_static_compliance_is_exact_at_nodes(element, n_e, x):
    """TIM7 interpolates the static Timoshenko solution exactly at nodes; with the hat the load may sit
    inside a span too (here at a node of 2 and 4 elements per span; tim7 there has one slope and misses the
    jump). Against the exact static oracle."""
    m = TrackModel(table2(element, n_e))
    h0 = receptance(m, [x], [0.0]).value[0, 0]
    assert h0.real == pytest.approx(exact_receptance(TRACK0, x, [x], [0.0])[0, 0].real, rel=1e-10)


# ============================================================================ convergence
def fe_errors(element: str, n_e: int, freqs, x: float) -> np.ndarray:
    m = TrackModel(table2(element, n_e))
    return rel(receptance(m, [x], freqs).value[:, 0], exact_receptance(TRACK0, x, [x], freqs)[:, 0])


@pytest.mark.parametrize("element", ["tim7", "hermite"])
@pytest.mark.parametrize("x", [X_SLEEPER, X_MID])
def test_receptance_converges_to_the_exact_solution(element, x, f_pp):
    """Relative error at 100 Hz, the pinned–pinned peak and 2 kHz falls with the elements per span."""
    freqs = [100.0, f_pp, 2000.0]
    err = np.array([fe_errors(element, n, freqs, x) for n in (1, 2, 4, 8)])
    assert np.all(err[-1] < err[0] / 4), err
    assert np.all(np.diff(err, axis=0) < 1e-12), err  # never worse on a finer mesh
    bound = {("tim7", X_SLEEPER): 1e-3, ("tim7", X_MID): 0.06, ("hermite", X_SLEEPER): 0.07,
             ("hermite", X_MID): 0.07}[element, x]
    assert err[-1].max() < bound, err


@pytest.mark.parametrize("element", ["tim7-hat", "tim7-hat-static"])
def test_hat_over_a_sleeper_is_tim7(element, f_pp):
    """Over a sleeper no hat is built: both hats equal tim7 there and converge with it."""
    f = [100.0, f_pp, 2000.0]
    for n in (1, 3):
        a = receptance(TrackModel(table2(element, n)), [X_SLEEPER], f).value
        b = receptance(TrackModel(table2("tim7", n)), [X_SLEEPER], f).value
        np.testing.assert_allclose(a, b, rtol=1e-12)
    assert fe_errors(element, 8, f, X_SLEEPER).max() < 1e-3


#: 40 frequencies from 10 Hz to 2 kHz, log-spaced, with the pinned–pinned range dense
SWEEP = np.unique(np.concatenate([np.geomspace(10.0, 2000.0, 30), np.linspace(950.0, 1050.0, 11)]))


@pytest.mark.parametrize("x", [X_SLEEPER, X_MID, float(A0[10] + 0.29 * 0.7)])
def test_inertial_hat_converges_in_span(x):
    """tim7-hat, the hat with its consistent mass (docs/model.md §4), against the exact track over a
    sleeper, at mid-span and off-centre: within 2 % from 10 Hz to 2 kHz at 8 elements per span, within
    5 % up to 1 kHz at 3 away from the pinned–pinned peak, and the largest error falls from 3 to 8 to 16
    elements per span. On the flank of that sharp, undamped peak (997 Hz) a shift of the peak by 0.05 %
    (test_inertial_hat_pinned_pinned_peak) moves the magnitude by 5.1 % at 1 kHz (measured at mid-span;
    1.0 % at 950 Hz, 0.8 % below): the bound there is 6 %."""
    err = {n: fe_errors("tim7-hat", n, SWEEP, x) for n in (3, 8, 16)}
    assert err[8].max() < 0.02, err[8].max()
    assert err[3][SWEEP < 950.0].max() < 0.05, err[3].max()
    assert err[3][SWEEP <= 1000.0].max() < 0.06, err[3].max()
    worst = [err[n].max() for n in (3, 8, 16)]
    assert worst[1] < worst[0] / 4 and worst[2] < worst[1] / 4, worst


def test_inertial_hat_pinned_pinned_peak(f_pp):
    """The mid-span pinned–pinned peak of tim7-hat at 3 elements per span within 0.5 % of the exact one
    (the massless hat puts it 4–5 % high at every mesh)."""
    m = TrackModel(table2("tim7-hat", 3))
    cf = characteristic_frequencies(m)
    exact = exact_peak(TRACK0, cf.x_midspan, 900.0, 1100.0)
    assert abs(cf.pinned_pinned / exact - 1) < 5e-3, (cf.pinned_pinned, exact)
    static = characteristic_frequencies(TrackModel(table2("tim7-hat-static", 3))).pinned_pinned
    assert static / exact - 1 > 0.02  # what the inertia cures


def test_massless_hat_does_not_converge_in_span():
    """The mechanism behind tim7-hat-static's mid-span error: the massless hat's compliance C (the span's
    static shear compliance) stays in series at every frequency, so at 2 kHz the error does not fall with
    the mesh while tim7's does, and the FE receptance is off by the order of C."""
    x = float(A0[10] + 0.29 * 0.7)
    c = 0.29 * 0.7 * 0.29 * 1.3 / (RAIL.GAK * 0.58)
    e4, e16 = (fe_errors("tim7-hat-static", n, [2000.0], x)[0] for n in (4, 16))
    assert e16 > 1.0 and abs(e16 / e4 - 1) < 0.1
    assert fe_errors("tim7", 16, [2000.0], x)[0] < 0.05
    m = TrackModel(table2("tim7-hat-static", 16))
    h = receptance(m, [x], [2000.0]).value[0, 0]
    ex = exact_receptance(TRACK0, x, [x], [2000.0])[0, 0]
    assert 0.5 * c < abs(h - ex) < 2 * c
    assert loaded_point(m, x).load.compliance == pytest.approx(c, rel=1e-12)


def test_pinned_pinned_frequency_converges(f_pp):
    """The mid-span peak of the FE track approaches the exact one (tim7 and hermite)."""
    for element in ("tim7", "hermite"):
        errs = [abs(characteristic_frequencies(TrackModel(table2(element, n))).pinned_pinned / f_pp - 1)
                for n in (1, 2, 4, 8)]
        assert errs[-1] < 2e-3 and errs[-1] < errs[0] / 4, (element, errs)


def test_characteristic_frequencies_match_the_exact_track():
    """Full-track resonance and the pinned–pinned antiresonance over the sleeper (tim7-hat: no hat there)."""
    cf = characteristic_frequencies(TrackModel(table2("tim7-hat", 4)))
    assert cf.full_track == pytest.approx(exact_peak(TRACK0, cf.x_sleeper, 60.0, 160.0), rel=1e-3)
    f = np.linspace(0.97, 1.03, 61) * cf.pinned_pinned_antiresonance
    mag = np.abs(exact_receptance(TRACK0, cf.x_sleeper, [cf.x_sleeper], f)[:, 0])
    assert 5 < np.argmin(mag) < 55  # the exact minimum lies within ±3 %
    assert cf.antiresonance is None  # the Table 2 supports' damping (ζ ≈ 0.7 for the sleeper) leaves none


# ============================================================================ reciprocity, supports, joint
@pytest.mark.parametrize("element", ELEMENTS)
def test_reciprocity(element):
    """u(x₂)/F(x₁) = u(x₁)/F(x₂) between standing wheels, for every element (D(ω) is symmetric), and the
    exact track agrees with the FE transfer receptance (tim7: within 3 %)."""
    x1, x2 = float(A0[5] + 0.2), float(A0[12] + 0.41)
    f = [50.0, 400.0, 1500.0]
    m = TrackModel(table2(element, 3))
    h = receptance_matrix(m, [x1, x2], f).value
    np.testing.assert_allclose(h[:, 0, 1], h[:, 1, 0], rtol=1e-10)
    ex = exact_receptance(TRACK0, x1, [x2], f)[:, 0]
    np.testing.assert_allclose(exact_receptance(TRACK0, x2, [x1], f)[:, 0], ex, rtol=1e-9)
    if element == "tim7":
        assert rel(h[:, 1, 0], ex).max() < 0.03


def test_reciprocity_across_a_joint():
    """On the jointed track (upper rail, bar, lower rail) too: a force on one rail, the response on the other."""
    from solver.joint import jointed_table2

    sc = jointed_table2()
    m = TrackModel(sc)
    x1, x2 = sc.joint_centre - 0.5, sc.joint_centre + 0.2
    h = receptance_matrix(m, [x1, x2], [30.0, 300.0, 1200.0]).value
    np.testing.assert_allclose(h[:, 0, 1], h[:, 1, 0], rtol=1e-9)
    assert np.all(np.abs(h[:, 0, 1]) > 0)
    with pytest.raises(ValueError, match="gap"):
        receptance(m, [sc.joint_centre], [100.0])


def test_hanging_sleeper_converges_to_the_exact_track():
    """Per-sleeper supports: sleeper 10 hangs (k_b = 0, no support damping). The receptance over it rises,
    and the FE converges to the exact track with the same per-sleeper arrays."""
    kb = np.full(21, 60e6)
    kb[10] = 0.0
    cb = np.full(21, 42e3)
    cb[10] = 0.0
    sc = table2("tim7", 8, support_stiffness=tuple(kb), support_damping=tuple(cb))
    f = [0.0, 100.0, 800.0]
    h = receptance(TrackModel(sc), [X_SLEEPER], f).value[:, 0]
    ex = exact_receptance(sc.track, X_SLEEPER, [X_SLEEPER], f)[:, 0]
    assert rel(h, ex).max() < 1e-3
    assert abs(h[0]) > 1.2 * abs(exact_receptance(TRACK0, X_SLEEPER, [X_SLEEPER], [0.0])[0, 0])


def test_rigid_supports_table1():
    """Railpads on rigid ground (k_b = ∞: no sleeper unknowns), against the exact track with k_p only."""
    from solver import koro_table1

    sc = koro_table1(elements_per_span=8, element="tim7")
    x = float(sc.track.sleeper_positions[22])
    f = [0.0, 300.0, 1200.0]
    h = receptance(TrackModel(sc), [x], f).value[:, 0]
    assert rel(h, exact_receptance(sc.track, x, [x], f)[:, 0]).max() < 2e-3


# ============================================================================ time domain
def harmonic_steady_state(model: TrackModel, x: float, f: float, periods: int = 60) -> complex:
    """u_c(t)/F of a force F cos ωt at x stepped with the project's trapezoidal step to steady state.

    The increment is docs/model.md §6 with the force's trapezoidal average F̄ = (F_M + F_M−1)/2:
    A_M Δy = Δt M w − Δt²/2 K̃ y + Δt²/2 T F̄. Without a hat this is the step algebra's own
    ``free_increment`` plus one ``band_solve`` with A0's factor; with the hat A_M = A0 − Δt²/4 C q qᵀ is
    solved by Sherman–Morrison on A0's factor. The force is ramped on over ``periods`` periods (raised
    cosine), then u_c is projected on e^{iωt} over the next ``periods`` periods."""
    dt = model.dt
    steps_per = round(1 / (f * dt))
    assert abs(steps_per * f * dt - 1) < 1e-12
    n = model.n_dof
    p = loaded_point(model, x).load
    nvec = np.zeros(n)
    nvec[p.n_idx] = p.n_val
    q = np.zeros(n)
    q[p.q_idx] = p.q_val
    c = p.compliance
    t_vec = nvec - c * q
    tr = track_arrays(model)
    st = State(np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(1), np.zeros(1), np.zeros(1),
               np.zeros(2, dtype=np.int64))
    ch = empty_channels(1, model.width)
    act = np.zeros(1, dtype=np.int64)
    rhs, z, dy = np.zeros(n), np.zeros(n), np.zeros(n)
    solve = model.step_factor.solve
    a0q = solve(q.copy())
    alpha = dt * dt / 4 * c
    omega = 2 * np.pi * f
    total = 2 * periods * steps_per
    ramp = periods * steps_per

    def force(k: int) -> float:
        env = 0.5 * (1 - math.cos(math.pi * min(k, ramp) / ramp))
        return env * math.cos(omega * k * dt)

    acc = 0j
    for k in range(1, total + 1):
        fbar = 0.5 * (force(k) + force(k - 1))
        free_increment(tr, st, ch, act, 0, rhs, z)  # A0⁻¹ (Δt M w − Δt²/2 K y)
        band_solve(tr.factor, 0.5 * dt * dt * (fbar * t_vec + c * (q @ st.y) * q), dy)
        inc = z + dy  # = A0⁻¹ r
        if c > 0:  # A_M⁻¹ r = A0⁻¹ r + α A0⁻¹q (qᵀ A0⁻¹ r)/(1 − α qᵀ A0⁻¹ q)
            inc = inc + alpha * a0q * (q @ inc) / (1 - alpha * (q @ a0q))
        st.w[:] = 2 * inc / dt - st.w
        st.y[:] += inc
        if k > ramp:
            acc += (t_vec @ st.y + c * force(k)) * np.exp(-1j * omega * k * dt)
    return 2 * acc / (total - ramp)


@pytest.mark.parametrize("element,x", [("tim7", X_SLEEPER), ("tim7", X_MID), ("tim7-hat-static", float(A0[10] + 0.2))])
def test_time_domain_matches_receptance_at_the_warped_frequency(element, x):
    """The trapezoidal rule maps e^{iωt} to s̃ = (2/Δt) i tan(ωΔt/2): its steady state at ω is the
    receptance at ω̃ = (2/Δt) tan(ωΔt/2). Δt = 1/4000 s, 500 Hz: ω̃/ω = 1.055, which moves the receptance
    by more than 1 %; at ω̃ the two agree within 1e-3."""
    dt, f = 1 / 4000, 500.0
    m = TrackModel(table2(element, 3, dt=dt))
    steady = harmonic_steady_state(m, x, f)
    f_warp = math.tan(math.pi * f * dt) / (math.pi * dt)
    h_warp, h = receptance(m, [x], [f_warp, f]).value[:, 0]
    assert abs(steady - h_warp) < 1e-3 * abs(h_warp)
    assert abs(steady - h) > 1e-2 * abs(h)


# ============================================================================ decay rate, shapes
def test_decay_rate_formula_on_an_exponential():
    """|A(x)|² = e^{−2βx} gives DR = 20 log10(e) β [dB/m] (dense sampling of the EN 15461 sum)."""
    x = np.linspace(0, 40.0, 4001)
    for beta in (0.5, 2.0):
        assert decay_rate_sum(x, np.exp(-2 * beta * x)) == pytest.approx(20 / math.log(10) * beta, rel=1e-3)


def test_decay_rate_against_the_exact_track():
    """Per band, from the FE transfer receptances (tim7, 8 el/span) and from the exact ones (same
    positions and band averaging, evaluated here): within 3 %. Longer track (41 sleepers)."""
    sc = table2("tim7", 8, n_sleepers=41)
    m = TrackModel(sc)
    dr = decay_rate(m, f_low=100.0, f_high=1600.0, per_band=6)
    x0 = dr.x_force
    centres = dr.band_centre
    lo, hi = centres * 2 ** (-1 / 6), centres * 2 ** (1 / 6)
    f = np.concatenate([np.geomspace(a, b, 8)[1:-1] for a, b in zip(lo, hi, strict=True)])
    ex = np.abs(exact_receptance(sc.track, x0, dr.x, f)) ** 2
    ms = ex.reshape(len(centres), 6, dr.x.size).mean(axis=1)
    ratio = ms / ms[:, :1]
    d = dr.x - x0
    w = np.gradient(d)
    w[[0, -1]] /= 2
    exact = 10 / math.log(10) / (ratio @ w)
    np.testing.assert_allclose(dr.value, exact, rtol=0.03)
    assert np.all(dr.value > 0)


def test_operating_shape_at_pinned_pinned_has_nodes_at_the_sleepers():
    """At the pinned–pinned frequency the rail bends between the sleepers: near the force, the rail moves
    over the sleepers far less than at mid-span. The shape equals the transfer receptance on its grid."""
    m = TrackModel(table2("tim7", 8))
    cf = characteristic_frequencies(m)
    ods = operating_shape(m, X_MID, cf.pinned_pinned)
    near = np.abs(ods.x - X_MID) < 3 * 0.58
    on_sleeper = near & np.isclose((ods.x - A0[0]) / 0.58 % 1, 0, atol=1e-6)
    mid = near & np.isclose((ods.x - A0[0]) / 0.58 % 1, 0.5, atol=1e-6)
    assert np.abs(ods.rail[on_sleeper]).max() < 0.25 * np.abs(ods.rail[mid]).min()
    tr = transfer_receptance(m, X_MID, ods.x, [cf.pinned_pinned])
    np.testing.assert_allclose(ods.rail, tr.value[0], rtol=1e-12, atol=1e-25)
    assert ods.point == pytest.approx(tr.point[0], rel=1e-12)


def test_operating_shape_at_full_track_resonance_moves_in_phase():
    """At the full-track resonance rail and sleepers move together, in phase, over the loaded region."""
    m = TrackModel(table2("tim7-hat", 3))
    cf = characteristic_frequencies(m)
    ods = operating_shape(m, X_SLEEPER, cf.full_track)
    near = np.abs(ods.sleeper_x - X_SLEEPER) < 1.0
    ph = np.angle(ods.sleeper[near] / ods.point)
    assert np.all(np.abs(ph) < np.pi / 4)
    assert np.all(np.abs(ods.sleeper[near]) > 0.3 * abs(ods.point))


def test_bad_inputs_name_the_parameter():
    m = TrackModel(table2("tim7-hat", 3))
    with pytest.raises(ValueError, match="not on the rail"):
        receptance(m, [-1.0], [100.0])
    with pytest.raises(ValueError, match="frequency"):
        receptance(m, [X_MID], [-5.0])
    with pytest.raises(ValueError, match="same hat segment"):
        receptance_matrix(m, [X_MID, X_MID + 0.1], [100.0])


# ============================================================================ solver.analysis.exact (the CLI's
# reference)
def test_solver_exact_equals_the_oracle():
    """solver/analysis/exact.py (vectorised, banded, used by `trackviz receptance --exact`) against this file's oracle:
    the Table 2 track with overhangs, a hanging sleeper, and rigid supports (Table 1)."""
    from solver import koro_table1
    from solver.analysis.exact import exact_receptance as product_exact
    from solver.analysis.exact import exact_transfer

    kb = np.full(21, 60e6)
    kb[7] = 0.0
    tracks = [koro_table2().track, table2(support_stiffness=tuple(kb)).track, koro_table1().track]
    f = np.array([0.0, 7.0, 100.0, 996.0, 2500.0])
    for tr in tracks:
        x = [float(tr.sleeper_positions[5]), float(tr.sleeper_positions[8] + 0.17)]
        got = product_exact(tr, RAIL, x, f).value
        want = np.stack([exact_receptance(tr, v, [v], f)[:, 0] for v in x], axis=1)
        np.testing.assert_allclose(got, want, rtol=1e-9)
        np.testing.assert_allclose(exact_transfer(tr, RAIL, [x[0]], [x[1]], f)[:, 0, 0],
                                   exact_receptance(tr, x[0], [x[1]], f)[:, 0], rtol=1e-9)
