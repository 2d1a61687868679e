"""``trackviz flat-study``: wheel-flat impact against speed, for several flat depths (issue 15).

For every speed × depth, the scenario (a preset or TOML file, default ``koro-table2``, with the usual
overrides such as ``--vehicle``) runs with a flat on its first wheel that reaches the rail after
:data:`~trackviz.scenarios.FLAT_POSITION` m of rolling, until the flat has passed and 0.4 m more.
Outputs, written together under temporary names (``trackviz.atomic``):

* ``<name>.csv`` — speed [km/h], depth [mm], peak contact force [kN], steps without contact, and the
  rigid-track loss-of-contact speed v_c = (L/2π) √(2W/(m_b d)) [km/h] (docs/model.md §16);
* ``<name>.png`` — peak force against speed, one line per depth, hollow where contact was lost.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from solver import RunControl, Scenario, Simulation, kmh
from solver.model.params import Excitation
from solver.model.track_model import TrackModel
from solver.model.wheel_flat import WheelFlat
from solver.units import mm, to_kmh, to_kn

from . import scenarios as S
from .argtypes import csv_list, positive_float
from .atomic import Pending, commit_all, discard_all
from .entities import palette

DEFAULT_SPEEDS = (10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 80.0, 100.0, 120.0, 150.0)
DEFAULT_DEPTHS = (0.5, 1.0, 2.0)
AFTER = 0.4  #: distance run after the flat has passed [m]


@dataclass(frozen=True)
class FlatRow:
    speed_kmh: float
    depth_mm: float
    peak_force_kN: float
    steps_without_contact: int
    critical_speed_kmh: float  #: rigid-track v_c


def flat_case(base: Scenario, speed_kmh: float, flat: WheelFlat) -> Scenario:
    """``base`` at this speed with ``flat`` on wheel 0, run until the flat has passed (+ :data:`AFTER`)."""
    x0 = base.wheels.positions[0]
    ex = Excitation(roughness=base.excitation.roughness, corrugation=base.excitation.corrugation,
                    flats=(*(f for f in base.excitation.flats if f.wheel != 0), flat))
    return base.replace(wheels=dataclasses.replace(base.wheels, speed=kmh(speed_kmh)), excitation=ex,
                        run=RunControl(**{**base.run.__dict__, "duration": None,
                                          "end_position": x0 + flat.position + flat.flat_length + AFTER}))


def critical_speed(flat: WheelFlat, load: float, mass: float) -> float:
    """Rigid-track loss-of-contact speed of a rounded flat [km/h]: d/2 (2πv/L)² = W/m_b."""
    v = flat.flat_length / (2 * math.pi) * math.sqrt(2 * load / (mass * flat.depth))
    return to_kmh(v)


def sweep(base: Scenario, speeds_kmh: Sequence[float], depths_mm: Sequence[float], kind: str = "rounded",
          on_row=None) -> list[FlatRow]:
    """Run every speed × depth; ``on_row(row)`` after each."""
    rows = []
    for d in depths_mm:
        flat = WheelFlat(depth=mm(d), kind=kind, position=S.FLAT_POSITION)
        for v in speeds_kmh:
            sim = Simulation(flat_case(base, v, flat))
            res = sim.run(keep="wheels")
            if res.status != "finished":
                raise RuntimeError(f"flat-study at {v:g} km/h, {d:g} mm: {res.message}")
            p = res.contact_force[:, 0]
            load, mass = float(sim.model.static_wheel_load[0]), float(sim.model.wheel_mass[0])
            row = FlatRow(float(v), float(d), to_kn(float(p.max())), int(np.sum(p == 0.0)),
                          critical_speed(flat, load, mass))
            rows.append(row)
            if on_row is not None:
                on_row(row)
    return rows


def to_csv(rows: Sequence[FlatRow], path: Path) -> None:
    lines = ["speed_kmh,depth_mm,peak_force_kN,steps_without_contact,rigid_track_critical_speed_kmh"]
    lines += [f"{r.speed_kmh:g},{r.depth_mm:g},{r.peak_force_kN:.4f},{r.steps_without_contact},"
              f"{r.critical_speed_kmh:.3f}" for r in rows]
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def figure(rows: Sequence[FlatRow], path: Path, title: str, static_kN: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    for k, d in enumerate(sorted({r.depth_mm for r in rows})):
        sel = sorted((r for r in rows if r.depth_mm == d), key=lambda r: r.speed_kmh)
        v = np.array([r.speed_kmh for r in sel])
        p = np.array([r.peak_force_kN for r in sel])
        lost = np.array([r.steps_without_contact > 0 for r in sel])
        c = np.array(palette(k)) / 255
        ax.plot(v, p, "-", color=c, label=f"d = {d:g} mm")
        ax.plot(v[~lost], p[~lost], "o", color=c)
        ax.plot(v[lost], p[lost], "o", mfc="white", color=c)
        ax.axvline(sel[0].critical_speed_kmh, ls="--", lw=0.8, color=c)
    ax.axhline(static_kN, color="grey", lw=0.8)
    ax.set_xlabel("speed [km/h]")
    ax.set_ylabel("peak contact force [kN]")
    ax.set_title(f"{title}\nhollow: contact lost; dashed: rigid-track v_c; grey: static load", fontsize=9)
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)


def configure_parser(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", nargs="?", default=None, help="a preset or a .toml scenario file (default koro-table2)")
    p.add_argument("--speeds", type=csv_list(positive_float), default=list(DEFAULT_SPEEDS), metavar="KMH,...",
                   help="comma-separated speeds [km/h]")
    p.add_argument("--depths", type=csv_list(positive_float), default=list(DEFAULT_DEPTHS), metavar="MM,...",
                   help="comma-separated flat depths [mm] (default 0.5,1,2)")
    p.add_argument("--flat-kind", choices=("rounded", "new"), default="rounded")
    p.add_argument("--vehicle", choices=("bogie", "half-car", "car"), help="put the Manchester vehicle on the wheels")
    p.add_argument("--out-dir", type=Path, default=Path("recordings"))
    p.add_argument("--name", default="flat-study", help="output file stem")


def cmd_flat_study(a: argparse.Namespace) -> int:
    for d in a.depths:
        if d > 4.0:
            raise S.ScenarioError(f"--depths {d:g}: a flat's depth is out of range: allowed (0, 4] mm")
    base = S.build(a.scenario, S.Overrides(vehicle=a.vehicle))
    if base.joint is not None:
        raise S.ScenarioError("flat-study needs a continuous track (no joint)")
    try:  # every case must fit on the track before any runs
        for v in a.speeds:
            flat_case(base, v, WheelFlat(depth=mm(max(a.depths)), kind=a.flat_kind, position=S.FLAT_POSITION))
    except ValueError as err:
        raise S.ScenarioError(f"flat-study: {str(err).splitlines()[0]}") from None
    rows = sweep(base, a.speeds, a.depths, a.flat_kind, on_row=lambda r: print(
        f"{r.speed_kmh:g} km/h, {r.depth_mm:g} mm: peak {r.peak_force_kN:.1f} kN"
        + (f", no contact for {r.steps_without_contact} steps" if r.steps_without_contact else "")))
    a.out_dir.mkdir(parents=True, exist_ok=True)
    files: list[Pending] = []
    try:
        csv = Pending.create(a.out_dir / f"{a.name}.csv", into=files)
        to_csv(rows, csv.tmp)
        png = Pending.create(a.out_dir / f"{a.name}.png", into=files)
        figure(rows, png.tmp, f"{a.flat_kind} wheel flat, {base.name}", to_kn(TrackModel(base).static_wheel_load[0]))
        commit_all(files)
    except BaseException:
        discard_all(files)
        raise
    for f in files:
        print(f"wrote       {f.path}")
    return 0
