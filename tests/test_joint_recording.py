"""A jointed run's recording read back equals the solver's Result (rerun.chunk.RrdReader, strict mode).

The reference is an independent ``JointSimulation`` run of the same scenario; expected geometry is
computed here from its arrays with the documented drawing rules (trackviz.joint): rail z = −e·u,
bar z = BAR_Z − e·u_bar at y = BAR_Y, bolts from the rail to the bar at each bolt.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from solver import Result, RunControl
from solver.joint import EdgeContactTable, JointScenario, JointSimulation, RailJoint, jointed_table2
from trackviz import scenarios as S
from trackviz.cli import main
from trackviz.joint import BAR_Y, BAR_Z
from trackviz.readback import blueprint_view_names, entity_paths, properties, read_component, read_scalars
from trackviz.recorder import LogOptions
from trackviz.runner import record_run

RERUN = str(Path(sys.executable).with_name("rerun"))
EXAG = 300.0
GEOM_EVERY = 4


@pytest.fixture(autouse=True)
def strict():
    rr.set_strict_mode(True)
    yield
    rr.set_strict_mode(False)


def short_joint(speed_kmh: float = 150.0, gap_mm: float = 14.0, before: float = 0.25, after: float = 0.25,
                **joint) -> JointScenario:
    """The paper's jointed track, the wheel running from ``before`` m ahead of the joint to ``after`` m past it."""
    sc = jointed_table2(speed_kmh=speed_kmh, gap_mm=gap_mm)
    xj = sc.joint_centre
    b = sc.base
    base = b.replace(wheels=dataclasses.replace(b.wheels, positions=(xj - before,)),
                     run=RunControl(end_position=xj + after))
    return sc.replace(base=base, joint=dataclasses.replace(sc.joint, **joint))


def flat(arr, depth: int, width: int) -> np.ndarray:
    rows = len(arr)
    for _ in range(depth):
        arr = arr.flatten()
    return np.asarray(arr).reshape(rows, -1, width)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> tuple[JointScenario, Path, Result]:
    rr.set_strict_mode(True)
    sc = short_joint()
    path = tmp_path_factory.mktemp("joint") / "joint.rrd"
    out = record_run(sc, path, options=LogOptions(exaggeration=EXAG, geometry_every=GEOM_EVERY,
                                                chunk_rows=37))  # events straddle chunks
    assert out.result.status == "finished"
    rr.set_strict_mode(False)
    ref = JointSimulation(sc).run()
    assert ref.status == "finished"
    f = ref.rail_contact_force[:, 0]
    assert np.any((f[:, 0] > 0) & (f[:, 1] > 0)), "the short scenario must show two-point contact"
    return sc, path, ref


def test_contact_by_rail_at_every_step_equals_the_solver(recorded):
    _, path, ref = recorded
    steps, F = read_scalars(path, "/series/contact_by_rail")
    np.testing.assert_array_equal(steps, ref.step)
    assert F.shape == (ref.n_rows, 2)  # one wheel: [upper, lower]
    f = ref.rail_contact_force[:, 0, :]
    # kN (to round-off); absent (NaN) on a rail not touched
    np.testing.assert_allclose(F, np.where(f > 0, f, np.nan) * 1e-3, rtol=1e-15, atol=0)
    _, total = read_scalars(path, "/series/contact_force")
    np.testing.assert_allclose(total[:, 0], ref.rail_contact_force[:, 0].sum(axis=1) * 1e-3, rtol=1e-12, atol=1e-12)
    # the per-rail series names say which rail is which
    _, names = read_component(path, "/series/contact_by_rail", "SeriesLines:names", index=None)
    assert [n.split(":")[-1].strip() for n in names.to_pylist()[-1]] == [
        "contact force on the upper rail [kN]", "contact force on the lower rail [kN]"]


