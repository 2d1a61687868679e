"""Sweeps that batch (issue 16): the cost per case of N cases stepped together, against one case's floor.

    .venv/bin/python benchmarks/bench_batch.py                 # jointed and continuous, 1, 4, 16, 64 cases
    .venv/bin/python benchmarks/bench_batch.py --case jointed --counts 1,4 --steps 500

For N = 1, 4, 16, 64 cases of one model that differ only in the speed (N speeds from 50 to 150 km/h;
the paper's Table 2 track, jointed (:func:`solver.joint.jointed_table2`) or continuous
(:func:`solver.koro_table2`), every case cut to the same number of steps), all in the same run:

* ``per_case_us`` — :func:`solver.run.batch.run_batch` on the N cases (which steps at most
  ``solver.run.batch.BATCH_CASES`` = 32 of them together, so 64 cases are two batches), µs per step per case:
  (T(s) − T(1)) / (N (s − 1)) for s = ``steps``, T(1) the same batch cut to one step, so that the
  batch's setup (assembly, factorisation, the static start) drops out as it does from ``bench.py``'s
  stepping times; the cases record only their first and last rows (``output_every`` = the step
  count); each T the least of ``repeats`` runs (the machine may be shared);
* ``with_setup_us`` — T(s) / (N s): what a sweep pays per case and step, setup included;
* ``floor_us`` — one pre-factorised banded solve with one right-hand side on the model's own
  factor, LAPACK ``dpbtrs`` (``model.step_factor.factor``) through ``scipy.linalg.lapack``: what
  a single run cannot go below (as ``floor_times`` in ``bench.py``);
* ``ratio`` — per_case_us / floor_us: below 1, a batched case costs less than a single run's floor.

The BLAS runs single-threaded, as the solver does.
"""

from __future__ import annotations

# ruff: noqa: E402  (the BLAS thread count must be set before numpy is imported)
import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import dataclasses
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from scipy.linalg import lapack

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from solver import koro_table2
from solver.joint import jointed_table2
from solver.model.track_model import TrackModel
from solver.run.batch import run_batch

CASES = ("jointed", "continuous", "long")  #: long: the Table 2 track with 101 sleepers (bench.py's 101 x 3)
SPEEDS_KMH = (50.0, 150.0)  #: the speeds of a batch span this range (the paper's)


def speed_cases(case: str, n: int, steps: int) -> list:
    """``n`` cases of one model at speeds from 50 to 150 km/h, each cut to ``steps`` steps, recording
    only their first and last rows."""
    if case not in CASES:
        raise ValueError(f"case must be one of {CASES}, got {case!r}")
    out = []
    for v in np.linspace(*SPEEDS_KMH, n):
        joint = jointed_table2(speed_kmh=float(v)) if case == "jointed" else None
        base = joint.base if joint is not None else koro_table2(speed_kmh=float(v))
        run = dataclasses.replace(base.run, duration=steps * base.discretisation.dt, end_position=None,
                                  output_every=steps)
        base = base.replace(run=run, name=f"{base.name}-{v:.4g}kmh")
        if case == "long":
            track = dataclasses.replace(base.track, n_sleepers=101)
            x0 = float(track.sleeper_positions[25] + 0.37 * track.span)
            base = base.replace(track=track, wheels=dataclasses.replace(base.wheels, positions=(x0,)))
        out.append(joint.replace(base=base) if joint is not None else base)
    return out


def pbtrs_floor(model: TrackModel, reps: int) -> float:
    """Seconds per ``dpbtrs`` solve with one right-hand side on the model's own factor (best of 3)."""
    cb = model.step_factor.factor
    rhs = np.random.default_rng(0).standard_normal(cb.shape[1])
    lapack.dpbtrs(cb, rhs, lower=0)
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(reps):
            lapack.dpbtrs(cb, rhs, lower=0)
        best = min(best, (time.perf_counter() - t0) / reps)
    return float(best)


def _batch_time(scenarios: list, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = run_batch(scenarios)
        best = min(best, time.perf_counter() - t0)
        bad = [r.message for r in res if r.status != "finished"]
        assert not bad, bad
    return float(best)


def batch_costs(case: str = "jointed", counts: Sequence[int] = (1, 4, 16, 64), steps: int = 2000,
                repeats: int = 3) -> dict:
    """Per-case µs per step of :func:`solver.run.batch.run_batch` on N speed-varied cases of one model,
    for each N in ``counts``, and the single-case floor, measured in the same run (module docstring).

    Returns ``{"case", "steps", "n_dof", "bandwidth", "floor_us", "rows": [{"cases", "per_case_us",
    "with_setup_us", "ratio"}, ...]}``."""
    if steps < 10:
        raise ValueError(f"steps must be >= 10, got {steps}")
    counts = [int(n) for n in counts]
    if not counts or min(counts) < 1:
        raise ValueError(f"counts must be positive, got {counts}")
    model = TrackModel(speed_cases(case, 1, steps)[0])
    run_batch(speed_cases(case, 1, 10))  # compile / load the kernel outside the timings
    out: dict = {"case": case, "steps": steps, "n_dof": model.n_dof, "bandwidth": model.step_factor.bandwidth,
                 "rows": []}
    floor = pbtrs_floor(model, int(np.clip(2e7 / model.n_dof, 200, 20000)))
    out["floor_us"] = 1e6 * floor
    for n in counts:
        t_setup = _batch_time(speed_cases(case, n, 1), repeats)
        t = _batch_time(speed_cases(case, n, steps), repeats)
        per_case = max(t - t_setup, 0.0) / (n * (steps - 1))
        out["rows"].append({"cases": n, "per_case_us": 1e6 * per_case, "with_setup_us": 1e6 * t / (n * steps),
                            "ratio": per_case / floor})
    return out


def table(res: dict) -> str:
    lines = [f"{res['case']}: {res['n_dof']} DOFs, bandwidth {res['bandwidth']}, {res['steps']} steps per case; "
             f"floor (dpbtrs, one rhs) {res['floor_us']:.2f} us",
             f"{'cases':>6} {'per case us':>12} {'with setup us':>14} {'per case/floor':>15}"]
    for r in res["rows"]:
        lines.append(f"{r['cases']:>6} {r['per_case_us']:>12.2f} {r['with_setup_us']:>14.2f} {r['ratio']:>15.2f}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--case", choices=(*CASES, "both"), default="both", help="both: jointed and continuous")
    ap.add_argument("--counts", default="1,4,16,64", help="comma-separated numbers of cases (default 1,4,16,64)")
    ap.add_argument("--steps", type=int, default=2000, help="steps per case (default 2000)")
    ap.add_argument("--repeats", type=int, default=3, help="runs per timing, the least kept (default 3)")
    a = ap.parse_args(argv)
    counts = [int(x) for x in a.counts.split(",") if x.strip()]
    for case in ("jointed", "continuous") if a.case == "both" else (a.case,):
        print(table(batch_costs(case, counts, a.steps, a.repeats)))
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
