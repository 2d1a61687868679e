"""Cases that share one model, run together (docs/model.md §6.2).

A sweep over speeds runs many cases on the same track, mesh and time step: the same matrices,
the same factor of A0. :func:`run_batch` steps such cases together; :func:`groups` sorts a list of
cases into the groups that can be batched. Two cases share a model when they differ only in the
wheels' speed, the run's length (``run.duration``, ``run.end_position``) and the name
(:func:`shared_model`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np

from .result import Result
from .simulation import CancelToken, Simulation, check_scenario

#: what may differ between the cases of one batch
FREE_FIELDS = ("wheels.speed", "run.duration", "run.end_position", "name")


def _same(a: object, b: object, path: str = "") -> bool:
    """Equality of scenario parts (numpy arrays included), skipping the paths in :data:`FREE_FIELDS`."""
    if path in FREE_FIELDS:
        return True
    if type(a) is not type(b):
        return False
    if isinstance(a, np.ndarray):
        return a.shape == b.shape and bool(np.array_equal(a, b))
    if dataclasses.is_dataclass(a):
        pre = f"{path}." if path else ""
        return all(_same(getattr(a, f.name), getattr(b, f.name), pre + f.name) for f in dataclasses.fields(a))
    if isinstance(a, tuple | list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    return bool(a == b)


def shared_model(a: object, b: object) -> bool:
    """True if cases ``a`` and ``b`` differ only in :data:`FREE_FIELDS` (so they share every matrix)."""
    return _same(getattr(a, "base", a), getattr(b, "base", b)) and _same(getattr(a, "joint", None),
                                                                       getattr(b, "joint", None))


def groups(scenarios: Sequence[object]) -> list[list[int]]:
    """The indices of ``scenarios`` in groups of cases that share a model, in first-seen order."""
    out: list[list[int]] = []
    for k, sc in enumerate(scenarios):
        check_scenario(sc)
        for g in out:
            if shared_model(scenarios[g[0]], sc):
                g.append(k)
                break
        else:
            out.append([k])
    return out


def run_batch(
    scenarios: Sequence[object],
    *,
    engine: str = "fast",
    keep: str = "wheels",
    cancel: CancelToken | None = None,
    on_done: Callable[[int, Result], object] | None = None,
) -> list[Result]:
    """Run cases that share one model (``ValueError`` if they do not: :func:`groups`); the
    :class:`Result` of each, in order, as ``Simulation(sc).run(keep=keep)`` would give it.
    ``on_done(k, result)`` is called as case k's result is complete."""
    scenarios = list(scenarios)
    if not scenarios:
        raise ValueError("run_batch: give at least one scenario")
    if len(groups(scenarios)) != 1:
        raise ValueError(f"run_batch: the cases must differ only in {', '.join(FREE_FIELDS)}; "
                         "use solver.batch.groups() to split them")
    out = []
    for k, sc in enumerate(scenarios):
        res = Simulation(sc, engine).run(keep=keep, cancel=cancel)
        out.append(res)
        if on_done is not None:
            on_done(k, res)
    return out
