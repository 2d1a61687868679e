"""``trackviz joint-sensitivity`` (solver/joint/sensitivity.py, trackviz/joint_sensitivity.py) on the
short ``--quick`` wheel path: a batched point equals a single run of a scenario built here with the
solver's API; the CSV's trends are the ratios of its own peaks; the tornado PNG and the side-by-side
recording are written; the levels change what they say they change."""

from __future__ import annotations

import csv
import dataclasses
import math

import numpy as np
import pytest

from solver import RunControl
from solver.analysis.peaks import interpolated_peak
from solver.joint import Bolts, EdgeContactTable, jointed_table2, run_case
from solver.joint import sensitivity as SN
from trackviz.cli import main
from trackviz.joint_sensitivity import QUICK_PATH_M
from trackviz.readback import entity_paths, read_scalars


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    d = tmp_path_factory.mktemp("sens")
    code = main(["joint-sensitivity", "--quick", "--params", "tie_positions", "--no-combine", "--workers", "1",
                 "--out-dir", str(d), "--name", "s", "-q"])
    with (d / "s.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    return code, d, rows


def test_a_batched_point_equals_a_single_run(quick):
    code, _, rows = quick
    assert code == 0
    assert [r["variant"] for r in rows] == ["baseline", "tie_positions=bolt holes"]
    # built here: the bolt holes of a JIS 4-hole bar, short path; 150 km/h ends first in its batch, 50 km/h
    # runs on alone (the case a batch's compaction could spoil: docs/verification.md)
    for v in (150, 50):
        sc = jointed_table2(speed_kmh=v, gap_mm=3)
        j = dataclasses.replace(sc.joint, gap=0.003, bolts=Bolts(offsets=(-0.195, -0.065, 0.065, 0.195)))
        xj = sc.joint_centre
        b = sc.base.replace(wheels=dataclasses.replace(sc.base.wheels, positions=(xj - QUICK_PATH_M[0],)),
                            run=RunControl(end_position=xj + QUICK_PATH_M[1]))
        single = run_case(sc.replace(base=b, joint=j))[0].peak_force_lower_kN
        assert float(rows[1][f"peak_v{v}-g3_kN"]) == pytest.approx(single, rel=1e-9)
    assert float(rows[1]["peak_v150-g3_kN"]) != pytest.approx(float(rows[0]["peak_v150-g3_kN"]), rel=1e-3)


def test_the_csv_trends_are_the_ratios_of_its_peaks(quick):
    _, _, rows = quick
    for r in rows:
        p = {k: float(v) for k, v in r.items() if k.startswith("peak_")}
        assert float(r["gap_rise_50"]) == pytest.approx(p["peak_v50-g14_kN"] / p["peak_v50-g3_kN"])
        assert float(r["speed_rise_3"]) == pytest.approx(p["peak_v150-g3_kN"] / p["peak_v50-g3_kN"])
        assert float(r["speed_ratio_14"]) == pytest.approx(p["peak_v150-g14_kN"] / p["peak_v50-g14_kN"])
        assert float(r["change_v50-g3_pct"]) == pytest.approx(
            100 * (p["peak_v50-g3_kN"] / float(rows[0]["peak_v50-g3_kN"]) - 1))


def test_the_tornado_png_and_the_side_by_side_recording(quick):
    _, d, rows = quick
    png = (d / "s.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 30_000
    rrd = d / "s.rrd"
    paths = set(entity_paths(rrd))
    for v, g in SN.CASES:
        assert f"/sens/v{v:g}-g{g:g}/00-baseline" in paths
        assert f"/sens/v{v:g}-g{g:g}/01-tie_positions_bolt_holes" in paths
    x_um, f = read_scalars(rrd, "/sens/v150-g3/01-tie_positions_bolt_holes", index="wheel_from_joint_um")
    assert x_um.min() >= -300_000 and x_um.max() <= 300_000  # from the joint centre, within the window
    # the table holds the study's peak, the vertex of the parabola through the largest sample and its
    # neighbours (solver/analysis/peaks.py): the recorded curve's samples (equally spaced in x) give it again
    f = np.asarray(f, dtype=float).reshape(len(x_um), -1)[:, 0]
    ok = np.isfinite(f)
    assert interpolated_peak(x_um[ok].astype(float), f[ok])[0] == pytest.approx(float(rows[1]["peak_v150-g3_kN"]),
                                                                                rel=1e-6)
    assert "/sensitivity/table" in paths


def test_trends_and_thresholds_of_synthetic_peaks():
    peaks = {(50.0, 3.0): 65.0, (50.0, 6.0): 90.0, (50.0, 14.0): 150.0,
             (150.0, 3.0): 97.5, (150.0, 6.0): 120.0, (150.0, 14.0): 145.0}
    t = SN.trends(peaks)
    assert t == pytest.approx({"gap_rise_50": 150 / 65, "speed_rise_3": 1.5, "speed_ratio_14": 145 / 150})
    assert SN.reproduced(t) == {"gap_rise_50": True, "speed_rise_3": True, "speed_ratio_14": True}
    assert SN.distance(t) == pytest.approx(abs(math.log(145 / 150)))
    flat = dict.fromkeys(peaks, 70.0)
    assert SN.reproduced(SN.trends(flat)) == {"gap_rise_50": False, "speed_rise_3": False, "speed_ratio_14": True}
    assert math.isnan(SN.trends({})["gap_rise_50"])


def test_levels_change_what_they_name():
    sc = jointed_table2(speed_kmh=50, gap_mm=6)
    by = {p.key: p for p in SN.parameters()}
    assert all(sum(lv.default for lv in p.levels) == 1 for p in by.values())  # one default each
    assert len(by) >= 7 and all(len(p.levels) >= 2 for p in by.values())

    def level(key, lab):
        return next(lv for lv in by[key].levels if lv.label == lab).apply(sc)

    assert level("tie_stiffness", "1").joint.bolts.stiffness == 1e9
    assert level("unsprung_mass", "1000").base.wheels.mass == 1000.0
    assert level("step", "+0.5").joint.height_mismatch == pytest.approx(5e-4)
    sup = level("location", "supported")
    assert np.isclose(sup.base.track.sleeper_positions, sup.joint_centre).any()
    # the joint sleepers: the two either side of the suspended joint, nothing else changed
    pads = level("joint_pads", "4").base.track.pad_stiffness_array()
    a = np.asarray(sc.base.track.sleeper_positions)
    near = np.sort(np.argsort(np.abs(a - sc.joint_centre))[:2])
    assert a[near[0]] < sc.joint_centre < a[near[1]]
    assert np.all(pads[near] == 240e6) and np.all(np.delete(pads, near) == 60e6)


def test_the_held_table_holds_the_minus_15_mm_value():
    table = EdgeContactTable.default()
    held = SN.held_table(table)
    s = np.linspace(table.s_min, 0.08, 400)
    k15 = np.interp(-0.015, table.s, table.kappa)  # the computed κ at −15 mm, interpolated here
    k, a = held.at(s)
    k0, a0 = table.at(s)
    assert np.allclose(k[s <= -0.015], k15) and np.allclose(a[s <= -0.015], np.interp(-0.015, table.s, table.alpha))
    assert np.allclose(k[s >= -0.013], k0[s >= -0.013]) and np.allclose(a[s >= -0.013], a0[s >= -0.013])
    assert held.s_min == table.s_min


def test_bad_params_exit_2_with_one_line(tmp_path, capsys):
    assert main(["joint-sensitivity", "--params", "nope", "--out-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--params" in err and "tie_stiffness" in err and len(err.strip().splitlines()) == 1
