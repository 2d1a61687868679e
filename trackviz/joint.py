"""Recording a jointed track (``solver.joint``, docs/model.md §8): the joint's entities, events and properties.

Under the run's prefix ``P`` (see :mod:`trackviz.entities`) a jointed run adds::

    P/track/rail                        two strips per row: the upper rail (x < x_J − g/2), the lower rail
    P/track/rail_undeformed             two strips (static)
    P/track/joint/bar                   LineStrips3D: the joint bar's deflected line, drawn in front of the
                                        rail (y = BAR_Y, z = BAR_Z − e·u_bar)
    P/track/joint/bolts                 LineStrips3D: one segment per bolt, from the rail (x_b, 0, −e·u_rail)
                                        to the bar (x_b, BAR_Y, BAR_Z − e·u_bar)
    P/track/joint/label                 Points3D, static: "joint: gap g mm, <location>" under the joint centre
                                        (below the ground, clear of the force arrow's label)
    P/track/joint/gap                   LineStrips3D: the two rail ends as short vertical bars (in front of the rail)
    P/series/contact_by_rail            Scalars [kN]: per wheel, [upper, lower] (wheel-major), from
                                        ``Result.rail_contact_force``; NaN (absent) while the wheel does not
                                        touch that rail. Named to sort before ``contact_force``: rerun 0.41
                                        draws a plot's series in entity-path order, so the total is on top
    P/profile/rail_u                    two strips per row (the gap is not bridged)
    P/events                            also: wheel crosses the joint gap (its centre passes x_J), two-point
                                        contact begins / ends, first load on the lower rail

Recording property ``joint`` (``runs/<label>/joint`` in a study): gap, location, centre, rail-end
geometry, joint bar, bolts and the κ/α edge table (JSON), and ``json`` with all of it.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import rerun as rr

from solver import Result
from solver.joint import Bolts, EdgeContactTable, JointBar, JointScenario, RailJoint
from solver.model.scenario import ScenarioLike
from solver.units import mm, to_kn, to_mm

from . import entities as E
from . import palette as C
from .events import Event, EventDetector
from .export import rail_force_or_absent
from .recorder import RunLogger, _interp_columns, send_properties, strips_column

UPPER, LOWER = 0, 1
RAIL_NAMES = ("upper", "lower")
BAR_Y = -0.07  #: the joint bar is drawn in front of the rail (towards the default camera)
BAR_Z = -0.035
BAR_RADIUS = 0.022
BOLT_RADIUS = 0.012
GAP_HALF_HEIGHT = 0.09  #: the rail-end markers reach this far above and below the rail's line [m]
BAR = C.BAR
BOLT = C.BOLT
UPPER_RAIL = C.FORCE_UPPER  #: series colours of a single run
LOWER_RAIL = C.FORCE_LOWER


# --- scenario helpers ------------------------------------------------------------------------------------
def joint_to_dict(joint: RailJoint) -> dict:
    """Plain dict of a :class:`RailJoint` (tuples as lists): TOML- and JSON-friendly."""
    return json.loads(json.dumps(dataclasses.asdict(joint)))


def joint_from_dict(d: dict, base: RailJoint | None = None, root: Path | None = None) -> RailJoint:
    """A :class:`RailJoint` from ``base`` (default: the solver's defaults) with the fields of ``d``.

    ``bar`` and ``bolts`` are tables of :class:`JointBar` / :class:`Bolts` fields (merged into the
    base's); ``edge_table`` is a CSV/TOML file name (relative to ``root``) or a table with ``s``
    [m], ``kappa``, ``alpha`` (or ``s_mm``). Raises ``ValueError``/``TypeError`` on bad input.
    """
    base = base or RailJoint()
    d = dict(d)
    names = {f.name for f in dataclasses.fields(RailJoint)}
    unknown = sorted(set(d) - names)
    if unknown:
        raise ValueError(f"joint: unknown field(s) {', '.join(unknown)} (allowed: {', '.join(sorted(names))})")
    for key, cls in (("bar", JointBar), ("bolts", Bolts)):
        if key in d:
            if not isinstance(d[key], dict):
                raise ValueError(f"joint.{key} must be a table of {cls.__name__} fields")
            allowed = {f.name for f in dataclasses.fields(cls)}
            bad = sorted(set(d[key]) - allowed)
            if bad:
                raise ValueError(f"joint.{key}: unknown field(s) {', '.join(bad)} "
                                 f"(allowed: {', '.join(sorted(allowed))})")
            sub = {k: tuple(v) if isinstance(v, list) else v for k, v in d[key].items()}
            d[key] = dataclasses.replace(getattr(base, key), **sub)
    if "edge_table" in d:
        d["edge_table"] = edge_table(d["edge_table"], root)
    return dataclasses.replace(base, **d)


def edge_table(v: object, root: Path | None = None) -> EdgeContactTable:
    """κ/α table from a file name (CSV s_mm,kappa,alpha or TOML) or a dict (``s`` [m] or ``s_mm``)."""
    if isinstance(v, EdgeContactTable):
        return v
    if isinstance(v, str | Path):
        p = Path(v)
        if root is not None and not p.is_absolute():
            p = root / p
        try:
            return EdgeContactTable.from_file(p)
        except OSError as err:
            raise ValueError(f"joint.edge_table: cannot read {v}: {err.strerror or err}") from None
        except Exception as err:  # tomllib.TOMLDecodeError and friends
            if isinstance(err, ValueError) and str(err).startswith("joint."):
                raise
            raise ValueError(f"joint.edge_table: {v}: {err}") from None
    if isinstance(v, dict):
        if "s_mm" in v:
            s = tuple(mm(float(x)) for x in v["s_mm"])
        elif "s" in v:
            s = tuple(v["s"])
        else:
            raise ValueError("joint.edge_table: a table needs s (or s_mm), kappa and alpha")
        try:
            return EdgeContactTable(s, tuple(v["kappa"]), tuple(v["alpha"]))
        except KeyError as err:
            raise ValueError(f"joint.edge_table: missing {err}") from None
    raise ValueError(f"joint.edge_table: expected a file name or a table, got {type(v).__name__}")


def joint_properties(sc: JointScenario) -> dict[str, object]:
    """The joint's parameters for the recording properties (numbers in the units of the names; tables as JSON).

    Fields that are ``None`` in one scenario and numbers in another are stored as JSON text
    (``rr.AnyValues`` fixes a field's type the first time a name is logged in a process).
    """
    j = sc.joint
    d = joint_to_dict(j)
    return {
        "gap_mm": float(to_mm(j.gap)),
        "location": j.location,
        "centre_m": float(sc.joint_centre),
        "position": json.dumps(j.position),
        "height_mismatch_mm": float(to_mm(j.height_mismatch)),
        "dip_depth_mm": float(to_mm(j.dip_depth)),
        "dip_length_mm": float(to_mm(j.dip_length)),
        "wheel_radius_m": float(j.wheel_radius),
        "bar": json.dumps(d["bar"]),
        "bolts": json.dumps(d["bolts"]),
        "tie_offsets_m": json.dumps(j.tie_springs()[0].tolist()),  #: where the tie springs act (None → bearing points)
        "edge_table": json.dumps(d["edge_table"]),
        "json": json.dumps(d | {"centre": float(sc.joint_centre)}),
    }


def send_joint_properties(rec: rr.RecordingStream, sc: JointScenario, base: str = "joint") -> None:
    send_properties(rec, base, joint_properties(sc))


def rail_pieces(x_grid: np.ndarray, centre: float) -> tuple[int, int]:
    """Numbers of output-grid points on the upper (x < centre) and lower rail."""
    k = int(np.searchsorted(x_grid, centre))
    return k, len(x_grid) - k


# --- events ---------------------------------------------------------------------------------------------
class JointEventDetector(EventDetector):
    """Sleeper passages and contact loss (as for a continuous track), plus per wheel: its centre
    crossing the joint gap's centre, two-point contact (both rails' forces > 0) beginning and
    ending, and the first load on the lower rail."""

    def __init__(self, sleeper_x: np.ndarray, centre: float, gap: float, contact_events: bool = True) -> None:
        super().__init__(sleeper_x, contact_events)
        self.centre, self.gap = float(centre), float(gap)
        self._prev: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  #: past, both, lower-loaded (per wheel)
        self._lower_seen: np.ndarray | None = None

    def feed(self, chunk: Result) -> list[Event]:
        events = super().feed(chunk)
        if chunk.n_rows == 0:
            return events
        f = chunk.rail_contact_force  # (n, nw, 2)
        past = chunk.wheel_x >= self.centre
        both = (f[..., UPPER] > 0) & (f[..., LOWER] > 0)
        lower = f[..., LOWER] > 0
        if self._prev is None:
            self._prev = (past[0], both[0], lower[0])
            self._lower_seen = lower[0].copy()
        p_past, p_both, _ = self._prev
        all_past = np.concatenate([p_past[None], past])
        all_both = np.concatenate([p_both[None], both])
        for r, w in zip(*np.nonzero(all_past[1:] & ~all_past[:-1]), strict=True):
            events.append(self._event(chunk, r, f"wheel {w} crosses the joint gap (x = {self.centre:.3f} m, "
                                                 f"gap {to_mm(self.gap):g} mm)"))
        for r, w in zip(*np.nonzero(all_both[1:] != all_both[:-1]), strict=True):
            fu, fl = to_kn(f[r, w, UPPER]), to_kn(f[r, w, LOWER])
            if all_both[r + 1, w]:
                text = f"wheel {w}: two-point contact begins (upper {fu:.1f} kN, lower {fl:.1f} kN)"
            else:
                on = [n for n, v in zip(RAIL_NAMES, (fu, fl), strict=True) if v > 0]
                text = f"wheel {w}: two-point contact ends (now on the {' and '.join(on) or 'no'} rail)"
            events.append(self._event(chunk, r, text))
        seen = self._lower_seen
        for w in range(f.shape[1]):
            if not seen[w] and lower[:, w].any():
                r = int(np.argmax(lower[:, w]))
                seen[w] = True
                events.append(self._event(chunk, r, f"wheel {w}: first load on the lower rail "
                                                    f"({to_kn(f[r, w, LOWER]):.1f} kN)"))
        self._prev = (past[-1].copy(), both[-1].copy(), lower[-1].copy())
        events.sort(key=lambda e: e.step)
        return events


# --- logging --------------------------------------------------------------------------------------------
def _lighter(c: Sequence[int], t: float = 0.55) -> tuple[int, int, int]:
    return tuple(round(v + t * (255 - v)) for v in c)  # type: ignore[return-value]


class JointRunLogger(RunLogger):
    """:class:`RunLogger` for a :class:`JointScenario`: two rails, the joint bar and bolts, per-rail forces."""

    def __init__(self, rec: rr.RecordingStream, scenario: JointScenario, paths: E.Paths | None = None,
                 **kwargs: object) -> None:
        super().__init__(rec, scenario.base, paths, **kwargs)  # type: ignore[arg-type]
        self.joint_scenario = scenario
        self.centre = scenario.joint_centre
        base = scenario.base
        self.events = JointEventDetector(base.track.sleeper_positions, self.centre, scenario.joint.gap,
                                         contact_events=base.contact.law == "hertz")
        tie_off, self.bolts_lower = scenario.joint.tie_springs()
        self.bolts_x = self.centre + tie_off
        self._bolt_interp = None

    @property
    def joint_path(self) -> str:
        return f"{self.paths.track}/joint"

    def log_static(self, x_grid: np.ndarray, sleeper_x: np.ndarray) -> None:
        self.rail_pieces = rail_pieces(np.asarray(x_grid), self.centre)
        super().log_static(x_grid, sleeper_x)
        rec, P, j = self.rec, self.paths, self.joint_scenario.joint
        rec.log(f"{self.joint_path}/bar", rr.LineStrips3D.from_fields(colors=[BAR], radii=BAR_RADIUS), static=True)
        rec.log(f"{self.joint_path}/bolts", rr.LineStrips3D.from_fields(colors=[BOLT], radii=BOLT_RADIUS), static=True)
        rec.log(f"{self.joint_path}/gap", rr.LineStrips3D.from_fields(colors=[C.GAP], radii=0.008), static=True)
        rec.log(f"{self.joint_path}/label", rr.Points3D(  # under the track: the force arrow's label is above it
            [[self.centre, BAR_Y, E.GROUND_Z - 0.15]], radii=0.001, show_labels=True,
            labels=[f"joint: gap {to_mm(j.gap):g} mm, {j.location}"]), static=True)
        nw = self.scenario.wheels.n
        names, colours = [], []
        for i in range(nw):
            who = " ".join(filter(None, [self.label, f"wheel {i}" if nw > 1 or not self.label else ""]))
            for r, rail in enumerate(RAIL_NAMES):
                names.append(f"{who}: contact force on the {rail} rail [kN]")
                if self.colour is None and nw == 1:  # one run, one wheel: blue upper, red lower rail
                    colours.append((UPPER_RAIL, LOWER_RAIL)[r])
                else:  # the run's (or wheel's) colour, lighter for the upper rail
                    c = self.colour or E.palette(i)
                    colours.append(_lighter(c) if r == UPPER else tuple(c))
        rec.log(P.series("contact_by_rail"), rr.SeriesLines(names=names, colors=colours, widths=1.5,
                                                                   aggregation_policy=E.AGGREGATION), static=True)

    def on_chunk(self, chunk: Result) -> None:
        if chunk.n_rows == 0:
            return
        self._ensure_static(chunk)
        idx = self._indexes(chunk)
        f = chunk.rail_contact_force
        f = rail_force_or_absent(f)  # a rail the wheel does not touch carries no contact force: absent, not 0
        self._send_scalars(self.paths.series("contact_by_rail"), idx, to_kn(f.reshape(len(f), -1)))
        mask = (chunk.step // self.scenario.run.output_every) % self.geometry_every == 0
        super().on_chunk(chunk)
        if np.any(mask):
            self._send_joint_geometry(chunk, mask)

    def _send_joint_geometry(self, chunk: Result, mask: np.ndarray) -> None:
        e = self.exaggeration
        idx = self._indexes(chunk, mask)
        bu = chunk.bar_u[mask]  # (G, nb)
        G, nb = bu.shape
        bar = np.empty((G, nb, 3))
        bar[..., 0], bar[..., 1], bar[..., 2] = chunk.bar_x, BAR_Y, BAR_Z - e * bu
        self.rec.send_columns(f"{self.joint_path}/bar", indexes=idx, columns=[strips_column(bar)])
        u = chunk.rail_u[mask]
        if self._bolt_interp is None:
            self._bolt_interp = self._bolt_weights(chunk.x_grid, chunk.bar_x)
        (r0, r1, rw), (b0, b1, bw) = self._bolt_interp
        ur = u[:, r0] * (1 - rw) + u[:, r1] * rw  # (G, nbolt): rail under each bolt
        ub = bu[:, b0] * (1 - bw) + bu[:, b1] * bw
        nbolt = len(self.bolts_x)
        seg = np.empty((G, nbolt, 2, 3))
        seg[:, :, :, 0] = self.bolts_x[None, :, None]
        seg[:, :, 0, 1], seg[:, :, 0, 2] = 0.0, -e * ur
        seg[:, :, 1, 1], seg[:, :, 1, 2] = BAR_Y, BAR_Z - e * ub
        self.rec.send_columns(f"{self.joint_path}/bolts", indexes=idx,
                              columns=[strips_column(seg.reshape(G * nbolt, 2, 3), nbolt)])
        self._send_gap_markers(chunk, mask, idx)

    def _send_gap_markers(self, chunk: Result, mask: np.ndarray, idx: list) -> None:
        """The two rail ends at the gap as short vertical bars that move with the rail ends."""
        e, k = self.exaggeration, self.rail_pieces[0]
        x = chunk.x_grid
        u = chunk.rail_u[mask]
        G = len(u)
        seg = np.empty((G, 2, 2, 3))
        for j, col in enumerate((k - 1, k)):  # the upper rail's last grid point, the lower rail's first
            seg[:, j, :, 0] = x[col]
            seg[:, j, :, 1] = E.FRONT_Y
            seg[:, j, 0, 2] = -e * u[:, col] - GAP_HALF_HEIGHT
            seg[:, j, 1, 2] = -e * u[:, col] + GAP_HALF_HEIGHT
        self.rec.send_columns(f"{self.joint_path}/gap", indexes=idx,
                              columns=[strips_column(seg.reshape(G * 2, 2, 3), 2)])

    def _bolt_weights(self, x_grid: np.ndarray, bar_x: np.ndarray):
        """Interpolation of the rail (on the bolt's own rail only, never across the gap) and bar at the bolts."""
        k = self.rail_pieces[0] if self.rail_pieces else int(np.searchsorted(x_grid, self.centre))
        r0, r1, rw = [], [], []
        for xb, on_lower in zip(self.bolts_x, self.bolts_lower, strict=True):
            lo, hi = (k, len(x_grid)) if on_lower else (0, k)
            i0, i1, w = _interp_columns(x_grid[lo:hi], np.array([xb]))
            r0.append(lo + i0[0]), r1.append(lo + i1[0]), rw.append(w[0])
        return (np.array(r0), np.array(r1), np.array(rw)), _interp_columns(np.asarray(bar_x), self.bolts_x)

    def start(self) -> None:
        super().start()
        j = self.joint_scenario.joint
        sc = self.scenario
        self.log_text(0, 0.0, sc.wheels.positions[0],
                      f"joint at x = {self.centre:.3f} m: gap {to_mm(j.gap):g} mm, {j.location}, "
                      f"step {to_mm(j.height_mismatch):g} mm, dip {to_mm(j.dip_depth):g} mm over "
                      f"{to_mm(j.dip_length):g} mm")


def has_joint(scenario: ScenarioLike) -> bool:
    """Whether a scenario carries a rail joint (its model then has two rails and a bar)."""
    return scenario.joint is not None


def run_logger(rec: rr.RecordingStream, scenario: ScenarioLike, **kwargs: object) -> RunLogger:
    """The logger for what ``scenario`` has: with a joint, its properties are sent and the joint's
    entities (two rails, bar, bolts, per-rail forces) are logged too."""
    if has_joint(scenario):
        send_joint_properties(rec, scenario)
        return JointRunLogger(rec, scenario, **kwargs)
    return RunLogger(rec, scenario, **kwargs)
