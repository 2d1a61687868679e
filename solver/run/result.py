"""Recorded histories of a run, with ``.npz`` save/load."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..model.params import Scenario

#: per-row arrays, their trailing dimension ("wheel", "sleeper", "grid" or "")
ROW_FIELDS = {
    "step": "",
    "time": "",
    "wheel_x": "wheel",
    "contact_force": "wheel",
    "compression": "wheel",
    "wheel_u": "wheel",
    "rail_u_under_wheel": "wheel",
    "sleeper_u": "sleeper",
    "pad_force": "sleeper",
    "support_force": "sleeper",
    "rail_u": "grid",
    "rail_psi": "grid",
}
#: per-row arrays only some models have (None otherwise): the jointed track's contact force on
#: each rail (n_rows, n_wheels, 2: upper, lower), the joint bar's deflection (n_rows, n_bar), and
#: with vehicles their body DOFs (n_rows, n_bodies: ``solver.model.vehicle.Fleet``; m down, rad), and with
#: ``run(section_forces=True)`` the rail's bending moment and shear force (n_rows, n_grid)
OPTIONAL_ROW_FIELDS = ("rail_contact_force", "bar_u", "body_u", "rail_moment", "rail_shear")
#: the trailing dimensions of the field histories (large; a streamed run need not keep them)
FIELD_KINDS = ("sleeper", "grid")


@dataclass
class Result:
    """Histories at the recorded steps (every ``run.output_every``-th step, step 0 included).

    Shapes: ``(n_rows,)`` for step/time; ``(n_rows, n_wheels)`` for wheel_x, contact_force
    (P(δ) at the step's end, N), compression δ (m), wheel_u (m, down), rail_u_under_wheel
    (m); ``(n_rows, n_sleepers)`` for sleeper_u (m), pad_force and support_force (step
    forces of the Voigt units, N, positive in compression); ``(n_rows, n_grid)`` for rail_u
    (deflection, m) and rail_psi (rotation, rad) on ``x_grid``.
    ``status`` is "finished", "cancelled" or "failed" (then ``message`` says why).
    A run streamed with ``keep="wheels"`` keeps the per-wheel histories of every row but no
    field rows (``has_fields`` is False: sleeper_u ... rail_psi, bar_u have 0 rows); its
    observer saw the fields chunk by chunk. With ``run(profile_every=k)`` the grid profiles
    (rail_u, rail_psi, bar_u) are sampled on every k-th row only and are NaN on the others.
    A jointed track adds ``rail_contact_force``, ``bar_x``/``bar_u`` and ``extra["joint"]``
    (the joint's parameters); ``contact_force`` is then the sum over both rails.
    Vehicles add ``body_u``: each vehicle's frame bounce [m] and pitch [rad], then its body's
    (``Vehicle.body_names``), in the order of ``scenario.vehicles``.
    ``run(section_forces=True)`` adds ``rail_moment`` [N m] and ``rail_shear`` [N] (n_rows, n_grid): the
    rail's bending moment EI ψ′ and shear force GAK (u′ − ψ) from the element's operators
    (``solver.analysis.section_forces``), on the profile's rows (NaN on the others).
    """

    scenario: Scenario
    x_grid: np.ndarray
    sleeper_x: np.ndarray
    step: np.ndarray
    time: np.ndarray
    wheel_x: np.ndarray
    contact_force: np.ndarray
    compression: np.ndarray
    wheel_u: np.ndarray
    rail_u_under_wheel: np.ndarray
    sleeper_u: np.ndarray
    pad_force: np.ndarray
    support_force: np.ndarray
    rail_u: np.ndarray
    rail_psi: np.ndarray
    rail_contact_force: np.ndarray | None = None
    bar_x: np.ndarray | None = None
    bar_u: np.ndarray | None = None
    body_u: np.ndarray | None = None
    rail_moment: np.ndarray | None = None
    rail_shear: np.ndarray | None = None
    status: str = "finished"
    message: str = ""
    elapsed: float = 0.0  #: wall-clock solver time [s]
    extra: dict = field(default_factory=dict)

    @classmethod
    def allocate(
        cls, scenario: Scenario, x_grid: np.ndarray, sleeper_x: np.ndarray, n_rows: int, fields: bool = True
    ) -> Result:
        """Zeroed rows; ``fields=False`` keeps only the per-wheel histories (the sleeper and grid
        arrays then have no rows: see :data:`FIELD_KINDS`)."""
        nw, ns, ng = scenario.wheels.n, len(sleeper_x), len(x_grid)
        dims = {"": (), "wheel": (nw,), "sleeper": (ns,), "grid": (ng,)}
        rows = {d: n_rows if fields or d not in FIELD_KINDS else 0 for d in dims}
        arrays = {
            k: np.zeros((rows[d], *dims[d]), dtype=int if k == "step" else float) for k, d in ROW_FIELDS.items()
        }
        return cls(scenario=scenario, x_grid=x_grid, sleeper_x=sleeper_x, **arrays)

    @property
    def has_fields(self) -> bool:
        """Whether the sleeper and grid histories are kept for every row (``keep="all"``)."""
        return len(self.rail_u) == self.n_rows

    @property
    def n_rows(self) -> int:
        return len(self.step)

    def rows(self, start: int, stop: int) -> Result:
        """A view of rows [start, stop) (used for streamed chunks)."""
        fields = [*ROW_FIELDS, *(k for k in OPTIONAL_ROW_FIELDS if getattr(self, k) is not None)]
        return dataclasses.replace(self, **{k: getattr(self, k)[start:stop] for k in fields})

    def record_wheels(self, row: int, state: object) -> None:
        """Copy a step state's step, time and per-wheel histories into ``row``."""
        self.step[row] = state.step
        self.time[row] = state.time
        self.wheel_x[row] = state.wheel_x
        self.contact_force[row] = state.contact_force
        self.wheel_u[row] = state.wheel_u
        self.rail_u_under_wheel[row] = state.rail_u_under_wheel

    def peak(self, wheel: int = 0) -> dict[str, float]:
        """The largest contact force of a wheel, with its time and position."""
        i = int(np.argmax(self.contact_force[:, wheel]))
        return {
            "force": float(self.contact_force[i, wheel]),
            "time": float(self.time[i]),
            "position": float(self.wheel_x[i, wheel]),
        }

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        meta = {
            "scenario": self.scenario.to_dict(),
            "status": self.status,
            "message": self.message,
            "elapsed": self.elapsed,
            "joint": self.extra.get("joint"),
        }
        optional = {k: getattr(self, k) for k in (*OPTIONAL_ROW_FIELDS, "bar_x") if getattr(self, k) is not None}
        np.savez_compressed(
            path,
            meta=np.array(json.dumps(meta)),
            x_grid=self.x_grid,
            sleeper_x=self.sleeper_x,
            **{k: getattr(self, k) for k in ROW_FIELDS},
            **optional,
        )
        return path if path.suffix == ".npz" else path.with_name(path.name + ".npz")

    @classmethod
    def load(cls, path: str | Path) -> Result:
        with np.load(path, allow_pickle=False) as f:
            meta = json.loads(str(f["meta"]))
            arrays = {k: f[k] for k in (*ROW_FIELDS, "x_grid", "sleeper_x")}
            arrays |= {k: f[k] for k in (*OPTIONAL_ROW_FIELDS, "bar_x") if k in f.files}
        extra = {"joint": meta["joint"]} if meta.get("joint") else {}
        return cls(
            extra=extra,
            scenario=Scenario.from_dict(meta["scenario"]),
            status=meta["status"],
            message=meta["message"],
            elapsed=meta["elapsed"],
            **arrays,
        )
