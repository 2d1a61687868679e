"""Vehicles and excitations in a recording (issue 15): bogie frames, car bodies, suspensions, and the
surface the wheels roll on.

Entity paths (under the run's prefix P)::

    P/wheels/vehicles/<k>/<name>         Boxes3D (static) moved by Transform3D: frame b, body (bounce, pitch)
    P/wheels/vehicles/<k>/suspension     LineStrips3D: primary springs wheel → frame, secondary frame → body
    P/wheels/vehicles/label              Points3D, static: what the vehicle's heights mean
    P/track/surface                 LineStrips3D, static: the rail-surface height r(x) (roughness,
                                    corrugation, irregularity) at z = e·r, drawn when there is one
    P/series/surface_under_wheel    Scalars [µm]: the surface offset in each wheel's compression
                                    (rail surface − the wheel's flat depth), drawn when there is one

The vehicles sit under ``P/wheels`` so that the 3D view of every blueprint shows them.
A body's suspension sags by centimetres under its weight, which × e would put it tens of metres up;
so bodies are drawn at their rest height plus e × their displacement **from the first recorded
state** (the static equilibrium with ``run.start = "static"``), and the label says so. Pitch φ is
drawn as a rotation by e·φ (a point a ahead moves by e·(z + aφ)).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import rerun as rr

from solver.model.params import Scenario
from solver.run.result import Result

from . import entities as E
from . import palette as C

FRAME_Z = 0.95  #: frame centre at rest [m] (drawing only)
BODY_Z = 2.1  #: body centre at rest [m]
FRAME_HALF = (1.6, 0.45, 0.12)
BODY_HALF_Z = 0.6
FRAME, BODY, SUSPENSION, SURFACE = C.VEHICLE_FRAME, C.VEHICLE_BODY, C.SUSPENSION, C.SURFACE


def _surface(sc: Scenario, x: np.ndarray) -> np.ndarray:
    return sc.contact.irregularity_at(x) + sc.excitation.rail_surface(x, sc.track.length)


def has_surface(sc: Scenario) -> bool:
    ex = sc.excitation
    return sc.contact.irregularity is not None or ex.roughness is not None or ex.corrugation is not None or bool(
        ex.flats)


class VehicleView:
    """Logs the vehicles and the surface of one run (call :meth:`log_static` once, :meth:`send` per chunk)."""

    def __init__(self, rec: rr.RecordingStream, scenario: Scenario, prefix: str, exaggeration: float) -> None:
        self.rec, self.sc, self.prefix, self.e = rec, scenario, prefix, exaggeration
        self._q0: np.ndarray | None = None
        self.offsets = [np.asarray(v.body_offsets()) for v in scenario.vehicles]
        self.names = [v.body_names() for v in scenario.vehicles]

    def _p(self, rel: str) -> str:
        return f"{self.prefix}/{rel}"

    def log_static(self, x_grid: np.ndarray) -> None:
        rec, sc = self.rec, self.sc
        for k, v in enumerate(sc.vehicles):
            for b in range(v.n_bogies):
                rec.log(self._p(f"wheels/vehicles/{k}/frame_{b + 1}"), rr.Boxes3D(
                    half_sizes=[FRAME_HALF], colors=[FRAME], fill_mode="solid"), static=True)
            if v.kind != "bogie":
                half_x = (v.wheel_offsets()[-1] + 3.0) / 2
                rec.log(self._p(f"wheels/vehicles/{k}/body"), rr.Boxes3D(
                    half_sizes=[[half_x, 0.7, BODY_HALF_Z]], colors=[BODY], fill_mode="solid"), static=True)
            rec.log(self._p(f"wheels/vehicles/{k}/suspension"),
                    rr.LineStrips3D.from_fields(colors=[SUSPENSION], radii=0.02), static=True)
        if sc.vehicles:
            rec.log(self._p("wheels/vehicles/label"), rr.Points3D(
                [[sc.wheels.positions[0], 0.0, BODY_Z + 1.2]], radii=0.001, show_labels=True,
                labels=[f"frames and bodies: rest height + {self.e:g} × displacement from the first state"]),
                static=True)
        if has_surface(sc):
            x = np.linspace(0.0, sc.track.length, max(2, int(sc.track.length / 0.002)))
            rec.log(self._p("track/surface"), rr.LineStrips3D([np.c_[x, 0 * x + 0.05, self.e * _surface(sc, x)]],
                                                              colors=[SURFACE], radii=0.004), static=True)
            names = [f"wheel {i}: surface under the wheel [µm]" for i in range(sc.wheels.n)]
            rec.log(self._p("series/surface_under_wheel"), rr.SeriesLines(
                names=names, colors=[E.palette(i) for i in range(sc.wheels.n)], widths=1.0), static=True)

    def surface_under_wheels(self, wheel_x: np.ndarray) -> np.ndarray:
        """The surface offset of every wheel's compression at rows of positions (R, n_wheels) [m]."""
        sc = self.sc
        x0 = np.asarray(sc.wheels.positions)
        return _surface(sc, wheel_x) - sc.excitation.flat_depth(wheel_x, x0)

    def send_scalars(self, chunk: Result, idx: Sequence[rr.TimeColumn]) -> None:
        if not has_surface(self.sc):
            return
        vals = self.surface_under_wheels(chunk.wheel_x) * 1e6
        self.rec.send_columns(self._p("series/surface_under_wheel"), indexes=idx,
                              columns=rr.Scalars.columns(scalars=vals.reshape(-1)).partition(
                                  np.full(len(vals), vals.shape[1])))

    def send(self, chunk: Result, mask: np.ndarray, idx: Sequence[rr.TimeColumn]) -> None:
        """Frames, bodies and suspension springs at the geometry rows ``mask`` of a chunk."""
        if chunk.body_u is None or not self.sc.vehicles:
            return
        if self._q0 is None:
            self._q0 = chunk.body_u[0].copy()
        e, q = self.e, chunk.body_u[mask] - self._q0
        wx, wu = chunk.wheel_x[mask], chunk.wheel_u[mask]
        g = len(q)
        j = 0
        for k, v in enumerate(self.sc.vehicles):
            x_first = wx[:, v.first_wheel]
            rests, centres = [], []
            for b in range(v.n_bogies):
                xc = x_first + self.offsets[k][j]
                z = FRAME_Z - e * q[:, j]
                self._move(f"wheels/vehicles/{k}/frame_{b + 1}", idx, xc, z, e * q[:, j + 1])
                centres.append((xc, z, q[:, j + 1]))
                j += 2
            if v.kind != "bogie":
                xc = x_first + self.offsets[k][j]
                z = BODY_Z - e * q[:, j]
                pitch = q[:, j + 1] if v.kind == "car" else np.zeros(g)
                self._move(f"wheels/vehicles/{k}/body", idx, xc, z, e * pitch)
                rests.append((xc, z, pitch))
                j += 1 if v.kind == "half-car" else 2
            strips = []
            for b, (xc, zf, phf) in enumerate(centres):
                for w, a in ((2 * b, -v.wheelbase / 2), (2 * b + 1, v.wheelbase / 2)):
                    i = v.first_wheel + w
                    top = zf - FRAME_HALF[2] - e * a * phf
                    strips.append(np.stack([np.c_[wx[:, i], np.zeros(g), E.WHEEL_RADIUS - e * wu[:, i]],
                                            np.c_[wx[:, i], np.zeros(g), top]], axis=1))
                if rests:
                    xb, zb, phb = rests[0]
                    d = xc - xb
                    strips.append(np.stack([np.c_[xc, np.zeros(g), zf + FRAME_HALF[2]],
                                            np.c_[xc, np.zeros(g), zb - BODY_HALF_Z - e * d * phb]], axis=1))
            arr = np.stack(strips, axis=1)  # (g, n_strips, 2, 3)
            self.rec.send_columns(self._p(f"wheels/vehicles/{k}/suspension"), indexes=idx,
                                  columns=rr.LineStrips3D.columns(strips=list(arr.reshape(-1, 2, 3))).partition(
                                      np.full(g, arr.shape[1])))

    def _move(self, rel: str, idx: Sequence[rr.TimeColumn], x: np.ndarray, z: np.ndarray, angle: np.ndarray) -> None:
        rot = [rr.RotationAxisAngle(axis=[0, 1, 0], radians=float(a)) for a in angle]
        self.rec.send_columns(self._p(rel), indexes=idx, columns=rr.Transform3D.columns(
            translation=np.c_[x, np.zeros(len(x)), z], rotation_axis_angle=rot))
