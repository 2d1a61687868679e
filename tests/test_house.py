"""One scenario interface, one route in, derived quantities once (issue 27).

The panel and the CLI build a scenario by the same route (``trackviz.scenarios.build``); here their
scenario is compared with one written out by hand from the solver's presets. The unit conversions and
limits are checked against their definitions (1 m/s = 3.6 km/h, 1 m = 1000 mm, the documented
ranges), and the import graph of ``solver/run/simulation.py`` is read from the sources: it must not reach
the joint package, which imports it.
"""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from solver import Discretisation, Wheels, koro_table2
from solver.joint import EdgeContactTable, JointBar, JointScenario, RailJoint, jointed_table2
from solver.limits import MAX_GAP_MM, MAX_SPEED_KMH
from solver.model.presets import PRESETS
from solver.units import kmh, mm, to_kmh, to_mm
from trackviz import scenarios as S
from trackviz.panel.params import PanelParams, build_scenario

SOLVER = Path(__file__).resolve().parents[1] / "solver"


def test_the_panel_builds_what_the_presets_give_by_hand():
    p = PanelParams(scenario="jointed", speed_kmh=80.0, gap_mm=9.0, elements_per_span=4, element="tim7", dt_us=50.0)
    sc = build_scenario(p)
    want = jointed_table2(speed_kmh=80.0, gap_mm=9.0, elements_per_span=4, element="tim7")
    want = want.with_base(want.base.replace(discretisation=Discretisation("tim7", 4, p.dt), name=p.name()))
    assert sc == want
    cont = build_scenario(dataclasses.replace(p, scenario="continuous", contact="linear"))
    assert cont.joint is None and cont.contact.law == "linear" and cont.contact.stiffness == 2000e6
    assert cont.track == koro_table2(speed_kmh=80.0).track and cont.wheels.speed == pytest.approx(80 / 3.6)


def test_the_cli_route_rebuilds_only_the_parts_it_changes():
    sc = S.build("koro-table2", S.Overrides(elements_per_span=5, speed_kmh=100.0))
    ref = koro_table2(speed_kmh=100.0)
    assert sc.discretisation == Discretisation(ref.discretisation.element, 5, ref.discretisation.dt)
    assert (sc.track, sc.wheels, sc.run, sc.contact) == (ref.track, ref.wheels, ref.run, ref.contact)
    jointed = S.build("koro-table2", S.Overrides(gap_mm=7.0))  # --gap on a continuous track: the default joint
    assert jointed.joint == RailJoint(gap=0.007) and jointed.base.track == ref.track


def test_both_scenario_kinds_answer_base_joint_and_with_base():
    c, j = koro_table2(), jointed_table2()
    assert c.base is c and c.joint is None and c.with_base(c.replace(name="x")).name == "x"
    moved = j.with_base(j.base.replace(name="y"))
    assert isinstance(moved, JointScenario) and moved.joint == j.joint and moved.name == "y"
    joint_preset = PRESETS["koro-joint"](speed_kmh=150.0)
    assert joint_preset.name == "koro-joint" and joint_preset.joint.gap == 0.006
    assert joint_preset.base.wheels.speed == pytest.approx(150 / 3.6)


def test_units_and_limits():
    assert kmh(36.0) == pytest.approx(10.0, rel=1e-15) and to_kmh(10.0) == pytest.approx(36.0, rel=1e-15)
    assert mm(6.0) == pytest.approx(0.006, rel=1e-15) and to_mm(0.014) == pytest.approx(14.0, rel=1e-15)
    with pytest.raises(TypeError, match="speed_kmh"):
        kmh("50")
    Wheels(speed=kmh(MAX_SPEED_KMH))
    with pytest.raises(ValueError, match=r"wheels\.speed"):
        Wheels(speed=kmh(MAX_SPEED_KMH + 1.0))
    with pytest.raises(S.ScenarioError, match=f"allowed 0 to {MAX_GAP_MM:g} mm"):
        S.build("koro-joint", S.Overrides(gap_mm=MAX_GAP_MM + 1.0))
    wide = EdgeContactTable((-0.05, 0.0), (1.0, 1.0), (1.5, 1.5))  # a table that reaches over a 50 mm gap
    RailJoint(gap=mm(MAX_GAP_MM), edge_table=wide, bar=JointBar(length=0.6))
    with pytest.raises(ValueError, match=r"joint\.gap"):
        RailJoint(gap=mm(MAX_GAP_MM + 1.0), edge_table=wide, bar=JointBar(length=0.6))


def _imports(path: Path, package: str) -> set[str]:
    """The solver modules a file imports (lazily too; not those under ``if TYPE_CHECKING``)."""
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and getattr(node.test, "id", "") == "TYPE_CHECKING":
            node.body = []
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level:
            parts = package.split(".")
            base = ".".join(parts[: len(parts) - node.level + 1])
            names = [f"{base}.{node.module}"] if node.module else [f"{base}.{a.name}" for a in node.names]
            out.update(names)
    return out


def test_the_run_modules_do_not_import_the_joint_package():
    def file_of(mod: str) -> Path | None:
        rel = Path(*mod.split(".")[1:])
        for p in (SOLVER / rel.with_suffix(".py"), SOLVER / rel / "__init__.py"):
            if p.exists():
                return p
        return None

    seen, todo = set(), ["solver.run.simulation", "solver.model.track_model"]
    while todo:
        mod = todo.pop()
        path = file_of(mod)
        if mod in seen or path is None or mod == "solver":
            continue
        seen.add(mod)
        package = mod if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
        todo.extend(_imports(path, package))
    assert "solver.analysis.edge_reach" in seen  # the walk reads the imports
    assert not [m for m in seen if m.startswith("solver.joint")]


@pytest.mark.parametrize("element", ["tim7", "hermite"])
def test_the_mesh_numbers_the_layout_the_element_declares(element):
    """DOF count in closed form from the declared layout: nodal DOFs per node, a jump DOF once more at
    each interior support node, the elastic sleepers, the interior DOFs per element."""
    from solver.model.elements import ELEMENTS
    from solver.model.mesh import build_rail_mesh

    el = ELEMENTS[element]
    a = 0.29 + 0.58 * np.arange(6)
    elastic = np.array([True, False, True, True, False, True])
    mesh = build_rail_mesh(0.0, 3.48, a, elastic, element, 3, 0.58 / 3, np.array([1.0]))
    n = len(mesh.node_x)
    interior_supports = 7  # 6 sleepers and one break, none at a rail end
    expected = (len(el.nodal_dofs) * n + len(el.jump_dofs) * interior_supports + int(elastic.sum())
                + len(el.interior_dofs) * (n - 1))
    assert mesh.n_dof == expected
    assert sorted(np.unique(mesh.elem_dofs).tolist() + mesh.sleeper_dof[elastic].tolist()) == list(range(expected))
    assert np.all(mesh.sleeper_dof[~elastic] == -1)
    assert mesh.elem_dofs.shape == (n - 1, el.n_dof) and len(el.dofnames) == el.n_dof
