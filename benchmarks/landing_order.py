"""The order in Δt of a wheel flat's landing, and of the moving load under it (docs/model.md §7, §8).

Prints Δt ladders (1/8000 s halved down to 1/n_max s) of:

* ``rolling``: the 1 mm rounded (or new) flat at 100 km/h on the Table 2 track, the wheel rolling:
  the landing's peak (the interpolant's and the largest sample) and the change ratios per halving;
* ``standing``: the same landing on a standing wheel, the flat pulled through the contact at 100 km/h
  (``WheelFlat.speed``, the moving-irregularity form: the contact events without the moving load);
* ``windows``: the rolling (``--standing``: standing) landing's largest errors at each run's own step
  times against the finest run (``--n-max``, interpolated by a cubic spline) over 2 ms before the loss
  of contact, the flight (the first loss to the last regain) and from 1 ms before to 0.5 ms after the
  peak: the wheel's displacement, the compression and the force (what converges at which order, and
  where);
* ``crossing``: the plain track, the wheel rolling over its first sleeper (``--element``): the force's
  error step by step around the crossing, and its largest over 0.5 ms after it, against the finest run
  (the inertial hat born on the new segment rings: docs/model.md §6.2);
* ``plain``: the plain track (no flat) with the wheel rolling at 100 km/h, per element: the largest
  error of the wheel's displacement and of the contact force at the multiples of 1/8000 s against the
  finest Δt (the moving load's error, with no contact event at all).

``--wheel-x`` puts the wheel elsewhere at t = 0 (the default, 2.03 m, is over a sleeper; 2.32 m is
mid-span), ``--flat-position`` the flat's first contact (distance rolled, m), ``--per-span`` the mesh,
``--substeps`` the sub-steps of a step around a landing (1: none; default 16, docs/model.md §8).

    PYTHONPATH=$PWD python benchmarks/landing_order.py rolling standing windows crossing plain [--kind new]
        [--n-max 512000] [--element tim7] [--wheel-x 2.32] [--flat-position 1.0] [--per-span 3] [--standing]
        [--substeps 1]
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
from scipy.interpolate import CubicSpline

from solver import RunControl, Simulation
from solver.analysis.peaks import interpolated_peak
from solver.model.paper_tracks import koro_table2
from solver.model.params import Excitation
from solver.model.wheel_flat import WheelFlat


@dataclasses.dataclass(frozen=True)
class Setup:
    """What a run varies besides Δt: the element, the wheel standing (the flat pulled through), where
    the wheel is at t = 0 (None: the preset's, over a sleeper), the flat's position and the mesh."""

    element: str = "tim7-hat"
    standing: bool = False
    wheel_x: float | None = None
    flat_position: float = 1.0
    per_span: int | None = None
    substeps: int | None = None  #: ``discretisation.landing_substeps`` (None: the default, 16)


def run(n: int, kind: str | None, standing: bool = False, element: str = "tim7-hat",
        setup: Setup | None = None) -> dict[str, np.ndarray]:
    """One run at Δt = 1/n s: time, wheel displacement, contact force and compression of wheel 0
    (``setup`` overrides ``standing`` and ``element``)."""
    s = setup if setup is not None else Setup(element=element, standing=standing)
    sc = koro_table2(speed_kmh=100.0)
    c = sc.wheels.speed
    if kind is None:
        exc, length = Excitation(), 1.2
    else:
        flat = WheelFlat(depth=1e-3, kind=kind, position=s.flat_position, speed=c if s.standing else None)
        exc, length = Excitation(flats=(flat,)), flat.position + flat.flat_length + 0.1
    d = dataclasses.replace(sc.discretisation, dt=1 / n, element=s.element)
    if s.per_span is not None:
        d = dataclasses.replace(d, elements_per_span=s.per_span)
    if s.substeps is not None:
        d = dataclasses.replace(d, landing_substeps=s.substeps)
    wheels = sc.wheels if s.wheel_x is None else dataclasses.replace(sc.wheels, positions=(s.wheel_x,))
    sc = sc.replace(excitation=exc, run=RunControl(duration=length / c, end_position=None), discretisation=d,
                    wheels=dataclasses.replace(wheels, speed=0.0) if s.standing else wheels)
    r = Simulation(sc).run(keep="wheels")
    if r.status != "finished":
        raise RuntimeError(f"1/{n} s: {r.status} {r.message}")
    return {"t": r.time, "u": r.wheel_u[:, 0], "f": r.contact_force[:, 0], "d": r.compression[:, 0]}


def ratios(values: list[float]) -> str:
    d = np.diff(values)
    return " ".join(f"{d[i] / d[i + 1]:.2f}" for i in range(len(d) - 1))


def peaks(ns: list[int], kind: str, setup: Setup) -> None:
    interp, largest = [], []
    standing, element = setup.standing, setup.element
    for n in ns:
        r = run(n, kind, setup=setup)
        interp.append(interpolated_peak(r["t"], r["f"])[0] / 1e3)
        largest.append(float(r["f"].max()) / 1e3)
    who = "standing" if standing else "rolling"
    print(f"{who} wheel, {kind} flat, {element}: landing peak [kN] at Δt = 1/" + ", 1/".join(map(str, ns)))
    print("  interpolant's:", " ".join(f"{p:.4f}" for p in interp), "  change ratios:", ratios(interp))
    print("  largest sample:", " ".join(f"{p:.4f}" for p in largest), "  change ratios:", ratios(largest))


def windows(ns: list[int], kind: str, setup: Setup) -> None:
    """The landing's largest errors per window (module docstring) at Δt = 1/ns[0] … 1/ns[-2] s against
    1/ns[-1] s, with the ratio per halving."""
    ref = run(ns[-1], kind, setup=setup)
    off = np.nonzero(ref["f"] <= 0.0)[0]
    t0, t1, tp = ref["t"][off[0]], ref["t"][off[-1]], ref["t"][np.argmax(ref["f"])]
    spline = {k: CubicSpline(ref["t"], ref[k]) for k in ("u", "d", "f")}
    wins = {"before the loss (2 ms)": (t0 - 2e-3, t0), "flight (first loss to last regain)": (t0, t1),
            "peak (−1 ms … +0.5 ms)": (tp - 1e-3, tp + 5e-4)}
    err = {(w, k): [] for w in wins for k in ("u", "d", "f")}
    for n in ns[:-1]:
        r = run(n, kind, setup=setup)
        for w, (a, b) in wins.items():
            s = (r["t"] >= a) & (r["t"] < b)
            for k in ("u", "d", "f"):
                err[w, k].append(float(np.max(np.abs(r[k][s] - spline[k](r["t"][s])))))
    print(f"{'standing' if setup.standing else 'rolling'} wheel, {kind} flat, {setup}: largest errors at Δt = 1/"
          + ", 1/".join(map(str, ns[:-1])) + f" against 1/{ns[-1]} s")
    for (w, k), e in err.items():
        if w.startswith("flight") and k == "f":
            continue
        scale, unit = (1e9, "nm") if k != "f" else (1.0, "N")
        name = {"u": "wheel", "d": "compression", "f": "force"}[k]
        print(f"  {w:34s} {name:11s} [{unit}]", " ".join(f"{v * scale:.2f}" for v in e),
              "  per halving", " ".join(f"{e[i] / e[i + 1]:.2f}" for i in range(len(e) - 1)))


def crossing(ns: list[int], setup: Setup) -> None:
    """The force's error around the wheel's first sleeper crossing on the plain track (module docstring)."""
    ref = run(ns[-1], None, setup=setup)
    spline = CubicSpline(ref["t"], ref["f"])
    x0 = setup.wheel_x if setup.wheel_x is not None else koro_table2(speed_kmh=100.0).wheels.positions[0]
    span, c = koro_table2(speed_kmh=100.0).track.span, 100.0 / 3.6
    tc = ((np.floor((x0 - span / 2) / span + 1e-9) + 1.5) * span - x0) / c  # the next sleeper (at span/2 + j span)
    print(f"plain track, {setup.element}: the wheel crosses a sleeper at {tc * 1e3:.3f} ms; force error [N] "
          f"against 1/{ns[-1]} s")
    for n in ns[:-1]:
        r = run(n, None, setup=setup)
        e = r["f"] - spline(r["t"])
        k = int(np.ceil(tc * n))
        after = (r["t"] >= tc) & (r["t"] < tc + 5e-4)
        print(f"  1/{n}: largest over 0.5 ms after {np.max(np.abs(e[after])):.1f}; steps k-2 … k+8 (k the crossing's):",
              " ".join(f"{v:.1f}" for v in e[k - 2 : k + 9]))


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
    ap.add_argument("what", nargs="+", choices=("rolling", "standing", "windows", "crossing", "plain"))
    ap.add_argument("--kind", default="rounded", choices=("rounded", "new"))
    ap.add_argument("--n-max", type=int, default=512000, help="the finest 1/Δt [1/s] (8000 · 2^k)")
    ap.add_argument("--element", default="tim7-hat", help="the element of the landing's runs (plain: all)")
    ap.add_argument("--wheel-x", type=float, default=None,
                    help="the wheel's position at t = 0 [m] (default 2.03: over a sleeper)")
    ap.add_argument("--flat-position", type=float, default=1.0, help="the flat's first contact, distance rolled [m]")
    ap.add_argument("--per-span", type=int, default=None, help="elements per span (default: the preset's, 3)")
    ap.add_argument("--standing", action="store_true", help="windows: the standing wheel (the flat pulled through)")
    ap.add_argument("--substeps", type=int, default=None,
                    help="sub-steps of a step around a landing (default: the scenario's, 16; 1: none)")
    a = ap.parse_args()
    if a.n_max < 32000:
        ap.error(f"--n-max={a.n_max}: allowed 32000 or more (three steps of the ladder, from 1/8000 s)")
    setup = Setup(a.element, a.standing, a.wheel_x, a.flat_position, a.per_span, a.substeps)
    ns = [8000]
    while ns[-1] < a.n_max:
        ns.append(2 * ns[-1])
    try:
        _run(a, ns, setup)
    except ValueError as e:  # a scenario's own check (solver.validation), naming the parameter and its range
        ap.error(str(e))


def _run(a: argparse.Namespace, ns: list[int], setup: Setup) -> None:
    for what in a.what:
        if what == "plain":
            plain(ns)
        elif what == "windows":
            windows(ns, a.kind, setup)
        elif what == "crossing":
            crossing(ns, setup)
        else:
            peaks(ns, a.kind, dataclasses.replace(setup, standing=what == "standing"))


if __name__ == "__main__":
    main()
