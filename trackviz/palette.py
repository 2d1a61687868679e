"""One colour per quantity, the same in every view: recordings, comparisons, the study figure, the panel.

A colour names a *quantity* in a single run's views (the contact force is always red, the rail
always blue) and a *run* in views that overlay several runs of one quantity (``trackviz compare``,
the study, the panel's kept runs). The run colours (:data:`RUNS`) avoid the quantity colours that
share a plot with them: the contact force, the force on each rail, the rail, the wheel and the
reference lines. Series of one quantity at many places (the railpads under each sleeper) use shades
of that quantity's colour (:func:`shade`).
"""

from __future__ import annotations

from collections.abc import Sequence

RGB = tuple[int, int, int]

# --- quantities --------------------------------------------------------------------------------------
CONTACT_FORCE: RGB = (215, 40, 40)  #: total wheel–rail contact force (plots, the 3D force arrow, the peak)
FORCE_UPPER: RGB = (240, 140, 20)  #: contact force on the upper rail (the one the wheel leaves)
FORCE_LOWER: RGB = (140, 60, 190)  #: contact force on the lower rail (the one the wheel enters)
RAIL: RGB = (40, 90, 230)  #: the rail: 3D, rail deflection under the wheel, the deflection profile
WHEEL: RGB = (70, 75, 90)  #: the wheel: its body in 3D and its displacement
CONTACT_POINT: RGB = (255, 205, 0)  #: where the wheel touches the rail (3D)
COMPRESSION: RGB = (90, 120, 150)  #: Hertz compression δ
SLEEPER: RGB = (150, 105, 65)  #: sleepers (3D boxes) and sleeper displacements
PAD: RGB = (40, 160, 80)  #: railpads (3D springs) and railpad forces
SUPPORT: RGB = (200, 150, 40)  #: supports (3D springs) and support forces
BAR: RGB = (95, 95, 110)  #: joint bar
BOLT: RGB = (230, 110, 20)  #: bolts / tie springs of a joint
GAP: RGB = (255, 60, 200)  #: the rail ends at a joint gap
VEHICLE_FRAME: RGB = (90, 90, 110)  #: bogie frames (3D)
VEHICLE_BODY: RGB = (170, 190, 215)  #: car bodies (3D)
SUSPENSION: RGB = (60, 170, 90)  #: primary and secondary suspension springs (3D; springs are green, as the pads)
SURFACE: RGB = (35, 35, 35)  #: the rail-surface profile: roughness, corrugation, a wheel flat (3D, plots)
GROUND: RGB = (90, 90, 90)
UNDEFORMED: RGB = (170, 170, 170)  #: the rail at rest
REFERENCE: RGB = (120, 120, 120)  #: reference lines: the static wheel load
DIFFERENCE: RGB = (215, 40, 40)  #: a run's contact force minus the reference (a contact force)
MARKER_SLEEPER: RGB = (150, 105, 65)  #: sleeper positions marked on plots against x
MARKER_ELEMENT: RGB = (120, 120, 120)  #: element boundaries marked on plots against x
EXACT: RGB = (20, 20, 20)  #: the exact (continuous-beam) receptance: black, dashed, beside the FE curves' run colours
FREQUENCY_MARK: RGB = (95, 95, 95)  #: characteristic frequencies marked on a receptance (point, leader, label)

# --- runs in a comparison ------------------------------------------------------------------------------
RUNS: tuple[RGB, ...] = (
    (0, 150, 140),  # teal
    (215, 70, 160),  # magenta
    (120, 150, 0),  # olive
    (160, 110, 230),  # violet (not brown: brown is the sleepers)
    (25, 45, 120),  # navy
    (190, 190, 0),  # mustard
    (0, 100, 45),  # dark green
    (80, 180, 230),  # sky
)

#: colour-by key of the 3D rail (a diverging scale): negative, zero, positive
SCALE_NEGATIVE: RGB = (30, 90, 255)
SCALE_ZERO: RGB = (150, 150, 150)
SCALE_POSITIVE: RGB = (255, 40, 30)


RUN_NAMES = ("teal", "magenta", "olive", "violet", "navy", "mustard", "dark green", "sky")


def run_colour_name(i: int) -> str:
    """The name of :func:`run_colour`'s colour, for view titles that replace a legend."""
    return RUN_NAMES[i % len(RUN_NAMES)]


def run_colour(i: int) -> RGB:
    """Colour of the i-th run of a comparison (cycling)."""
    return RUNS[i % len(RUNS)]


def shade(colour: Sequence[int], i: int, n: int) -> RGB:
    """The i-th of n shades of ``colour``: from darker (i = 0) to lighter (i = n − 1), same hue."""
    if n <= 1:
        return tuple(int(c) for c in colour)  # type: ignore[return-value]
    t = i / (n - 1)  # 0 .. 1
    f = -0.35 + 0.75 * t  # -0.35 (darker) .. +0.4 (lighter)
    if f < 0:
        return tuple(round(c * (1 + f)) for c in colour)  # type: ignore[return-value]
    return tuple(round(c + f * (255 - c)) for c in colour)  # type: ignore[return-value]


def hex_colour(rgb: Sequence[int]) -> str:
    """``#rrggbb`` (uPlot, matplotlib)."""
    return "#" + "".join(f"{int(c):02x}" for c in rgb)


def mpl(rgb: Sequence[int]) -> tuple[float, float, float]:
    """A matplotlib colour tuple."""
    return tuple(c / 255 for c in rgb)  # type: ignore[return-value]
