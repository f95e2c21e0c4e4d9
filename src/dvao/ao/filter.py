"""Edge-aware smoothing of a noisy AO estimate: the guided filter (He, Sun & Tang, TPAMI 2013) in 3D.

The non-learned denoising baseline of the quality benchmark: few-ray Monte Carlo AO followed by a
guided filter whose guide is the opacity volume, so that AO is smoothed within a material and
keeps its steps at material boundaries. For guide ``I`` and input ``p``, with box means ``⟨·⟩``
over ``(2r+1)³`` windows::

    a = (⟨I p⟩ − ⟨I⟩⟨p⟩) / (⟨I²⟩ − ⟨I⟩² + ε),   b = ⟨p⟩ − a ⟨I⟩,   q = ⟨a⟩ I + ⟨b⟩

Box means come from :func:`scipy.ndimage.uniform_filter` (separable, ``mode="nearest"``).
:data:`FITTED` holds ``(r, ε)`` per ray count, fitted on training items only
(``scripts/fit_guided_filter.py``; never on the validation set).
"""

from __future__ import annotations

import numpy as np

from dvao.errors import DvaoError

FITTED: dict[int, tuple[int, float]] = {4: (3, 0.1), 8: (2, 0.1), 16: (1, 0.1)}
"""Ray count → ``(radius, eps)``, the best mean SSIM-2D (TF box) over radius 1–3 and
ε ∈ {0.01, 0.03, 0.1, 0.3} on 12 training items (``scripts/fit_guided_filter.py
data-build/denoise/train 12``: unfiltered → filtered 0.632 → 0.842 at 4 rays, 0.748 → 0.909 at 8,
0.847 → 0.945 at 16). Other ray counts use the nearest."""


def fitted_parameters(rays: int) -> tuple[int, float]:
    """``(radius, eps)`` of :data:`FITTED` for the ray count nearest to ``rays`` (log scale)."""
    best = min(FITTED, key=lambda k: abs(np.log2(k) - np.log2(max(1, rays))))
    return FITTED[best]


def guided_filter(ao: np.ndarray, guide: np.ndarray, radius: int, eps: float) -> np.ndarray:
    """``ao`` filtered with ``guide`` (same shape, float32) as in the module docstring, in [0, 1]."""
    from scipy.ndimage import uniform_filter

    ao = np.asarray(ao, np.float32)
    guide = np.asarray(guide, np.float32)
    if ao.shape != guide.shape or ao.ndim != 3:
        raise DvaoError(f"AO and guide must be 3D of one shape, got {ao.shape} and {guide.shape}")
    if not (isinstance(radius, int | np.integer) and 0 <= radius <= 64):
        raise DvaoError(f"radius must be a whole number in 0…64, got {radius!r}")
    if not (np.isfinite(eps) and eps > 0):
        raise DvaoError(f"eps must be a positive number, got {eps!r}")
    if radius == 0:
        return ao.copy()
    size = 2 * int(radius) + 1

    def box(x: np.ndarray) -> np.ndarray:
        return uniform_filter(x, size=size, mode="nearest")

    mean_i, mean_p = box(guide), box(ao)
    cov = box(guide * ao) - mean_i * mean_p
    var = box(guide * guide) - mean_i * mean_i
    a = cov / (var + np.float32(eps))
    b = mean_p - a * mean_i
    out = box(a) * guide + box(b)
    return np.clip(out, 0.0, 1.0, out=out)
