"""The contact-force chart in the panel (viser's uPlot): this run, and with "compare" the kept runs.

uPlot wants one shared x array, so every curve is resampled onto a common grid of wheel positions
(x of wheel 0 [m]; runs at different speeds line up sleeper by sleeper); outside a run's range
its values are NaN, which uPlot leaves undrawn.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import viser.uplot

from solver.units import to_kn

from .. import palette as C

POINTS = 1500  #: chart resolution (the recording keeps every step)
CURRENT_COLOUR = C.hex_colour(C.CONTACT_FORCE)  #: this run: the contact force's colour


@dataclass(frozen=True)
class Curve:
    """Contact force of wheel 0 [kN] against its position x [m] (and time t [s])."""

    label: str
    x: np.ndarray
    t: np.ndarray
    force_kN: np.ndarray

    @classmethod
    def from_result(cls, label: str, res) -> Curve:
        return cls(label, np.asarray(res.wheel_x[:, 0], float), np.asarray(res.time, float),
                   to_kn(np.asarray(res.contact_force[:, 0], float)))

    def append(self, res) -> Curve:
        """This curve extended by the rows of ``res`` (a chunk of the same run)."""
        c = Curve.from_result(self.label, res)
        return Curve(self.label, np.r_[self.x, c.x], np.r_[self.t, c.t], np.r_[self.force_kN, c.force_kN])

    @property
    def empty(self) -> bool:
        return len(self.x) == 0


def scales(data: tuple[np.ndarray, ...]) -> dict[str, viser.uplot.Scale]:
    """x is a position, not uPlot's default UNIX time; y gets a fixed range from the finite values
    (uPlot's auto range turns NaN, i.e. when a run has no value at some x, into an empty plot) that starts at
    0 kN (or below, for a negative value), so a 3 % ripple around the static load looks like 3 %, not like
    the whole plot."""
    ys = np.concatenate([np.asarray(d)[np.isfinite(d)] for d in data[1:]]) if len(data) > 1 else np.zeros(0)
    lo, hi = (min(0.0, float(ys.min())), float(ys.max())) if ys.size else (0.0, 1.0)
    pad = 0.05 * (hi - lo) if hi > lo else max(1.0, abs(hi) * 0.05)
    return {"x": viser.uplot.Scale(time=False), "y": viser.uplot.Scale(range=(lo - pad if lo < 0 else 0.0, hi + pad))}


AXES = (viser.uplot.Axis(label="wheel x [m]"), viser.uplot.Axis(label="contact force [kN]"))


STATIC_LABEL = "static wheel load W [kN]"


def series(current: str, kept: Sequence[str], static: bool = False) -> tuple[viser.uplot.Series, ...]:
    """The chart's series: x, this run, the kept runs, and (``static``) the static-load line, grey and dashed
    (the reference colour of the recordings)."""
    out = [viser.uplot.Series(label="wheel x [m]"),
           viser.uplot.Series(label=current or "contact force [kN]", stroke=CURRENT_COLOUR, width=2)]
    for i, label in enumerate(kept):
        out.append(viser.uplot.Series(label=label, stroke=C.hex_colour(C.run_colour(i)), width=1))
    if static:
        out.append(viser.uplot.Series(label=STATIC_LABEL, stroke=C.hex_colour(C.REFERENCE), width=1, dash=(6, 4)))
    return tuple(out)


def with_static_load(data: tuple[np.ndarray, ...], static_kN: float | None) -> tuple[np.ndarray, ...]:
    """``data`` with one more column, the static wheel load W [kN] at every x (none if ``static_kN`` is None)."""
    if static_kN is None or not np.isfinite(static_kN):
        return data
    return (*data, np.full(len(data[0]), float(static_kN)))


def chart_data(current: Curve | None, kept: Sequence[Curve] = (), points: int = POINTS) -> tuple[np.ndarray, ...]:
    """``(x, F_current, F_kept_0, ...)`` on one grid of at most ``points`` positions (NaN where a run has no value).

    A run with more samples than the grid is decimated, not interpolated: the grid has two positions
    in each of ``points // 2`` equal bins of x, and a run takes its least and its greatest force in the
    bin there, in the order they occur. So an impact peak one step wide, or a loss of contact, is drawn
    at its true height however far the chart is zoomed out."""
    curves = [c for c in ([current] if current is not None else []) + list(kept) if not c.empty]
    if not curves:
        return (np.zeros(0), np.zeros(0), *[np.zeros(0) for _ in kept])
    lo = min(float(c.x.min()) for c in curves)
    hi = max(float(c.x.max()) for c in curves)
    longest = max(len(c.x) for c in curves)
    if longest <= points or hi <= lo:  # every sample fits: interpolate onto one grid
        n = max(2, min(points, longest))
        grid = np.linspace(lo, hi, n) if hi > lo else np.full(1, lo)
        bins = 0
    else:
        bins = max(1, points // 2)
        edges = np.linspace(lo, hi, bins + 1)
        grid = np.column_stack([edges[:-1] + 0.25 * (edges[1] - edges[0]), edges[:-1] + 0.75 * (edges[1] - edges[0])])
        grid = grid.ravel()

    def on_grid(c: Curve | None) -> np.ndarray:
        if c is None or c.empty:
            return np.full(len(grid), np.nan)
        order = np.argsort(c.x, kind="stable")
        x, f = c.x[order], c.force_kN[order]
        out = np.interp(grid, x, f, left=np.nan, right=np.nan)
        if bins:
            _extremes(x, f, lo, hi, bins, out)
        return out

    return (grid, on_grid(current), *[on_grid(c) for c in kept])


def _extremes(x: np.ndarray, f: np.ndarray, lo: float, hi: float, bins: int, out: np.ndarray) -> None:
    """Put the least and the greatest finite f of each of ``bins`` equal bins of [lo, hi] into the bin's
    two slots of ``out`` (in the order of x; bins without a finite sample keep what ``out`` holds)."""
    ok = np.isfinite(f)
    x, f = x[ok], f[ok]
    if not x.size:
        return
    b = np.clip(((x - lo) / (hi - lo) * bins).astype(np.int64), 0, bins - 1)  # x is sorted: so is b
    first = np.flatnonzero(np.r_[True, b[1:] != b[:-1]])
    i_max = np.lexsort((-f, b))[first]  # within each bin, the first of its greatest values
    i_min = np.lexsort((f, b))[first]
    max_first = i_max < i_min
    used = b[first]
    out[2 * used] = np.where(max_first, f[i_max], f[i_min])
    out[2 * used + 1] = np.where(max_first, f[i_min], f[i_max])


def peak(curve: Curve) -> tuple[float, float]:
    """``(peak force [kN], x at the peak [m])``."""
    if curve.empty:
        return float("nan"), float("nan")
    i = int(np.argmax(curve.force_kN))
    return float(curve.force_kN[i]), float(curve.x[i])
