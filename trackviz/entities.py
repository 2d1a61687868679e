"""The entity tree of a trackviz recording, and the scene's fixed geometry.

Every run logs the same tree under a prefix ``P``: ``""`` for ``trackviz run`` and
``/runs/<label>`` for each run of ``trackviz compare``. Units: metres in the 3D scene,
kN for forces, mm for displacements in the plots. The solver's vertical coordinate ``u``
points **down**; the 3D scene is z-up, so a displacement ``u`` is drawn at
``z = z_rest − exaggeration · u`` (the factor is stored in the recording properties and shown
as a label in the scene)::

    P/                                  ViewCoordinates RIGHT_HAND_Z_UP (static)
    P/track/rail_undeformed             LineStrips3D, static: the rail at rest (z = 0)
    P/track/rail                        LineStrips3D: deflected rail, one strip per rail (z = −e·u); with
                                        --colour-by: two-point segments coloured by u, M or Q
    P/track/sleepers                    Boxes3D: static size/colour, centres move (z = −0.30 m − e·u_s); on rigid
                                        supports (k = ∞, u_s ≡ 0) static only, at rest
    P/track/railpads                    LineStrips3D: one zig-zag spring per sleeper, rail → sleeper
    P/track/supports                    LineStrips3D: one zig-zag spring per sleeper, sleeper → ground (static
                                        on rigid supports)
    P/track/ground                      Boxes3D, static
    P/track/exaggeration                Points3D, static: a label "vertical displacements × e"
    P/track/joint/{bar,bolts,label}     jointed track only: joint bar, bolts (see trackviz.joint)
    P/wheels/<i>/body                   Cylinders3D (static) moved by Transform3D (z = R − e·u_wheel)
    P/wheels/<i>/contact_point          Points3D on the deflected rail under wheel i, in front of the wheel
    P/series/contact_force              Scalars [kN], one series per wheel
    P/series/wheel_u                    Scalars [mm], wheel displacement as −u (up +: a wheel pushed down is drawn down)
    P/series/rail_u_under_wheel         Scalars [mm], rail deflection under each wheel as −u (up +)
    P/series/compression                Scalars [µm], Hertz compression δ per wheel (1 row in k, see below)
    P/series/sleeper_u                  Scalars [mm], one series per sleeper, as −u (up +) (1 row in k)
    P/series/pad_force                  Scalars [kN], railpad force per sleeper (compression positive; compare
                                        and study: 1 row in k)
    P/series/support_force              Scalars [kN], support force per sleeper (1 row in k)
    P/series/static_load                Scalars [kN]: the static wheel load W (m g + P, or its vehicle share), 0 kN
    P/series/peak                       Scalars [kN] drawn as points: the largest contact force per wheel
    P/series/at_rest                    Scalars [mm]: 0 mm, the rail and wheel at rest (the displacement plots'
                                        reference line: their y range reaches 0, so it has several ticks)
    P/wheels/<i>/force                  Arrows3D: the contact force, pointing down onto the rail, length
                                        ARROW_M_PER_KN per kN, in front of the wheel (y = FRONT_Y)
    P/bars/{pad_force,support_force}    BarChart [kN] against sleeper x [m]: the forces at the current time
    P/wheels/0/body/colour_key          (--colour-by only) LineStrips3D + labels above the wheel: the rail's
                                        colour scale, its unit and what the signs mean
    P/profile/rail_u                    LineStrips2D: rail deflection along x: (x [m], u [mm] · s), y down,
                                        s = profile_m_per_mm(scenario) (stored as a property)
    P/profile/sleepers                  Points2D, static: sleeper positions on the profile
    P/profile/wheels                    Points2D: wheel positions on the profile
    P/events                            TextLog: wheel passes sleeper j, contact lost / re-established,
                                        run start and end; jointed: wheel crosses the gap, two-point contact
    /runs/<label>/diff/contact_force    (compare only) Scalars [kN]: this run minus the finest run

The jointed track (:mod:`trackviz.joint`) adds ``P/track/joint/bar``, ``P/track/joint/bolts`` and
``P/series/contact_by_rail`` (per wheel: upper, lower rail; it sorts before ``contact_force`` because
rerun 0.41 draws a plot's series in entity-path order, so the total is drawn on top) without changing the paths above;
its two rails are two strips of ``P/track/rail`` (and of the profile).

Timelines: ``step`` (sequence), ``sim_time`` (duration), ``wheel_x_mm`` (sequence: x of wheel 0 in
mm, so a user can scrub by where the wheel is, and runs at different speeds line up; the default
timeline of ``trackviz compare`` and the study). Scalars are logged at every recorded step; the 3D
geometry and the profile every ``geometry_every``-th recorded step (k), and so are the series that no view
of the recording's layout shows (:data:`trackviz.recorder.SPARSE_SERIES`; their names say "1 row in k").
A run's railpad forces (one series per sleeper) are each block of k rows' largest and smallest value, two
rows a block (:data:`trackviz.recorder.ENVELOPE_SERIES`; their names say "max and min of each k rows").
A quantity that does not exist at a step is logged as NaN and drawn as a gap: the rail under a wheel
without a normal contact (over a joint gap), the force on a rail the wheel does not touch. Every series is styled with
min/max aggregation (:data:`AGGREGATION`) and its unit in its name.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from solver.units import MM_PER_M

from . import palette as C

# --- fixed scene geometry [m] (for drawing only; the model has no heights) -----------------------
RAIL_RADIUS = 0.035
PAD_TOP = -0.06  #: rail foot below the rail's line
SLEEPER_Z = -0.30  #: sleeper centre at rest
SLEEPER_HALF = (0.11, 0.5, 0.09)  #: half sizes x, y, z
GROUND_Z = -0.60
WHEEL_RADIUS = 0.43
WHEEL_WIDTH = 0.14
SPRING_COILS = 3
SPRING_AMPLITUDE = 0.035

# --- colours (one per quantity, trackviz.palette) ------------------------------------------------------
GREY = C.UNDEFORMED
RAIL = C.RAIL
SLEEPER = C.SLEEPER
PAD = C.PAD
SUPPORT = C.SUPPORT
GROUND = C.GROUND
WHEEL = C.WHEEL
CONTACT = C.CONTACT_POINT
#: one colour per run in a comparison
PALETTE = C.RUNS
#: the contact point and force arrow sit in front of the wheel (towards the default camera), not inside it
FRONT_Y = -(0.14 / 2 + 0.03)
ARROW_M_PER_KN = 0.01  #: length of the 3D contact-force arrow per kN of force


def profile_m_per_mm(track_length: float) -> float:
    """Vertical scale of the 2D profile: 1 mm of deflection is drawn as this many metres.

    A 1-2-5 number near L/8, so a 1 mm dip fills a quarter of a view as wide as the track.
    """
    target = max(track_length, 1e-3) / 8
    exp = 10.0 ** np.floor(np.log10(target))
    return float(min((m * exp for m in (1, 2, 5, 10)), key=lambda v: abs(np.log(v / target))))


def palette(i: int) -> tuple[int, int, int]:
    """The i-th run's colour (:func:`trackviz.palette.run_colour`)."""
    return C.run_colour(i)


