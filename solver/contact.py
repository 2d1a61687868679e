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
        self, a: np.ndarray, b: np.ndarray, compliance: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """P̄, ∂P̄/∂a, P(a), P'(a) with the series compliance C (module docstring)."""
        dphi, ddphi, dp, ddp = self.quotients(a, b)
        pa, pb = self.force(a), self.force(b)
        dpa = self.force_derivative(a)
        c = compliance
        denom = 1.0 + c * dp
        pbar = (dphi + 0.5 * c * (pa + pb) * dp) / denom
        dpbar = (ddphi + 0.5 * c * dpa * dp + c * ddp * (0.5 * (pa + pb) - pbar)) / denom
        return pbar, dpbar, pa, dpa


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
