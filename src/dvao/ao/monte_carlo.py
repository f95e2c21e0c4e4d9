"""Monte Carlo ambient occlusion, the ground truth (``docs/ao.md``): the public function, which
runs the numba kernel (:mod:`dvao.ao.numba_backend`) on the CPU or a device backend
(:mod:`dvao.ao.devices`) elsewhere."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from dvao.ao._slabs import Progress
from dvao.ao.devices import march_on_device
from dvao.ao.settings import GROUND_TRUTH, AOSettings


def monte_carlo_ao(
    intensity: np.ndarray,
    lut: np.ndarray,
    spacing: tuple[float, float, float],
    settings: AOSettings = GROUND_TRUTH,
    *,
    unit: float | None = None,
    diagonal: float | None = None,
    device: str = "cpu",
    progress: Progress = False,
    cancel: Callable[[], bool] | None = None,
) -> np.ndarray:
    """Ground-truth ambient occlusion by ray marching (``docs/ao.md``).

    Args:
        intensity: float32 ``[z, y, x]`` normalised to ``[0, 1]``.
        lut: float32 ``(R,)`` opacity lookup table (texel ``t`` at intensity ``t/(R−1)``).
        spacing: ``(dz, dy, dx)`` in mm.
        settings: rays, step, offset, ray length, directions, early stop (world units).
        unit: mm per world unit (default ``min(spacing)``).
        diagonal: mm; the diagonal the ray length refers to (default: this grid's box). A
            dataset builder that computes AO on a cropped, resampled grid passes the original
            volume's ``unit = min(original spacing)`` and ``diagonal = original full diagonal``
            (and may pass a larger ``settings.step``; opacities are then corrected).
        device: ``"cpu"`` (numba kernel), ``"cuda"`` (Triton kernel, or PyTorch without Triton)
            or ``"torch-cpu"`` (:mod:`dvao.ao.devices`).
        progress: ``True`` for a progress bar on stderr, or a callable ``progress(done, total)``
            (:mod:`dvao.ao._slabs`).
        cancel: called between chunks of rows (~0.2 s); when it returns True, :class:`Cancelled` is raised.

    Returns:
        float32 AO on the same grid, in ``[0, 1]``; 1 = unoccluded.
    """
    return march_on_device(
        intensity,
        lut,
        spacing,
        settings,
        spread=False,
        unit=unit,
        diagonal=diagonal,
        device=device,
        progress=progress,
        cancel=cancel,
        desc="ground-truth AO",
    )


def nominal_samples(shape: tuple[int, int, int], rays: int, samples: int) -> float:
    """Voxels × rays × samples per ray: the work measure of ``samples_per_second``."""
    return float(math.prod(shape)) * rays * samples
