"""The track in the frequency domain (docs/model.md §14): receptance, decay rate, operating shapes.

Harmonic motion y(t) = Re(Y e^{iωt}) of the one :class:`~solver.model.track_model.TrackModel` obeys

    D(ω) Y = F,    D(ω) = K − ω² M + iω C                      (:func:`dynamic_stiffness`)

with the model's own mass, stiffness and damping: the matrices the stepper integrates. A sleeper
fixed to the ground (k_b = ∞) has no unknown there either, so its railpad acts on rigid ground.

**Loaded points.** A harmonic force acts at a point x of a rail the way a standing wheel's contact
force does (:class:`LoadedPoint`): through N(x) and, with ``tim7-hat``, through the hat of its
hat segment. The hat has no mass and no damping (docs/model.md §4), so its condensation is the same
at every frequency: its amplitude follows from k_hh Δu + qᵀY = F, and the rail's deflection is the
rail profile u(x) = N(x)ᵀ Y + w(x) Δu, as in a run's recorded profile. At the loaded point itself
that is the contact point's u_c = TᵀY + C F of the static start (docs/model.md §11), so the
receptance at ω = 0 is the static compliance that the time-domain static start produces.

* :func:`receptance`: the point receptance at each x, each point loaded on its own.
* :func:`receptance_matrix`: the receptances between standing wheels at several points (each with
  its hat, all present at once). It is symmetric (reciprocity) for every element.
* :func:`transfer_receptance`: the rail profile (and the sleepers) under a force at one point.
* :func:`decay_rate`: the track decay rate per one-third-octave band (EN 15461 form).
* :func:`operating_shape`: the complex rail, sleeper (and joint-bar) displacement at one frequency.
* :func:`characteristic_frequencies`: the full-track resonance, the antiresonance above it and the
  pinned–pinned peak, found on the curves.

Solves (:mod:`solver.analysis.harmonic`). D(ω) is banded (a half-bandwidth below ten per beam, docs/model.md
§10): each frequency is one complex banded LU (LAPACK ``zgbsv``) with every right-hand side at once, O(n) per frequency.
The hats enter by their small Schur complement (the bordered system of the static start).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..model.track_model import TrackModel
from ..validation import real_number, whole_number
from .beam_modes import pinned_pinned_frequency
from .harmonic import (
    HarmonicSolver,
    LoadedPoint,
    UnitResponses,
    _check_frequencies,
    _check_model,
    _on_rail,
    _points,
    _positions,
    _Readout,
    _sweep,
    dynamic_stiffness,
    loaded_point,
    rail_of,
)

#: 10 log10(e): the decay rate's constant, DR = 4.343 / Σ (|A_n|²/|A_0|²) Δx_n [dB]
DB_PER_NEPER_POWER = 10.0 / np.log(10.0)
#: the standard one-third-octave band centres (IEC 61260 nominal values) from 50 Hz to 5 kHz [Hz]
THIRD_OCTAVE_CENTRES = (50.0, 63.0, 80.0, 100.0, 125.0, 160.0, 200.0, 250.0, 315.0, 400.0, 500.0, 630.0, 800.0,
                        1000.0, 1250.0, 1600.0, 2000.0, 2500.0, 3150.0, 4000.0, 5000.0)


# ---------------------------------------------------------------------------------- results
@dataclass(frozen=True)
class Receptance:
    """Point receptances u/F [m/N] at positions ``x`` (each point loaded on its own)."""

    frequency: np.ndarray  #: (n_f,) [Hz]
    x: np.ndarray  #: (n_x,) [m]
    value: np.ndarray  #: (n_f, n_x) complex [m/N]

    @property
    def magnitude(self) -> np.ndarray:
        return np.abs(self.value)

    @property
    def phase_deg(self) -> np.ndarray:
        """Phase of the displacement relative to the force [deg] (0 statically, −180 far above resonance)."""
        return np.degrees(np.angle(self.value))


@dataclass(frozen=True)
class ReceptanceMatrix:
    """u_c(x_i)/F(x_j) [m/N] between standing wheels at ``x`` (all hats present)."""

    frequency: np.ndarray  #: (n_f,) [Hz]
    x: np.ndarray  #: (m,) [m]
    value: np.ndarray  #: (n_f, m, m) complex [m/N]


@dataclass(frozen=True)
class Transfer:
    """The rail deflection at ``x`` and the sleepers' under a unit force at ``x_force`` [m/N]."""

    frequency: np.ndarray  #: (n_f,) [Hz]
    x_force: float
    x: np.ndarray  #: (n_x,) response positions [m]
    value: np.ndarray  #: (n_f, n_x) complex [m/N]
    point: np.ndarray  #: (n_f,) the point receptance at x_force [m/N]


