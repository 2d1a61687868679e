"""Hertz theory of a wheel tread on a rail crown: the elliptical contact and the constant k_c of
P = k_c δ^{3/2} (docs/model.md §7, §9).

The wheel tread is a cylinder of radius R with its axis lateral, the rail head a cylinder of crown
radius R_c with its axis along the rail. Near the contact the gap is h = A x² + B y² with
A = 1/(2R) (along the rail) and B = 1/(2R_c) (across it). Hertz's solution (K. L. Johnson,
*Contact Mechanics*, 1985, §4.2) is an ellipse with semi-axes a (along the direction of the smaller
curvature) and b, eccentricity e² = 1 − (b/a)², pressure p0 √(1 − (x/a)² − (y/b)²), and with
K(e), E(e) the complete elliptic integrals of the first and second kind:

    B/A = ((a/b)² E − K) / (K − E)          (fixes e, whatever the load)
    a³  = 3 P (K − E) / (2π E* e² A_min)     (A_min the smaller of A, B)
    δ   = 3 P K / (2π a E*),   p0 = 3 P / (2π a b)

so P = k_c δ^{3/2} with k_c independent of P. E* is the contact modulus,
1/E* = (1 − ν_w²)/E_w + (1 − ν_r²)/E_r.

The paper's wheel (Table 2: R = 0.43 m, E = 206 GPa, ν = 0.3, a cylindrical tread) on the crown of
a JIS 50 kg N rail gives :data:`HERTZ_K_TABLE2` = 9.07·10¹⁰ N/m^1.5 (δ = 78.3 µm, semi-axes 6.0 mm
along and 4.7 mm across the rail, p0 = 1.07 GPa under the static wheel load of 62.9 kN), the
project's default. Jenkins et al.'s empirical fit for worn profiles (:func:`jenkins_constant`,
H. H. Jenkins et al., Railway Eng. J. 3 (1974) 2–16) gives 1.14·10¹¹, 26 % stiffer; it stays
available as ``Contact(stiffness="jenkins")``. The crown radius is 300 mm: the 50 kg N head is a
three-centre profile 13R + 80R + 300R, the 300 mm arc on top (保線ウィキ "50kgNレール",
http://hosenwiki.com/index.php?title=50kgNレール; the same 300 mm crown as UIC 60).
"""

from __future__ import annotations

import math
import sys
from typing import NamedTuple

from ..validation import check_positive, check_range

#: the crown radius of a JIS 50 kg N rail head [m] (module docstring)
CROWN_RADIUS_50N = 0.30
#: the wheel of the paper's Table 2: radius [m], Young's modulus [Pa], Poisson ratio
TABLE2_WHEEL_RADIUS, TABLE2_E, TABLE2_NU = 0.43, 206e9, 0.3


class Materials(NamedTuple):
    """Young's moduli [Pa] and Poisson ratios of wheel and rail."""

    wheel_E: float = TABLE2_E
    wheel_nu: float = TABLE2_NU
    rail_E: float = TABLE2_E
    rail_nu: float = TABLE2_NU

    def check(self) -> Materials:
        for part in ("wheel", "rail"):
            check_range(f"{part}_E", getattr(self, f"{part}_E"), low=1e6, high=1e13)
            check_range(f"{part}_nu", getattr(self, f"{part}_nu"), low=0.0, high=0.5, high_open=True)
        return self

    @property
    def contact_modulus(self) -> float:
        """E* with 1/E* = (1 − ν_w²)/E_w + (1 − ν_r²)/E_r [Pa]."""
        return 1.0 / ((1 - self.wheel_nu**2) / self.wheel_E + (1 - self.rail_nu**2) / self.rail_E)


#: the paper's steel (Table 2) for wheel and rail
STEEL = Materials()


class HertzEllipse(NamedTuple):
    """Hertz's elliptical contact: semi-axes along (a_x) and across (b_y) the rail [m], peak
    pressure [Pa], approach [m] and load [N]."""

    a_x: float
    b_y: float
    p0: float
    delta: float
    load: float


