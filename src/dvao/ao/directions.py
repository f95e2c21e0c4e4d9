"""Ray direction sets over the full sphere (world ``(x, y, z)`` unit vectors)."""

from __future__ import annotations

import numpy as np

from dvao.ao.settings import AOSettings


def fibonacci_directions(n: int) -> np.ndarray:
    """``n`` spherical-Fibonacci directions, float64 ``(n, 3)`` as world ``(x, y, z)``.

    ``y = (2i + 1)/n − 1``, ``r = sqrt(1 − y²)``, ``φ = ((i + 1) mod n) · π(3 − √5)``,
    ``d = (r cos φ, y, r sin φ)`` (``docs/ao.md``).
    """
    i = np.arange(n, dtype=np.float64)
    y = (2.0 * i + 1.0) / n - 1.0
    r = np.sqrt(1.0 - y * y)
    phi = ((np.arange(n) + 1) % n).astype(np.float64) * (np.pi * (3.0 - np.sqrt(5.0)))
    return np.stack([np.cos(phi) * r, y, np.sin(phi) * r], axis=1)


def random_directions(n: int, seed: int) -> np.ndarray:
    """``n`` directions uniform on the sphere (normalised Gaussians), reproducible from ``seed``."""
    rng = np.random.default_rng(seed)
    v = rng.standard_normal((n, 3))
    norm = np.linalg.norm(v, axis=1, keepdims=True)
    while np.any(norm < 1e-12):  # practically never; keeps the set well defined
        bad = norm[:, 0] < 1e-12
        v[bad] = rng.standard_normal((int(bad.sum()), 3))
        norm = np.linalg.norm(v, axis=1, keepdims=True)
    return v / norm


def rotated_fibonacci_directions(n: int, seed: int) -> np.ndarray:
    """The ``n`` spherical-Fibonacci directions under one rotation drawn uniformly from SO(3)
    with ``seed``: as evenly spread as the plain set, with errors that do not correlate with it
    (a second, independent hint of the same quality)."""
    from scipy.spatial.transform import Rotation

    return Rotation.random(random_state=np.random.default_rng(seed)).apply(fibonacci_directions(n))


def ray_directions(settings: AOSettings) -> np.ndarray:
    """The direction set that ``settings`` asks for, float64 ``(rays, 3)`` world ``(x, y, z)``."""
    if settings.directions == "random":
        return random_directions(settings.rays, int(settings.seed))
    if settings.directions == "rotated":
        return rotated_fibonacci_directions(settings.rays, int(settings.seed))
    return fibonacci_directions(settings.rays)
