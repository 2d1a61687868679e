"""Rail-surface excitations (docs/model.md §16): random roughness from a standard spectrum, and
sinusoidal corrugation. Both are a height r(x) of the rail surface (positive = raised) that adds
to the contact compression, like ``contact.irregularity``.

**Roughness.** ``spectrum="iso3095"`` is the one-third-octave limit spectrum of rail roughness of
ISO 3095:2013 (Figure 2; the same values as the TSI Noise limit listed in EN 15610:2009, Annex B),
levels L_b in dB re 1 µm at band-centre wavelengths 0.4 m … 3.15 mm, shifted by
``level_offset_db``. A band's mean square is r_b² = (10^{L_b/20} µm)². The profile is synthesised
on a grid of step ``dx`` over [start, end]: its one-sided wavenumber spectrum is constant in each
band, G_b = r_b² / Δk_b (Δk_b the band's width), and each FFT bin k in the band gets an
independent complex Gaussian amplitude of mean square G_b Δk (``numpy.random.default_rng(seed)``),
so the profile is a stationary Gaussian process with the target band levels, reproducible from
(spectrum, offset, seed, extent, dx). Outside the bands (and outside [start, end]) r = 0.
The contact patch's filtering of short wavelengths is not modelled.

**Corrugation.** r(x) = a sin(2π (x − start)/λ) on [start, end] (0 elsewhere).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..validation import check_choice, check_int, check_positive, check_range

#: ISO 3095:2013 Figure 2 rail roughness limit: band-centre wavelength [m] -> level [dB re 1 µm]
ISO3095_LIMIT_DB = {
    0.4: 17.1, 0.315: 15.0, 0.25: 13.0, 0.2: 11.0, 0.16: 9.0, 0.125: 7.0, 0.1: 4.9, 0.08: 2.9, 0.063: 0.9,
    0.05: -1.1, 0.04: -3.2, 0.0315: -5.0, 0.025: -5.6, 0.02: -6.2, 0.016: -6.8, 0.0125: -7.4, 0.01: -8.0,
    0.008: -8.6, 0.0063: -9.2, 0.005: -9.8, 0.004: -10.4, 0.00315: -11.0,
}
SPECTRA = {"iso3095": ISO3095_LIMIT_DB}


def band_edges(wavelength: float) -> tuple[float, float]:
    """Wavenumber band [k_lo, k_hi] (rad/m) of a one-third-octave band of centre wavelength λ:
    the exact base-10 band centre f = 10^{n/10} nearest 1/λ, edges at 10^{∓1/20} of it."""
    centre = 10 ** (round(10 * math.log10(1 / wavelength)) / 10)
    return 2 * math.pi * centre * 10**-0.05, 2 * math.pi * centre * 10**0.05


@dataclass(frozen=True)
class Roughness:
    """Random rail roughness from a named spectrum (module docstring). Extent default: the whole rail."""

    spectrum: str = "iso3095"
    level_offset_db: float = 0.0  #: added to every band level [dB]
    seed: int = 0
    start: float = 0.0  #: [m]
    end: float | None = None  #: [m]; None: the rail's end
    dx: float = 0.0005  #: grid step of the synthesised profile [m] (<= the shortest wavelength / 4)

    def __post_init__(self) -> None:
        check_choice("excitation.roughness.spectrum", self.spectrum, tuple(SPECTRA))
        check_range("excitation.roughness.level_offset_db", self.level_offset_db, low=-60.0, high=40.0)
        check_int("excitation.roughness.seed", self.seed, low=0)
        check_range("excitation.roughness.start", self.start)
        if self.end is not None:
            check_range("excitation.roughness.end", self.end, low=self.start, low_open=True)
        shortest = min(SPECTRA[self.spectrum])
        check_range("excitation.roughness.dx", self.dx, low=0.0, high=shortest / 4, low_open=True)

    def bands(self) -> tuple[np.ndarray, np.ndarray]:
        """Band-centre wavelengths [m] and target rms amplitudes [m]."""
        lam = np.array(sorted(SPECTRA[self.spectrum]))
        db = np.array([SPECTRA[self.spectrum][x] for x in lam]) + self.level_offset_db
        return lam, 1e-6 * 10 ** (db / 20)

    def profile(self, rail_end: float) -> tuple[np.ndarray, np.ndarray]:
        """(x, r) of the synthesised profile on [start, end or rail_end]."""
        end = rail_end if self.end is None else self.end
        return _synthesise(self.spectrum, self.level_offset_db, self.seed, self.start, end, self.dx)


@lru_cache(maxsize=8)
def _synthesise(spectrum: str, offset: float, seed: int, start: float, end: float, dx: float
                ) -> tuple[np.ndarray, np.ndarray]:
    n = max(2, math.ceil((end - start) / dx) + 1)
    x = start + dx * np.arange(n)
    k = 2 * np.pi * np.fft.rfftfreq(n, dx)
    dk = 2 * np.pi / (n * dx)
    rough = Roughness(spectrum, offset, seed, start, end, dx)
    g = np.zeros_like(k)
    for lam, rms in zip(*rough.bands(), strict=True):
        lo, hi = band_edges(lam)
        g[(k >= lo) & (k < hi)] = rms**2 / (hi - lo)
    rng = np.random.default_rng(seed)
    # r(x) = Σ_k Re(c_k e^{ikx}) with E|c_k|² = 2 G(k) Δk, so E r² = Σ G Δk
    c = (rng.standard_normal(k.size) + 1j * rng.standard_normal(k.size)) * np.sqrt(g * dk)
    spec = c * n / 2
    spec[0] = 0.0
    r = np.fft.irfft(spec, n)
    x.flags.writeable = False
    r.flags.writeable = False
    return x, r


@dataclass(frozen=True)
class Corrugation:
    """Sinusoidal corrugation r = a sin(2π (x − start)/λ) on [start, end] (module docstring)."""

    wavelength: float = 0.05  #: λ [m]
    amplitude: float = 10e-6  #: a [m]
    start: float = 0.0  #: [m]
    end: float | None = None  #: [m]; None: the rail's end

    def __post_init__(self) -> None:
        check_range("excitation.corrugation.wavelength", self.wavelength, low=1e-3, high=10.0)
        check_range("excitation.corrugation.amplitude", self.amplitude, low=0.0, high=5e-3)
        check_range("excitation.corrugation.start", self.start)
        if self.end is not None:
            check_positive("excitation.corrugation.end - start", self.end - self.start)

    def at(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        on = (x >= self.start) & (x <= (np.inf if self.end is None else self.end))
        return np.where(on, self.amplitude * np.sin(2 * np.pi * (x - self.start) / self.wavelength), 0.0)
