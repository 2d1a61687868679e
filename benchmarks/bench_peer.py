"""trackviz side by side with another Python FE track code (issue 29): run by hand, optional.

    .venv/bin/python benchmarks/bench_peer.py --peer MODULE:FUNCTION [--rounds 3] [--json out.json]
    TRACKVIZ_PEER=MODULE:FUNCTION .venv/bin/python benchmarks/bench_peer.py

The case: the 101-sleeper Table 2 track (``bench.continuous``), one wheel at 100 km/h, 2000 steps
of Δt = 1/16000 s, 1, 2 and 3 elements per span, every step recorded (trackviz: ``Simulation.run()``,
every field of every row kept) and every 100th (``run.output_every = 100``). The two codes take
turns in one run, ``--rounds`` times; the table gives the medians, as in issue 29:

    | el/span | output | trackviz µs/step | other µs/step | speed-up |

The other code is not part of this repository, and is not installed by it: the benchmark is
skipped (exit 0, one line saying so) unless ``--peer`` (or ``TRACKVIZ_PEER``) names an importable
adapter ``MODULE:FUNCTION``. The adapter is called as ``FUNCTION(case)`` with a :class:`PeerCase`,
builds the other code's model of that case (its time is not counted) and returns a callable that
runs the case's steps, recording its output every ``case.output_every``-th step; that call is
timed. ``--ours-only`` prints trackviz's side alone, with stepping alone and the rows as recorded
before issue 29 measured in the same run.
"""

from __future__ import annotations

# ruff: noqa: E402  (the BLAS thread count must be set before numpy is imported)
import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import dataclasses
import importlib
import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench import continuous

from solver import Simulation


@dataclass(frozen=True)
class PeerCase:
    """What the adapter builds: the Table 2 track (``koro_table2``'s values) and one wheel."""

    n_sleepers: int
    span: float  #: sleeper spacing [m]
    elements_per_span: int
    speed: float  #: [m/s]
    dt: float  #: [s]
    n_steps: int
    output_every: int
    wheel_x0: float  #: the wheel's start [m] from the track's left end
    scenario: object  #: the trackviz Scenario itself, for an adapter that reads any other value from it


#: elements per span and output rates of issue 29's table
ELEMENTS = (1, 2, 3)
OUTPUTS = ((1, "every step"), (100, "every 100th"))


def load_peer(spec: str | None) -> Callable[[PeerCase], Callable[[], object]] | None:
    """The adapter ``MODULE:FUNCTION``, or None (with the reason printed) when there is none to load."""
    if not spec:
        print("bench_peer: skipped: no peer code named (--peer MODULE:FUNCTION or TRACKVIZ_PEER)")
        return None
    module, _, func = spec.partition(":")
    try:
        return getattr(importlib.import_module(module), func or "prepare")
    except (ImportError, AttributeError) as err:
        print(f"bench_peer: skipped: the peer code is not installed ({spec}: {err})")
        return None


def trackviz_case(n_e: int, every: int, steps: int, speed_kmh: float = 100.0):
    sc = continuous(101, n_e, steps=steps)
    return sc.replace(wheels=dataclasses.replace(sc.wheels, speed=speed_kmh / 3.6),
                      run=dataclasses.replace(sc.run, output_every=every))


def side_by_side(peer: Callable[[PeerCase], Callable[[], object]], rounds: int = 3, steps: int = 2000) -> list[dict]:
    """Median µs per step of both codes for every row of the table, the codes taking turns."""
    Simulation(trackviz_case(1, 1, 20)).run()  # the cached kernel loaded
    out = []
    for n_e in ELEMENTS:
        for every, label in OUTPUTS:
            sc = trackviz_case(n_e, every, steps)
            case = PeerCase(101, sc.track.span, n_e, sc.wheels.speed, sc.discretisation.dt, sc.n_steps, every,
                            sc.wheels.positions[0], sc)
            ours, theirs = [], []
            for _ in range(rounds):
                sim = Simulation(sc)
                t0 = time.perf_counter()
                sim.run()
                ours.append(time.perf_counter() - t0)
                run = peer(case)
                t0 = time.perf_counter()
                run()
                theirs.append(time.perf_counter() - t0)
            t_ours, t_theirs = (1e6 * float(np.median(t)) / sc.n_steps for t in (ours, theirs))
            out.append({"el_per_span": n_e, "output": label, "trackviz_us": t_ours, "other_us": t_theirs,
                        "speedup": t_theirs / t_ours})
    return out


def ours_only(rounds: int = 3, steps: int = 2000) -> list[dict]:
    """trackviz's side of the table alone (no peer): median µs per step of the run, with stepping alone
    and the path before issue 29 (``bench.python_path_run``) measured in turn."""
    from bench import python_path_run

    Simulation(trackviz_case(1, 1, 20)).run()
    out = []
    for n_e in ELEMENTS:
        for every, label in OUTPUTS:
            sc = trackviz_case(n_e, every, steps)
            ways = {"trackviz_us": lambda s: s.run(),
                    "stepping_us": lambda s: s.stepper().advance(s.n_steps, every=s.n_steps + 1)}
            if every == 1:
                ways["before_us"] = python_path_run
            t = {k: [] for k in ways}
            for _ in range(rounds):
                for k, f in ways.items():
                    sim = Simulation(sc)
                    t0 = time.perf_counter()
                    f(sim)
                    t[k].append(1e6 * (time.perf_counter() - t0) / sc.n_steps)
            out.append({"el_per_span": n_e, "output": label} | {k: float(np.median(v)) for k, v in t.items()})
    return out


def ours_table(rows: list[dict]) -> str:
    lines = ["| el/span | output | trackviz µs/step | stepping alone µs/step | ratio | before (Python rows) µs/step |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        before = f"{r['before_us']:.1f}" if "before_us" in r else "–"
        lines.append(f"| {r['el_per_span']} | {r['output']} | {r['trackviz_us']:.1f} | {r['stepping_us']:.1f} | "
                     f"{r['trackviz_us'] / r['stepping_us']:.2f} | {before} |")
    return "\n".join(lines)


def table(rows: list[dict]) -> str:
    lines = ["| el/span | output | trackviz µs/step | other µs/step | speed-up |", "|---|---|---|---|---|"]
    lines += [f"| {r['el_per_span']} | {r['output']} | {r['trackviz_us']:.1f} | {r['other_us']:.0f} | "
              f"{r['speedup']:.1f}× |" for r in rows]
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--peer", default=os.environ.get("TRACKVIZ_PEER"), help="the adapter, MODULE:FUNCTION")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", type=Path, help="also write the rows as JSON")
    ap.add_argument("--ours-only", action="store_true",
                    help="no peer: trackviz's side of the table, with stepping alone and the rows as recorded before")
    args = ap.parse_args()
    if args.ours_only:
        print(f"101-sleeper Table 2 track, 100 km/h, 2000 steps of dt = 1/16000 s; {os.cpu_count()} cores; medians "
              f"of {args.rounds} rounds taking turns")
        print(ours_table(ours_only(rounds=args.rounds)))
        return 0
    peer = load_peer(args.peer)
    if peer is None:
        return 0
    rows = side_by_side(peer, rounds=args.rounds)
    print(f"101-sleeper Table 2 track, 100 km/h, 2000 steps of dt = 1/16000 s; {os.cpu_count()} cores; medians "
          f"of {args.rounds} rounds taking turns")
    print(table(rows))
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
