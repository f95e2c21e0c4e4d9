"""Synthetic test volumes for the dataset tests."""

from __future__ import annotations

import numpy as np


def blob_volume(n: int = 24, seed: int = 0, radius: float = 6.0) -> np.ndarray:
    """A noisy ball off-centre in a noisy background: histogram peaks at ~0.2 and ~0.8."""
    rng = np.random.default_rng(seed)
    z, y, x = np.mgrid[:n, :n, :n]
    c = n / 2 + rng.uniform(-2, 2, size=3)
    ball = (x - c[2]) ** 2 + (y - c[1]) ** 2 + (z - c[0]) ** 2 < radius**2
    return (np.where(ball, 200.0, 50.0) + rng.normal(0, 8, (n, n, n))).astype(np.float32)
