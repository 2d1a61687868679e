"""``python -m solver [preset] [--out FILE.npz]``: run a preset and print a summary."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

from .model.presets import PRESETS
from .run.simulation import Simulation
from .units import to_kmh, to_kn, to_mm


def _existing_parent(path: Path) -> Path:
    """The nearest folder of ``path`` that exists (where --out's folders would be created)."""
    p = path.absolute().parent
    while not p.exists():
        p = p.parent
    return p


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m solver", description=__doc__)
    ap.add_argument("preset", nargs="?", default="koro-table2", choices=sorted(PRESETS))
    ap.add_argument("--out", type=Path, default=None, help="save the result as .npz")
    args = ap.parse_args(argv)
    if args.out is not None and (args.out.is_dir() or not os.access(_existing_parent(args.out), os.W_OK)):
        ap.error(f"--out {args.out}: cannot write there")
    scenario = PRESETS[args.preset]()
    sim = Simulation(scenario)
    res = sim.run()
    pk = res.peak()
    sc = scenario.base
    w = sc.wheels
    print(f"scenario      {sc.name}: {sc.discretisation.element}, {sc.discretisation.elements_per_span}/span, "
          f"dt = {sc.discretisation.dt:.3g} s, {to_kmh(w.speed):g} km/h, {sc.n_steps} steps")
    print(f"model         {sim.model.n_dof} DOFs, half-bandwidth {sim.model.step_factor.bandwidth}")
    print(f"static load   {to_kn(sim.model.static_wheel_load[0]):.2f} kN on wheel 0")
    print(f"peak force    {to_kn(pk['force']):.2f} kN at t = {pk['time']:.4f} s, x = {pk['position']:.3f} m")
    print(f"min force     {to_kn(res.contact_force[:, 0].min()):.2f} kN")
    print(f"max rail u    {to_mm(np.nanmax(res.rail_u_under_wheel)):.3f} mm under the wheel")
    print(f"status        {res.status} {res.message}")
    print(f"solver time   {res.elapsed:.2f} s ({sc.n_steps / res.elapsed:.0f} steps/s)")
    if args.out is not None:
        try:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            print(f"saved         {res.save(args.out)}")
        except OSError as err:
            print(f"python -m solver: cannot write {args.out}: {err.strerror or err}", file=sys.stderr)
            return 2
    return 0 if res.status == "finished" else 1


if __name__ == "__main__":
    sys.exit(main())