@dataclass(frozen=True)
class OperatingShape:
    """Complex displacements [m] per newton of a harmonic force at ``x_force``, at one frequency.

    The motion is Re(value · e^{iωt}) per newton of force F cos ωt.
    """

    frequency: float  #: [Hz]
    x_force: float
    x: np.ndarray  #: rail grid [m]
    grid_rail: np.ndarray  #: rail of each grid point (0 on a continuous track; 0 upper, 1 lower)
    rail: np.ndarray  #: (n_x,) complex rail deflection [m/N]
    sleeper_x: np.ndarray
    sleeper: np.ndarray  #: (n_sleepers,) complex sleeper displacement [m/N] (0 where fixed)
    bar_x: np.ndarray | None = None
    bar: np.ndarray | None = None  #: joint bar deflection [m/N] (jointed track)
    point: complex = 0j  #: the point receptance at x_force [m/N]


@dataclass(frozen=True)
class DecayRate:
    """Track decay rate per one-third-octave band [dB/m] (EN 15461 form, :func:`decay_rate_sum`)."""

    band_centre: np.ndarray  #: (n_b,) [Hz]
    value: np.ndarray  #: (n_b,) [dB/m]
    x_force: float
    x: np.ndarray  #: response positions x_n [m]
    ratio: np.ndarray  #: (n_b, n_x) band-averaged |A(x_n)|²/|A(x_0)|²


@dataclass(frozen=True)
class TrackFrequencies:
    """Characteristic frequencies of a track's receptance [Hz] (:func:`characteristic_frequencies`)."""

    full_track: float  #: the lowest resonance: the track bouncing on its supports (peak over a sleeper)
    antiresonance: float | None  #: the sleeper antiresonance above it (None: damped out, no minimum)
    pinned_pinned: float  #: the mid-span receptance's peak where the rail bends between the sleepers
    pinned_pinned_antiresonance: float  #: the minimum over the sleeper at the same mode
    x_sleeper: float  #: where the curves were taken [m]
    x_midspan: float


# ---------------------------------------------------------------------------------- public API
def receptance(model: TrackModel, x: Sequence[float] | np.ndarray | float,
               frequency: Sequence[float] | np.ndarray) -> Receptance:
    """The point receptance u(x)/F(x) [m/N] at each x, each point loaded on its own (docs/model.md §14)."""
    f = _check_frequencies(frequency)
    pts = _points(model, x, together=False)
    rd = _Readout(model, pts)
    val = _sweep(model, pts, f, False, lambda r: np.diagonal(rd.at_points(r)).copy())
    return Receptance(f, np.array([p.x for p in pts]), val)


def receptance_matrix(model: TrackModel, x: Sequence[float] | np.ndarray,
                      frequency: Sequence[float] | np.ndarray) -> ReceptanceMatrix:
    """u_c(x_i)/F(x_j) between standing wheels at all x (``tim7-hat``: one per hat segment)."""
    f = _check_frequencies(frequency)
    pts = _points(model, x, together=True)
    rd = _Readout(model, pts)
    return ReceptanceMatrix(f, np.array([p.x for p in pts]), _sweep(model, pts, f, True, rd.at_points))


def transfer_receptance(model: TrackModel, x_force: float, x: Sequence[float] | np.ndarray,
                        frequency: Sequence[float] | np.ndarray) -> Transfer:
    """The rail profile u(x)/F at x (the force's hat included, as in a run's profile) under a force at x_force."""
    f = _check_frequencies(frequency)
    pts = _points(model, [_on_rail(_check_model(model), "x_force", x_force)], together=False)
    rd = _Readout(model, pts)
    xs = _positions("x", x)
    su, w = rd.profile(xs)

    def read(r: UnitResponses) -> np.ndarray:
        return np.concatenate([(su @ r.y + w @ r.hat)[:, 0], rd.at_points(r)[0]])

    val = _sweep(model, pts, f, False, read)
    return Transfer(f, pts[0].x, xs, val[:, :-1], val[:, -1])


