"""Shared small scenarios for the solver tests."""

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


def interrupted(*args, **kwargs):
    """A stand-in for a writer that the user interrupts."""
    raise KeyboardInterrupt
