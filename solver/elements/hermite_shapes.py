"""Cubic Hermite shape functions on [0, h] (docs/model.md §3: N1..N4)."""

from __future__ import annotations

import numpy as np


def cubic_hermite(x: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Values and x-derivatives of N1..N4 for DOFs (f(0), f'(0), f(h), f'(h))."""
    x = np.asarray(x, dtype=float)
    n = np.stack(
        [
            (2 * x + h) * (x - h) ** 2 / h**3,
            x * (h - x) ** 2 / h**2,
            x**2 * (3 * h - 2 * x) / h**3,
            x**2 * (x - h) / h**2,
        ],
        axis=-1,
    )
    dn = np.stack(
        [
            6 * x * (x - h) / h**3,
            (h - x) * (h - 3 * x) / h**2,
            6 * x * (h - x) / h**3,
            x * (3 * x - 2 * h) / h**2,
        ],
        axis=-1,
    )
    return n, dn
