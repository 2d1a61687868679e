"""Normal contact of a wheel tread on a rail head near the rail's end, and the modified Hertz law
fitted to it: κ(s), α(s) of docs/model.md §8.

**Geometry.** The rail end face is the plane x = 0; the rail occupies x < 0 (z down into the
rail), the gap lies beyond. The wheel tread is a cylinder of radius R (axis lateral) whose lowest
point is at x_w = −s, with s the wheel centre's distance from the edge, positive over the rail
(as in ``solver/step/channels.py``). The rail head is a cylinder of crown radius R_c along the rail.
With the wheel moved down by d from first touching the crown line, the rigid gap is

    h(x, y) = R − √(R² − (x − x_w)²) + R_c − √(R_c² − y²) − d      (x < 0)

**δ as the stepper measures it** (docs/model.md §8): for s ≥ 0 the normal contact under the
wheel centre, δ = d; for s < 0 the edge contact, δ = R − |v| with |v|² = s² + (R − d)² the
distance from the wheel centre to the edge point, i.e. d = g(δ) of ``contact.edge_kinematic``.
(The stepper, too, puts a wheel whose centre is past the edge in edge contact, whatever the
end's tilt.) At the edge the stepper applies the vertical force
P(δ)/g′(δ) (the normal force's vertical component), so the law's P is the computed vertical
load times g′(δ).

**Contact problem.** Frictionless, elastic, linear: the surface is cut into rectangles of
uniform pressure p_j ≥ 0, the surface displacements at the cell centres are u = D p, and the
contact satisfies gap = h + u ≥ 0, p ≥ 0, p · gap = 0. It is solved by Kalker's active-set
method NORM (J. J. Kalker, *Three-Dimensional Elastic Bodies in Rolling Contact*, Kluwer 1990,
§5.2): solve D p = −h on the cells in contact, drop cells with p < 0, add cells with gap < 0,
repeat. The problem is symmetric in y, so only the cells at y > 0 are unknowns (each stands
for itself and its mirror image).

**Elasticity.** Both bodies are steel-like and linear; dissimilar materials' normal–tangential
coupling is ignored (frictionless, as in Hertz theory). The wheel is a half-space. The
displacement of a half-space under uniform pressure on a rectangle is Love's closed form
(A. E. H. Love, Phil. Trans. R. Soc. A 228 (1929) 377–420; Johnson, *Contact Mechanics* 1985,
eq. 3.25): :func:`love_corner`. The rail near its end is a **quarter space** (top surface
z = 0 and the traction-free end face x = 0). Three models are offered (``correction``):

* ``"none"``: a half-space truncated at the edge (pressure only at x < 0);
* ``"mirror"``: the first step of Hetényi's scheme, the half-space loaded by p and its mirror
  image about x = 0: the end face carries no shear but keeps the normal stress σ_xx;
* ``"hetenyi"`` (default): Hetényi's superposition of two overlapping half-spaces
  (M. Hetényi, "A general solution for the elastic quarter space", J. Appl. Mech. 37 (1970)
  70–76; L. M. Keer, J. C. Lee, T. Mura, "Hetényi's elastic quarter space problem revisited",
  Int. J. Solids Struct. 19 (1983) 497–508). Half-space H1 (surface z = 0) carries p + t and
  its mirror image about x = 0; half-space H2 (surface x = 0) carries a pressure e on the end
  face and its mirror image about z = 0. The images remove the shear on both faces; the normal
  stresses cancel when

      e = σ_A (p + t)       (σ_xx of H1 on the plane x = 0 is cancelled by H2's surface load)
      t = σ_B e             (σ_zz of H2 on the plane z = 0 is cancelled by H1's extra load),

  with σ_A, σ_B the Boussinesq interior stress parallel to a half-space's surface under uniform
  pressure on a rectangle, in closed form (:func:`boussinesq_corner`, derived from Love's
  potential ψ₁ = ∫∫ p ln(ρ + z) dA: σ_xx = (2ν ∂²ψ₁/∂z² − (1 − 2ν) ∂²ψ₁/∂x² − z ∂³ψ₁/∂x²∂z)/2π).
  Hetényi iterates t ← σ_B σ_A (p + t); here the discrete equations are solved directly,
  t = σ_B (I − σ_A σ_B)⁻¹ σ_A p (the converged series, on the end face's unknowns). H2's
  load gives no vertical displacement on z = 0 (it is antisymmetric in z there), so the top
  surface moves by H1's displacement of p + t and its image.

The corrections t and e live on finite, geometrically graded grids around the loaded region
(``GridSpec.reach``); :func:`edge_force` gives the same contact with each model, and the tests
show the effect (``tests/test_rail_end_contact.py``). The grids are graded and the correction is
not a convolution in x, so the influence matrices are dense (a few thousand cells at most) and
no FFT is used; the correction's solve is on the end face's cells only.

**Scale separation.** At scales beyond the rail's section the rail end is the Timoshenko beam's
free end, which the track model already has. The correction's vertical displacement is therefore
counted relative to the rail at ``EdgeGeometry.reference_depth`` H below the point where the
stepper takes the rail's deflection (x = −s for s >= 0, the edge for s < 0;
:func:`reference_displacement`, closed forms of Boussinesq's interior displacement). The
half-space part keeps the usual reference at infinity, so far from the edge the law is exactly
Hertz's with k_c. Counted from infinity (H = ∞) the quarter space's 1/r far field makes κ approach
1 only as 1 − O(a/s).

**The law.** For each s, P is computed at approaches δ/δ_ref ∈ ``FIT_RANGE`` (log-spaced) and
P = κ W (δ/δ_ref)^α, i.e. P = κ k_c δ_ref^{3/2} (δ/δ_ref)^α with δ_ref = (W/k_c)^{2/3}, is
fitted in log–log least squares (:func:`fit_law`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import scipy.linalg as sla

from ..model.hertz import Materials, hertz_constant
from ..model.static_load import TABLE2_WHEEL_LOAD, contact_compression
from ..step.contact import edge_kinematic
from ..units import mm, to_mm
from ..validation import check_choice, check_int, check_positive, check_range
from .half_space import (
    Grid,
    corner_sum,
    depth_displacement_corner,
    face_stress,
    surface_influence,
    tangential_displacement_corner,
)

CORRECTIONS = ("hetenyi", "mirror", "none")
#: the fit's approaches, δ/δ_ref: from a light touch (P ≈ W/8 in Hertz contact) to the impact
#: peaks of the study (P ≈ 2.8 W in Hertz contact)
FIT_RANGE = (0.25, 2.0)
#: the table's wheel positions s [mm] (negative: the wheel centre over the gap)
TABLE_S_MM = (-45, -40, -35, -30, -25, -20, -16, -13, -10, -8, -6, -5, -4, -3, -2, -1,
              0, 1, 2, 3, 4, 5, 6, 8, 10, 12, 15, 20, 25, 30, 40, 60, 80)


@dataclass(frozen=True)
class EdgeGeometry:
    """Wheel tread radius R and rail crown radius R_c [m], the materials, and the depth H [m] below
    the running surface from which the rail end's extra compliance is counted (about the rail's
    neutral axis: JIS 50 kg N is 153 mm high; ``math.inf``: from infinity)."""

    wheel_radius: float = 0.43
    crown_radius: float = 0.30
    materials: Materials = field(default_factory=Materials)
    reference_depth: float = 0.08

    def __post_init__(self) -> None:
        check_range("wheel_radius", self.wheel_radius, low=0.05, high=5.0)
        check_range("crown_radius", self.crown_radius, low=0.02, high=10.0)
        check_range("reference_depth", self.reference_depth, low=0.005, allow_inf=True)
        self.materials.check()

    @property
    def hertz_constant(self) -> float:
        return hertz_constant(self.wheel_radius, self.crown_radius, self.materials)


@dataclass(frozen=True)
class GridSpec:
    """The surface grid: ``cells_x`` × ``cells_y`` uniform cells over the region the wheel can
    touch (along the rail × half the width), ``edge_levels`` halvings of the cell next to the
    rail end, and cells growing by ``growth`` out to ``reach`` × that region's size beyond it
    (where the quarter-space corrections t, e act)."""

    cells_x: int = 40
    cells_y: int = 16
    edge_levels: int = 2
    growth: float = 1.3
    reach: float = 4.0
    correction: str = "hetenyi"

    def __post_init__(self) -> None:
        check_int("cells_x", self.cells_x, low=4, high=400)
        check_int("cells_y", self.cells_y, low=2, high=200)
        check_int("edge_levels", self.edge_levels, low=0, high=8)
        check_range("growth", self.growth, low=1.0, high=3.0, low_open=True)
        check_range("reach", self.reach, low=0.0, high=50.0)
        check_choice("correction", self.correction, CORRECTIONS)


# ---------------------------------------------------------------- the grid
def _graded(start: float, first: float, growth: float, length: float) -> np.ndarray:
    """Offsets from ``start`` of cells growing by ``growth`` from size ``first`` until ``length``."""
    out, size, pos = [], first, 0.0
    while pos < length - 1e-15:
        size *= growth
        pos += size
        out.append(pos)
    return start + np.array(out)


def wheel_height(geometry: EdgeGeometry, s: float, x: np.ndarray) -> np.ndarray:
    """Height of the wheel tread above its lowest point at x (wheel centre at x = −s)."""
    r = geometry.wheel_radius
    dx = np.minimum(np.abs(x + s), r)
    return dx * dx / (r + np.sqrt(r * r - dx * dx))


def crown_drop(geometry: EdgeGeometry, y: np.ndarray) -> np.ndarray:
    """How far the crown falls below its top at y."""
    rc = geometry.crown_radius
    ay = np.minimum(np.abs(y), rc)
    return ay * ay / (rc + np.sqrt(rc * rc - ay * ay))


def cell_grid(geometry: EdgeGeometry, s: float, d: float, spec: GridSpec) -> Grid:
    """The grid for a wheel at s pressed down by d: the candidates are the cells where the rigid
    bodies overlap, with 10 % of the deepest overlap as margin (module docstring)."""
    r, rc = geometry.wheel_radius, geometry.crown_radius
    deepest = d - float(wheel_height(geometry, s, np.array(0.0))) if s < 0 else d
    if deepest <= 0:
        raise ValueError(f"s={to_mm(s):g} mm: the wheel does not reach the rail at d = {d:g} m")
    reach_x, reach_y = d + 0.1 * deepest, 1.1 * deepest
    half_x = math.sqrt(2 * r * reach_x - reach_x**2)
    half_y = math.sqrt(2 * rc * reach_y - reach_y**2)
    lo, hi = -s - half_x, min(-s + half_x, 0.0)
    h = (hi - lo) / spec.cells_x
    x = list(np.linspace(lo, hi, spec.cells_x + 1))
    if hi < 0.0:  # on to the edge: uniform cells, or growing ones if the edge is far
        n = math.ceil(-hi / h - 1e-9)
        far = _graded(0.0, h / spec.growth, spec.growth, -hi) if -hi > hi - lo else np.linspace(0.0, -hi, n + 1)[1:]
        x += list(hi - hi * far / far[-1])
    if spec.edge_levels:  # halve the cell at the rail end (the pressure peaks there)
        last = x[-1] - x[-2]
        x = x[:-1] + [-(last / 2**k) for k in range(1, spec.edge_levels + 1)] + [0.0]
    size = spec.reach * max(hi - lo, half_y)
    x = np.concatenate([lo - _graded(0.0, h, spec.growth, size)[::-1], x])  # graded away from the edge
    hy = half_y / spec.cells_y
    y = np.concatenate([np.linspace(0.0, half_y, spec.cells_y + 1), _graded(half_y, hy, spec.growth, size)])
    dx_edge = x[-1] - x[-2]
    z = np.concatenate([[0.0, dx_edge], _graded(dx_edge, dx_edge, spec.growth, size + half_y)])
    xc, yc = 0.5 * (x[1:] + x[:-1]), 0.5 * (y[1:] + y[:-1])
    gap0 = wheel_height(geometry, s, xc)[:, None] + crown_drop(geometry, yc)[None, :]
    inside = (xc >= lo)[:, None] & (yc <= half_y)[None, :]
    return Grid(x, y, z, inside & (gap0 < d + 0.1 * deepest))


def compliance(grid: Grid, geometry: EdgeGeometry, correction: str, s: float) -> tuple[np.ndarray, np.ndarray]:
    """The candidate cells (flat indices) and D: the approach of wheel and rail surfaces at the
    candidates per unit pressure on each [m/Pa], with the rail end modelled by ``correction``.

    The correction's displacement is counted relative to the rail at ``geometry.reference_depth``
    below the point where the stepper takes the rail's deflection (x = −s for s >= 0, the edge
    for s < 0): :func:`reference_displacement`."""
    check_choice("correction", correction, CORRECTIONS)
    m = geometry.materials
    c = np.flatnonzero(grid.candidate.ravel())
    g = surface_influence(grid, c, mirror_x=False)
    wheel = (1 - m.wheel_nu**2) / (math.pi * m.wheel_E) * g[:, c]
    rail_factor = (1 - m.rail_nu**2) / (math.pi * m.rail_E)
    if correction == "none":
        return c, wheel + rail_factor * g[:, c]
    image = surface_influence(grid, c, mirror_x=True)
    if correction == "mirror":
        t = e = None
        extra = image[:, c]
    else:
        sig_a, sig_b = end_face_operators(grid, m.rail_nu)
        e = sla.solve(np.eye(sig_a.shape[0]) - sig_a @ sig_b, sig_a[:, c])  # e = (I − σ_A σ_B)⁻¹ σ_A p
        t = sig_b @ e  # t = σ_B e
        extra = image[:, c] + (g + image) @ t
    ref = reference_displacement(grid, geometry, s, c, t, e)
    return c, wheel + rail_factor * (g[:, c] + extra) - ref[None, :]


def end_face_operators(grid: Grid, nu: float) -> tuple[np.ndarray, np.ndarray]:
    """σ_A (end face ← top face) and σ_B (top face ← end face) of Hetényi's scheme, flattened
    (end cells z-major, top cells x-major; y minor)."""
    nx, ny = grid.xc.size, grid.yc.size
    zc = 0.5 * (grid.z[1:] + grid.z[:-1])
    sig_a = face_stress((-grid.x[::-1], grid.y), grid.y, (zc, grid.yc), nu)
    sig_a = sig_a.reshape(zc.size * ny, nx, ny)[:, ::-1, :].reshape(zc.size * ny, nx * ny)  # x ascending
    sig_b = face_stress((grid.z, grid.y), grid.y, (-grid.xc, grid.yc), nu)
    return sig_a, sig_b


def reference_displacement(grid: Grid, geometry: EdgeGeometry, s: float, cand: np.ndarray,
                           t: np.ndarray | None, e: np.ndarray | None) -> np.ndarray:
    """The rail end correction's vertical displacement at the reference point (x = −s or the
    edge, y = 0, depth H) per unit pressure on each candidate cell [m/Pa]; 0 for H = ∞.

    The correction is the image of p in H1, the loads t (and their images) in H1, and e (and its
    image in z = 0) in H2 (module docstring). At scales beyond H the rail end is the Timoshenko
    beam's free end, which the track model already has."""
    depth = geometry.reference_depth
    if math.isinf(depth):
        return np.zeros(cand.size)
    nu = geometry.materials.rail_nu
    shear = geometry.materials.rail_E / (2 * (1 + nu))
    x_ref = min(-s, 0.0)
    x, y = grid.x[:, None], grid.y[None, :]

    def h1(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:  # top cells (x from lo to hi) and their y images
        return (corner_sum(depth_displacement_corner, x_ref - lo, x_ref - hi, -y[:, :-1], -y[:, 1:], depth, nu)
                + corner_sum(depth_displacement_corner, x_ref - lo, x_ref - hi, y[:, 1:], y[:, :-1], depth, nu))

    direct = h1(x[:-1], x[1:]).ravel()
    image = h1(-x[1:], -x[:-1]).ravel()
    out = image[cand].copy()
    if t is not None:
        z = grid.z[:, None]
        d = -x_ref

        def h2(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
            return (corner_sum(tangential_displacement_corner, depth - lo, depth - hi, -y[:, :-1], -y[:, 1:], d, nu)
                    + corner_sum(tangential_displacement_corner, depth - lo, depth - hi, y[:, 1:], y[:, :-1], d, nu))

        end = (h2(z[:-1], z[1:]) + h2(-z[1:], -z[:-1])).ravel()
        out += (direct + image) @ t + end @ e
    return out / (4 * math.pi * shear)


# ---------------------------------------------------------------- the contact solve
class Patch(NamedTuple):
    """One solved contact: vertical load [N], approach d [m], the stepper's δ [m], the pressure
    [Pa] on the grid's cells (y ≥ 0 half; NaN outside the candidates) and the grid."""

    load: float
    approach: float
    delta: float
    pressure: np.ndarray
    grid: Grid


def norm_solve(d_mat: np.ndarray, gap0: np.ndarray, active: np.ndarray | None = None,
               max_iter: int = 200) -> np.ndarray:
    """Kalker's NORM: p ≥ 0 with gap0 + D p ≥ 0 and p·(gap0 + D p) = 0 (module docstring)."""
    n = gap0.size
    act = (gap0 < 0) if active is None else active.copy()
    tol = 1e-9 * max(float(np.max(np.abs(gap0))), 1e-12)
    for _ in range(max_iter):
        p = np.zeros(n)
        if act.any():
            p[act] = np.linalg.solve(d_mat[np.ix_(act, act)], -gap0[act])
        neg = act & (p < 0)
        if neg.any():
            act &= ~neg
            continue
        gap = gap0 + d_mat @ p
        pen = ~act & (gap < -tol)
        if not pen.any():
            return np.maximum(p, 0.0)
        act |= pen
    raise RuntimeError("rail_end_contact.norm_solve: the active set did not settle")


def approach_of(geometry: EdgeGeometry, s: float, delta: float) -> float:
    """The wheel's descent d below first touching the crown line, for the stepper's δ at s."""
    if s >= 0:
        return delta
    return edge_kinematic(geometry.wheel_radius, s * s, delta)[0]


def vertical_to_law(geometry: EdgeGeometry, s: float, delta: float) -> float:
    """g′(δ): the law's P over the vertical force the stepper applies (1 for s ≥ 0)."""
    if s >= 0:
        return 1.0
    return edge_kinematic(geometry.wheel_radius, s * s, delta)[1]


def edge_force(geometry: EdgeGeometry, s: float, deltas: Sequence[float], spec: GridSpec = GridSpec()) -> list[Patch]:
    """The contact of a wheel at s [m] for each δ of ``deltas`` [m], with the rail end modelled by
    ``spec.correction``. Each δ gets its own grid over the region the wheel touches, so every
    patch is resolved alike."""
    out = []
    for delta in deltas:
        dz = approach_of(geometry, s, check_positive("delta", delta))
        grid = cell_grid(geometry, s, dz, spec)
        c, d_mat = compliance(grid, geometry, spec.correction, s)
        gap = (wheel_height(geometry, s, grid.xc)[:, None] + crown_drop(geometry, grid.yc)[None, :]).ravel()[c]
        p = norm_solve(d_mat, gap - dz)
        field_ = np.full(grid.xc.size * grid.yc.size, np.nan)
        field_[c] = p
        load = 2.0 * float(p @ grid.area.ravel()[c])
        out.append(Patch(load, dz, delta, field_.reshape(grid.xc.size, grid.yc.size), grid))
    return out


# ---------------------------------------------------------------- the law
class LawFit(NamedTuple):
    """κ, α of P = κ W (δ/δ_ref)^α at one s, and the fit's largest relative error in P."""

    s: float
    kappa: float
    alpha: float
    max_error: float


def fit_law(s: float, delta: np.ndarray, load: np.ndarray, wheel_load: float, delta_ref: float) -> LawFit:
    """Log–log least squares of P = κ W (δ/δ_ref)^α (module docstring)."""
    xl, yl = np.log(np.asarray(delta) / delta_ref), np.log(np.asarray(load) / wheel_load)
    alpha, ln_k = np.polyfit(xl, yl, 1)
    err = np.exp(yl - (ln_k + alpha * xl)) - 1.0
    return LawFit(s, float(math.exp(ln_k)), float(alpha), float(np.max(np.abs(err))))


class EdgeTable(NamedTuple):
    """The computed table: one :class:`LawFit` per s, the sampled P(δ; s) and how it was made."""

    fits: list[LawFit]
    deltas: np.ndarray  #: (n_s, n_δ) the stepper's δ [m]
    loads: np.ndarray  #: (n_s, n_δ) the law's P [N] (vertical load × g′(δ) at the edge)
    vertical_loads: np.ndarray  #: (n_s, n_δ) the contact solver's vertical load [N]
    patches: list[Patch]  #: the contact at δ_ref for each s
    geometry: EdgeGeometry
    spec: GridSpec
    wheel_load: float
    k_c: float

    @property
    def delta_ref(self) -> float:
        return contact_compression("hertz", self.k_c, self.wheel_load)


def compute_table(
    geometry: EdgeGeometry = EdgeGeometry(),
    s_mm: Sequence[float] = TABLE_S_MM,
    spec: GridSpec = GridSpec(),
    wheel_load: float = TABLE2_WHEEL_LOAD,
    k_c: float | None = None,
    n_delta: int = 7,
    on_row: Callable[[LawFit], object] | None = None,
) -> EdgeTable:
    """κ(s), α(s) for the wheel positions ``s_mm`` [mm], fitted over δ/δ_ref ∈ FIT_RANGE at
    ``n_delta`` log-spaced approaches; δ_ref = (W/k_c)^{2/3} with k_c the geometry's Hertz
    constant unless given (the default W is the Table 2 wheel, m_b g + P_b)."""
    check_positive("wheel_load", wheel_load)
    k_c = geometry.hertz_constant if k_c is None else check_positive("k_c", k_c)
    check_int("n_delta", n_delta, low=3, high=50)
    d_ref = contact_compression("hertz", k_c, wheel_load)
    ratios = np.geomspace(*FIT_RANGE, n_delta)
    if not np.any(np.isclose(ratios, 1.0)):
        ratios = np.sort(np.append(ratios, 1.0))
    fits, ds, ps, vs, patches = [], [], [], [], []
    for s in s_mm:
        check_range("s_mm", s, low=-100.0, high=100.0)
        sm = mm(s)
        res = edge_force(geometry, sm, list(ratios * d_ref), spec)
        delta = np.array([r.delta for r in res])
        vertical = np.array([r.load for r in res])
        load = vertical * np.array([vertical_to_law(geometry, sm, d) for d in delta])
        fits.append(fit_law(sm, delta, load, wheel_load, d_ref))
        ds.append(delta)
        ps.append(load)
        vs.append(vertical)
        patches.append(res[int(np.argmin(np.abs(ratios - 1.0)))])
        if on_row is not None:
            on_row(fits[-1])
    return EdgeTable(fits, np.array(ds), np.array(ps), np.array(vs), patches, geometry, spec, wheel_load, k_c)


def table_csv(table: EdgeTable) -> str:
    """The table as ``EdgeContactTable.from_csv`` reads it, with a header saying how it was made."""
    g, sp, m = table.geometry, table.spec, table.geometry.materials
    lines = [
        "# kappa(s), alpha(s) of P = kappa k_c d_ref^1.5 (d/d_ref)^alpha, computed by "
        "solver/analysis/rail_end_contact.py",
        f"# wheel tread R = {g.wheel_radius:g} m (cylinder), rail crown R_c = {g.crown_radius:g} m; "
        f"wheel E = {m.wheel_E:g} Pa, nu = {m.wheel_nu:g}; rail E = {m.rail_E:g} Pa, nu = {m.rail_nu:g}",
        f"# W = {table.wheel_load:.6g} N, k_c = {table.k_c:.6g} N/m^1.5 (Hertz), d_ref = (W/k_c)^(2/3) = "
        f"{table.delta_ref * 1e6:.4g} um",
        f"# frictionless normal contact, Kalker's NORM on a {sp.cells_x} x {sp.cells_y} (half-width) cell grid, "
        f"{sp.edge_levels} halvings at the rail end, graded x{sp.growth:g} out to {sp.reach:g} x the patch region",
        f"# rail end: {sp.correction} (hetenyi: Hetenyi's quarter-space superposition, J. Appl. Mech. 37 (1970) "
        f"70-76); its extra compliance counted from the depth H = {g.reference_depth:g} m below the running surface",
        f"# fit: log-log least squares over d/d_ref in [{FIT_RANGE[0]:g}, {FIT_RANGE[1]:g}]; d as the stepper measures "
        "it (s >= 0: under the wheel centre; s < 0: R - |v| to the edge, P = vertical load x g'(d))",
        "# s = wheel centre's distance from the rail edge [mm]: > 0 over the rail, < 0 over the gap; "
        "max_fit_error: largest |P_fit/P - 1| over the fit range",
        "s_mm,kappa,alpha",
    ]
    lines += [f"{to_mm(f.s):g},{f.kappa:.4f},{f.alpha:.4f}" for f in table.fits]
    lines.insert(-len(table.fits) - 1, "# max_fit_error by s: " + " ".join(
        f"{to_mm(f.s):g}:{f.max_error:.3f}" for f in table.fits))
    return "\n".join(lines) + "\n"
