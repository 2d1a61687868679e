"""Is the discretisation fine enough for what the model can do? Warnings before a run (docs/model.md §6.3).

The trapezoidal rule is unconditionally stable, so a coarse time step never blows up: it distorts
silently. It steps an undamped oscillation of angular frequency ω with the phase 2 arctan(ωΔt/2)
per step instead of ωΔt, so the oscillation comes out with its frequency too low by the factor

    r(ωΔt) = 2 arctan(ωΔt/2) / (ωΔt)        (1 − r ≈ (ωΔt)²/12 for small ωΔt).

Three frequencies of the model set the finest time scale a run has to follow:

* the **contact resonance** f_c = √(k_lin/m_b)/2π: the wheel mass on the contact spring,
  linearised at the static wheel load W = m_b g + P_b (Hertz: k_lin = dP/dδ at P = W,
  = 3/2 k_c^{2/3} W^{1/3}; linear contact: k_c);
* the **pinned–pinned frequency** f_pp: the rail's lowest flexural mode with nodes at the
  sleepers, one span L as a simply supported Rayleigh–Timoshenko beam (wavenumber π/L), the
  highest frequency at which the discretely supported rail responds strongly;
* the **element passage** c/h: a wheel at speed c crossing elements of length h = L/n_e, the
  period of the fictitious response (docs/model.md §4) and of the mesh's own forcing.

A run is **warned** when the trapezoidal rule shifts any of them by more than
:data:`MAX_FREQUENCY_ERROR` (5 %: at most about 8 steps per period), and when the wheel moves
farther in one step than the gap of a rail joint (its path over the gap is then not sampled).
Beyond the **hard limit** Δt > T_c/2 (the contact resonance sampled less than twice per period)
the contact force cannot be represented at all: :func:`check_time_step` raises.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..model.params import Scenario
from ..model.scenario import ScenarioLike
from ..model.static_load import contact_compression, law_parameters, static_wheel_loads
from ..step.contact import force_slope
from ..units import to_mm
from .beam_modes import pinned_pinned_frequency

#: largest accepted relative frequency error of the trapezoidal rule at a relevant frequency
MAX_FREQUENCY_ERROR = 0.05


def trapezoidal_frequency_ratio(omega_dt: float) -> float:
    """r = ω_numerical/ω of the trapezoidal rule for an undamped oscillator, ``omega_dt`` = ωΔt ≥ 0."""
    if omega_dt <= 0.0:
        return 1.0
    return 2.0 * math.atan(0.5 * omega_dt) / omega_dt


def omega_dt_for_ratio(ratio: float) -> float:
    """The ωΔt at which :func:`trapezoidal_frequency_ratio` falls to ``ratio`` (0 < ratio < 1), by bisection."""
    lo, hi = 0.0, 1e3
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if trapezoidal_frequency_ratio(mid) > ratio else (lo, mid)
    return 0.5 * (lo + hi)


def contact_stiffness_at(law: str, stiffness: float, load: float) -> float:
    """dP/dδ [N/m] of the contact law at the compression that carries ``load`` (linear: the spring itself)."""
    kind, alpha = law_parameters(law)
    # the law's own (compiled) function, called uncompiled: a scalar, no dispatcher to load
    return force_slope.py_func(kind, stiffness, alpha, contact_compression(law, stiffness, load))


@dataclass(frozen=True)
class Resolution:
    """The time and length scales a scenario's discretisation has to resolve."""

    dt: float  #: Δt [s]
    frequencies: dict[str, float]  #: name -> frequency [Hz]: contact resonance, pinned–pinned, element passage
    travel_per_step: float  #: c Δt [m]
    gap: float | None  #: the rail joint's gap [m] (None: continuous rail)

    def steps_per_period(self, name: str) -> float:
        f = self.frequencies[name]
        return math.inf if f <= 0 else 1.0 / (f * self.dt)

    def frequency_error(self, name: str) -> float:
        """1 − r: how much too low the trapezoidal rule makes this frequency."""
        return 1.0 - trapezoidal_frequency_ratio(2.0 * math.pi * self.frequencies[name] * self.dt)

    def max_dt(self, error: float = MAX_FREQUENCY_ERROR) -> float:
        """The largest Δt at which every frequency stays within ``error``."""
        f = max(self.frequencies.values())
        return omega_dt_for_ratio(1.0 - error) / (2.0 * math.pi * f) if f > 0 else math.inf

    @property
    def hard_limit_dt(self) -> float:
        """Half the period of the contact resonance (Nyquist): beyond it the contact cannot be represented."""
        f = self.frequencies["contact resonance"]
        return 0.5 / f if f > 0 else math.inf