def test_two_rails_are_two_strips_ending_at_the_gap(recorded):
    sc, path, ref = recorded
    steps, strips = read_component(path, "/track/rail", "LineStrips3D:strips")
    rows = np.nonzero(ref.step % GEOM_EVERY == 0)[0]
    np.testing.assert_array_equal(steps, ref.step[rows])
    xj, g = sc.joint_centre, sc.joint.gap
    up, lo = ref.x_grid < xj, ref.x_grid > xj
    per_row = strips.to_pylist()
    assert all(len(r) == 2 for r in per_row)
    for k, row in zip(rows[[0, len(rows) // 2, -1]], [per_row[0], per_row[len(rows) // 2], per_row[-1]], strict=True):
        upper, lower = np.array(row[0]), np.array(row[1])
        np.testing.assert_allclose(upper[:, 0], ref.x_grid[up], atol=1e-6)
        np.testing.assert_allclose(lower[:, 0], ref.x_grid[lo], atol=1e-6)
        assert upper[-1, 0] == pytest.approx(xj - g / 2, abs=1e-6)
        assert lower[0, 0] == pytest.approx(xj + g / 2, abs=1e-6)
        np.testing.assert_allclose(upper[:, 2], -EXAG * ref.rail_u[k, up], rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(lower[:, 2], -EXAG * ref.rail_u[k, lo], rtol=1e-6, atol=1e-6)
    _, still = read_component(path, "/track/rail_undeformed", "LineStrips3D:strips", index=None)
    assert len(still.to_pylist()[-1]) == 2
    _, prof = read_component(path, "/profile/rail_u", "LineStrips2D:strips")
    assert all(len(r) == 2 for r in prof.to_pylist())


def test_joint_bar_and_bolts_follow_the_solver(recorded):
    sc, path, ref = recorded
    paths = entity_paths(path)
    assert {"/track/joint/bar", "/track/joint/bolts", "/track/joint/label"} <= set(paths)
    # the joint's label stands clear of the force arrow and its label: well below the arrow's lower end
    _, lab = read_component(path, "/track/joint/label", "Points3D:positions", index=None)
    _, org = read_component(path, "/wheels/0/force", "Arrows3D:origins")
    _, vec = read_component(path, "/wheels/0/force", "Arrows3D:vectors")
    tip = np.array([o[0][2] + v[0][2] for o, v in zip(org.to_pylist(), vec.to_pylist(), strict=True)])
    assert lab.to_pylist()[-1][0][2] < tip.min() - 0.3
    rows = np.nonzero(ref.step % GEOM_EVERY == 0)[0]
    steps, bar = read_component(path, "/track/joint/bar", "LineStrips3D:strips")
    np.testing.assert_array_equal(steps, ref.step[rows])
    pts = flat(bar, 3, 3)  # (G, n_bar, 3): one strip per row
    np.testing.assert_allclose(pts[:, :, 0], np.broadcast_to(ref.bar_x, pts[:, :, 0].shape), atol=1e-6)
    np.testing.assert_allclose(pts[:, :, 1], BAR_Y, atol=1e-7)
    np.testing.assert_allclose(pts[:, :, 2], BAR_Z - EXAG * ref.bar_u[rows], rtol=1e-6, atol=1e-6)
    assert np.ptp(ref.bar_u[rows]) > 0  # the bar does move

    _, bolts = read_component(path, "/track/joint/bolts", "LineStrips3D:strips")
    offsets, on_lower = sc.joint.tie_springs()
    xb = sc.joint_centre + offsets
    seg = flat(bolts, 3, 3).reshape(len(rows), len(xb), 2, 3)
    xj = sc.joint_centre
    up, lo = ref.x_grid < xj, ref.x_grid > xj
    for j, x in enumerate(xb):
        on = lo if on_lower[j] else up
        u_rail = np.array([np.interp(x, ref.x_grid[on], ref.rail_u[k, on]) for k in rows])
        u_bar = np.array([np.interp(x, ref.bar_x, ref.bar_u[k]) for k in rows])
        np.testing.assert_allclose(seg[:, j, :, 0], x, atol=1e-6)
        np.testing.assert_allclose(seg[:, j, 0, 2], -EXAG * u_rail, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(seg[:, j, 1, 2], BAR_Z - EXAG * u_bar, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(seg[:, j, 1, 1], BAR_Y, atol=1e-7)


def _events(path: Path) -> list[tuple[int, str]]:
    steps, text = read_component(path, "/events", "TextLog:text")
    return [(int(s), t[0]) for s, t in zip(steps, text.to_pylist(), strict=True)]


def test_events_at_the_gap_and_for_two_point_contact(recorded):
    sc, path, ref = recorded
    ev = _events(path)
    f = ref.rail_contact_force[:, 0]
    both = (f[:, 0] > 0) & (f[:, 1] > 0)
    begins = ref.step[1:][both[1:] & ~both[:-1]]
    ends = ref.step[1:][~both[1:] & both[:-1]]
    assert len(begins) >= 1
    assert [s for s, t in ev if "two-point contact begins" in t] == list(begins)
    assert [s for s, t in ev if "two-point contact ends" in t] == list(ends)
    assert begins[0] == ref.step[np.argmax(both)]  # exactly where both rail forces are first > 0
    cross = [s for s, t in ev if "crosses the joint gap" in t]
    assert cross == [int(ref.step[np.argmax(ref.wheel_x[:, 0] >= sc.joint_centre)])]
    first_lower = [s for s, t in ev if "first load on the lower rail" in t]
    assert first_lower == [int(ref.step[np.argmax(f[:, 1] > 0)])]


def test_properties_hold_the_joint_parameters(recorded, capsys):
    sc, path, ref = recorded
    props = properties(path)
    j = props["joint"]
    assert j["gap_mm"] == pytest.approx(14.0)
    assert j["location"] == "suspended"
    assert j["centre_m"] == pytest.approx(ref.extra["joint"]["centre"])
    assert json.loads(j["bolts"]) == dataclasses.asdict(sc.joint.bolts)
    assert json.loads(j["tie_offsets_m"]) == pytest.approx(sc.joint.tie_springs()[0].tolist())
    stored = json.loads(j["json"])
    assert stored["gap"] == sc.joint.gap and stored["bar"] == dataclasses.asdict(sc.joint.bar)
    assert stored["edge_table"]["kappa"] == list(sc.joint.edge_table.kappa)
    assert props["trackviz"]["track"] == "jointed"
    assert any(v.startswith("Contact force, total and on each rail [kN]") for v in blueprint_view_names(path))
    assert main(["info", str(path)]) == 0
    assert "joint        gap 14 mm, suspended" in capsys.readouterr().out
    assert main(["info", "--full", str(path)]) == 0
    out = capsys.readouterr().out
    assert "[joint]" in out and "gap_mm" in out and "14.0" in out


def test_rrd_verify_passes(recorded):
    _, path, _ = recorded
    r = subprocess.run([RERUN, "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr


def _toml(path: Path, sc: JointScenario, extra: str = "") -> Path:
    x0, x1 = sc.base.wheels.positions[0], sc.base.run.end_position
    path.write_text(f'preset = "koro-joint"\nname = "tiny-joint"\n[wheels]\npositions = [{x0!r}]\nspeed = '
                    f'{sc.base.wheels.speed!r}\n[run]\nend_position = {x1!r}\n[joint]\ngap = {sc.joint.gap!r}\n'
                    + extra)
    return path


def test_cli_run_toml_joint_with_csv_columns_per_rail(tmp_path, capsys):
    sc = short_joint(before=0.12, after=0.08)
    toml = _toml(tmp_path / "j.toml", sc)
    out, csv = tmp_path / "j.rrd", tmp_path / "j.csv"
    assert main(["run", str(toml), "-o", str(out), "--csv", str(csv), "-q", "--colour-by", "moment"]) == 0
    text = capsys.readouterr().out
    assert "joint at x" in text and "lower rail" in text
    ref = JointSimulation(sc).run()
    head = csv.read_text().splitlines()[0].split(",")
    data = np.genfromtxt(csv, delimiter=",", skip_header=1)  # empty fields (no rail under the wheel) -> NaN
    assert "w0_contact_force_upper_N" in head and "w0_contact_force_lower_N" in head
    rail_u = data[:, head.index("w0_rail_u_m")]
    np.testing.assert_array_equal(np.isnan(rail_u), np.isnan(ref.rail_u_under_wheel[:, 0]))
    over_gap = np.abs(ref.wheel_x[:, 0] - sc.joint_centre) < sc.joint.gap / 2 - 3e-3  # > 3 mm from both ends
    assert np.all(np.isnan(rail_u[over_gap])) and over_gap.sum() >= 3  # no rail under a wheel over the gap
    # a rail the wheel does not touch carries no force: an empty field, not 0 (docs/usage.md)
    x = ref.wheel_x[:, 0] - sc.joint_centre
    for r, name, away in ((0, "upper", x > sc.joint.gap), (1, "lower", x < -sc.joint.gap)):
        col = data[:, head.index(f"w0_contact_force_{name}_N")]
        f = ref.rail_contact_force[:, 0, r]
        assert away.sum() >= 3 and np.all(np.isnan(col[away])) and not np.any(col == 0.0)
        np.testing.assert_array_equal(col[f > 0], f[f > 0])
        assert np.all(np.isnan(col[f <= 0]))
    # coloured rail: two-point segments, none bridging the gap
    _, strips = read_component(out, "/track/rail", "LineStrips3D:strips")
    segs = np.array(strips.to_pylist()[0])
    assert len(segs) == len(ref.x_grid) - 2
    assert not np.any((segs[:, 0, 0] < sc.joint_centre) & (segs[:, 1, 0] > sc.joint_centre))


def test_gap_option_turns_a_continuous_scenario_into_a_jointed_one(tmp_path):
    sc = short_joint(before=0.05, after=0.02)
    cont = tmp_path / "c.toml"
    x0, x1 = sc.base.wheels.positions[0], sc.base.run.end_position
    cont.write_text(f'preset = "koro-table2"\n[wheels]\npositions = [{x0!r}]\n[run]\nend_position = {x1!r}\n')
    built = S.apply(S.load(str(cont)), S.Overrides(gap_mm=9.0, joint_location="suspended", step_mm=0.5,
                                                   dip_mm=0.4, dip_length_mm=300.0))
    assert isinstance(built, JointScenario)
    assert built.joint == dataclasses.replace(RailJoint(), gap=0.009, height_mismatch=0.0005, dip_depth=0.0004,
                                              dip_length=0.3)
    out = tmp_path / "c.rrd"
    assert main(["run", str(cont), "--gap", "9", "-o", str(out), "-q"]) == 0
    assert properties(out)["joint"]["gap_mm"] == pytest.approx(9.0)
    assert "/track/joint/bar" in entity_paths(out)


def test_toml_joint_table_with_bar_bolts_and_edge_table(tmp_path):
    (tmp_path / "k.csv").write_text("s_mm,kappa,alpha\n-40,0.3,1.3\n0,0.5,1.4\n10,1,1.5\n")
    toml = _toml(tmp_path / "t.toml", short_joint(), 'location = "supported"\nedge_table = "k.csv"\n'
                 '[joint.bar]\nlength = 0.6\n[joint.bolts]\nstiffness = 5e8\n')
    sc = S.load(str(toml))
    assert isinstance(sc, JointScenario)
    assert sc.joint.location == "supported" and sc.joint.bar.length == 0.6 and sc.joint.bolts.stiffness == 5e8
    assert sc.joint.edge_table == EdgeContactTable((-0.04, 0.0, 0.01), (0.3, 0.5, 1.0), (1.3, 1.4, 1.5))
    sc2 = S.apply(sc, S.Overrides(settings=("joint.bar.length=0.7", "joint.gap=0.004", "track.pad_stiffness=7e7")))
    assert sc2.joint.bar.length == 0.7 and sc2.joint.gap == 0.004 and sc2.base.track.pad_stiffness == 7e7
    holes = S.apply(sc, S.Overrides(settings=("joint.bolts.offsets=[-0.195, -0.065, 0.065, 0.195]",)))
    assert holes.joint.bolts.offsets == (-0.195, -0.065, 0.065, 0.195) and holes.joint.bolts.stiffness == 5e8
    with pytest.raises(S.ScenarioError, match="unknown field"):
        S.load(str(_toml(tmp_path / "bad.toml", short_joint(), "wobble = 1\n")))
