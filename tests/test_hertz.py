"""Hertz theory of the wheel on the rail crown (solver/model/hertz.py): the complete elliptic integrals
against scipy.special, the ellipse against its closed-form limits, and the import that needs neither
scipy.special nor scipy.optimize."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.special import ellipe, ellipk

from solver.model.hertz import STEEL, complete_elliptic, hertz_ellipse


@pytest.mark.parametrize("m", [0.0, 1e-12, 1e-6, 0.1, 0.3, 0.5, 0.7, 0.9, 0.99, 1 - 1e-6, 1 - 1e-12])
def test_complete_elliptic_integrals_are_scipys(m):
    k, e = complete_elliptic(m)
    assert k == pytest.approx(float(ellipk(m)), rel=1e-14)
    assert e == pytest.approx(float(ellipe(m)), rel=1e-13)


def test_complete_elliptic_integrals_limits():
    """K(0) = E(0) = π/2; E(1) = 1 and K ≈ ln(4/√(1 − m)) as m → 1 (A&S 17.3.26)."""
    assert complete_elliptic(0.0) == (math.pi / 2, math.pi / 2)
    m = 1 - 1e-14
    k, e = complete_elliptic(m)
    assert e == pytest.approx(1.0, abs=1e-12)
    assert k == pytest.approx(math.log(4 / math.sqrt(1 - m)), rel=1e-12)


@pytest.mark.parametrize("m", [-0.1, 1.0, 2.0, math.nan, "0.5", None])
def test_complete_elliptic_refuses_a_parameter_outside_0_1(m):
    with pytest.raises((ValueError, TypeError), match="m"):
        complete_elliptic(m)


def test_the_ellipse_fits_its_curvature_ratio_and_the_circle():
    """The eccentricity solves B/A = ((a/b)² E − K)/(K − E) (Johnson §4.2) for the Table 2 wheel on
    the 300 mm crown; equal radii give the circle of a³ = 3PR/(4E*) with R the relative radius."""
    h = hertz_ellipse(62.9e3, 0.43, 0.30)
    major, minor = max(h.a_x, h.b_y), min(h.a_x, h.b_y)
    m = 1 - (minor / major) ** 2
    k, e = float(ellipk(m)), float(ellipe(m))
    assert ((major / minor) ** 2 * e - k) / (k - e) == pytest.approx(0.43 / 0.30, rel=1e-9)
    c = hertz_ellipse(1e4, 0.5, 0.5)
    a = (3 * 1e4 * 0.5 / (4 * STEEL.contact_modulus)) ** (1 / 3)  # crossed cylinders of R: the sphere of R
    np.testing.assert_allclose([c.a_x, c.b_y], [a, a], rtol=1e-12)
    assert c.delta == pytest.approx(a * a / 0.5, rel=1e-12)


def test_importing_the_solver_loads_neither_scipy_special_nor_optimize():
    code = ("import sys, solver, solver.joint, solver.model.presets; print(sorted({m.split('.')[1] "
            "for m in sys.modules if m.startswith(('scipy.special', 'scipy.optimize'))}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
