"""Local Ambient Occlusion (Hernell, Ljung and Ynnerman, TVCG 2010), as ``docs/ao.md`` states it.

Per voxel, K rays (Fibonacci, N = K) over the full sphere, with the ground truth's world units,
step, first-sample offset and reach (radius ≈ ray_length_factor · diagonal) by default, and the
same transfer function for absorption. The ambient light enters along the ray:

* ``light="spread"`` (the paper's choice, ``g_A = 1/(R − a)``): a ray's value is its mean
  transmittance over its M samples; samples after the ray leaves the box (or after early
  termination) count with its last transmittance; nothing is renormalised;
* ``light="boundary"`` (``g_A = δ(s − R)``): its transmittance at the end, i.e. the ground truth
  with fewer rays.

Both run on the ground-truth kernel (:func:`dvao.ao.numba_backend.march`): spread light weights the
opacity increment of sample m by ``(M − m)/M``, which equals averaging the transmittances.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from dvao.ao._slabs import Progress
from dvao.ao.devices import march_on_device
from dvao.ao.settings import AOSettings
from dvao.errors import DvaoError

LAO_PRESETS: dict[str, AOSettings] = {
    "lao-16": AOSettings(rays=16),
    "lao-32": AOSettings(rays=32),
    "lao-190": AOSettings(rays=190),
}
"""The ray counts of the paper's Table 3; everything else as the ground truth."""

LIGHTS = ("spread", "boundary")


def local_ambient_occlusion(
    intensity: np.ndarray,
    lut: np.ndarray,
    spacing: tuple[float, float, float],
    settings: AOSettings = LAO_PRESETS["lao-32"],
    *,
    light: str = "spread",
    unit: float | None = None,
    diagonal: float | None = None,
    device: str = "cpu",
    progress: Progress = False,
    cancel: Callable[[], bool] | None = None,
) -> np.ndarray:
    """LAO volume, float32 ``[z, y, x]`` in ``[0, 1]`` (1 = unoccluded).

    Arguments as :func:`dvao.ao.monte_carlo_ao`; ``light`` is ``"spread"`` or ``"boundary"``.
    """
    if light not in LIGHTS:
        raise DvaoError(f"light must be one of {LIGHTS}, got {light!r}")
    spread = light == "spread"
    return march_on_device(
        intensity,
        lut,
        spacing,
        settings,
        spread=spread,
        unit=unit,
        diagonal=diagonal,
        device=device,
        progress=progress,
        cancel=cancel,
        desc=f"LAO ({light})",
    )
