"""Shared small scenarios for the solver tests, and waiting for a condition (never a fixed time)."""

import re
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from solver import RunControl, Track, koro_table2


def short_track(n_sleepers: int = 9, **kw) -> Track:
    """A Table-2 track with fewer sleepers (fast tests)."""
    base = dict(
        n_sleepers=n_sleepers, span=0.58, overhang=0.29, pad_stiffness=60e6, pad_damping=98e3,
        sleeper_mass=80.0, support_stiffness=60e6, support_damping=42e3,
    )
    base.update(kw)
    return Track(**base)


def run_for(duration: float, **kw) -> RunControl:
    return RunControl(duration=duration, end_position=None, **kw)


@pytest.fixture
def table2_short():
    """Table-2 track of 9 sleepers, wheel in mid-span 4, 0.02 s."""
    return koro_table2().replace(track=short_track(), run=run_for(0.02))


def old_output_set(folder, stem: str) -> dict:
    """An earlier CSV, PNG and RRD set ``stem.*`` in ``folder``, each holding "old <suffix>"."""
    old = {n: folder / f"{stem}.{n}" for n in ("csv", "png", "rrd")}
    for n, p in old.items():
        p.write_text(f"old {n}")
    return old


#: s: a generous bound for a subprocess to reach a state on a busy machine (it is met in about a second)
PROCESS_TIMEOUT = 120.0


def wait_until(cond: Callable[[], object], what: str, timeout: float = PROCESS_TIMEOUT, poll: float = 0.05):
    """Poll ``cond`` until it is true (returns its value); fail naming ``what`` after ``timeout`` seconds."""
    t_end = time.monotonic() + timeout
    while True:
        value = cond()
        if value:
            return value
        assert time.monotonic() < t_end, f"timed out after {timeout:g} s waiting for {what}"
        time.sleep(poll)


def growing_partial(folder: Path, is_partial: Callable[[Path], bool], what: str,
                    timeout: float = PROCESS_TIMEOUT, proc: subprocess.Popen | None = None) -> Path:
    """Wait until a run's temporary (partial) file in ``folder`` has grown since it was first seen:
    the run is past its set-up and writing steps (its signal handlers are in place). Fails at once
    if ``proc`` has ended."""
    first: dict[Path, int] = {}

    def grown() -> Path | None:
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"the process ended while waiting for {what}: {proc.communicate()[1]}")
        for q in folder.iterdir():
            if is_partial(q):
                size = q.stat().st_size if q.exists() else 0
                if first.setdefault(q, size) < size:
                    return q
        return None

    return wait_until(grown, what, timeout)


def interrupted(*args, **kwargs):
    """A stand-in for a writer that the user interrupts."""
    raise KeyboardInterrupt


def assert_position_axes_have_units(path, note_entity: str) -> None:
    """Every plot of a recording that runs against the wheel position names the axis' unit in its title, every
    plot its y unit; the recording says once what the axis' "#12 190" labels are (rerun's sequence timeline)."""
    from trackviz.blueprint import AGAINST_X, POSITION_NOTE
    from trackviz.readback import blueprint_legends, blueprint_view_names, read_component

    plots = [n for n, _ in blueprint_legends(path).items()]
    assert plots
    for name in plots:
        if name.startswith("Railpad and support forces now"):  # the bar chart: against sleeper x [m]
            continue
        assert AGAINST_X in name and re.search(r"\[(kN|mm)\]", name), name
    assert set(plots) <= set(blueprint_view_names(path))
    _, text = read_component(path, note_entity, "TextDocument:text", index=None)
    assert POSITION_NOTE in text.to_pylist()[-1][0]

