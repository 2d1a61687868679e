"""``--csv``: per-step histories as a plain CSV file for people who plot in their own tools.

Columns: ``step, time_s``, then per wheel i: ``w{i}_x_m, w{i}_contact_force_N, w{i}_wheel_u_m,
w{i}_rail_u_m`` (displacements positive down). The continuous track has a single rail, so the
contact force per rail equals the force per wheel; a jointed track adds
``w{i}_contact_force_upper_N, w{i}_contact_force_lower_N`` (the rail the wheel leaves / enters;
their sum is ``w{i}_contact_force_N``). A value that does not exist at a step is an empty field:
``w{i}_rail_u_m`` while the wheel has no rail under it (over a joint gap, in contact with a rail edge), and
a per-rail force while the wheel does not touch that rail (:func:`rail_force_or_absent`, as in the recording).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from solver import Result

from .atomic import write_atomic


def rail_force_or_absent(force: np.ndarray) -> np.ndarray:
    """The contact force on one rail, NaN (absent) where the wheel does not touch that rail (force ≤ 0): a rail
    the wheel is not on carries no contact force, which a plot or a CSV must not show as 0."""
    return np.where(force > 0, force, np.nan)


def csv_columns(res: Result) -> tuple[list[str], np.ndarray]:
    names, cols = ["step", "time_s"], [res.step.astype(float), res.time]
    for i in range(res.wheel_x.shape[1]):
        names += [f"w{i}_x_m", f"w{i}_contact_force_N", f"w{i}_wheel_u_m", f"w{i}_rail_u_m"]
        cols += [res.wheel_x[:, i], res.contact_force[:, i], res.wheel_u[:, i], res.rail_u_under_wheel[:, i]]
        if res.rail_contact_force is not None:
            names += [f"w{i}_contact_force_upper_N", f"w{i}_contact_force_lower_N"]
            cols += [rail_force_or_absent(res.rail_contact_force[:, i, r]) for r in (0, 1)]
    return names, np.column_stack(cols)


def csv_text(names: list[str], data: np.ndarray) -> str:
    """The CSV text: a header, the first column as integers, the others to full precision, NaN as an empty field."""
    def cell(j: int, v: float) -> str:
        if not np.isfinite(v):
            return ""
        return str(int(v)) if j == 0 else f"{v:.17g}"

    lines = [",".join(names)]
    lines += [",".join(cell(j, v) for j, v in enumerate(row)) for row in data.tolist()]
    return "\n".join(lines) + "\n"


def write_csv(res: Result, path: str | Path) -> Path:
    """Written under a temporary name and renamed when complete (an earlier file stays until then)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names, data = csv_columns(res)
    text = csv_text(names, data)
    return write_atomic(path, lambda p: p.write_text(text))