def operating_shape(model: TrackModel, x_force: float, frequency: float,
                    x: Sequence[float] | np.ndarray | None = None) -> OperatingShape:
    """The complex rail, sleeper and joint-bar displacement [m/N] under a force at x_force.

    ``x`` defaults to the model's output grid (``run.grid_points_per_span`` per span)."""
    f = _check_frequencies(frequency)
    if f.size != 1:
        raise ValueError("frequency: operating_shape takes one frequency [Hz]")
    pts = _points(model, [_on_rail(_check_model(model), "x_force", x_force)], together=False)
    rd = _Readout(model, pts)
    xs = model.grid if x is None else _positions("x", x)
    su, w = rd.profile(xs)
    r = HarmonicSolver(model).unit_responses(2 * np.pi * float(f[0]), pts, False)
    y = r.y[:, 0]
    sd = model.sleeper_dof
    sleeper = np.where(sd >= 0, y[np.maximum(sd, 0)], 0.0)
    bar = None if model.bar_sampler is None else model.bar_sampler.su @ y[: model.bar_sampler.su.shape[1]]
    grid_rail = np.array([rail_of(model, float(v)) for v in xs], dtype=int)
    return OperatingShape(float(f[0]), pts[0].x, xs, grid_rail, su @ y + w[:, 0] * r.hat[0, 0],
                          model.base.track.sleeper_positions.copy(), sleeper,
                          None if bar is None else model.bar_grid.copy(), bar, complex(rd.at_points(r)[0, 0]))


def third_octave_bands(f_low: float = 50.0, f_high: float = 5000.0) -> tuple[np.ndarray, np.ndarray]:
    """Nominal centres and exact edges f_m 2^{∓1/6} of the one-third-octave bands with centres in [f_low, f_high].

    The edges use the exact base-2 mid-band frequencies 1000 · 2^{k/3} (IEC 61260)."""
    c = np.array([v for v in THIRD_OCTAVE_CENTRES if f_low * 0.99 <= v <= f_high * 1.01])
    if c.size == 0:
        raise ValueError(f"no one-third-octave band centre in [{f_low:g}, {f_high:g}] Hz (50 Hz to 5 kHz)")
    exact = 1000.0 * 2.0 ** (np.round(3 * np.log2(c / 1000.0)) / 3)
    return c, np.stack([exact * 2 ** (-1 / 6), exact * 2 ** (1 / 6)], axis=1)


