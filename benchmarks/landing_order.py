"""The order in Δt of a wheel flat's landing, and of the moving load under it (docs/model.md §7, §8).

Prints Δt ladders (1/8000 s halved down to 1/n_max s) of:

* ``rolling``: the 1 mm rounded (or new) flat at 100 km/h on the Table 2 track, the wheel rolling:
  the landing's peak (the interpolant's and the largest sample) and the change ratios per halving;
* ``standing``: the same landing on a standing wheel, the flat pulled through the contact at 100 km/h
  (``WheelFlat.speed``, the moving-irregularity form: the contact events without the moving load);
* ``plain``: the plain track (no flat) with the wheel rolling at 100 km/h, per element: the largest
  error of the wheel's displacement and of the contact force at the multiples of 1/8000 s against the
  finest Δt (the moving load's error, with no contact event at all).

    PYTHONPATH=$PWD python benchmarks/landing_order.py rolling standing plain [--kind new] [--n-max 512000]
        [--element tim7]
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from solver import RunControl, Simulation
from solver.analysis.peaks import interpolated_peak
from solver.model.paper_tracks import koro_table2
from solver.model.params import Excitation
from solver.model.wheel_flat import WheelFlat


def run(n: int, kind: str | None, standing: bool = False, element: str = "tim7-hat") -> dict[str, np.ndarray]:
    """One run at Δt = 1/n s: time, wheel displacement and contact force of wheel 0."""
    sc = koro_table2(speed_kmh=100.0)
    c = sc.wheels.speed
    if kind is None:
        exc, length = Excitation(), 1.2
    else:
        flat = WheelFlat(depth=1e-3, kind=kind, position=1.0, speed=c if standing else None)
        exc, length = Excitation(flats=(flat,)), flat.position + flat.flat_length + 0.1
    sc = sc.replace(excitation=exc, run=RunControl(duration=length / c, end_position=None),
                    discretisation=dataclasses.replace(sc.discretisation, dt=1 / n, element=element))
    if standing:
        sc = sc.replace(wheels=dataclasses.replace(sc.wheels, speed=0.0))
    r = Simulation(sc).run(keep="wheels")
    if r.status != "finished":
        raise RuntimeError(f"1/{n} s: {r.status} {r.message}")
    return {"t": r.time, "u": r.wheel_u[:, 0], "f": r.contact_force[:, 0]}


def ratios(values: list[float]) -> str:
    d = np.diff(values)
    return " ".join(f"{d[i] / d[i + 1]:.2f}" for i in range(len(d) - 1))


def peaks(ns: list[int], kind: str, standing: bool, element: str = "tim7-hat") -> None:
    interp, largest = [], []
    for n in ns:
        r = run(n, kind, standing, element)
        interp.append(interpolated_peak(r["t"], r["f"])[0] / 1e3)
        largest.append(float(r["f"].max()) / 1e3)
    who = "standing" if standing else "rolling"
    print(f"{who} wheel, {kind} flat, {element}: landing peak [kN] at Δt = 1/" + ", 1/".join(map(str, ns)))
    print("  interpolant's:", " ".join(f"{p:.4f}" for p in interp), "  change ratios:", ratios(interp))
    print("  largest sample:", " ".join(f"{p:.4f}" for p in largest), "  change ratios:", ratios(largest))


def plain(ns: list[int]) -> None:
    print("plain track, 100 km/h: largest error at the multiples of 1/8000 s against 1/" + str(ns[-1]) + " s")
    for element in ("tim7-hat", "tim7-hat-static", "tim7", "hermite"):
        runs = [run(n, None, element=element) for n in ns]
        ref = runs[-1]
        ri = np.arange(0, len(ref["t"]), ns[-1] // 8000)
        eu, ef = [], []
        for n, r in zip(ns[:-1], runs[:-1], strict=True):
            i = np.arange(0, len(r["t"]), n // 8000)
            m = min(len(i), len(ri))
            eu.append(np.max(np.abs(r["u"][i[:m]] - ref["u"][ri[:m]])) * 1e9)
            ef.append(np.max(np.abs(r["f"][i[:m]] - ref["f"][ri[:m]])))
        print(f"  {element:16s} wheel u [nm]:", " ".join(f"{e:.1f}" for e in eu),
              "  force [N]:", " ".join(f"{e:.1f}" for e in ef))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", nargs="+", choices=("rolling", "standing", "plain"))
    ap.add_argument("--kind", default="rounded", choices=("rounded", "new"))
    ap.add_argument("--n-max", type=int, default=512000, help="the finest 1/Δt [1/s] (8000 · 2^k)")
    ap.add_argument("--element", default="tim7-hat", help="the element of the landing's runs (plain: all)")
    a = ap.parse_args()
    ns = [8000]
    while ns[-1] < a.n_max:
        ns.append(2 * ns[-1])
    for what in a.what:
        if what == "plain":
            plain(ns)
        else:
            peaks(ns, a.kind, standing=what == "standing", element=a.element)


if __name__ == "__main__":
    main()
