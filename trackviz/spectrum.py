"""``trackviz run --spectrum FILE.png``: the contact-force spectrum of a run (:mod:`solver.analysis.spectrum`),
with the sleeper-passing frequency v/a and its harmonics marked."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from solver import Result
from solver.analysis.spectrum import Spectrum, contact_force_spectrum

from . import entities as E
from . import scenarios as S
from .atomic import write_atomic


def check_png_path(path: Path) -> None:
    """A usable output name for the figure, checked before the run (one-line error otherwise)."""
    if path.suffix.lower() != ".png":
        raise S.ScenarioError(f"trackviz: --spectrum {path}: the figure must be a .png file")
    if path.exists() and path.is_dir():
        raise S.ScenarioError(f"trackviz: --spectrum {path} is a directory")
    if not path.parent.is_dir():
        raise S.ScenarioError(f"trackviz: --spectrum {path}: the folder {path.parent} does not exist")


def spectrum_figure(spec: Spectrum, path: Path, title: str, f_max: float | None = None) -> Path:
    """PNG: amplitude [N] (log) against frequency [Hz], one line per wheel, k·v/a marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    nyq = float(spec.frequency[-1])
    if f_max is None:
        f_max = min(nyq, max(1000.0, 12 * (spec.sleeper_passing or 0.0)))
    sel = (spec.frequency > 0) & (spec.frequency <= f_max)
    fig, ax = plt.subplots(figsize=(8.5, 4.8), layout="constrained")
    for w in range(spec.amplitude.shape[1]):
        ax.semilogy(spec.frequency[sel], spec.amplitude[sel, w], color=np.array(E.palette(w)) / 255, lw=1.1,
                    label=f"wheel {w}" if spec.amplitude.shape[1] > 1 else "contact force")
    for k, fk in enumerate(spec.harmonics(f_max), start=1):
        ax.axvline(fk, color="0.45", lw=0.7, ls=":")
        if k <= 6:
            ax.annotate("v/a" if k == 1 else f"{k}v/a", (fk, 1.0), xycoords=("data", "axes fraction"),
                        fontsize=7, ha="left", va="top", xytext=(2, -2), textcoords="offset points")
    note = (f"v/a = {spec.sleeper_passing:.2f} Hz" if spec.sleeper_passing else "standing wheel")
    ax.set_title(f"{title}: contact-force spectrum ({note}; Hann window, mean removed, "
                 f"resolution {spec.resolution:.2g} Hz)", fontsize=9)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("amplitude of the contact force [N]")
    ax.set_xlim(0, f_max)
    ax.grid(True, which="both", alpha=0.25)
    ax.legend(fontsize=8)
    write_atomic(path, lambda p: fig.savefig(p, dpi=110, format="png"))
    plt.close(fig)
    return path


def write_spectrum(res: Result, path: Path) -> str:
    """The figure of ``res``'s contact-force spectrum at ``path``; the line ``trackviz run`` prints."""
    try:
        spec = contact_force_spectrum(res)
    except ValueError as err:  # a run that stopped too early: the recording is still written
        return f"not written ({err})"
    top = spec.frequency[np.argmax(np.where(spec.frequency > 0, spec.amplitude[:, 0], 0.0))]
    return f"{spectrum_figure(spec, path, res.scenario.name)} (largest peak at {top:.1f} Hz)"
