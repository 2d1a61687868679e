"""The default scenario runs to the end and carries the static wheel load on average."""

import numpy as np

from solver import koro_table2, simulate
from solver.model.params import RunControl


def test_default_scenario_runs_and_carries_the_load():
    sc = koro_table2()
    sc = sc.replace(run=RunControl(duration=0.02, end_position=None))
    res = simulate(sc)
    assert res.status == "finished"
    w = 697.5 * 9.81 + 56_050.0
    # mean contact force over the run equals the wheel's weight plus load within 2 %
    assert abs(np.mean(res.contact_force[:, 0]) - w) < 0.02 * w
