"""Wheel–rail contact laws, their step forces and the rail-edge geometry (docs/model.md §7–8).

Every function here is a compiled scalar function (numba ``@njit``): the step kernel calls
them, and Python code (the start states, the energy, the tests) calls the same functions.

A law is ``(kind, c, alpha)``:

* ``LINEAR``: P = c δ, bilateral (the paper's verification spring; ``alpha`` unused);
* ``POWER``: P = c max(δ, 0)^α — Hertz is α = 3/2 with c = k_c; the modified Hertz law of a
  rail joint has c = κ k_c δ_ref^{3/2 - α}.

A law gives the endpoint force P(δ), its energy Φ(δ) and two difference quotients between the
compressions a = δ_M and b = δ_{M-1} of a step,

    D_Φ = (Φ(a) - Φ(b)) / (a - b)   (the step-average force of Eq. (13) for δ linear in τ)
    D_P = (P(a) - P(b)) / (a - b),

each with its a-derivative, written so that nothing cancels as a -> b and exact through loss
and re-establishment of contact inside a step.

With the moving hat the spring sits in series with the hat's shear compliance C: the total
compression is d = g(δ) + C P(δ), with energy Ψ = Φ(δ) + C P(δ)²/2, and g the edge geometry
(g(δ) = δ away from a rail edge). The step force is the discrete gradient of Ψ in d,

    P̄ = (D_Φ + C (P_a + P_b) D_P / 2) / (D_g + C D_P),

which conserves the discrete energy exactly when the wheels stand still.
"""

from __future__ import annotations

import math

from ..jit import compiled

LINEAR, POWER = 0, 1
#: law kinds by scenario name (``Contact.law``)
LAW_KINDS = {"linear": LINEAR, "hertz": POWER}


# ---------------------------------------------------------------- the laws
@compiled
def force(kind, c, alpha, d):
    """P(δ)."""
    if kind == LINEAR:
        return c * d
    if alpha == 1.5:  # Hertz: one square root instead of a power (several times cheaper)
        dp = max(d, 0.0)
        return c * dp * math.sqrt(dp)
    return c * max(d, 0.0) ** alpha


@compiled
def force_slope(kind, c, alpha, d):
    """P'(δ)."""
    if kind == LINEAR:
        return c
    if d <= 0.0:
        return 0.0
    if alpha == 1.5:
        return 1.5 * c * math.sqrt(d)
    return c * alpha * d ** (alpha - 1.0)


@compiled
def energy(kind, c, alpha, d):
    """Φ(δ) = ∫ P dδ."""
    if kind == LINEAR:
        return 0.5 * c * d * d
    return c * max(d, 0.0) ** (alpha + 1.0) / (alpha + 1.0)


@compiled
def inverse_force(kind, c, alpha, p):
    """δ with P(δ) = p (p >= 0 for a power law)."""
    if kind == LINEAR:
        return p / c
    return (max(p, 0.0) / c) ** (1.0 / alpha)


@compiled
def power_quotient(a, b, p):
    """(a^p - b^p)/(a - b) for x^p := 0 at x <= 0, and its a-derivative.

    Written as b^(p-1) expm1(p L)/expm1(L), L = ln(a/b), which does not cancel as a -> b; the
    derivative uses its second-order limit there.
    """
    ap, bp = max(a, 0.0), max(b, 0.0)
    hi, lo = max(ap, bp), min(ap, bp)
    if lo > 0.0:
        big_l = math.log(hi / lo)
        ratio = p if big_l <= 1e-12 else math.expm1(p * big_l) / math.expm1(big_l)
        diff = a - b
        if abs(diff) <= 1e-6 * hi:
            dq = 0.5 * p * (p - 1.0) * ap ** (p - 2.0)
        else:
            dq = (p * ap ** (p - 1.0) * diff - (ap**p - bp**p)) / (diff * diff)
        return lo ** (p - 1.0) * ratio, dq
    if hi > 0.0:  # only one of a, b in contact
        diff = a - b
        if ap > 0.0:
            return ap**p / diff, (p * ap ** (p - 1.0) * diff - ap**p) / (diff * diff)
        return -(bp**p) / diff, bp**p / (diff * diff)
    return 0.0, 0.0


