"""The contact-force spectrum of a time-domain run (docs/model.md §14).

A wheel rolling over discrete sleepers at speed c meets a stiffness that varies with the sleeper
spacing a, so its contact force carries the sleeper-passing frequency c/a and its harmonics.
:func:`force_spectrum` is the single-sided amplitude spectrum of a uniformly sampled force with its
mean (the static load) removed, through a Hann window: a sinusoid A cos(2πft) between bins shows a
peak of about A (the window's coherent gain 1/2 is divided out), and the window keeps the leakage of
the run's start and end small.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..run.result import Result


@dataclass(frozen=True)
class Spectrum:
    """Amplitude spectrum of the contact force of each wheel."""

    frequency: np.ndarray  #: (n_f,) [Hz], 0 to the Nyquist frequency
    amplitude: np.ndarray  #: (n_f, n_wheels) [N] (single-sided, Hann window, mean removed)
    resolution: float  #: 1/duration of the record [Hz] (the bins are finer when zero-padded)
    sleeper_passing: float | None  #: c/a [Hz]; None for a standing wheel

    def harmonics(self, f_max: float | None = None) -> np.ndarray:
        """k c/a for k = 1, 2, … up to f_max (default: the Nyquist frequency)."""
        if self.sleeper_passing is None or self.sleeper_passing <= 0:
            return np.empty(0)
        top = self.frequency[-1] if f_max is None else min(f_max, self.frequency[-1])
        return self.sleeper_passing * np.arange(1, int(top / self.sleeper_passing) + 1)


def force_spectrum(time: np.ndarray, force: np.ndarray, pad: int = 4) -> tuple[np.ndarray, np.ndarray, float]:
    """``(frequency [Hz], amplitude (n_f, ...) [N], resolution [Hz])`` of forces sampled at ``time`` (n,).

    The samples must be uniform in time (a run's recorded rows are); the record is zero-padded to
    ``pad`` times its length (a finer grid of the same spectrum, not more resolution)."""
    t = np.asarray(time, dtype=float)
    x = np.asarray(force, dtype=float)
    if t.ndim != 1 or t.size < 8 or x.shape[0] != t.size:
        raise ValueError("force spectrum: needs at least 8 recorded steps (time and force of equal length)")
    dt = np.diff(t)
    if np.any(dt <= 0) or np.ptp(dt) > 1e-6 * dt.mean():
        raise ValueError("force spectrum: the recorded steps must be uniform in time")
    step = float(dt.mean())
    w = np.hanning(t.size)
    shape = (t.size,) + (1,) * (x.ndim - 1)
    y = (x - x.mean(axis=0)) * w.reshape(shape)
    n = int(2 ** np.ceil(np.log2(pad * t.size)))
    amp = 2.0 * np.abs(np.fft.rfft(y, n=n, axis=0)) / w.sum()
    amp[0] *= 0.5
    return np.fft.rfftfreq(n, step), amp, 1.0 / (t.size * step)


def contact_force_spectrum(result: Result) -> Spectrum:
    """The contact-force spectrum of every wheel of a run, with its sleeper-passing frequency."""
    if result.n_rows < 8:
        raise ValueError(f"force spectrum: the run recorded {result.n_rows} steps, needs at least 8")
    f, amp, res = force_spectrum(result.time, result.contact_force)
    sc = result.scenario.base
    c, a = sc.wheels.speed, sc.track.span
    return Spectrum(f, amp, res, c / a if c > 0 else None)


__all__ = ["Spectrum", "contact_force_spectrum", "force_spectrum"]
