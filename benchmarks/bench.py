"""trackviz benchmark (issues 5 and 16): run by hand, not part of the test suite.

    .venv/bin/python benchmarks/bench.py            # the whole table (a few minutes)
    .venv/bin/python benchmarks/bench.py --quick    # fewer steps, smaller cases
    .venv/bin/python benchmarks/bench.py --json out.json

For every case, on the same model (``solver.model.track_model.TrackModel``) in the same run:

* ``fast``   — the compiled step loop (``Stepper(model).advance(n)``, ``solver.step.kernel.run_steps``:
  stepping only, no recorded rows, the new segments' cached columns included), µs per step and
  steps per second: the least of three runs, each from a fresh stepper (the floor below is also
  the least of three);
* ``ref``    — the reference engine, ``Stepper(model, engine="reference")``: since the one-model
  rewrite this is the *same* step loop run interpreted (``step_loop.py_func``, calling the
  compiled equation functions), no longer a separate numpy stepper; timed on a short run
  (200 steps, 50 with ``--quick``) after one warm-up step;
* ``naive``  — a naive stepper written here (:class:`NaiveStepper`): every step it assembles the
  whole step matrix A_M = M + Δt²/4 K̃_M + Δt/2 C (hats included, from ``model.hats[0].at(x)``)
  and solves it with ``scipy.sparse.linalg.spsolve`` for the right-hand side and the wheels' load
  vectors T = N - C q, then the contact Newton with ``solver.step.contact.step_force`` per wheel;
  checked against the fast engine on its first steps (contact-force history and y);
* ``floor``  — one pre-factorised banded solve of a system of the same size and bandwidth per
  step: LAPACK ``dpbtrs`` on the model's own factor (``model.step_factor.factor``, SPD band) and
  ``dgbtrs`` (general band LU of the same matrix) through ``scipy.linalg.lapack``, one rhs;
* ratios naive/fast (speed-up) and fast/floor (pbtrs), and the peak traced memory
  (``tracemalloc``) of a decimated ``Simulation.run``.

Then: memory against the number of steps (decimated output); the first-run JIT time in fresh
processes with an empty numba cache (``NUMBA_CACHE_DIR`` a temporary directory) — there is one
step loop for both track kinds, so a continuous run and then a jointed run are timed in the same
process (the second should not compile again), and the same with the warm cache; and the default
passage (paper Table 2) and the default jointed passage (``solver.joint.jointed_table2``) end to
end on the fast engine, with the reference engine on a short piece (the first steps).

Then, measured in the same run as ratios: the recording overhead of the default run against
stepping alone (streamed rows, every row kept, ``trackviz.record_run``); the full rows
(:func:`row_costs`, issue 29: µs per step of stepping alone, the per-wheel scalars every step, every
field of every row and of every 100th row at 101 × 1, 101 × 3 and 501 × 8; ``--rows-only`` runs
just these); the sweeps that batch
(``benchmarks/bench_batch.py``: the per-case cost per step of 1, 4, 16 and 64 speeds of one model
stepped together, against the single-case ``dpbtrs`` floor, on the 101-sleeper track and the
jointed track); and the panel's re-run latency (``benchmarks/bench_panel.py``).
"""

from __future__ import annotations

# ruff: noqa: E402  (the BLAS thread count must be set before numpy is imported)
import os

# single-threaded BLAS: the solver is single-threaded, and the floor is one LAPACK solve per step
for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import dataclasses
import json
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.linalg import lapack

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from solver import RunControl, Simulation, Track, Wheels, koro_table2
from solver.joint import jointed_table2
from solver.model.track_model import TrackModel
from solver.run.result import ROW_FIELDS
from solver.run.stepper import Stepper
from solver.step import contact
from solver.step.contact_newton import NEWTON_MAX_ITER, ContactSolveError
from solver.step.hat import PointLoad