@compiled
def hertz_quotients(k, a, b):
    """D_Φ, ∂D_Φ/∂a, D_P, ∂D_P/∂a of P = k δ^{3/2}, in s = √a, t = √b (no cancellation)."""
    if a > 0.0 and b > 0.0:
        s, t = math.sqrt(a), math.sqrt(b)
        st = s + t
        s2, t2 = s * s, t * t
        return (0.4 * k * (s2 * s2 + s2 * s * t + s2 * t2 + s * t2 * t + t2 * t2) / st,
                0.2 * k * (3 * s2 * s + 6 * s2 * t + 4 * s * t2 + 2 * t2 * t) / (st * st),
                k * (s2 + s * t + t2) / st,
                k * (s + 2 * t) / (2 * st * st))
    if a > 0.0:  # contact established inside the step
        ra, den = math.sqrt(a), a - b
        return (0.4 * k * a * a * ra / den, 0.4 * k * a * ra * (1.5 * a - 2.5 * b) / (den * den),
                k * a * ra / den, k * ra * (0.5 * a - 1.5 * b) / (den * den))
    if b > 0.0:  # contact lost inside the step
        rb, den = math.sqrt(b), b - a
        return (0.4 * k * b * b * rb / den, 0.4 * k * b * b * rb / (den * den),
                k * b * rb / den, k * b * rb / (den * den))
    return 0.0, 0.0, 0.0, 0.0


@compiled
def quotients(kind, c, alpha, a, b):
    """D_Φ, ∂D_Φ/∂a, D_P, ∂D_P/∂a of the law between a = δ_M and b = δ_{M-1}."""
    if kind == LINEAR:
        return 0.5 * c * (a + b), 0.5 * c, c, 0.0
    if alpha == 1.5:
        return hertz_quotients(c, a, b)
    q1, dq1 = power_quotient(a, b, alpha + 1.0)
    q0, dq0 = power_quotient(a, b, alpha)
    k = c / (alpha + 1.0)
    return k * q1, k * dq1, c * q0, c * dq0


# ---------------------------------------------------------------- the rail-edge geometry
@compiled
def edge_kinematic(radius, dx2, d):
    """s = g(δ) = R - √((R - δ)² - dx²) for a wheel of radius R whose centre is dx from a rail
    edge (s: wheel minus edge displacement, both down; dx = 0 gives g(δ) = δ), and g'(δ)."""
    if dx2 == 0.0:
        return d, 1.0
    r = radius - d
    root = math.sqrt(r * r - dx2)
    return d + dx2 / (r + root), r / root


@compiled
def edge_compression(radius, dx2, s):
    """δ = g⁻¹(s) = s - dx² / ((R - s) + √(dx² + (R - s)²))."""
    if dx2 == 0.0:
        return s
    r = radius - s
    return s - dx2 / (r + math.sqrt(dx2 + r * r))


@compiled
def edge_quotient(radius, dx2, a, b):
    """(g(a) - g(b))/(a - b) and its a-derivative, in a form that does not cancel."""
    if dx2 == 0.0:
        return 1.0, 0.0
    ra = math.sqrt((radius - a) ** 2 - dx2)
    rb = math.sqrt((radius - b) ** 2 - dx2)
    da, db = (radius - a) + ra, (radius - b) + rb
    q = 1.0 + dx2 * (1.0 + (2 * radius - a - b) / (ra + rb)) / (da * db)
    dq = (-1.0 + (radius - a) / ra * (2 * radius - a - b) / (ra + rb)) / (ra + rb)
    return q, dq


# ---------------------------------------------------------------- the step force
@compiled
def step_force(kind, c, alpha, a, b, compliance, radius, dx2):
    """P̄, ∂P̄/∂a, h(a) = g(a) + C P(a) and h'(a) of one contact over a step (module docstring)."""
    dphi, ddphi, dp, ddp = quotients(kind, c, alpha, a, b)
    pa = force(kind, c, alpha, a)
    pb = force(kind, c, alpha, b)
    dpa = force_slope(kind, c, alpha, a)
    dgeo, ddgeo = edge_quotient(radius, dx2, a, b)
    geo, dg = edge_kinematic(radius, dx2, a)
    denom = dgeo + compliance * dp
    pbar = (dphi + 0.5 * compliance * (pa + pb) * dp) / denom
    dpbar = (ddphi + 0.5 * compliance * dpa * dp + compliance * ddp * (0.5 * (pa + pb) - pbar)
             - pbar * ddgeo) / denom
    return pbar, dpbar, geo + compliance * pa, dg + compliance * dpa