@dataclass(frozen=True)
class Paths:
    """Entity paths of one run, under ``prefix`` ("" or "/runs/<label>")."""

    prefix: str = ""

    def __post_init__(self) -> None:
        if self.prefix and (not self.prefix.startswith("/") or self.prefix.endswith("/")):
            raise ValueError(f"prefix must be '' or '/a/b' (no trailing slash), got {self.prefix!r}")

    def _p(self, rel: str) -> str:
        return f"{self.prefix}/{rel}"

    @property
    def root(self) -> str:
        return self.prefix or "/"

    @property
    def track(self) -> str:
        return self._p("track")

    @property
    def rail_undeformed(self) -> str:
        return self._p("track/rail_undeformed")

    @property
    def rail(self) -> str:
        return self._p("track/rail")

    @property
    def sleepers(self) -> str:
        return self._p("track/sleepers")

    @property
    def railpads(self) -> str:
        return self._p("track/railpads")

    @property
    def supports(self) -> str:
        return self._p("track/supports")

    @property
    def ground(self) -> str:
        return self._p("track/ground")

    @property
    def exaggeration_label(self) -> str:
        return self._p("track/exaggeration")

    @property
    def wheels(self) -> str:
        return self._p("wheels")

    def wheel_body(self, i: int) -> str:
        return self._p(f"wheels/{i}/body")

    def contact_point(self, i: int) -> str:
        return self._p(f"wheels/{i}/contact_point")

    def camera_frame(self, i: int) -> str:
        """Two invisible points around wheel i (a child of its body, so they move with it) that a camera
        following the wheel frames."""
        return self._p(f"wheels/{i}/body/camera_frame")

    def force_arrow(self, i: int) -> str:
        return self._p(f"wheels/{i}/force")

    @property
    def bars_root(self) -> str:
        return self._p("bars")

    def bars(self, name: str) -> str:
        """``name``: ``pad_force`` or ``support_force`` at the current time, one bar per sleeper."""
        return self._p(f"bars/{name}")

    @property
    def static_load(self) -> str:
        return self._p("series/static_load")

    @property
    def peak(self) -> str:
        return self._p("series/peak")

    @property
    def at_rest(self) -> str:
        """The 0 mm reference line of the displacement plots."""
        return self._p("series/at_rest")

    def series(self, name: str) -> str:
        """``name`` is one of :data:`SERIES`."""
        return self._p(f"series/{name}")

    @property
    def profile(self) -> str:
        return self._p("profile")

    @property
    def profile_rail(self) -> str:
        return self._p("profile/rail_u")

    @property
    def profile_sleepers(self) -> str:
        return self._p("profile/sleepers")

    @property
    def profile_wheels(self) -> str:
        return self._p("profile/wheels")

    @property
    def events(self) -> str:
        return self._p("events")

    @property
    def diff_contact_force(self) -> str:
        return self._p("diff/contact_force")


