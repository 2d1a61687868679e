"""Contact laws: the step force is the discrete gradient of the contact energy (docs/model.md §7)."""

import numpy as np
import pytest

from solver.step import contact as C

K = 1.14e11


class Law:
    """A contact law (kind, c, alpha) of ``solver.step.contact``, evaluated on 1-element arrays, with an
    optional rail-edge geometry (radius, dx)."""

    def __init__(self, kind: int, c: float, alpha: float = 1.5) -> None:
        self.args = (kind, c, alpha)

    def force(self, d):
        return np.array([C.force(*self.args, float(d[0]))])

    def energy(self, d):
        return np.array([C.energy(*self.args, float(d[0]))])

    def inverse_force(self, p):
        return np.array([C.inverse_force(*self.args, float(p[0]))])

    def step_force(self, a, b, c, geo=None):
        radius, dx2 = (0.43, 0.0) if geo is None else (geo.radius, geo.dx**2)
        pbar, dpbar, h, dh = C.step_force(*self.args, float(a[0]), float(b[0]), float(c[0]), radius, dx2)
        return np.array([pbar]), np.array([dpbar]), h, dh


class Edge:
    def __init__(self, radius: float, dx: float) -> None:
        self.radius, self.dx = radius, dx

    def kinematic(self, d):
        return np.array([C.edge_kinematic(self.radius, self.dx**2, float(d[0]))[0]])


def HertzContact(k):
    return Law(C.POWER, k, 1.5)


def LinearContact(k):
    return Law(C.LINEAR, k)


def PowerLawContact(c, alpha):
    return Law(C.POWER, float(c[0]), float(alpha[0]))


LAWS = [HertzContact(K), LinearContact(2e9)]
#: (new, old) compressions: in contact, contact made, contact lost, no contact, equal, tiny
PAIRS = [(8e-5, 6e-5), (5e-5, -2e-5), (-1e-5, 4e-5), (-1e-5, -3e-5), (7e-5, 7e-5), (1e-9, 6e-5)]


def one(v: float) -> np.ndarray:
    return np.array([v])


def step_force(law, a: float, b: float, c: float) -> tuple[float, float]:
    pbar, dpbar, _, _ = law.step_force(one(a), one(b), one(c))
    return float(pbar[0]), float(dpbar[0])


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("c", [0.0, 2e-10])
def test_step_force_is_the_discrete_gradient_of_the_series_energy(law, c):
    """P̄ (d_M - d_M-1) = Ψ(d_M) - Ψ(d_M-1), with d = δ + C P(δ), Ψ = Φ(δ) + C P(δ)²/2."""

    def psi(d: float) -> float:
        p = float(law.force(one(d))[0])
        return float(law.energy(one(d))[0]) + 0.5 * c * p * p

    def total(d: float) -> float:
        return d + c * float(law.force(one(d))[0])

    for a, b in PAIRS:
        if a != b:
            pbar, _ = step_force(law, a, b, c)
            assert pbar * (total(a) - total(b)) == pytest.approx(psi(a) - psi(b), rel=1e-12, abs=1e-18)


@pytest.mark.parametrize("law", LAWS)
def test_step_force_derivative_matches_finite_differences(law):
    for a, b in PAIRS:
        for c in (0.0, 3e-10):
            if abs(a) < 1e-8:
                continue
            h = 1e-6 * abs(a)
            fd = (step_force(law, a + h, b, c)[0] - step_force(law, a - h, b, c)[0]) / (2 * h)
            assert step_force(law, a, b, c)[1] == pytest.approx(fd, rel=1e-5, abs=1e-3)


def test_equal_compressions_give_the_hertz_force():
    law = HertzContact(K)
    assert step_force(law, 7e-5, 7e-5, 1e-10)[0] == pytest.approx(K * 7e-5**1.5, rel=1e-14)
    assert law.inverse_force(law.force(one(7e-5)))[0] == pytest.approx(7e-5, rel=1e-14)


def test_power_law_with_hertz_exponent_equals_hertz():
    hz, pw = HertzContact(K), PowerLawContact(np.array([K]), np.array([1.5]))
    for a, b in PAIRS:
        for c in (0.0, 2e-10):
            p_power = pw.step_force(one(a), one(b), one(c))[0]
            p_hertz = hz.step_force(one(a), one(b), one(c))[0]
            np.testing.assert_allclose(p_power, p_hertz, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("alpha", [1.2, 1.5, 1.8])
@pytest.mark.parametrize("dx", [0.0, 0.004, 0.007])
def test_edge_step_force_is_the_discrete_gradient_in_the_kinematic_variable(alpha, dx):
    """At a rail edge the kinematic variable is s = R - √((R-δ)² - dx²); P̄ Δs = ΔΦ exactly, and
    ∂P̄/∂δ_M matches finite differences."""
    law = PowerLawContact(np.array([3e10]), np.array([alpha]))
    geo = Edge(0.43, dx)
    for a, b in PAIRS:
        if a == b:
            continue
        pbar, dpbar, _, _ = law.step_force(one(a), one(b), one(0.0), geo)
        ds = geo.kinematic(one(a)) - geo.kinematic(one(b))
        dphi = law.energy(one(a)) - law.energy(one(b))
        assert pbar[0] * ds[0] == pytest.approx(dphi[0], rel=1e-11, abs=1e-18)
        if abs(a) > 1e-8:
            h = 1e-6 * abs(a)
            up = law.step_force(one(a + h), one(b), one(0.0), geo)[0]
            down = law.step_force(one(a - h), one(b), one(0.0), geo)[0]
            fd = (up - down) / (2 * h)
            assert dpbar[0] == pytest.approx(fd[0], rel=1e-4, abs=1e-2)