def decay_rate_sum(x: np.ndarray, ratio: np.ndarray) -> np.ndarray:
    """DR = 10 log10(e) / Σ_n (|A(x_n)|²/|A(x_0)|²) Δx_n [dB/m] (EN 15461 form).

    ``x``: positions x_0 < x_1 < … from the excitation point (x_0 = the force's position); ``ratio``:
    (..., n) the squared transfer ratios; Δx_n = (x_{n+1} − x_{n−1})/2, half intervals at the ends.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.size < 2 or np.any(np.diff(x) <= 0):
        raise ValueError("decay rate: the response positions must increase away from the force (>= 2 of them)")
    dx = np.gradient(x)
    dx[[0, -1]] *= 0.5
    return DB_PER_NEPER_POWER / (np.asarray(ratio) @ dx)


def decay_rate(model: TrackModel, x_force: float | None = None, x: Sequence[float] | np.ndarray | None = None,
               f_low: float = 50.0, f_high: float = 5000.0, per_band: int = 12) -> DecayRate:
    """Track decay rate per one-third-octave band [dB/m] from transfer receptances along the rail.

    The force acts at ``x_force`` (default: the mid-span of :func:`middle_points`); the responses are at ``x``
    (default: every half span from x_force towards the far rail end, up to the last sleeper; on a jointed
    track a position in the gap moves to the nearer rail end).
    Each band averages |A(x_n)|² over ``per_band`` log-spaced frequencies. On a finite track the sum
    stops at the last sleeper, so a band whose vibration has not decayed by then is overestimated
    against an infinite track, and the waves reflected at the rail ends distort it (docs/model.md §14).
    """
    a = _check_model(model).base.track.sleeper_positions
    span = model.base.track.span
    x_force = middle_points(model)[1] if x_force is None else _on_rail(model, "x_force", x_force)
    real_number("f_low", f_low, low=0.0, low_open=True)
    real_number("f_high", f_high, low=0.0, low_open=True)
    whole_number("per_band", per_band, low=1, high=1000)
    if x is None:
        x = x_force + 0.5 * span * np.arange(int((a[-1] - x_force) / (0.5 * span) + 1e-9) + 1)
        x = x[x <= a[-1] + 1e-9]
        if model.joint is not None:  # a position in the joint gap moves to the nearer rail end
            e0, e1 = model.gap_edges
            x = np.where((x > e0) & (x < e1), np.where(x - e0 < e1 - x, e0, e1), x)
    xs = _positions("x", x)
    centres, edges = third_octave_bands(f_low, f_high)
    f = np.concatenate([np.geomspace(lo, hi, per_band + 2)[1:-1] for lo, hi in edges])
    tr = transfer_receptance(model, x_force, xs, f)
    mean_sq = (np.abs(tr.value) ** 2).reshape(len(centres), per_band, xs.size).mean(axis=1)
    ratio = mean_sq / mean_sq[:, :1]
    return DecayRate(centres, decay_rate_sum(np.abs(xs - x_force), ratio), float(x_force), xs, ratio)


def middle_points(model: TrackModel) -> tuple[float, float]:
    """A sleeper near the track's middle and the mid-span after it [m]; on a jointed track the nearest
    such pair at least a quarter span from the joint centre (so neither lies in the gap or on its sleeper)."""
    t = model.base.track
    a = t.sleeper_positions
    k0 = (len(a) - 1) // 2
    order = sorted(range(len(a) - 1), key=lambda k: (abs(k - k0), k))
    for k in order:
        xs, xm = float(a[k]), float(a[k] + t.span / 2)
        if model.joint is None or min(abs(xs - model.centre), abs(xm - model.centre)) >= t.span / 4:
            return xs, xm
    raise ValueError("the track has no sleeper span away from the joint")


def characteristic_frequencies(model: TrackModel, n: int = 400) -> TrackFrequencies:
    """The full-track resonance, the antiresonance and the pinned–pinned peak of a track [Hz].

    Taken from the point receptances over a sleeper and at mid-span near the track's middle
    (:func:`middle_points`), on ``n`` log-spaced frequencies from 5 Hz to 2 f_pp
    (f_pp: :func:`pinned_pinned_frequency`), each refined by golden-section search:

    * full track: the first maximum over the sleeper;
    * antiresonance: the first minimum over the sleeper above it and below 0.6 f_pp (None if the
      supports' damping leaves none);
    * pinned–pinned: the largest mid-span maximum in [0.6, 1.6] f_pp, and the smallest value over the
      sleeper there (its antiresonance).
    """
    sc = _check_model(model).base
    n = whole_number("n", n, low=8, high=100_000)
    xs, xm = middle_points(model)
    f_ss = pinned_pinned_frequency(sc.rail, sc.track.span)
    solver = HarmonicSolver(model)
    pts = _points(model, [xs, xm], together=False)
    rd = _Readout(model, pts)

    def mags(f: float) -> np.ndarray:
        return np.abs(np.diagonal(rd.at_points(solver.unit_responses(2 * np.pi * f, pts, False))))

    f = np.geomspace(5.0, 2.0 * f_ss, n)
    h = np.array([mags(v) for v in f])
    hs, hm = h[:, 0], h[:, 1]

    def refine(i: int, which: int, sign: float) -> float:
        return _golden(lambda v: sign * mags(v)[which], f[max(i - 1, 0)], f[min(i + 1, n - 1)])

    peaks = _local_extrema(hs, maximum=True)
    if peaks.size == 0:
        raise ValueError(f"no resonance over the sleeper below {f[-1]:.4g} Hz")
    i0 = int(peaks[0])
    lows = [i for i in _local_extrema(hs, maximum=False) if i0 < i and f[i] < 0.6 * f_ss]
    window = np.nonzero((f >= 0.6 * f_ss) & (f <= 1.6 * f_ss))[0]
    i_pp = int(window[np.argmax(hm[window])])
    i_pa = int(window[np.argmin(hs[window])])
    return TrackFrequencies(refine(i0, 0, -1.0), refine(lows[0], 0, 1.0) if lows else None,
                            refine(i_pp, 1, -1.0), refine(i_pa, 0, 1.0), xs, xm)


def _local_extrema(v: np.ndarray, maximum: bool) -> np.ndarray:
    s = v if maximum else -v
    return np.nonzero((s[1:-1] > s[:-2]) & (s[1:-1] >= s[2:]))[0] + 1


def _golden(fun, lo: float, hi: float, tol: float = 1e-7) -> float:
    """The minimiser of a unimodal ``fun`` on [lo, hi] (golden-section search, relative tolerance)."""
    g = (np.sqrt(5.0) - 1.0) / 2.0
    a, b = lo, hi
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = fun(c), fun(d)
    while b - a > tol * (a + b):
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = fun(c)
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = fun(d)
    return 0.5 * (a + b)


__all__ = [
    "DecayRate", "HarmonicSolver", "LoadedPoint", "OperatingShape", "Receptance", "ReceptanceMatrix",
    "TrackFrequencies", "Transfer", "UnitResponses", "characteristic_frequencies", "decay_rate", "decay_rate_sum",
    "dynamic_stiffness", "loaded_point", "middle_points", "operating_shape", "pinned_pinned_frequency", "rail_of",
    "receptance", "receptance_matrix", "third_octave_bands", "transfer_receptance",
]