def complete_elliptic(m: float) -> tuple[float, float]:
    """K(m) and E(m), the complete elliptic integrals of the first and second kind of parameter
    m = e² in [0, 1), by the arithmetic–geometric mean (Abramowitz & Stegun 17.6): with a₀ = 1,
    b₀ = √(1 − m), c₀ = √m and a, b, c → (a + b)/2, √(ab), (a − b)/2, K = π/(2 a_∞) and
    E = K (1 − Σₙ 2ⁿ⁻¹ cₙ²). It converges quadratically (some ten steps at m = 1 − 10⁻¹⁵).

    (Here rather than scipy.special's, with scipy.optimize's root finder: the solver computes
    :data:`HERTZ_K_TABLE2` when it is imported, and those two packages were 170 modules and some
    0.6 s of every import of it.)"""
    m = check_range("m", m, low=0.0, high=1.0, high_open=True)
    a, b = 1.0, math.sqrt(1.0 - m)
    total, weight = 0.5 * m, 0.5
    for _ in range(64):  # (converged in at most some ten: a − b then stays within a few ulp of a)
        if a - b <= 4.0 * sys.float_info.epsilon * a:
            break
        a, b, c = 0.5 * (a + b), math.sqrt(a * b), 0.5 * (a - b)
        weight *= 2.0
        total += weight * c * c
    k = math.pi / (2.0 * a)
    return k, k * (1.0 - total)


def _eccentricity_squared(ratio: float) -> float:
    """e² of the ellipse for the curvature ratio B/A >= 1 (module docstring): B/A grows with e², so
    bisection on (0, 1) to the last bit of the double."""
    if ratio <= 1.0 + 1e-12:
        return 0.0

    def f(m: float) -> float:
        k, e = complete_elliptic(m)
        return (e / (1.0 - m) - k) / (k - e) - ratio

    lo, hi = 1e-14, 1.0 - 1e-15
    while True:
        mid = 0.5 * (lo + hi)
        if mid <= lo or mid >= hi:
            return mid
        if f(mid) < 0.0:
            lo = mid
        else:
            hi = mid


def hertz_ellipse(load: float, wheel_radius: float, crown_radius: float, materials: Materials = STEEL) -> HertzEllipse:
    """Hertz's contact of the wheel tread (radius R, axis lateral) on the rail crown (radius R_c,
    axis along the rail) under ``load`` [N] (module docstring)."""
    check_positive("load", load)
    check_positive("wheel_radius", wheel_radius)
    check_positive("crown_radius", crown_radius)
    e_star = materials.check().contact_modulus
    a_curv, b_curv = 0.5 / wheel_radius, 0.5 / crown_radius
    lo, hi = min(a_curv, b_curv), max(a_curv, b_curv)
    m = _eccentricity_squared(hi / lo)
    if m == 0.0:  # circular: a³ = 3 P R'/(4 E*) with R' = 1/(2A)
        a = (3 * load / (8 * e_star * lo)) ** (1 / 3)
        return HertzEllipse(a, a, 3 * load / (2 * math.pi * a * a), 3 * load / (4 * a * e_star), load)
    k, e = complete_elliptic(m)
    major = (3 * load * (k - e) / (2 * math.pi * e_star * m * lo)) ** (1 / 3)
    minor = major * math.sqrt(1.0 - m)
    delta = 3 * load * k / (2 * math.pi * major * e_star)
    p0 = 3 * load / (2 * math.pi * major * minor)
    a_x, b_y = (major, minor) if a_curv <= b_curv else (minor, major)
    return HertzEllipse(a_x, b_y, p0, delta, load)


def hertz_constant(wheel_radius: float, crown_radius: float, materials: Materials = STEEL) -> float:
    """k_c of P = k_c δ^{3/2} [N/m^1.5] for the wheel tread on the rail crown (module docstring)."""
    h = hertz_ellipse(1.0, wheel_radius, crown_radius, materials)  # k_c does not depend on the load
    return float(h.load / h.delta**1.5)


def jenkins_constant(wheel_radius: float) -> float:
    """The empirical k_c of Jenkins et al. (1974) for worn profiles [N/m^1.5]:
    G = 3.86 R^-0.115 · 10⁻⁸ m/N^(2/3), k_c = G^-3/2."""
    return (3.86 * check_positive("wheel_radius", wheel_radius) ** -0.115 * 1e-8) ** -1.5


#: Hertz k_c of the paper's wheel (Table 2) on a JIS 50 kg N crown (R_c = 300 mm) [N/m^1.5]
HERTZ_K_TABLE2 = hertz_constant(TABLE2_WHEEL_RADIUS, CROWN_RADIUS_50N)
#: Jenkins et al. (1974) k_c for the Table 2 wheel (R = 0.43 m) [N/m^1.5], about 26 % stiffer
HERTZ_K_JENKINS = jenkins_constant(TABLE2_WHEEL_RADIUS)
#: k_c by name, for ``Contact(stiffness=...)`` (TOML ``stiffness = "jenkins"``, ``--set contact.stiffness=jenkins``)
NAMED_STIFFNESS = {"hertz": HERTZ_K_TABLE2, "jenkins": HERTZ_K_JENKINS}
