"""The step loop's cold compile, this tree against another revision, measured in turn in one run (issue 30).

    .venv/bin/python benchmarks/bench_compile.py                     # this tree only
    .venv/bin/python benchmarks/bench_compile.py --against 7ea0645   # and a baseline, alternating
    .venv/bin/python benchmarks/bench_compile.py --against main --rounds 3 --json out.json

Each measurement is a fresh process with an empty numba cache (``NUMBA_CACHE_DIR`` a new temporary
directory) that runs 20 steps of the continuous Table 2 track, then of the jointed track, then of the
Table 2 car (a vehicle): the first compiles the step loop, the other two should only add what their
data need. Then the same in a second process on the now warm cache (the cached loop's load). The
baseline runs from a temporary ``git worktree`` of ``--against``, with this interpreter; the two trees
alternate round by round, so that a machine's load falls on both alike. The compile is single-threaded:
its CPU seconds are robust to other load, its wall seconds are what a user waits.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: run in the tree's root: three 20-step runs in one process, in order; prints wall and CPU seconds
SNIPPET = """
import json, time
t0, c0 = time.perf_counter(), time.process_time()
from solver import koro_table2, RunControl, Simulation
from solver.joint import jointed_table2
try:
    from solver.model.presets import koro_table2_car
except ImportError:  # a revision before solver's layers
    from solver.presets import koro_table2_car
out = {"import": [time.perf_counter() - t0, time.process_time() - c0]}
jt = jointed_table2()
cases = {"continuous": koro_table2().replace(run=RunControl(duration=20 / 16000, end_position=None)),
         "jointed": jt.replace(base=jt.base.replace(run=RunControl(duration=20 * jt.base.discretisation.dt,
                                                                   end_position=None))),
         "vehicle": koro_table2_car().replace(run=RunControl(duration=20 / 16000, end_position=None))}
for name, sc in cases.items():
    t, c = time.perf_counter(), time.process_time()
    res = Simulation(sc).run()
    assert res.status == "finished", res.message
    out[name] = [time.perf_counter() - t, time.process_time() - c]
print(json.dumps(out))
"""

PHASES = ("import", "continuous", "jointed", "vehicle")


def measure(tree: Path) -> dict[str, dict[str, list[float]]]:
    """A cold and a warm process in ``tree``: {"cold"|"warm": {phase: [wall s, CPU s]}}."""
    out = {}
    with tempfile.TemporaryDirectory(prefix="trackviz-jit-") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=str(tree))
        for kind in ("cold", "warm"):
            p = subprocess.run([sys.executable, "-c", SNIPPET], env=env, cwd=tree, capture_output=True, text=True)
            if p.returncode != 0:
                raise SystemExit(f"bench_compile: the run in {tree} failed:\n{p.stderr[-2000:]}")
            out[kind] = json.loads(p.stdout.strip().splitlines()[-1])
    return out


def total(m: dict[str, list[float]], i: int) -> float:
    return sum(m[p][i] for p in PHASES)


def report(label: str, runs: list[dict]) -> dict[str, float]:
    """Print the best (least CPU) round of ``runs`` and return its totals."""
    best = min(runs, key=lambda r: total(r["cold"], 1))
    c, w = best["cold"], best["warm"]
    cells = "  ".join(f"{p} {c[p][0]:6.1f} s ({c[p][1]:5.1f} CPU)" for p in PHASES)
    print(f"  {label:<10} cold: {cells}")
    print(f"  {'':<10} cold total {total(c, 0):6.1f} s wall, {total(c, 1):6.1f} s CPU; "
          f"warm total {total(w, 0):5.2f} s wall (cached loop loaded)")
    return {"cold_wall": total(c, 0), "cold_cpu": total(c, 1), "warm_wall": total(w, 0)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--against", metavar="REV", help="also time this git revision (a temporary worktree)")
    ap.add_argument("--rounds", type=int, default=1, help="rounds of each tree, alternating (default 1)")
    ap.add_argument("--json", type=Path, help="also write the results as JSON")
    a = ap.parse_args()
    if a.rounds < 1:
        ap.error("--rounds must be at least 1")
    trees = {"this": ROOT}
    with tempfile.TemporaryDirectory(prefix="trackviz-base-") as base:
        if a.against:
            wt = Path(base) / "tree"
            subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(wt), a.against],
                           check=True)
            trees = {"baseline": wt, "this": ROOT}
        try:
            runs: dict[str, list] = {k: [] for k in trees}
            for r in range(a.rounds):
                for label, tree in trees.items():
                    print(f"round {r + 1}/{a.rounds}: {label} ...", flush=True)
                    runs[label].append(measure(tree))
        finally:
            if a.against:
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(wt)], check=False)
    print(f"\nstep-loop compile from an empty numba cache, 20 steps of each kind, best of {a.rounds} "
          f"(python {sys.version.split()[0]}, {os.cpu_count()} cores; load average {os.getloadavg()[0]:.1f}):")
    res = {label: report(label, rs) for label, rs in runs.items()}
    if "baseline" in res:
        b, t = res["baseline"], res["this"]
        print(f"  baseline/this: cold CPU {b['cold_cpu'] / t['cold_cpu']:.2f}x, cold wall "
              f"{b['cold_wall'] / t['cold_wall']:.2f}x, warm wall {b['warm_wall'] / t['warm_wall']:.2f}x")
    if a.json:
        a.json.write_text(json.dumps({"runs": runs, "best": res, "against": a.against}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
