"""The inertial moving hat (``tim7-hat``, docs/model.md §4, §6.1–6.2, solver/step/hat_state.py).

The oracles are independent of the code under test: the hats' overlap integrals by hand (closed
forms and fine numerical quadrature), the normal equations of an orthogonal projection checked with
the model's own sparse K and M (the transfer must leave a residual orthogonal to the new basis), the
projection theorem (the transfer never raises either energy), exact energy conservation of the
trapezoidal rule in a fixed basis, and convergence towards `tim7` on a fine mesh.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import run_for, short_track

from solver import Discretisation, Wheels, kmh, koro_table2
from solver.model.track_model import TrackModel
from solver.run.stepper import Stepper
from solver.step.channels import Channels, candidates, candidates_at, classify, law_positions
from solver.step.hat import HatArrays, hat_overlap
from solver.step.hat_state import hat_columns, save_hats, transfer_hats
from solver.step.work import make_work

SPAN = 0.58


# ============================================================================ the hat's integrals
@pytest.mark.parametrize("xa,xb", [(0.1, 0.1), (0.1, 0.4), (0.45, 0.2), (1e-6, 0.57), (0.29, 0.2900001)])
def test_hat_overlap_against_quadrature_and_closed_forms(xa, xb):
    """∫ w_a w_b and ∫ w_a' w_b' against a fine midpoint quadrature, and the slopes' closed form
    L/(x_hi (L - x_lo)) (w' is 1/x_c then -1/(L - x_c): three constant pieces)."""
    m, k = hat_overlap(SPAN, xa, xb)
    s = (np.arange(400_000) + 0.5) * SPAN / 400_000
    wa = np.where(s <= xa, s / xa, (SPAN - s) / (SPAN - xa))
    wb = np.where(s <= xb, s / xb, (SPAN - s) / (SPAN - xb))
    assert m == pytest.approx(np.sum(wa * wb) * SPAN / s.size, rel=1e-8)
    lo, hi = min(xa, xb), max(xa, xb)
    assert k == pytest.approx(SPAN / (hi * (SPAN - lo)), rel=1e-12)
    if xa == xb:
        assert m == pytest.approx(SPAN / 3, rel=1e-14)


def test_hat_mass_coupling_reproduces_the_hat_integrals():
    """m = ρA ∫ w N on the segment: N reproduces cubics exactly, so mᵀU for the nodal values of
    u = 1 and u = (x - a) gives ρA ∫ w and ρA ∫ w (x - a) (closed forms: L0/2 and L0 (L0 + x_c)/6)."""
    sc = koro_table2(elements_per_span=3)
    m = TrackModel(sc)
    hats = m.hats[0]
    rho_a = sc.rail.rhoA
    mesh = hats.mesh
    a = float(sc.track.sleeper_positions[10])
    for xc in (0.05, 0.3, 0.55):
        blk = hats.block(np.array([a + xc]))
        j = int(blk.segment[0])
        basis = hats.basis[j]
        mv = blk.m_local[0, : basis.size]
        one, lin = np.zeros(m.n_dof), np.zeros(m.n_dof)
        el = mesh.element
        for e in range(mesh.elem_dofs.shape[0]):
            d = mesh.elem_dofs[e]
            x0 = mesh.node_x[e]
            h = mesh.node_x[e + 1] - x0
            one[d[el.u_slice]] = [1.0, 0.0, 1.0, 0.0]
            lin[d[el.u_slice]] = [x0 - a, 1.0, x0 + h - a, 1.0]
        L0 = float(blk.mass[0] * 3 / rho_a)
        assert L0 == pytest.approx(sc.track.span, rel=1e-12)
        assert mv @ one[basis] == pytest.approx(rho_a * L0 / 2, rel=1e-12)
        assert mv @ lin[basis] == pytest.approx(rho_a * L0 * (L0 + xc) / 6, rel=1e-12)


def test_shape_fill_writes_the_hat_fill_s_n_and_segment():
    """``HatBuilder.shape_fill`` (N alone, the observation points of the inertial hat) writes what the
    whole ``hat_fill`` writes for N and the segment: inside spans, on a sleeper, on element nodes, at the
    rail's ends; the rows of wheels off the rail cleared from whatever they held."""
    m = TrackModel(koro_table2(elements_per_span=3))
    hats = m.hats[0]
    sb = hats.mesh.segment_bounds
    a = float(sb[5, 0])
    x = np.array([[a + 0.1, a], [a + 0.58 / 3, float(sb[0, 0])], [float(sb[-1, 1]), a + 0.41234]])
    on = np.array([[True, True], [True, False], [True, True]])
    shape, width = (3, 2, 1), m.width
    full = HatArrays(np.full(shape, 7, dtype=np.int64), *(np.full((*shape, width), 3.0) for _ in range(2)),
                     *(np.full(shape, 3.0) for _ in range(4)), np.full((*shape, width), 3.0), np.full(shape, 3.0))
    hats.fill(x, on, 0, 4, full)
    seg, n_local = np.full(shape, 7, dtype=np.int64), np.full((*shape, width), 3.0)
    hats.shape_fill(x, on, 0, 4, seg, n_local)
    np.testing.assert_array_equal(seg, full.seg)
    np.testing.assert_array_equal(n_local, full.n_local)
    assert seg[1, 1, 0] == -1 and not n_local[1, 1].any()
    assert seg[0, 0, 0] == 4 + 5 and n_local[0, 0, 0].sum() > 0.5  # (N sums to 1 on the deflections)


def test_the_inertial_hat_s_observation_is_n_and_the_hat_s_shape_at_the_step_s_end():
    """The candidates of a block of rolling steps on a continuous ``tim7-hat`` track observe at the step's
    end with N there (``HatBuilder.block``, the whole fill of one point) on the load's segment, and the
    load's hat's shape w(x_obs) by its closed form: (x - a)/x_c left of the peak, (L - (x - a))/(L - x_c)
    right of it; a step whose end is in another segment than its middle observes and loads at the end
    (weight 1). The block crosses a sleeper."""
    sc = koro_table2().replace(track=short_track(9), wheels=Wheels(positions=(2.3325,), speed=kmh(80)),
                               discretisation=Discretisation("tim7-hat", 3, 1 / 16000), run=run_for(0.02))
    m = TrackModel(sc)
    steps = np.arange(1, 301)
    cand = candidates(m, steps)
    x_end = m.wheel_positions(steps * m.dt).reshape(-1)
    blk = m.hats[0].block(x_end)
    mid = m.hats[0].block(law_positions(m, steps).reshape(-1))
    across = blk.segment != mid.segment
    assert across.sum() == 1  # step 200, whose end is past the sleeper at 2.61 m and its middle before it
    np.testing.assert_array_equal(cand.x_c[:, 0], np.where(across, blk.x_c, mid.x_c))
    np.testing.assert_array_equal(cand.n_obs[:, 0], blk.n_local)
    s = x_end - cand.seg_start[:, 0]
    xc, span = cand.x_c[:, 0], cand.seg_length[:, 0]
    w = np.where(s <= xc, s / xc, (span - s) / (span - xc))
    np.testing.assert_allclose(cand.obs_weight[~across, 0], w[~across], rtol=1e-14)
    assert cand.obs_weight[across, 0] == 1.0


# ============================================================================ the transfer
def _stepper(element: str = "tim7-hat", n_e: int = 3, speed: float = 80.0, n_sleepers: int = 9) -> Stepper:
    sc = koro_table2().replace(
        track=short_track(n_sleepers), wheels=Wheels(positions=(2.11,), speed=kmh(speed)),
        discretisation=Discretisation(element, n_e, 1 / 16000), run=run_for(0.02))
    return Stepper(TrackModel(sc), engine="reference")


def _energies(st: Stepper, ch: Channels, y: np.ndarray, w: np.ndarray) -> tuple[float, float]:
    """½ [y; η]ᵀ K_w [y; η] and ½ [w; η̇]ᵀ M_w [w; η̇] with the hats of ``ch`` (docs/model.md §4)."""
    m, tr = st.model, st.track
    ek, em = 0.5 * y @ (m.stiffness @ y), 0.5 * w @ (m.mass @ w)
    for c in np.nonzero(ch.active & (ch.hat_mass > 0))[0]:
        idx = tr.seg_dofs[ch.seg[c], : tr.seg_size[ch.seg[c]]]
        ek += ch.eta[c] * (ch.k_local[c, : idx.size] @ y[idx]) + 0.5 * ch.hat_stiffness[c] * ch.eta[c] ** 2
        em += ch.eta_v[c] * (ch.m_local[c, : idx.size] @ w[idx]) + 0.5 * ch.hat_mass[c] * ch.eta_v[c] ** 2
    return ek, em


def _transfer(st: Stepper, dx: float, seed: int):
    """A random state on the stepper's hat, moved by ``transfer_hats`` to the hat of the wheel at
    x + dx: (old channels, old y, w; new channels, new y, w)."""
    rng = np.random.default_rng(seed)
    n = st.model.n_dof
    old = Channels(*(v.copy() for v in st.ch))
    c = int(np.nonzero(old.hat_mass > 0)[0][0])
    y, w = rng.standard_normal(n) * 1e-4, rng.standard_normal(n) * 1e-2
    old.eta[c], old.eta_v[c] = rng.standard_normal() * 1e-4, rng.standard_normal() * 1e-2
    ch = Channels(*(v.copy() for v in old))
    st2 = st.st._replace(y=y.copy(), w=w.copy())
    save_hats(ch)
    x_new = st.model.wheel_positions(st.time) + dx
    classify(st.track, candidates_at(st.model, np.atleast_2d(x_new)), ch, st2, 0)
    assert transfer_hats(st.track, ch, st2, make_work(ch.active.size, st.model.width), np.zeros(n))
    return c, old, y, w, ch, st2.y, st2.w


@pytest.mark.parametrize("rows", [None, 16])  # the slot's columns fit its rows / reach beyond them
@pytest.mark.parametrize("long", [False, True])  # a short track (one full solve) / a long one (local solves)
def test_hat_columns_are_k_and_m_inverse_times_the_hat_s_couplings(rows, long):
    """``hat_columns``' K⁻¹k and M⁻¹m (from the segment's cached columns K⁻¹e_q, M⁻¹e_q, or solved where they
    do not fit the slot's rows) against sparse direct solves with the model's K and M, in the span and after
    the hat has moved into the next one; zero outside their windows."""
    import scipy.sparse.linalg as spla

    st = _stepper(n_sleepers=61) if long else _stepper()
    m, tr = st.model, st.track
    ch = Channels(*(v.copy() for v in st.ch))
    if rows is not None:
        ch = ch._replace(mcols=np.zeros((*ch.mcols.shape[:3], rows)), mcol_seg=np.full_like(ch.mcol_seg, -1))
    c = int(np.nonzero(ch.hat_mass > 0)[0][0])
    seg0 = ch.seg[c]
    for dx in (0.0, 0.1, 0.5):
        save_hats(ch)
        x = m.wheel_positions(st.time) + dx
        classify(tr, candidates_at(m, np.atleast_2d(x)), ch, st.st, 0)
        hat_columns(tr, ch, c, np.zeros(m.n_dof))
        idx = tr.seg_dofs[ch.seg[c], : tr.seg_size[ch.seg[c]]]
        for col, mat, vec, w0 in ((ch.zk[c], m.stiffness, ch.k_local[c], 0), (ch.zm[c], m.mass, ch.m_local[c], 2)):
            load = np.zeros(m.n_dof)
            load[idx] = vec[: idx.size]
            exact = spla.spsolve(mat.tocsc(), load)
            assert np.abs(col - exact).max() <= 1e-11 * np.abs(exact).max()
            lo, hi = ch.z_win[c, w0], ch.z_win[c, w0 + 1]
            assert not col[:lo].any() and not col[hi:].any()
        assert ((ch.mcol_win[c, :, 2] < 0) == (rows is not None)).all()
    assert ch.seg[c] == seg0 + 1 and ch.mcol_seg[c] == ch.seg[c]


@pytest.mark.parametrize("dx", [1e-3, 0.05, 0.2, 0.45])  # in the span, and into the next one
def test_transfer_is_the_orthogonal_projection(dx):
    """The residual of the displacement transfer is K-orthogonal to every rail DOF's shape function and
    to the new hat, that of the velocity M-orthogonal (the normal equations of the two projections,
    docs/model.md §6.2), checked with the model's sparse K and M and hand-derived overlaps."""
    st = _stepper()
    c, old, y0, w0, ch, y1, w1 = _transfer(st, dx, seed=1)
    m, tr = st.model, st.track
    rho_a, gak = m.base.rail.rhoA, m.base.rail.GAK

    def scatter(vec, seg):
        out = np.zeros(m.n_dof)
        out[tr.seg_dofs[seg, : tr.seg_size[seg]]] = vec[: tr.seg_size[seg]]
        return out

    k_old, k_new = scatter(old.k_local[c], old.seg[c]), scatter(ch.k_local[c], ch.seg[c])
    m_old, m_new = scatter(old.m_local[c], old.seg[c]), scatter(ch.m_local[c], ch.seg[c])
    res_k = m.stiffness @ (y0 - y1) + k_old * old.eta[c] - k_new * ch.eta[c]
    res_m = m.mass @ (w0 - w1) + m_old * old.eta_v[c] - m_new * ch.eta_v[c]
    scale_k = np.abs(m.stiffness @ y0).max()
    scale_m = np.abs(m.mass @ w0).max()
    assert np.abs(res_k).max() < 1e-9 * scale_k
    assert np.abs(res_m).max() < 1e-9 * scale_m
    same = ch.seg[c] == old.seg[c]
    x_old, x_new = old.x_c[c], ch.x_c[c]
    lo, hi = min(x_old, x_new), max(x_old, x_new)
    kappa = gak * SPAN / (hi * (SPAN - lo)) if same else 0.0  # GAK ∫ w_new' w_old'
    s = (np.arange(200_000) + 0.5) * SPAN / 200_000
    hat = lambda x: np.where(s <= x, s / x, (SPAN - s) / (SPAN - x))  # noqa: E731
    mu = rho_a * np.mean(hat(x_new) * hat(x_old)) * SPAN if same else 0.0
    xi, lam = ch.hat_stiffness[c], ch.hat_mass[c]
    hat_k = k_new @ (y0 - y1) + kappa * old.eta[c] - xi * ch.eta[c]
    hat_m = m_new @ (w0 - w1) + mu * old.eta_v[c] - lam * ch.eta_v[c]
    assert abs(hat_k) < 1e-9 * (abs(k_new @ y0) + xi * abs(ch.eta[c]) + 1e-30)
    assert abs(hat_m) < 1e-6 * (abs(m_new @ w0) + lam * abs(ch.eta_v[c]))


@pytest.mark.parametrize("seed", range(6))
def test_transfer_never_raises_either_energy(seed):
    """The projection theorem: ½‖·‖²_K and ½‖·‖²_M of the state after the transfer are at most those
    before, for random states and moves; a hat that does not move leaves the state as it was."""
    st = _stepper()
    dx = [2e-4, 0.01, 0.1, 0.3, 0.5, 0.58][seed]
    c, old, y0, w0, ch, y1, w1 = _transfer(st, dx, seed)
    ek0, em0 = _energies(st, old, y0, w0)
    ek1, em1 = _energies(st, ch, y1, w1)
    assert ek1 <= ek0 * (1 + 1e-12) and em1 <= em0 * (1 + 1e-12)
    assert ek1 < ek0 and em1 < em0  # a random state is not in the new basis: something is removed
    c, old, y0, w0, ch, y1, w1 = _transfer(st, 0.0, seed)
    np.testing.assert_array_equal(y1, y0)
    np.testing.assert_array_equal(w1, w0)
    assert ch.eta[c] == old.eta[c] and ch.eta_v[c] == old.eta_v[c]


# ============================================================================ the step in time
def _undamped(element: str, n_e: int, speed_kmh: float, steps: int, lift: float, dt: float = 1 / 16000,
              n_sleepers: int = 11) -> tuple[Stepper, np.ndarray, np.ndarray]:
    sc = koro_table2().replace(
        track=short_track(n_sleepers, pad_damping=0.0, support_damping=0.0),
        wheels=Wheels(positions=(1.93,), speed=kmh(speed_kmh), initial_lift=lift),
        discretisation=Discretisation(element, n_e, dt), run=run_for(steps * dt, start="rest"))
    st = Stepper(TrackModel(sc))
    energies, forces = [st.energy()], []
    for _ in range(steps // 20):
        ch = st.advance(20)
        energies.append(st.energy())
        forces.append(ch.rows.force[:, 0])
    return st, np.array(energies), np.concatenate(forces)


@pytest.mark.slow
def test_dropped_standing_wheel_conserves_energy_exactly():
    """Standing wheel dropped 0.2 mm on the undamped track: in a fixed basis the trapezoidal rule with
    the hat's rows and the discrete-gradient force conserves E exactly (docs/model.md §6.1), through
    loss and regain of contact: drift below 1e-9 of E over 4000 steps."""
    _, e, f = _undamped("tim7-hat", 3, 0.0, 4000, 2e-4)
    assert np.abs(e - e[0]).max() <= 1e-9 * abs(e[0])
    assert (f == 0).sum() > 50 and (f > 0).sum() > 50


@pytest.mark.slow
def test_stable_over_meshes_speeds_and_steps():
    """1–32 elements per span × 0–400 km/h × Δt from 1/4000 to 1/64000 s on the undamped track, wheel
    from rest: the contact force stays bounded, and the total energy grows no more than with `tim7`,
    which has no hat and so no transfer, within 1.5× and 1 J (E0 ≈ -31 J; a wheel moving over a vibrating
    rail exchanges energy with it whatever the element: at 32 per span, 400 km/h and 1/4000 s both gain
    the same ~145 J over 0.13 s). An unstable transfer grows without bound: reusing the amplitude with
    the new shape grew by 10³–10⁹ E0 (docs/model.md §4)."""
    grid = [(1, 400.0, 1 / 64000), (3, 0.0, 1 / 4000), (3, 400.0, 1 / 4000), (8, 200.0, 1 / 16000),
            (16, 50.0, 1 / 64000), (32, 400.0, 1 / 4000)]
    for n_e, v, dt in grid:
        steps = int(min(0.05, 2.9 / max(kmh(v), 1e-9)) / dt) // 20 * 20
        _, e, f = _undamped("tim7-hat", n_e, v, steps, 0.0, dt)
        _, e_ref, f_ref = _undamped("tim7", n_e, v, steps, 0.0, dt)
        w = 62.9e3
        assert np.all(np.isfinite(f)) and f.max() < 1.5 * max(f_ref.max(), 2 * w), (n_e, v, dt)
        gain, gain_ref = e.max() - e[0], e_ref.max() - e_ref[0]
        assert gain <= 1.5 * max(gain_ref, 0.0) + 1.0, (n_e, v, dt, gain, gain_ref)


@pytest.mark.slow
def test_no_growth_over_ten_seconds_of_travel():
    """10 s at 50 km/h (139 m, 245 sleepers, Δt = 1/8000 s) on the damped Table 2 track: the contact
    force's fluctuation about the static load in the last second is that of the second second
    (sleeper passing, a periodic steady state), within 10 %, and it never leaves ±15 % of W."""
    sc = koro_table2()
    track = short_track(245, pad_damping=sc.track.pad_damping, support_damping=sc.track.support_damping)
    a = track.sleeper_positions
    sc = sc.replace(track=track, wheels=Wheels(positions=(float(a[2]) + 0.1,), speed=kmh(50)),
                    discretisation=Discretisation("tim7-hat", 3, 1 / 8000), run=run_for(10.0))
    st = Stepper(TrackModel(sc))
    w = float(st.model.static_wheel_load[0])
    f = []
    while st.status == "running":
        f.append(st.advance(8000, every=4).rows.force[:, 0])
    p = np.concatenate(f) - w
    per_s = 2000
    assert st.status == "finished" and p.size == 10 * per_s
    second, last = p[per_s : 2 * per_s], p[-per_s:]
    assert np.std(last) == pytest.approx(np.std(second), rel=0.1)
    assert np.abs(p[per_s:]).max() < 0.15 * w


def test_refinement_check_says_when_it_cannot_see_the_error():
    """The study's convergence check refines the mesh: for the massless hat, whose dynamic error does
    not fall with the mesh, its table says so; for the converging elements it says nothing."""
    from solver.joint import jointed_table2
    from trackviz.sweep import StudyResult

    static = jointed_table2(element="tim7-hat-static")
    assert "does not converge" in static.base.discretisation.refinement_note
    assert jointed_table2().base.discretisation.refinement_note == ""
    assert "does not converge" in StudyResult(rows=[], results=[], scenarios=[static], checked=True).table()
    assert "note" not in StudyResult(rows=[], results=[], scenarios=[jointed_table2()], checked=True).table()


def _corrugation_force(element: str, n_e: int, lam: float, amp: float = 0.5e-6, n_sleepers: int = 27):
    """The contact force's amplitude at v/λ from a corrugation at 50 km/h on the Table 2 track: the run
    with corrugation minus the one without (the sleeper passing), projected through a Hann window."""
    import dataclasses
    import math

    from solver import RunControl, Simulation
    from solver.model.params import Excitation
    from solver.model.roughness import Corrugation

    sc = koro_table2(elements_per_span=n_e, element=element)
    tr = dataclasses.replace(sc.track, n_sleepers=n_sleepers)
    a = tr.sleeper_positions
    base = sc.replace(track=tr, wheels=dataclasses.replace(sc.wheels, positions=(float(a[4]),)),
                      run=RunControl(end_position=float(a[n_sleepers - 5])))
    corr = base.replace(excitation=Excitation(corrugation=Corrugation(wavelength=lam, amplitude=amp)))
    r0, r1 = Simulation(base).run(), Simulation(corr).run()
    dp = r1.contact_force[:, 0] - r0.contact_force[:, 0]
    x, t = r1.wheel_x[:, 0], r1.time
    sel = (x >= a[6]) & (x <= a[6] + lam * math.floor((a[n_sleepers - 7] - a[6]) / lam))
    win = np.hanning(sel.sum())
    ph = np.exp(-2j * math.pi * kmh(50) / lam * t[sel])
    r_amp = 2 * np.sum(win * amp * np.sin(2 * math.pi * x[sel] / lam) * ph) / np.sum(win)
    return 2 * np.sum(win * dp[sel] * ph) / np.sum(win), r_amp, base


@pytest.mark.slow
@pytest.mark.parametrize("f", [150.0, 463.0])
def test_corrugation_force_at_three_elements_per_span(f):
    """tim7-hat at 3 elements per span against tim7 at 32 (no hat: an independent element, converged
    here) within 1 %, and against the linear theory P = r / (α_w + α_c + ᾱ_r) with the exact rail
    receptance ᾱ_r averaged over a span (tests/test_frequency.py's oracle) within 3 % (the span
    average itself is about 2 % off near 500 Hz; the trapezoidal rule's frequency warp ω̃ is applied).
    The massless hat is off by more than 1 % at 150 Hz and 10 % at 463 Hz (measured 1.8 %, 14.7 %)."""
    import math

    from test_frequency import exact_receptance

    lam = kmh(50) / f
    p_hat, r_amp, base = _corrugation_force("tim7-hat", 3, lam)
    p_ref, _, _ = _corrugation_force("tim7", 32, lam)
    p_static, _, _ = _corrugation_force("tim7-hat-static", 3, lam)
    assert abs(p_hat) / abs(p_ref) == pytest.approx(1.0, abs=0.01)
    assert abs(abs(p_static) / abs(p_ref) - 1) > (0.01 if f < 300 else 0.1)
    model = TrackModel(base)
    dt, w = base.discretisation.dt, model.static_wheel_load[0]
    ow = 2 / dt * math.tan(math.pi * f * dt)
    k_h = 1.5 * base.contact.stiffness ** (2 / 3) * w ** (1 / 3)
    a, span = base.track.sleeper_positions, base.track.span
    xs = a[13] + np.linspace(0, span, 24, endpoint=False)
    ar = np.mean([exact_receptance(base.track, x, [x], [ow / (2 * math.pi)])[0, 0] for x in xs])
    p_lin = r_amp / (-1 / (model.wheel_mass[0] * ow**2) + 1 / k_h + ar)
    assert abs(p_hat) / abs(p_lin) == pytest.approx(1.0, abs=0.03)


def _flat_peak(element: str, n_e: int, speed_kmh: float) -> tuple[float, int]:
    from solver import RunControl, Simulation
    from solver.model.params import Excitation
    from solver.model.wheel_flat import WheelFlat

    flat = WheelFlat(depth=1e-3, kind="rounded", position=1.0)
    sc = koro_table2(speed_kmh=speed_kmh, element=element, elements_per_span=n_e)
    x0 = sc.wheels.positions[0]
    sc = sc.replace(excitation=Excitation(flats=(flat,)),
                    run=RunControl(end_position=x0 + flat.position + flat.flat_length + 0.4))
    f = Simulation(sc).run().contact_force[:, 0]
    return float(f.max()), int((f == 0).sum())


@pytest.mark.slow
def test_flat_landing_at_three_elements_per_span():
    """A 1 mm rounded flat at 100 km/h: the wheel leaves the rail and lands. The landing's peak with
    tim7-hat at 3 elements per span is within 2 % of tim7 at 32 (no hat; measured 0.1 %); the massless
    hat over-predicts it by more than 10 % (measured +22 % at 3 per span, +19 % at 32)."""
    ref, lost_ref = _flat_peak("tim7", 32, 100.0)
    peak, lost = _flat_peak("tim7-hat", 3, 100.0)
    assert lost > 5 and lost_ref > 5  # the wheel really left the rail
    assert peak == pytest.approx(ref, rel=0.02)
    assert _flat_peak("tim7-hat-static", 3, 100.0)[0] > 1.1 * ref


def _ripple(element: str, n_e: int) -> float:
    """Peak-to-peak contact force [N] over the middle four spans at 100 km/h (the sleeper passing)."""
    from solver import Simulation

    sc = koro_table2(speed_kmh=100.0, element=element, elements_per_span=n_e)
    r = Simulation(sc).run()
    a = sc.track.sleeper_positions
    x = r.wheel_x[:, 0]
    f = r.contact_force[(x > a[8]) & (x < a[12]), 0]
    return float(f.max() - f.min())


@pytest.mark.slow
def test_sleeper_passing_ripple_at_three_elements_per_span():
    """The element-scale fictitious response stays removed: tim7-hat's sleeper-passing ripple at 100 km/h
    at 3 elements per span within 3 % of the converged value, taken from tim7 (no hat) at 16 and 32 per
    span extrapolated at its order at the load, h¹ (measured: 7.15 kN against 7.27 kN; the massless hat
    6.97 kN at 3 per span and 6.87 kN at 32)."""
    t16, t32 = _ripple("tim7", 16), _ripple("tim7", 32)
    converged = 2 * t32 - t16
    assert abs(t32 / t16 - 1) < 0.03  # in the asymptotic range
    assert _ripple("tim7-hat", 3) == pytest.approx(converged, rel=0.03)


def test_moving_inertial_hat_energy_balance_with_the_consistent_pair():
    """On a plain undamped track the inertial hat's load sits at the step's middle and its amplitude η
    (a DOF of that basis) is observed at the step's end with the hat's shape there, w = w_{M−½}(x_M)
    (docs/model.md §7, "The consistent pair"). Within each step the energy then changes by exactly
    the moving geometry's and the moving load's work, Σ P̄ [h′ − δ_old + (T − O)ᵀΔy + (1 − w)(C qᵀΔy + Δη)]
    (h′ the compression of the start state), to 1e-9 of W·20 µm; w differs from 1 (the test can fail)."""
    import dataclasses

    from solver.step import kernel as K
    from solver.step.channels import candidates, rail_deflection

    sc = koro_table2(speed_kmh=100.0)
    sc = sc.replace(track=dataclasses.replace(sc.track, pad_damping=0.0, support_damping=0.0),
                    run=dataclasses.replace(sc.run, duration=150 * sc.discretisation.dt, end_position=None))
    st = Stepper(TrackModel(sc))
    m, tr, ch, s, scr = st.model, st.track, st.ch, st.st, st._loop.scratch
    w_load = 697.5 * 9.81 + 56_050.0
    worst, weights = 0.0, []
    for step in range(1, 151):
        K.begin_step(tr, candidates(m, np.array([step])), ch, s, 0, scr)
        e_start = st.energy(step_law=True)
        c = int(np.nonzero(ch.active)[0][0])
        h_start, d_old = s.u[c // tr.n_rails] - rail_deflection(tr, ch, s, c) + ch.offset[c], ch.delta[c]
        y_start, eta_start = s.y.copy(), ch.eta[c]
        st.step()
        dofs = tr.seg_dofs[ch.seg[c], : tr.seg_size[ch.seg[c]]]
        dy = s.y[dofs] - y_start[dofs]
        qdy = ch.q_local[c, : len(dofs)] @ dy
        moved = ((ch.t_local[c, : len(dofs)] - ch.t_obs[c, : len(dofs)]) @ dy
                 + (1.0 - ch.obs_weight[c]) * (ch.compliance[c] * qdy + ch.eta[c] - eta_start))
        work = scr.pbar[0] * (h_start - d_old + moved)
        worst = max(worst, abs(st.energy(step_law=True) - e_start - work))
        weights.append(ch.obs_weight[c])
    assert worst < 1e-9 * w_load * 2e-5
    assert ch.hat_mass[c] > 0.0 and min(weights) < 1.0 - 1e-4
