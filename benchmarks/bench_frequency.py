"""Frequency-domain solves (solver/analysis/frequency.py): run time, scaling, convergence, the README figure.

    .venv/bin/python benchmarks/bench_frequency.py            # everything (about a minute)
    .venv/bin/python benchmarks/bench_frequency.py --no-figure

Prints

1. the run time of 500 frequencies (point receptance over a sleeper and at mid-span) on the default
   track (koro-table2, tim7-hat, 3 elements per span), median of 5, and its scaling with the number of
   sleepers; the banded LU (LAPACK zgbsv, used) against a sparse LU per frequency (SuperLU);
2. the relative error |H_FE − H_exact|/|H_exact| at 100 Hz, at the exact pinned–pinned peak and at
   2 kHz for 1/2/3/4/8 elements per span and all three elements, over the middle sleeper and at the
   mid-span after it. The exact solution is the independent oracle of tests/test_frequency.py;
3. the characteristic frequencies of the Table 2 track (exact, and tim7-hat / tim7-hat-static / tim7 at 3 per
   span);

and writes docs/img/receptance_table2.png (exact; tim7-hat, tim7-hat-static and tim7 at 3 and 8 elements
per span).
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from test_frequency import exact_peak, exact_receptance  # noqa: E402  (the tests' own oracle)

from solver import Discretisation, koro_table2  # noqa: E402
from solver.analysis.exact import exact_receptance as product_exact  # noqa: E402
from solver.analysis.frequency import (  # noqa: E402
    HarmonicSolver,
    characteristic_frequencies,
    dynamic_stiffness,
    pinned_pinned_frequency,
    receptance,
)
from solver.model.track_model import TrackModel  # noqa: E402

ELEMENTS = ("tim7-hat", "tim7-hat-static", "tim7", "hermite")
MESHES = (1, 2, 3, 4, 8)


def scenario(element: str = "tim7-hat", n_e: int = 3, n_sleepers: int = 21):
    sc = koro_table2()
    tr = dataclasses.replace(sc.track, n_sleepers=n_sleepers)
    a = tr.sleeper_positions
    return sc.replace(track=tr, wheels=dataclasses.replace(sc.wheels, positions=(float(a[3]),)),
                      run=dataclasses.replace(sc.run, end_position=float(a[min(16, n_sleepers - 1)])),
                      discretisation=Discretisation(element, n_e, sc.discretisation.dt))


def middle(sc) -> tuple[float, float]:
    a = sc.track.sleeper_positions
    k = (len(a) - 1) // 2
    return float(a[k]), float(a[k] + sc.track.span / 2)


def timing() -> None:
    f = np.geomspace(10.0, 3000.0, 500)
    print("1. Run time of 500 frequencies (point receptance at 2 positions), median of 5")
    print(f"{'sleepers':>9} {'DOFs':>6} {'band':>5} {'zgbsv [s]':>10} {'µs/freq/DOF':>12} {'SuperLU [s]':>12}")
    for ns in (21, 41, 81, 161, 321):
        sc = scenario(n_sleepers=ns)
        m = TrackModel(sc)
        x = list(middle(sc))
        times = []
        for _ in range(5):
            t0 = time.perf_counter()
            receptance(m, x, f)
            times.append(time.perf_counter() - t0)
        t_band = statistics.median(times)
        rhs = np.zeros((m.n_dof, 4), dtype=complex)
        rhs[0] = 1.0
        t0 = time.perf_counter()
        for v in f:  # the same solves with a sparse LU per frequency
            d = sp.csc_matrix(dynamic_stiffness(m.stiffness, m.mass, m.damping, 2 * np.pi * v))
            spla.splu(d).solve(rhs)
        t_lu = time.perf_counter() - t0
        print(f"{ns:>9} {m.n_dof:>6} {HarmonicSolver(m).half_bandwidth:>5} {t_band:>10.3f} "
              f"{t_band / 500 / m.n_dof * 1e6:>12.3f} {t_lu:>12.3f}")


def convergence(track) -> float:
    sc0 = scenario()
    xs, xm = middle(sc0)
    f_pp = exact_peak(track, xm, 900.0, 1100.0)
    freqs = [100.0, f_pp, 2000.0]
    print(f"\n2. Relative error of the point receptance against the exact track (Table 2, 21 sleepers); "
          f"exact pinned–pinned peak at mid-span {f_pp:.2f} Hz")
    for where, x in (("over the middle sleeper", xs), ("at mid-span", xm)):
        ex = exact_receptance(track, x, [x], freqs)[:, 0]
        print(f"\n  {where} (x = {x:.3f} m)")
        print(f"  {'element':<15} {'el/span':>7} {'100 Hz':>10} {f'{f_pp:.0f} Hz (p-p)':>14} {'2 kHz':>10}")
        for el in ELEMENTS:
            for n in MESHES:
                h = receptance(TrackModel(scenario(el, n)), [x], freqs).value[:, 0]
                e = np.abs(h - ex) / np.abs(ex)
                print(f"  {el:<15} {n:>7} {e[0]:>10.2e} {e[1]:>14.2e} {e[2]:>10.2e}")
    return f_pp


def frequencies(track, f_pp_exact: float) -> dict[str, float]:
    sc0 = scenario()
    xs = middle(sc0)[0]
    print("\n3. Characteristic frequencies of the Table 2 track [Hz]")
    print(f"  pinned–pinned frequency of one span as a simply supported Timoshenko beam: "
          f"{pinned_pinned_frequency(sc0.rail, sc0.track.span):.2f}")
    full = exact_peak(track, xs, 60.0, 160.0)
    f = np.linspace(1000.0, 1100.0, 201)
    mag = np.abs(exact_receptance(track, xs, [xs], f)[:, 0])
    anti = float(f[np.argmin(mag)])
    print(f"  exact: full-track resonance {full:.2f}, pinned–pinned peak (mid-span) {f_pp_exact:.2f}, "
          f"p-p antiresonance over the sleeper ≈ {anti:.1f} (0.5 Hz grid)")
    for el, n in (("tim7-hat", 3), ("tim7-hat-static", 3), ("tim7", 3), ("tim7", 8)):
        cf = characteristic_frequencies(TrackModel(scenario(el, n)))
        low = "none" if cf.antiresonance is None else f"{cf.antiresonance:.2f}"
        print(f"  {el} {n}/span: full-track {cf.full_track:.2f}, antiresonance {low}, pinned–pinned "
              f"{cf.pinned_pinned:.2f}, p-p antiresonance {cf.pinned_pinned_antiresonance:.2f}")
    return {"full-track": full, "pinned–pinned": f_pp_exact, "p-p antiresonance": anti}


def figure(path: Path, marks: dict[str, float]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sc0 = scenario()
    xs, xm = middle(sc0)
    f = np.geomspace(10.0, 3000.0, 800)
    ex = product_exact(sc0.track, sc0.rail, [xs, xm], f)
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), sharex=True, height_ratios=[2, 1], layout="constrained")
    shades = {"tim7-hat": ((0.95, 0.45, 0.45), (0.65, 0.0, 0.0)),
              "tim7-hat-static": ((0.6, 0.85, 0.6), (0.1, 0.5, 0.1)),
              "tim7": ((0.55, 0.7, 1.0), (0.0, 0.15, 0.6))}
    for c, (title, x) in enumerate((("over the middle sleeper", xs), ("at mid-span", xm))):
        am, ap = axes[0, c], axes[1, c]
        for el in ("tim7-hat", "tim7-hat-static", "tim7"):
            for n, colour in zip((3, 8), shades[el], strict=True):
                r = receptance(TrackModel(scenario(el, n)), [x], f)
                am.loglog(f, r.magnitude[:, 0], color=colour, lw=1.1, label=f"{el}, {n} el/span")
                ap.semilogx(f, r.phase_deg[:, 0], color=colour, lw=1.1)
        am.loglog(f, ex.magnitude[:, c], "k--", lw=1.0, label="exact")
        ap.semilogx(f, ex.phase_deg[:, c], "k--", lw=1.0)
        for k, (name, fm) in enumerate(marks.items()):
            for ax in (am, ap):
                ax.axvline(fm, color="0.5", lw=0.7, ls=":")
            am.annotate(f"{name}\n{fm:.1f} Hz", (fm, 1.0), xycoords=("data", "axes fraction"), fontsize=7,
                        ha="right" if k == 1 else "left", va="top", xytext=(-2 if k == 1 else 2, -2 - 20 * (k == 2)),
                        textcoords="offset points")
        note = "; both hats = tim7 here (no hat)" if c == 0 else ""
        am.set_title(f"Table 2 track, {title}, x = {x:.2f} m{note}", fontsize=9)
        am.grid(True, which="both", alpha=0.25)
        ap.grid(True, which="both", alpha=0.25)
        ap.set_xlabel("frequency [Hz]")
        ap.set_ylim(-185, 5)
    axes[0, 0].set_ylabel("receptance |u/F| [m/N]")
    axes[1, 0].set_ylabel("phase of u/F [deg]")
    axes[0, 1].legend(fontsize=8, loc="lower left")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    print(f"\nfigure: {path}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-figure", action="store_true")
    ap.add_argument("--figure", type=Path, default=ROOT / "docs" / "img" / "receptance_table2.png")
    a = ap.parse_args()
    track = scenario().track
    timing()
    f_pp = convergence(track)
    marks = frequencies(track, f_pp)
    if not a.no_figure:
        figure(a.figure, marks)


if __name__ == "__main__":
    main()
