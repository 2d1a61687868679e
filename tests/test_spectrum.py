"""The contact-force spectrum (solver/analysis/spectrum.py, ``trackviz run --spectrum``).

Oracles: a sinusoid of known amplitude between two bins; the sleeper-passing frequency c/a of a wheel
rolling over discrete sleepers (the rail's stiffness under the wheel has the period a in x).
"""

from __future__ import annotations

import numpy as np
import pytest

from solver import RunControl, Simulation, kmh, koro_table2
from solver.analysis.spectrum import contact_force_spectrum, force_spectrum
from trackviz.cli import main


def test_sinusoid_amplitude_and_frequency():
    """A cos(2π f t) + a mean: the peak is A at f (the mean is removed, the Hann gain divided out)."""
    t = np.arange(4000) / 8000.0
    f0, amp = 123.4, 250.0  # between bins of the 2 Hz resolution
    f, a, res = force_spectrum(t, 6e4 + amp * np.cos(2 * np.pi * f0 * t + 0.3))
    assert res == pytest.approx(2.0)
    k = int(np.argmax(a))
    assert f[k] == pytest.approx(f0, abs=0.5)
    assert a[k] == pytest.approx(amp, rel=0.01)
    assert a[0] < 0.01 * amp  # the 60 kN mean is gone


def test_non_uniform_samples_are_rejected():
    with pytest.raises(ValueError, match="uniform"):
        force_spectrum(np.r_[np.arange(10), 10.5], np.zeros(11))


def test_sleeper_passing_frequency_dominates_a_rolling_wheel():
    """100 km/h over 6 spans of the Table 2 track: the largest peak above 5 Hz is c/a = 47.9 Hz."""
    sc = koro_table2(speed_kmh=100)
    a = sc.track.sleeper_positions
    sc = sc.replace(wheels=sc.wheels.__class__(positions=(float(a[6]),), speed=kmh(100)),
                    run=RunControl(end_position=float(a[12])))
    spec = contact_force_spectrum(Simulation(sc).run())
    assert spec.sleeper_passing == pytest.approx(kmh(100) / 0.58)
    sel = spec.frequency > 5.0
    peak = spec.frequency[sel][np.argmax(spec.amplitude[sel, 0])]
    assert abs(peak - spec.sleeper_passing) < spec.resolution
    np.testing.assert_allclose(spec.harmonics(200.0), spec.sleeper_passing * np.arange(1, 5))


def test_run_spectrum_option(tmp_path, capsys):
    png = tmp_path / "s.png"
    code = main(["run", "--speed", "100", "--length", "1.2", "-q", "-o", str(tmp_path / "r.rrd"),
                 "--spectrum", str(png)])
    assert code == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "spectrum" in capsys.readouterr().out
    assert main(["run", "--duration", "0.001", "-q", "-o", str(tmp_path / "r2.rrd"),
                 "--spectrum", str(tmp_path / "s.txt")]) == 2
    err = capsys.readouterr().err
    assert "--spectrum" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "r2.rrd").exists()
