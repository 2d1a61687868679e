"""The fictitious-response lesson in a ``trackviz compare`` recording (and the demo made from it).

Besides the runs (:mod:`trackviz.compare`), a comparison holds::

    /lesson/text                 TextDocument (markdown, static): what the student sees and what to scrub to
    /lesson/rms                  TextDocument (markdown, static, logged at the end): the RMS table of ΔP
    /lesson/sleepers             Scalars [kN] as points, on the wheel_x_mm timeline only: the sleeper positions,
                                 drawn on ΔP = 0 in the difference plot
    /lesson/elements_e<n>        the same for the element boundaries of the runs with n elements per span

The difference plot (:func:`trackviz.blueprint.compare_blueprint`) runs against the wheel position
``wheel_x_mm`` and opens on :func:`lesson_window`: three sleeper spans around the middle of the path.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import rerun as rr

from solver import Scenario
from solver.units import to_kn, to_mm

from . import palette as C
from .blueprint import POSITION_NOTE

TEXT, RMS, SLEEPERS = "/lesson/text", "/lesson/rms", "/lesson/sleepers"
SPANS_SHOWN = 3


def elements_path(n: int) -> str:
    return f"/lesson/elements_e{n}"


def lesson_window(sc: Scenario, spans: int = SPANS_SHOWN) -> tuple[float, float]:
    """``spans`` sleeper spans [m] of wheel-0 position around the middle of its path, starting at a sleeper."""
    x0, x1 = sc.wheels.positions[0], sc.wheels.positions[0] + sc.wheels.speed * sc.duration
    sx = sc.track.sleeper_positions
    mid = 0.5 * (x0 + x1)
    j = int(np.clip(np.searchsorted(sx, mid - spans * sc.track.span / 2), 0, len(sx) - 1))
    lo = float(sx[j])
    return lo, lo + spans * sc.track.span


def coarse_meshes(runs: Sequence[tuple[str, Scenario, str | None]]) -> list[int]:
    """Elements per span of the runs compared against a reference (``(label, scenario, reference)``)."""
    return sorted({sc.discretisation.elements_per_span for _, sc, ref in runs if ref is not None})


def log_markers(rec: rr.RecordingStream, sc: Scenario, meshes: Sequence[int]) -> None:
    """Sleeper positions and element boundaries along the wheel's path as points on ΔP = 0, on the
    ``wheel_x_mm`` timeline only (none outside the path: the timeline starts where the data does)."""
    x0 = sc.wheels.positions[0]
    x1 = x0 + sc.wheels.speed * sc.duration
    on_path = sc.track.sleeper_positions
    sx = on_path[(on_path >= x0) & (on_path <= x1)]
    if not len(sx):
        return
    rec.log(SLEEPERS, rr.SeriesPoints(names="sleeper (support) position [kN: on ΔP = 0]", colors=[C.MARKER_SLEEPER],
                                      markers="up", marker_sizes=10.0), static=True)
    rec.send_columns(SLEEPERS, indexes=[rr.TimeColumn("wheel_x_mm", sequence=np.rint(to_mm(sx)).astype(np.int64))],
                     columns=rr.Scalars.columns(scalars=np.zeros(len(sx))))
    for n in meshes:
        inner = np.concatenate([on_path[j] + sc.track.span * np.arange(1, n) / n for j in range(len(on_path) - 1)])
        inner = inner[(inner >= x0) & (inner <= x1)]
        if not len(inner):
            continue
        rec.log(elements_path(n), rr.SeriesPoints(names=f"element boundary, {n} per span [kN: on ΔP = 0]",
                                                  colors=[C.MARKER_ELEMENT], markers="circle", marker_sizes=5.0),
                static=True)
        rec.send_columns(elements_path(n),
                         indexes=[rr.TimeColumn("wheel_x_mm", sequence=np.rint(to_mm(inner)).astype(np.int64))],
                         columns=rr.Scalars.columns(scalars=np.zeros(len(inner))))


def lesson_markdown(reference: str | None, sc: Scenario, meshes: Sequence[int]) -> str:
    """What the difference plot shows, why, and what to scrub to."""
    L = sc.track.span
    h = ", ".join(f"{to_mm(L / n):.0f} mm at e{n}" for n in meshes) or "-"
    ref = f"`{reference}`" if reference else "the finest run"
    return f"""## The fictitious response