# ---------------------------------------------------------------------- scenarios
def continuous(n_sleepers: int, n_e: int, n_wheels: int = 1, steps: int = 1000, spacing_spans: float = 2.0,
               output_every: int = 1, element: str = "tim7-hat"):
    """A koro_table2-like scenario (Table 2 track, Hertz, 50 km/h, Δt = 1/16000 s)."""
    base = koro_table2(n_e, element=element)
    t = base.track
    track = Track(n_sleepers=n_sleepers, span=t.span, overhang=t.overhang, pad_stiffness=t.pad_stiffness,
                  pad_damping=t.pad_damping, sleeper_mass=t.sleeper_mass, support_stiffness=t.support_stiffness,
                  support_damping=t.support_damping)
    a = track.sleeper_positions
    start = a[max(1, min(n_sleepers // 4, n_sleepers - 6))] + 0.37 * t.span  # off a node
    if n_wheels > 1:
        start = a[1] + 0.37 * t.span
    pos = tuple(float(start + i * spacing_spans * t.span) for i in range(n_wheels))
    w = base.wheels
    return base.replace(
        track=track,
        wheels=Wheels(positions=pos, speed=w.speed, mass=w.mass, load=w.load),
        run=RunControl(duration=steps * base.discretisation.dt, end_position=None, output_every=output_every),
        name=f"bench-{n_sleepers}x{n_e}-{n_wheels}w",
    )


def shortened(sc, steps: int):
    """``sc`` (continuous or jointed) cut to its first ``steps`` steps."""
    base = sc.base
    short = dataclasses.replace(base.run, duration=steps * base.discretisation.dt, end_position=None)
    return sc.with_base(base.replace(run=short))


# ---------------------------------------------------------------------- the naive baseline
def tdot(load: PointLoad, v: np.ndarray) -> np.ndarray:
    """Tᵀ v for a wheel's load vector T = N - C q (``v``: a vector or (n, k) columns)."""
    t = load.n_val @ v[load.n_idx]
    if load.has_hat:
        t = t - load.compliance * (load.q_val @ v[load.q_idx])
    return t


class NaiveStepper:
    """The same scheme as the solver's step, written plainly: every step assembles the whole step
    matrix A_M = M + Δt²/4 K̃_M + Δt/2 C (K̃_M = K - Σ C q qᵀ, the hats of the wheels at the step's
    middle, ``model.hats[0].at(x)``) and ``spsolve``s it for the free increment and the wheels'
    load vectors, then the contact Newton on the compressions, observed with the hats of the step's
    end (the consistent pair, docs/model.md §7), with ``contact.step_force`` per wheel.
    Continuous track only (one rail); starts from ``start``'s state (a fresh :class:`Stepper`)."""

    def __init__(self, model: TrackModel, start: Stepper) -> None:
        if len(model.rails) != 1:
            raise ValueError("the naive stepper is for a continuous track (one rail)")
        self.model = m = model
        self.y, self.w = start.st.y.copy(), start.st.w.copy()
        self.wheel_u, self.wheel_v = start.st.u.copy(), start.st.v.copy()
        self.compression = start.ch.delta.copy()  # one slot per wheel on one rail
        self.step_index = start.step_index
        self.newton_iterations = 0
        self.contact_force = np.zeros(len(m.wheel_x0))
        self.kind, self.coef, self.alpha = m.law_kind, float(m.base.contact.stiffness), 1.5

    def newton(self, old: np.ndarray, r0: np.ndarray, s: np.ndarray, compliance: np.ndarray):
        """δ with h(δ) + S P̄(δ; δ_old) = r0 (Newton with backtracking, as ``solve_compressions``)."""
        kind, c, alpha, radius = self.kind, self.coef, self.alpha, self.model.wheel_radius
        nw = old.size
        tol = 8 * np.finfo(float).eps * (np.abs(r0) + np.abs(old) + 1e-9)

        def residual(d):
            out = np.array([contact.step_force(kind, c, alpha, d[i], old[i], compliance[i], radius, 0.0)
                            for i in range(nw)])
            pbar, dpbar, h, dh = out.T
            return h + s @ pbar - r0, pbar, dpbar, dh

        delta = old.copy()
        g, pbar, dpbar, dh = residual(delta)
        for it in range(NEWTON_MAX_ITER):
            dd = -np.linalg.solve(s * dpbar[None, :] + np.diag(dh), g)
            lam = 1.0
            while True:
                trial = delta + lam * dd
                gt, pbt, dpbt, dht = residual(trial)
                small = bool(np.all(np.abs(lam * dd) <= tol))
                if np.linalg.norm(gt) < np.linalg.norm(g) or lam < 1e-6 or small:
                    break
                lam *= 0.5
            delta, g, pbar, dpbar, dh = trial, gt, pbt, dpbt, dht
            if small or np.all(np.abs(g) <= tol):
                return delta, pbar, it + 1
        raise ContactSolveError(f"naive contact Newton did not converge at step {self.step_index + 1}")

    def step(self) -> np.ndarray:
        """One step; returns the contact forces P(δ_M) of the wheels."""
        m = self.model
        dt, half = m.dt, 0.5 * m.dt * m.dt
        x = m.wheel_positions((self.step_index + 1) * dt)
        # the consistent pair (docs/model.md §7): the loads (and K̃) at the step's middle, observed at its end
        obs = [m.hats[0].at(float(xi)) for xi in x]
        x_mid = m.wheel_positions((self.step_index + 0.5) * dt)
        loads = [m.hats[0].at(float(xi)) for xi in x_mid]
        loads = [ld if ld.segment == ob.segment else ob for ld, ob in zip(loads, obs, strict=True)]  # across a sleeper
        n = m.n_dof
        y, w = self.y, self.w
        k_tilde = m.stiffness
        for ld in loads:  # K̃ = K - Σ C q qᵀ
            if ld.has_hat:
                qv = sp.csr_matrix((ld.q_val, (ld.q_idx, np.zeros(ld.q_idx.size, dtype=int))), shape=(n, 1))
                k_tilde = k_tilde - ld.compliance * (qv @ qv.T)
        a_m = (m.mass + (dt * dt / 4) * k_tilde + (dt / 2) * m.damping).tocsc()
        nw = len(loads)
        cols = np.zeros((n, 1 + nw))
        cols[:, 0] = dt * (m.mass @ w) - half * (k_tilde @ y)
        for i, ld in enumerate(loads):  # T = N - C q
            np.add.at(cols[:, 1 + i], ld.n_idx, ld.n_val)
            if ld.has_hat:
                np.add.at(cols[:, 1 + i], ld.q_idx, -ld.compliance * ld.q_val)
        u = spla.spsolve(a_m, cols).reshape(n, 1 + nw)
        dy0, zt = u[:, 0], u[:, 1:]
        tz = np.array([tdot(ob, zt) for ob in obs]).reshape(nw, nw)
        ty = np.array([tdot(ob, y + dy0) for ob in obs])
        mb, wt = m.wheel_mass, m.wheel_weight
        off = m.surface_offset(x, 0)
        old = self.compression
        bad = ~np.isfinite(old)  # no compression yet: the kinematic one
        if bad.any():
            old = np.where(bad, self.wheel_u - np.array([tdot(ob, y) for ob in obs]) + off, old)
        r0 = self.wheel_u + dt * self.wheel_v + half * wt / mb - ty + off
        s = half * tz + np.diag(half / mb)
        delta, pbar, iters = self.newton(old, r0, s, np.array([ob.compliance for ob in obs]))
        self.newton_iterations += iters
        y_new = y + dy0 + half * (zt @ pbar)
        self.w = 2.0 * (y_new - y) / dt - w
        self.y = y_new
        acc = (wt - pbar) / mb
        self.wheel_u = self.wheel_u + dt * self.wheel_v + half * acc
        self.wheel_v = self.wheel_v + dt * acc
        self.compression = delta
        self.step_index += 1
        self.contact_force = np.array([contact.force(self.kind, self.coef, self.alpha, d) for d in delta])
        return self.contact_force


def naive_check(model: TrackModel, n_steps: int = 5) -> tuple[float, float]:
    """Relative differences naive vs fast engine over the first steps: (contact-force history, y)."""
    fast = Stepper(model)
    naive = NaiveStepper(model, Stepper(model))
    hist = np.array([naive.step() for _ in range(n_steps)])
    ch = fast.advance(n_steps)
    assert ch.error is None, ch.error
    ref = ch.rows.force  # (steps, wheels): one rail
    d_force = float(np.max(np.abs(hist - ref)) / np.max(np.abs(ref)))
    d_y = float(np.max(np.abs(naive.y - fast.y)) / np.max(np.abs(fast.y)))
    return d_force, d_y


# ---------------------------------------------------------------------- timers
def time_per_call(f, n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        f()
    return (time.perf_counter() - t0) / n


def floor_times(model: TrackModel, reps: int) -> tuple[float, float]:
    """Seconds per pre-factorised banded solve, one rhs: dpbtrs (the model's factor) and dgbtrs."""
    cb = model.step_factor.factor
    n = cb.shape[1]
    rhs = np.random.default_rng(0).standard_normal(n)
    lapack.dpbtrs(cb, rhs, lower=0)
    t_pb = min(time_per_call(lambda: lapack.dpbtrs(cb, rhs, lower=0), reps) for _ in range(3))
    # general band LU of the same matrix A0 (kl = ku = bandwidth)
    b = model.step_factor.bandwidth
    dt = model.dt
    a0 = (model.mass + (dt**2 / 4) * model.stiffness + (dt / 2) * model.damping).tocoo()
    ab = np.zeros((3 * b + 1, n), order="F")
    ab[2 * b + a0.row - a0.col, a0.col] = a0.data
    lub, piv, info = lapack.dgbtrf(ab, b, b)
    assert info == 0
    t_gb = min(time_per_call(lambda: lapack.dgbtrs(lub, b, b, rhs, piv), reps) for _ in range(3))
    return t_pb, t_gb


def fast_time(model: TrackModel, steps: int) -> tuple[float, Stepper, float]:
    """The least of three stepping-only runs from a fresh stepper (as the floor is the least of three):
    (s per step, the last stepper, its set-up time)."""
    best, setup = np.inf, np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        fs = Stepper(model)
        setup = min(setup, time.perf_counter() - t0)
        t0 = time.perf_counter()
        ch = fs.advance(steps, every=steps + 1)  # stepping only: no step is recorded
        best = min(best, (time.perf_counter() - t0) / steps)
        assert ch.error is None and ch.n_rows == 0 and fs.step_index == steps, (ch.error, ch.n_rows)
    return best, fs, setup


def bench_case(sc, fast_steps: int, ref_steps: int, naive_steps: int, check: bool = True) -> dict:
    model = TrackModel(sc)
    n = model.n_dof
    out = {"case": sc.name, "n_dof": n, "bandwidth": model.step_factor.bandwidth, "wheels": sc.wheels.n}
    t_fast, fs, out["setup_s"] = fast_time(model, fast_steps)
    out.update(fast_us=1e6 * t_fast, steps_per_s=1.0 / t_fast, segment_solves=fs.segment_solves,
               window_rows=fs.window_rows, newton_per_step=fs.newton_iterations / fast_steps)
    # the naive stepper assembles the massless hat: it and its check run on the tim7-hat-static twin, whose
    # fast time, measured here in turn, gives what the hat's inertia costs (docs/model.md §6.1-6.2)
    static = model
    if sc.discretisation.element == "tim7-hat":
        static = TrackModel(sc.replace(discretisation=dataclasses.replace(sc.discretisation,
                                                                          element="tim7-hat-static")))
        out["fast_static_us"] = 1e6 * fast_time(static, fast_steps)[0]
        out["inertia_cost"] = out["fast_us"] / out["fast_static_us"]
    ref = Stepper(model, engine="reference")
    ref.step()  # warm-up: the first segments' cached columns
    t0 = time.perf_counter()
    ch = ref.advance(ref_steps, every=ref_steps + 2)
    out["ref_us"] = 1e6 * (time.perf_counter() - t0) / ref_steps
    assert ch.error is None and ref.step_index == ref_steps + 1, ch.error
    if check:  # the naive stepper is the same scheme: compare with the fast engine on its first steps
        out["naive_check_force"], out["naive_check_y"] = naive_check(static)
    naive = NaiveStepper(static, Stepper(static))
    out["naive_us"] = 1e6 * time_per_call(naive.step, naive_steps)
    reps = int(np.clip(2e7 / n, 20, 20000))
    t_pb, t_gb = floor_times(model, reps)
    out.update(floor_pbtrs_us=1e6 * t_pb, floor_gbtrs_us=1e6 * t_gb)
    out["speedup_vs_naive"] = out["naive_us"] / out["fast_us"]
    out["fast_over_floor"] = out["fast_us"] / out["floor_pbtrs_us"]
    # peak traced memory of a full decimated run of this case (separate: tracemalloc slows Python)
    sc_mem = sc.replace(run=RunControl(duration=fast_steps * sc.discretisation.dt, end_position=None,
                                       output_every=50))
    sim = Simulation(sc_mem)
    tracemalloc.start()
    sim.run()
    out["peak_mem_mb"] = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    return out


def memory_vs_steps(steps_list: list[int], every: int) -> list[tuple[int, float, int, float]]:
    rows = []
    for steps in steps_list:
        sc = continuous(101, 3, steps=steps, output_every=every)
        sim = Simulation(sc)
        tracemalloc.start()
        res = sim.run()
        peak = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
        out_mb = sum(getattr(res, k).nbytes for k in ROW_FIELDS) / 2**20
        rows.append((steps, peak, res.n_rows, out_mb))
    return rows


#: a 20-step continuous and a 20-step jointed run in one process, in the order of argv[1]: wall and CPU seconds
JIT_SNIPPET = """
import json, sys, time
t0 = time.perf_counter()
from solver import koro_table2, RunControl, Simulation
from solver.joint import jointed_table2
short = RunControl(duration=20 / 16000, end_position=None)
cases = {"continuous": koro_table2().replace(run=short)}
jt = jointed_table2()
cases["jointed"] = jt.replace(base=jt.base.replace(run=RunControl(duration=20 * jt.base.discretisation.dt,
                                                                  end_position=None)))
t1 = time.perf_counter()
out = {"import_s": t1 - t0}
for name in sys.argv[1].split(","):
    t, c = time.perf_counter(), time.process_time()
    res = Simulation(cases[name]).run()
    assert res.status == "finished", res.message
    out[name] = time.perf_counter() - t
    out[name + "_cpu"] = time.process_time() - c  # the compile is single-threaded: CPU time is robust to load
print(json.dumps(out))
"""


def jit_times(order: str, cache_dir: str) -> dict:
    """Seconds of each 20-step run (model setup, compile or cache load, stepping) in a fresh process."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    p = subprocess.run([sys.executable, "-c", JIT_SNIPPET, order], env=env, cwd=ROOT, capture_output=True,
                       text=True, check=True)
    return json.loads(p.stdout.strip().splitlines()[-1])


def first_use(full: bool) -> dict:
    """Empty cache: continuous then jointed; warm cache: the same; (full) empty cache, jointed first."""
    out = {}
    with tempfile.TemporaryDirectory() as d:
        out["cold"] = jit_times("continuous,jointed", d)
        out["warm"] = jit_times("continuous,jointed", d)
    if full:
        with tempfile.TemporaryDirectory() as d:
            out["cold_jointed_first"] = jit_times("jointed,continuous", d)
    return out


def passage(sc, piece: int, full_reference: bool, repeat: int = 3) -> dict:
    """``sc`` end to end on the fast engine (best of ``repeat``, every step recorded as configured)
    and its first ``piece`` steps on both engines (and, if asked, the whole run on the reference)."""
    Simulation(sc).run()  # warm-up (the cached kernel is loaded)
    runs = [Simulation(sc).run() for _ in range(repeat)]
    best = min(runs, key=lambda r: r.elapsed)
    out = {"name": sc.name, "steps": sc.n_steps, "fast_s": best.elapsed, "status": best.status, "piece": piece}
    short = shortened(sc, piece)
    for engine in ("fast", "reference"):
        res = Simulation(short, engine=engine).run()
        assert res.status == "finished", res.message
        out[f"piece_{engine}_s"] = res.elapsed
    if full_reference:
        res = Simulation(sc, engine="reference").run()
        out["reference_s"] = res.elapsed
    return out


def print_passage(label: str, p: dict, target: float | None = None) -> None:
    tgt = f"; target < {target} s" if target is not None else ""
    per = 1e6 * p["fast_s"] / p["steps"]
    pf, pr = p["piece_fast_s"], p["piece_reference_s"]
    print(f"{label}: {p['steps']} steps, fast {p['fast_s']:.3f} s ({per:.0f} us/step{tgt}) [{p['status']}]; "
          f"first {p['piece']} steps: reference {pr:.3f} s ({1e6 * pr / p['piece']:.0f} us/step) vs fast "
          f"{pf:.3f} s ({1e6 * pf / p['piece']:.0f} us/step) -> {pr / pf:.1f}x", end="")
    if "reference_s" in p:
        ratio = p["reference_s"] / p["fast_s"]
        print(f"; whole passage on the reference engine {p['reference_s']:.2f} s ({ratio:.1f}x)")
    else:
        print()


# ---------------------------------------------------------------------- main
def recording_overhead(repeat: int = 5) -> dict:
    """The default run (koro_table2) five ways, each from building the model on: stepping only
    (``Stepper.advance`` recording no row), the per-wheel histories every step
    (``Simulation.run(keep="wheels")``), streamed rows (``Simulation.run(on_chunk=...)``: per-wheel and sleeper
    histories every step, the profile every ``DEFAULT_GEOMETRY_EVERY`` rows), every row kept
    (``Simulation.run()``), and ``trackviz.record_run`` into an ``.rrd``. The five take turns
    ``repeat`` times (so that they share the machine's moods) and each keeps its fastest time:
    the cost of the work itself, which the other load on a shared machine only adds to."""
    from trackviz.recorder import DEFAULT_GEOMETRY_EVERY
    from trackviz.runner import record_run

    sc = koro_table2()

    def recorded() -> None:
        with tempfile.TemporaryDirectory() as d:
            record_run(sc, Path(d) / "run.rrd")

    ways = {
        # model built each time, as below; no row recorded: the solver alone
        "stepping": lambda: Stepper(TrackModel(sc)).advance(sc.n_steps, every=sc.n_steps + 1),
        "scalars": lambda: Simulation(sc).run(keep="wheels"),  # the per-wheel histories, every step
        "streamed": lambda: Simulation(sc).run(on_chunk=lambda c: None, chunk_rows=1024,
                                               profile_every=DEFAULT_GEOMETRY_EVERY),
        "all_rows": lambda: Simulation(sc).run(),
        "record_run": recorded,
    }
    out = dict.fromkeys(ways, np.inf)
    for _ in range(repeat):
        for name, f in ways.items():
            t0 = time.perf_counter()
            f()
            out[name] = min(out[name], time.perf_counter() - t0)
    return out


#: the cases of the full-row costs (issue 29): sleepers, elements per span
ROW_CASES = ((101, 1), (101, 3), (501, 8))


def python_path_run(sim: Simulation) -> None:
    """Every field of every row kept as before issue 29, for a baseline: the loop copies every row's
    states (y, y_prev) and O y, and the fields are sampled from them in Python, chunk by chunk, by
    scipy's sparse products and numpy (``TrackModel.sleeper_outputs_observed``, ``rail_profile``)."""
    from solver.model.track_model import HatRows
    from solver.run.simulation import allocate, write_rows

    m, st = sim.model, sim.stepper()
    res = allocate(sim.scenario, m, sim.n_steps + 1)
    row, nr = 1, len(m.rails)
    while st.status == "running":
        ch = st.advance(max(1, Stepper.BUFFER_VALUES // m.n_dof), keep_states=True)
        r, sl = ch.rows, slice(row, row + ch.n_rows)
        row = write_rows(m, res, row, ch, fields_written=True)  # the per-wheel histories
        res.sleeper_u[sl], res.pad_force[sl], res.support_force[sl] = m.sleeper_outputs_observed(r.obs, r.obs_prev)
        rail = np.broadcast_to(np.arange(r.force.shape[1]) % nr, r.force.shape)
        res.rail_u[sl], res.rail_psi[sl] = m.rail_profile(r.y, HatRows(rail, r.hat_amplitude, r.seg_start,
                                                                      r.seg_length, r.x_c))


def row_costs(n_sleepers: int, n_e: int, steps: int = 2000, repeat: int = 5, speed_kmh: float = 100.0) -> dict:
    """µs per step of one case, four ways taking turns ``repeat`` times (each keeps its fastest, from
    a Simulation built beforehand, so that only the run is timed): stepping alone (``Stepper.advance``
    recording no row), the per-wheel scalars every step (``run(keep="wheels")``), every field of every
    row (``run()``: ``output_every=1``, ``keep="all"``, ``profile_every=1``), every field of every
    100th row (``run.output_every=100``), and every field of every row the way it was recorded before
    issue 29 (:func:`python_path_run`). Table 2 track at ``speed_kmh``, Δt = 1/16000 s. Also the
    estimate of a row's cost against a step (``simulation.row_cost``)."""
    sc = continuous(n_sleepers, n_e, steps=steps)
    sc = sc.replace(wheels=dataclasses.replace(sc.wheels, speed=speed_kmh / 3.6))
    every100 = sc.replace(run=dataclasses.replace(sc.run, output_every=100))
    ways = {
        "stepping": (sc, lambda s: s.stepper().advance(s.n_steps, every=s.n_steps + 1)),
        "scalars": (sc, lambda s: s.run(keep="wheels")),
        "rows": (sc, lambda s: s.run()),
        "rows_100": (every100, lambda s: s.run()),
        "rows_python": (sc, python_path_run),  # the path before issue 29, for comparison
    }
    out = dict.fromkeys(ways, np.inf)
    Simulation(sc).run()  # warm: the cached kernel loaded, the pages of a first allocation
    for _ in range(repeat):
        for name, (case, f) in ways.items():
            sim = Simulation(case)
            t0 = time.perf_counter()
            f(sim)
            out[name] = min(out[name], 1e6 * (time.perf_counter() - t0) / sc.n_steps)
    from solver.run.simulation import row_cost

    m = TrackModel(sc)
    out.update(sleepers=n_sleepers, el_per_span=n_e, n_dof=m.n_dof, n_grid=len(m.grid), steps=sc.n_steps,
               row_cost_estimate=row_cost(m))
    return out


def print_row_costs(costs: list[dict]) -> None:
    print("\nfull rows (issue 29; Table 2 track, 100 km/h, 2000 steps, dt = 1/16000 s; us per step, best of 5 "
          "taking turns; ratios to stepping alone in the same run; target: full rows every step <= 2x):")
    print(f"  {'sleepers':>8} {'el/span':>7} {'DOFs':>5} {'grid':>5} {'stepping':>9} {'scalars':>8} {'rows':>8} "
          f"{'rows/100':>8} {'python':>8} {'scalars/st':>10} {'rows/st':>8} {'rows100/st':>10} {'python/st':>9} "
          f"{'us/row':>7} {'est.':>5}")
    for c in costs:
        st = c["stepping"]
        print(f"  {c['sleepers']:>8} {c['el_per_span']:>7} {c['n_dof']:>5} {c['n_grid']:>5} {st:>9.1f} "
              f"{c['scalars']:>8.1f} {c['rows']:>8.1f} {c['rows_100']:>8.1f} {c['rows_python']:>8.1f} "
              f"{c['scalars'] / st:>10.2f} {c['rows'] / st:>8.2f} {c['rows_100'] / st:>10.2f} "
              f"{c['rows_python'] / st:>9.2f} {c['rows'] - st:>7.1f} {c['row_cost_estimate']:>5.2f}", flush=True)
    print("  (python: every row kept as before issue 29, the states copied and sampled in Python; us/row: rows "
          "less stepping; est.: simulation.row_cost, the operation-count estimate of a row over a step)")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="fewer steps; no 2001-sleeper cases, jointed-first compile or whole reference passages")
    ap.add_argument("--json", type=Path, help="also write the results as JSON")
    ap.add_argument("--rows-only", action="store_true", help="only the full-row costs (issue 29)")
    args = ap.parse_args()
    q = args.quick
    if args.rows_only:
        print_row_costs([row_costs(ns, ne) for ns, ne in ROW_CASES])
        return 0
    import numba
    import scipy

    print(f"trackviz benchmark — python {sys.version.split()[0]}, numpy {np.__version__}, scipy {scipy.__version__}, "
          f"numba {numba.__version__}, {os.cpu_count()} cores")
    print("scenario: Table 2 track (Hertz, 50 km/h, dt = 1/16000 s), tim7-hat (inertial hat); times per step\n")

    # warm the kernel (the compile time is measured separately below)
    Simulation(continuous(21, 3, steps=10)).run()
    Simulation(continuous(21, 3, steps=10), engine="reference").run()

    cases = []
    sleepers = [21, 101, 501] if q else [21, 101, 501, 2001]
    for ns in sleepers:
        for ne in (1, 3, 8):
            cases.append((continuous(ns, ne, steps=10), ns, ne, 1))
    for nw in (4, 16):
        cases.append((continuous(101, 3, n_wheels=nw, steps=10), 101, 3, nw))
    cases.append((continuous(301, 3, n_wheels=64, steps=10), 301, 3, 64))  # a short train, 2 spans apart
    results = []
    hdr = (f"{'sleepers':>8} {'el/span':>7} {'wheels':>6} {'DOFs':>6} {'fast us':>9} {'steps/s':>9} {'ref us':>9} "
           f"{'naive us':>10} {'pbtrs us':>9} {'gbtrs us':>9} {'naive/fast':>10} {'fast/floor':>10} {'peak MB':>8} "
           f"{'check':>8} {'inertia':>7}")
    print(hdr)
    print("-" * len(hdr))
    ref_steps = 50 if q else 200
    for sc0, ns, ne, nw in cases:
        n = TrackModel(sc0).n_dof
        fast_steps = int(np.clip(3e7 / n, 400, 4000)) // (4 if q else 1)
        naive_steps = int(np.clip(3e5 / n, 4, 200)) // (2 if q else 1)
        sc = continuous(ns, ne, n_wheels=nw, steps=max(fast_steps, ref_steps) + 2)
        r = bench_case(sc, fast_steps, ref_steps, max(naive_steps, 3))
        r.update(sleepers=ns, el_per_span=ne)
        results.append(r)
        chk = max(r["naive_check_force"], r["naive_check_y"])
        print(f"{ns:>8} {ne:>7} {nw:>6} {r['n_dof']:>6} {r['fast_us']:>9.1f} {r['steps_per_s']:>9.0f} "
              f"{r['ref_us']:>9.0f} {r['naive_us']:>10.0f} {r['floor_pbtrs_us']:>9.1f} {r['floor_gbtrs_us']:>9.1f} "
              f"{r['speedup_vs_naive']:>10.0f} {r['fast_over_floor']:>10.2f} {r['peak_mem_mb']:>8.1f} "
              f"{chk:>8.1e} {r.get('inertia_cost', float('nan')):>7.2f}", flush=True)
    print("(check: naive vs fast engine over the first 5 steps, max relative difference of the contact-force "
          "history and of y, on the tim7-hat-static twin, the massless hat the naive stepper assembles; "
          "inertia: the fast time of tim7-hat over that of tim7-hat-static, measured in turn)")

    by = {(r["sleepers"], r["el_per_span"], r["wheels"]): r for r in results}
    print("\ntargets (issue 5 §2):")
    r = by[(101, 3, 1)]
    print(f"  naive/fast at 101 sleepers, 3 el/span:      {r['speedup_vs_naive']:.0f}x   (target >= 50x)")
    print(f"  fast/floor at 101 sleepers, 3 el/span:      {r['fast_over_floor']:.2f}   (target <= 2.3)")
    r = by[(501, 8, 1)]
    print(f"  501 sleepers, 8 el/span:                    naive/fast {r['speedup_vs_naive']:.0f}x, "
          f"fast/floor {r['fast_over_floor']:.2f}")
    worst = max(results, key=lambda x: x["fast_over_floor"])
    print(f"  fast/floor (pbtrs), worst case:             {worst['fast_over_floor']:.2f}  ({worst['case']})")
    one = [x for x in results if x["wheels"] == 1]
    worst1 = max(one, key=lambda x: x["fast_over_floor"])
    print(f"  fast/floor, one wheel, worst case:          {worst1['fast_over_floor']:.2f}  ({worst1['case']}; "
          f"target <= 2 with the inertial hat)")
    print(f"  the hat's inertia, one wheel:               {min(x['inertia_cost'] for x in one):.2f}-"
          f"{max(x['inertia_cost'] for x in one):.2f}x the time of tim7-hat-static")
    if (2001, 3, 1) in by:
        for ne in (1, 3, 8):
            g = by[(2001, ne, 1)]["fast_us"] / by[(101, ne, 1)]["fast_us"]
            dofs = by[(2001, ne, 1)]["n_dof"] / by[(101, ne, 1)]["n_dof"]
            print(f"  2001 vs 101 sleepers, {ne} el/span:          {g:.1f}x time for {dofs:.1f}x DOFs (target <= 25x)")
    for nw in (4, 16):
        g = by[(101, 3, nw)]["fast_us"] / by[(101, 3, 1)]["fast_us"]
        print(f"  {nw:>2} wheels vs 1 wheel (101 sleepers, 3 el):  {g:.2f}x   (target <= 4x; wheels 2 spans apart; "
              f"fast/floor {by[(101, 3, nw)]['fast_over_floor']:.2f})")

    every = 100
    steps_list = [2000, 8000, 32000] if not q else [2000, 8000]
    mem = memory_vs_steps(steps_list, every)
    print(f"\nmemory vs steps (101 sleepers, 3 el/span, output every {every} steps, tracemalloc peak):")
    for steps, peak, rows, out_mb in mem:
        print(f"  {steps:>6} steps: peak {peak:6.2f} MB, of which the Result's own {rows} rows {out_mb:5.2f} MB "
              f"-> working memory {peak - out_mb:5.2f} MB")

    jit = first_use(full=not q)
    c, w = jit["cold"], jit["warm"]
    print("\nJIT (fresh processes, 20-step runs incl. model setup; one step loop for both track kinds):")
    print(f"  empty numba cache: continuous first {c['continuous']:.1f} s (compile; CPU {c['continuous_cpu']:.1f} s), "
          f"then jointed {c['jointed']:.2f} s in the same process (import solver {c['import_s']:.1f} s)")
    print(f"  warm cache:        continuous {w['continuous']:.2f} s (cached kernel load + 20 steps), then jointed "
          f"{w['jointed']:.2f} s (import solver {w['import_s']:.1f} s)")
    if "cold_jointed_first" in jit:
        j = jit["cold_jointed_first"]
        print(f"  empty numba cache, jointed first: jointed {j['jointed']:.1f} s (compile), then continuous "
              f"{j['continuous']:.2f} s")

    piece = 300 if q else 1000
    print()
    dp = passage(koro_table2(), piece, full_reference=not q)
    print_passage("default passage (koro_table2: 21 sleepers, 3 el/span, every step recorded)", dp)
    jp = passage(jointed_table2(), piece, full_reference=not q)
    print_passage(f"default jointed passage ({jp['name']}, jointed_table2, every step recorded)", jp, target=0.3)
    ro = recording_overhead()
    base = ro["stepping"]
    print(f"\nrecording overhead (default passage, {koro_table2().n_steps} steps, best of 5 taking turns; "
          f"ratios to stepping alone, no row recorded, {base:.3f} s):")
    print(f"  per-wheel scalars every step (keep='wheels'):                     {ro['scalars'] / base:.2f}x  "
          f"(target <= 1.15)")
    print(f"  streamed rows (scalars + sleepers every step, profile every 8th): {ro['streamed'] / base:.2f}x")
    print(f"  every row of every history kept:                                 {ro['all_rows'] / base:.2f}x")
    print(f"  trackviz record_run (.rrd, 3D every 8th row):                    {ro['record_run'] / base:.2f}x")
    rows = [row_costs(ns, ne, steps=1000 if q else 2000) for ns, ne in ROW_CASES]
    print_row_costs(rows)
    from bench_batch import batch_costs
    from bench_batch import table as batch_table

    batches = [batch_costs(case, (1, 4, 16, 64), steps=500 if q else 2000, repeats=2 if q else 3)
               for case in ("long", "jointed")]
    print("\nsweeps that batch (solver.run.batch.run_batch: N speeds of one model, per case and step, against the "
          "single-case floor measured in the same run; target < 1):")
    for b in batches:
        print("  " + batch_table(b).replace("\n", "\n  "))
    panel = panel_latency(q)
    if args.json:
        args.json.write_text(json.dumps({"cases": results, "memory": mem, "jit": jit, "default_passage": dp,
                                         "jointed_passage": jp, "recording": ro, "full_rows": rows,
                                         "batches": batches,
                                         "panel": panel}, indent=1))
    return 0


def panel_latency(quick: bool) -> dict:
    """The panel's re-run latency (``bench_panel.measure_latency``: live viewer, Run button and slider)."""
    from bench_panel import measure_latency

    lat = measure_latency(repeat=3 if quick else 5, viewer=True)
    print(f"\npanel latency (benchmarks/bench_panel.py, live viewer; target: a default continuous re-run complete "
          f"< 0.3 s): Run button {lat['button_finished_s']:.3f} s (first data {lat['button_first_s']:.3f} s), "
          f"slider {lat['slider_finished_s']:.3f} s")
    return lat


if __name__ == "__main__":
    sys.exit(main())