def resolution(scenario: ScenarioLike) -> Resolution:
    """The scales of a continuous :class:`Scenario` or a jointed one (``scenario.base`` and ``.joint``)."""
    sc: Scenario = scenario.base
    w = sc.wheels
    loads = static_wheel_loads(sc)  # W = m_b g + P_b, or the vehicle's share (docs/model.md §1, §15)
    masses = w.mass_array()
    f_c = 0.0
    for load, mass in zip(loads, masses, strict=True):
        if load > 0 and mass > 0:
            k_lin = contact_stiffness_at(sc.contact.law, sc.contact.stiffness, float(load))
            f_c = max(f_c, math.sqrt(k_lin / float(mass)) / (2.0 * math.pi))
    span = sc.track.span
    h = sc.element_length
    joint = scenario.joint
    return Resolution(
        dt=sc.discretisation.dt,
        frequencies={
            "contact resonance": f_c,
            "pinned–pinned mode": pinned_pinned_frequency(sc.rail, span),
            "element passage": abs(w.speed) / h,
        },
        travel_per_step=abs(w.speed) * sc.discretisation.dt,
        gap=float(joint.gap) if joint is not None else None,
    )


def _us(t: float) -> str:
    return f"{t * 1e6:.4g} µs" if t < 1e-3 else f"{t * 1e3:.4g} ms"


def _steps(n: float) -> str:
    return f"{n:.2f}" if n < 10 else f"{n:.0f}"


def resolution_warnings(scenario: ScenarioLike) -> list[str]:
    """One warning if Δt resolves a relevant frequency too coarsely, one if the wheel steps over the gap."""
    r = resolution(scenario)
    out = []
    coarse = [n for n in r.frequencies if r.frequency_error(n) > MAX_FREQUENCY_ERROR]
    if coarse:
        parts = [f"the {n} ({r.frequencies[n]:.4g} Hz: {_steps(r.steps_per_period(n))} steps per period, "
                 f"{100 * r.frequency_error(n):.2g} % too low)" for n in coarse]
        out.append(f"time step Δt = {_us(r.dt)} is too coarse for {'; '.join(parts)}: the trapezoidal rule "
                   f"shifts a frequency by more than {100 * MAX_FREQUENCY_ERROR:g} % there, so forces and "
                   f"peaks are artefacts of the step; use Δt ≤ {_us(r.max_dt())}")
    if r.gap is not None and r.gap > 0 and r.travel_per_step > r.gap:
        out.append(f"the wheel moves {to_mm(r.travel_per_step):.3g} mm per step, more than the joint gap "
                   f"({to_mm(r.gap):.3g} mm): its path over the gap is not sampled; use Δt ≤ "
                   f"{_us(r.gap / (r.travel_per_step / r.dt))}")
    return out


def check_time_step(scenario: ScenarioLike) -> None:
    """Raise ``ValueError`` (naming ``dt`` and its allowed range) beyond the hard limit Δt > T_c/2."""
    r = resolution(scenario)
    if r.dt > r.hard_limit_dt:
        raise ValueError(
            f"dt = {_us(r.dt)} samples the wheel's contact resonance ({r.frequencies['contact resonance']:.4g} Hz "
            f"at the static load) less than twice per period: the contact force cannot be represented; "
            f"allowed 0 < dt ≤ {_us(r.hard_limit_dt)} (≤ {_us(r.max_dt())} for {100 * MAX_FREQUENCY_ERROR:g} % "
            "accuracy)")
