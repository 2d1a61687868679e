"""The paper's Section 3 claim (Figs. 4–6): the moving hat removes the fictitious contact-force
fluctuation. Reference: tim7-hat at 32 elements per span. Independent reason: the mesh-converged
answer is formulation-independent; the coarse-mesh formulations are compared against it.

At Δt = 1/32000 s: the elements' time-step errors must be well below their mesh errors for the
comparison to measure the mesh (at 1/8000 s the 32-element references of tim7 and tim7-hat still
differ by 319 N RMS, as much as the 3-element hat from its reference, 231 N; at 1/32000 s 131 N
and 60 N; docs/model.md §7, "The consistent pair")."""

import dataclasses

import numpy as np
import pytest

from solver import RunControl, koro_table1, simulate

DT = 1 / 32000
STEPS = 9600  # 0.3 s at 100 km/h: 8.3 m, 14 sleeper spans


def contact_force(element: str, n_e: int) -> np.ndarray:
    sc = koro_table1(elements_per_span=n_e, element=element)
    sc = sc.replace(discretisation=dataclasses.replace(sc.discretisation, dt=DT),
                    run=RunControl(duration=STEPS * DT, end_position=None))
    return simulate(sc).contact_force[:, 0]


@pytest.fixture(scope="module")
def reference() -> np.ndarray:
    return contact_force("tim7-hat", 32)


def rms(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)))


@pytest.mark.slow
@pytest.mark.parametrize("n_e", [2, 3])
def test_hat_is_closest_to_the_fine_mesh_reference(reference, n_e):
    d_hat = rms(contact_force("tim7-hat", n_e), reference)
    d_tim7 = rms(contact_force("tim7", n_e), reference)
    d_herm = rms(contact_force("hermite", n_e), reference)
    print(f"n_e={n_e}: RMS to reference  tim7-hat {d_hat:.0f} N  tim7 {d_tim7:.0f} N  hermite {d_herm:.0f} N")
    static = 697.5 * 9.81 + 56_050.0
    assert d_hat < 0.0075 * static  # within 0.75 % of the static load (RMS)
    assert d_tim7 > 2.0 * d_hat  # measurably further: at least twice the hat's distance
    assert d_herm > 2.0 * d_hat
