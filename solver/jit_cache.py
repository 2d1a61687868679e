"""Keep numba's on-disk cache of the compiled step loop consistent with the sources.

numba keys a cached function on its own file only: after an edit of ``woodbury.py`` the
cached ``kernel.run_steps`` (which calls it) would still be loaded, silently running the old
equations. At import, :func:`check` hashes every solver source with compiled functions and, when
the hash differs from the one stored beside the cache, deletes the cached machine code (of every subpackage) so that it
is compiled again. :func:`main` compiles the step loop once (``scripts/setup.sh``).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

HERE = Path(__file__).resolve().parent
#: the modules whose numba functions call each other
SOURCES = ("jit.py", "jit_frame.py", "jit_views.py", "model/elements/shapes.py", "model/mesh.py", "step/contact.py",
           "step/hat.py", "step/linalg.py", "step/work.py", "step/woodbury.py", "step/channels.py",
           "step/trapezoid.py", "step/contact_newton.py", "step/hat_state.py", "model/vehicle.py", "step/voigt.py",
           "step/rows.py", "step/kernel.py", "step/batch_kernel.py")
STAMP = HERE / "__pycache__" / "jit-sources.sha256"


def sources_hash() -> str:
    h = hashlib.sha256()
    for name in SOURCES:
        h.update((HERE / name).read_bytes())
    return h.hexdigest()


def check() -> None:
    """Drop stale cached machine code (see the module docstring). Never raises."""
    try:
        digest = sources_hash()
        if STAMP.exists() and STAMP.read_text().strip() == digest:
            return
        for f in [*HERE.rglob("__pycache__/*.nbi"), *HERE.rglob("__pycache__/*.nbc")]:
            f.unlink(missing_ok=True)
        STAMP.parent.mkdir(exist_ok=True)
        STAMP.write_text(digest + "\n")
    except OSError:  # a read-only install: numba then caches elsewhere or not at all
        pass


def warm_up(batch: bool = False, single: bool = True) -> float:
    """Compile the step loop for both track kinds and a vehicle (a few steps each); returns the seconds
    taken. The loop of cases stepped together (``solver.run.batch``, ``batch_kernel.run_steps_batch``) is
    compiled only with ``batch`` (the test set-up: the suite's parallel workers then load it instead of
    each compiling it); else it compiles (and is cached) on the first batch, so that a user who never
    runs a sweep never waits for it. ``single=False``: the batch loop only."""
    import time

    from .model.params import RunControl
    from .model.presets import koro_table2

    t0 = time.perf_counter()
    short = RunControl(duration=2 / 16000, end_position=None)
    if single:
        from .joint import jointed_table2
        from .model.presets import koro_table2_car
        from .run.simulation import simulate

        simulate(koro_table2().replace(run=short))
        jt = jointed_table2()
        simulate(jt.replace(base=jt.base.replace(run=short)))
        simulate(koro_table2_car().replace(run=short))
    if batch:
        import dataclasses

        from .run.batch import run_batch
        from .units import kmh

        base = koro_table2().replace(run=short)
        run_batch([base, base.replace(wheels=dataclasses.replace(base.wheels, speed=kmh(60)))])
    return time.perf_counter() - t0


def main(batch: bool = False) -> None:
    """Compile (and cache) the step loop; with ``batch``, the batch loop too, in a second process at the same
    time where there is a second core (numba compiles on one; the two loops share no compiled code but
    the small cached helpers, so together they take about the time of the longer one)."""
    import os
    import signal
    import subprocess
    import sys
    import time

    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # so that the batch loop's process is stopped too
    check()
    what = "step loops (one case, cases stepped together)" if batch else "step loop"
    t0 = time.perf_counter()
    beside = None
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    if batch and cores > 1:
        beside = subprocess.Popen([sys.executable, "-c", "from solver.jit_cache import warm_up; "
                                   "warm_up(batch=True, single=False)"], cwd=HERE.parent)
    try:
        warm_up(batch=batch and beside is None)
        if beside is not None and beside.wait() != 0:
            raise SystemExit(f"solver: compiling the batch loop failed (exit status {beside.returncode})")
    finally:
        if beside is not None and beside.poll() is None:
            beside.terminate()
            beside.wait()
    print(f"solver: {what} compiled and cached in {time.perf_counter() - t0:.1f} s")