**The plot**: each run's contact force minus {ref}'s, ΔP [kN], against the wheel position x [mm], over
{SPANS_SHOWN} sleeper spans (zoom out for all). ▲ brown: sleepers; ● grey: element boundaries.
**e3** in a run's name means 3 elements per sleeper span (element length h = {h}).
{POSITION_NOTE}

* **The slope jump under the load.** Under a point load the shear force jumps, so the rail's slope
  u′ = ψ + γ jumps by −P/(KGA) right under the wheel. `tim7` and `hermite` have a smooth (C¹)
  deflection inside an element and cannot kink there: the rail under the wheel is too stiff, by an
  amount that depends on where in the element the wheel is. So ΔP repeats with every element the wheel
  crosses: a wave of length h, the *fictitious response*.
* **Why the hat removes it.** `tim7-hat` adds one hat-shaped deflection under each wheel (1 under the
  wheel, 0 at the sleepers either side), which carries exactly that slope jump. The stiffness under the
  wheel no longer depends on its place in the element, and its ΔP stays flat.
* **`hermite`** cannot kink at the sleepers either: it misses the dips at the sleeper passages too.

**Scrub to** (time panel, timeline `wheel_x_mm`): a ▲ (wheel over a sleeper), then a ● between two ▲
(an element boundary), then midway between two ●: ΔP of `tim7` swings between them, `tim7-hat`'s does
not. The 3D tabs show each run's rail at that moment. **RMS table**: the size of each wave.

## A cure that makes another fictitious response

`tim7-hat-static` is the same hat **without mass**. It removes the element-scale wave just as well, but
its hat spans the whole sleeper span whatever the mesh, so it puts the span's static shear compliance
under the wheel with none of the span's inertia. That is a second fictitious response, at the span's
scale, and refining the mesh does not remove it (docs/model.md §4, §14):

* **Receptance** (`trackviz receptance --compare-elements tim7-hat,tim7-hat-static,tim7`): at mid-span the
  massless hat is off the exact curve by about 100 % at 1 kHz and 330 % at 2 kHz at 3, 8 and 16 elements
  per span alike, with its pinned–pinned peak 4–5 % high; `tim7-hat` is within 2 % at 3 per span.
* **Corrugation** (5 µm-class, 50 km/h, Table 2 track): the force amplitude at 463 Hz is 14.7 % too high
  with the massless hat at 3 per span; `tim7-hat` at 3 per span is within 0.01 % of `tim7` at 32.
* **A flat's landing** after loss of contact: the massless hat over-predicts it by about a fifth.

In the plot above, the massless hat's ΔP against the converged reference is flat at the element scale but
does not vanish: it is the second response. **How convergence exposes it**: refine `tim7-hat-static` and
its error stays; refine `tim7-hat` or `tim7` and theirs falls. A refinement check is only as good as the
element's convergence in dynamics.
"""


def rms_markdown(rows: Sequence[tuple[str, str | None, float, float, float]], static_load: float) -> str:
    """``rows``: (label, reference, peak [N], max |ΔP| [N], RMS ΔP [N]); RMS also as % of the static load W."""
    lines = [f"## Contact force against the reference (W = {to_kn(static_load):.1f} kN)", "",
             "| run | reference | peak [kN] | max abs ΔP [kN] | RMS ΔP [kN] | RMS ΔP / W [%] |",
             "|---|---|---|---|---|---|"]
    for label, ref, peak, mx, rms in rows:
        pct = 100 * rms / static_load if static_load > 0 and rms == rms else float("nan")
        cells = [f"{v:.3f}" if v == v else "–" for v in (to_kn(peak), to_kn(mx), to_kn(rms))]
        lines.append(f"| {label} | {ref or '(itself)'} | {cells[0]} | {cells[1]} | {cells[2]} | "
                     f"{f'{pct:.2f}' if pct == pct else '–'} |")
    return "\n".join(lines) + "\n"


def log_text(rec: rr.RecordingStream, path: str, markdown: str) -> None:
    rec.log(path, rr.TextDocument(markdown, media_type=rr.MediaType.MARKDOWN), static=True)
