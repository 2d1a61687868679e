"""Wheel–rail contact laws and their step forces (MODEL.md §7).

A law gives the endpoint force P(δ), its energy Φ(δ) and two difference quotients
between the compressions a = δ_M and b = δ_{M-1} of a step:

    D_Φ = (Φ(a) - Φ(b)) / (a - b)   (the step-average force of Eq. (13) for δ linear in τ)
    D_P = (P(a) - P(b)) / (a - b)

each with its derivative in a. For Hertz the quotients are written in s = √a, t = √b so
that nothing cancels as a -> b, and they stay exact through loss and re-establishment of
contact inside a step.

With the moving hat the Hertz spring sits in series with the hat's shear compliance C
(see ``hat.py``): the total compression is d = δ + C P(δ), with energy
Ψ = Φ(δ) + C P(δ)²/2. The step force is the discrete gradient of Ψ,

    P̄ = (Ψ(d_M) - Ψ(d_{M-1})) / (d_M - d_{M-1}) = (D_Φ + C (P_a + P_b) D_P / 2) / (1 + C D_P),

which conserves the discrete energy exactly when the wheels stand still.
"""

from __future__ import annotations

import math

import numpy as np


class ContactLaw:
    """Vectorised over wheels: every method takes arrays a (new δ) and b (old δ)."""

    def __init__(self, stiffness: float) -> None:
        self.k = float(stiffness)

    def force(self, d: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def force_derivative(self, d: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def energy(self, d: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def inverse_force(self, p: np.ndarray) -> np.ndarray:
        """δ with P(δ) = p (p >= 0 for Hertz)."""
        raise NotImplementedError

    def quotients(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, ...]:
        """D_Φ, ∂D_Φ/∂a, D_P, ∂D_P/∂a."""
        raise NotImplementedError

    def step_force(
        self, a: np.ndarray, b: np.ndarray, compliance: np.ndarray, edge: EdgeGeometry | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """P̄, ∂P̄/∂a, P(a), P'(a) with the series compliance C (module docstring).

        With ``edge`` the kinematic variable is s = g(δ) (``EdgeGeometry``) instead of δ, and
        P̄ = (Ψ(a) - Ψ(b)) / (h(a) - h(b)) with h = g + C P: the vertical step force of a
        contact at a rail edge, still the discrete gradient of the contact energy.
        """
        dphi, ddphi, dp, ddp = self.quotients(a, b)
        pa, pb = self.force(a), self.force(b)
        dpa = self.force_derivative(a)
        c = compliance
        if edge is None:
            dgeo, ddgeo = 1.0, 0.0
        else:
            dgeo, ddgeo = edge.quotient(a, b)
        denom = dgeo + c * dp
        pbar = (dphi + 0.5 * c * (pa + pb) * dp) / denom
        dpbar = (ddphi + 0.5 * c * dpa * dp + c * ddp * (0.5 * (pa + pb) - pbar) - pbar * ddgeo) / denom
        return pbar, dpbar, pa, dpa


class EdgeGeometry:
    """Contact of a wheel (radius R) with a rail edge a horizontal distance dx from its centre.

    The compression is δ = R - |v| with |v|² = dx² + (R - s)², s = u_b - u_E (wheel minus
    edge displacement, both down), i.e. s = g(δ) = R - √((R - δ)² - dx²). dx = 0 gives
    g(δ) = δ, the ordinary contact. ``quotient`` returns (g(a) - g(b))/(a - b) and its
    a-derivative, in a form that does not cancel.
    """

    def __init__(self, radius: np.ndarray, dx: np.ndarray) -> None:
        self.R = np.asarray(radius, dtype=float)
        self.dx2 = np.asarray(dx, dtype=float) ** 2

    def kinematic(self, d: np.ndarray) -> np.ndarray:
        """s = g(δ) = δ + dx² / ((R - δ) + √((R - δ)² - dx²)) (exact for dx = 0)."""
        r = self.R - d
        return d + self.dx2 / (r + np.sqrt(r * r - self.dx2))

    def compression(self, s: np.ndarray) -> np.ndarray:
        """δ = g⁻¹(s) = s - dx² / ((R - s) + √(dx² + (R - s)²))."""
        r = self.R - s
        return s - self.dx2 / (r + np.sqrt(self.dx2 + r * r))

    def derivative(self, d: np.ndarray) -> np.ndarray:
        r = self.R - d
        return r / np.sqrt(r * r - self.dx2)

    def quotient(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(g(a) - g(b))/(a - b) = 1 + dx² (1 + (2R - a - b)/(r_a + r_b)) / (D_a D_b), D = (R - δ) + r."""
        ra, rb = np.sqrt((self.R - a) ** 2 - self.dx2), np.sqrt((self.R - b) ** 2 - self.dx2)
        da, db = (self.R - a) + ra, (self.R - b) + rb
        q = 1.0 + self.dx2 * (1.0 + (2 * self.R - a - b) / (ra + rb)) / (da * db)
        dq = (-1.0 + (self.R - a) / ra * (2 * self.R - a - b) / (ra + rb)) / (ra + rb)
        return q, dq


class PowerLawContact(ContactLaw):
    """P = c δ^α for δ > 0 (per-contact arrays c, α): the modified Hertz law of a rail joint.

    Difference quotients of x^p are written as b^(p-1) expm1(p L)/expm1(L), L = ln(a/b),
    which does not cancel as a -> b; their derivatives use the second-order limit there.
    """

    def __init__(self, coefficient: np.ndarray, exponent: np.ndarray) -> None:
        super().__init__(1.0)
        self.c = np.asarray(coefficient, dtype=float)
        self.alpha = np.asarray(exponent, dtype=float)

    def force(self, d: np.ndarray) -> np.ndarray:
        return self.c * np.maximum(d, 0.0) ** self.alpha

    def force_derivative(self, d: np.ndarray) -> np.ndarray:
        return self.c * self.alpha * np.maximum(d, 0.0) ** (self.alpha - 1.0)

    def energy(self, d: np.ndarray) -> np.ndarray:
        return self.c * np.maximum(d, 0.0) ** (self.alpha + 1.0) / (self.alpha + 1.0)

    def inverse_force(self, p: np.ndarray) -> np.ndarray:
        return (np.maximum(p, 0.0) / self.c) ** (1.0 / self.alpha)

    @staticmethod
    def _power_quotient(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(a^p - b^p)/(a - b) for a, b >= 0 (x^p := 0 for x <= 0) and its a-derivative.

        A scalar loop: the arrays hold the one or two contacts of a wheel, where numpy's
        per-call overhead would dominate.
        """
        n = np.size(a)
        out, dout = np.zeros(n), np.zeros(n)
        for i, (ai, bi, pi) in enumerate(zip(np.ravel(a), np.ravel(b), np.broadcast_to(p, (n,)), strict=True)):
            ap, bp = max(ai, 0.0), max(bi, 0.0)
            hi, lo = max(ap, bp), min(ap, bp)
            if lo > 0.0:
                big_l = math.log(hi / lo)
                ratio = pi if big_l <= 1e-12 else math.expm1(pi * big_l) / math.expm1(big_l)
                out[i] = lo ** (pi - 1.0) * ratio
                diff = ai - bi
                if abs(diff) <= 1e-6 * hi:
                    dout[i] = 0.5 * pi * (pi - 1.0) * ap ** (pi - 2.0)
                else:
                    dout[i] = (pi * ap ** (pi - 1.0) * diff - (ap**pi - bp**pi)) / diff**2
            elif hi > 0.0:  # only one of a, b in contact
                diff = ai - bi
                if ap > 0.0:
                    out[i] = ap**pi / diff
                    dout[i] = (pi * ap ** (pi - 1.0) * diff - ap**pi) / diff**2
                else:
                    out[i] = -(bp**pi) / diff
                    dout[i] = bp**pi / diff**2
        return out, dout

    def quotients(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, ...]:
        q1, dq1 = self._power_quotient(a, b, self.alpha + 1.0)
        q0, dq0 = self._power_quotient(a, b, self.alpha)
        k = self.c / (self.alpha + 1.0)
        return k * q1, k * dq1, self.c * q0, self.c * dq0


class LinearContact(ContactLaw):
    """P = k δ, bilateral (the paper's verification spring)."""

    def force(self, d: np.ndarray) -> np.ndarray:
        return self.k * d

    def force_derivative(self, d: np.ndarray) -> np.ndarray:
        return np.full_like(d, self.k)

    def energy(self, d: np.ndarray) -> np.ndarray:
        return 0.5 * self.k * d * d

    def inverse_force(self, p: np.ndarray) -> np.ndarray:
        return p / self.k

    def quotients(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, ...]:
        k = np.full_like(a, self.k)
        return 0.5 * self.k * (a + b), 0.5 * k, k, np.zeros_like(a)


class HertzContact(ContactLaw):
    """P = k δ^{3/2} for δ > 0, else 0."""

    def force(self, d: np.ndarray) -> np.ndarray:
        dp = np.maximum(d, 0.0)
        return self.k * dp * np.sqrt(dp)

    def force_derivative(self, d: np.ndarray) -> np.ndarray:
        return 1.5 * self.k * np.sqrt(np.maximum(d, 0.0))

    def energy(self, d: np.ndarray) -> np.ndarray:
        dp = np.maximum(d, 0.0)
        return 0.4 * self.k * dp * dp * np.sqrt(dp)

    def inverse_force(self, p: np.ndarray) -> np.ndarray:
        return (np.maximum(p, 0.0) / self.k) ** (2.0 / 3.0)

    def quotients(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, ...]:
        a = np.asarray(a, dtype=float)
        b = np.asarray(b, dtype=float)
        k = self.k
        dphi, ddphi, dp, ddp = (np.zeros_like(a) for _ in range(4))
        both = (a > 0) & (b > 0)
        if np.any(both):
            s, t = np.sqrt(a[both]), np.sqrt(b[both])
            st = s + t
            dphi[both] = 0.4 * k * (s**4 + s**3 * t + s**2 * t**2 + s * t**3 + t**4) / st
            ddphi[both] = 0.2 * k * (3 * s**3 + 6 * s**2 * t + 4 * s * t**2 + 2 * t**3) / st**2
            dp[both] = k * (s * s + s * t + t * t) / st
            ddp[both] = k * (s + 2 * t) / (2 * st**2)
        new = (a > 0) & (b <= 0)  # contact established inside the step
        if np.any(new):
            aa, bb = a[new], b[new]
            ra, den = np.sqrt(aa), aa - bb
            dphi[new] = 0.4 * k * aa**2 * ra / den
            ddphi[new] = 0.4 * k * aa * ra * (1.5 * aa - 2.5 * bb) / den**2
            dp[new] = k * aa * ra / den
            ddp[new] = k * ra * (0.5 * aa - 1.5 * bb) / den**2
        lost = (a <= 0) & (b > 0)  # contact lost inside the step
        if np.any(lost):
            aa, bb = a[lost], b[lost]
            rb, den = np.sqrt(bb), bb - aa
            dphi[lost] = 0.4 * k * bb**2 * rb / den
            ddphi[lost] = 0.4 * k * bb**2 * rb / den**2
            dp[lost] = k * bb * rb / den
            ddp[lost] = k * bb * rb / den**2
        return dphi, ddphi, dp, ddp


def make_contact_law(law: str, stiffness: float) -> ContactLaw:
    return {"hertz": HertzContact, "linear": LinearContact}[law](stiffness)