#: time series logged per run: name -> (Result field, scale from SI, unit, "wheel" or "sleeper", legend label).
#: Displacements are plotted as −u (up +): the solver's u points down, a plot's y axis up (rerun 0.41 cannot turn
#: it over), so a rail pushed down is drawn downward, as in the 3D scene and the profile
SERIES: dict[str, tuple[str, float, str, str, str]] = {
    "contact_force": ("contact_force", 1e-3, "kN", "wheel", "contact force"),
    "wheel_u": ("wheel_u", -MM_PER_M, "mm", "wheel", "wheel −u (up +)"),
    "rail_u_under_wheel": ("rail_u_under_wheel", -MM_PER_M, "mm", "wheel", "rail −u under the wheel (up +)"),
    "compression": ("compression", 1e6, "µm", "wheel", "compression δ"),
    "sleeper_u": ("sleeper_u", -MM_PER_M, "mm", "sleeper", "sleeper −u (up +)"),
    "pad_force": ("pad_force", 1e-3, "kN", "sleeper", "railpad"),
    "support_force": ("support_force", 1e-3, "kN", "sleeper", "support"),
}
#: the colour of each series' quantity (trackviz.palette)
SERIES_COLOUR: dict[str, tuple[int, int, int]] = {
    "contact_force": C.CONTACT_FORCE,
    "wheel_u": C.WHEEL,
    "rail_u_under_wheel": C.RAIL,
    "compression": C.COMPRESSION,
    "sleeper_u": C.SLEEPER,
    "pad_force": C.PAD,
    "support_force": C.SUPPORT,
}
#: how the viewer thins a series when many steps share a pixel: keep both the minimum and the maximum,
#: so that a peak a few steps wide survives any zoom level (the default, averaging, halves it)
AGGREGATION = "minmax"

TIMELINES = ("step", "sim_time", "wheel_x_mm")
