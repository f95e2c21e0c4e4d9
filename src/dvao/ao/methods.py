"""The interchangeable AO methods, by name, and the Volume/TransferFunction front door."""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

import numpy as np

from dvao.ao._slabs import Progress
from dvao.ao.lao import LAO_PRESETS, local_ambient_occlusion
from dvao.ao.monte_carlo import monte_carlo_ao
from dvao.ao.settings import GROUND_TRUTH, AOSettings
from dvao.errors import DvaoError
from dvao.tf.transfer_function import TEXELS, TransferFunction
from dvao.volume.volume import Volume

AO_METHODS: dict[str, Callable[..., np.ndarray]] = {
    "mc": monte_carlo_ao,
    "lao": partial(local_ambient_occlusion, light="spread"),
    "lao-boundary": partial(local_ambient_occlusion, light="boundary"),
}
"""``name → function(intensity, lut, spacing, settings, **kw)``, all returning float32 AO in [0, 1]."""

DEFAULT_SETTINGS: dict[str, AOSettings] = {
    "mc": GROUND_TRUTH,
    "lao": LAO_PRESETS["lao-32"],
    "lao-boundary": LAO_PRESETS["lao-32"],
}


def ambient_occlusion(
    volume: Volume,
    tf: TransferFunction,
    method: str = "mc",
    settings: AOSettings | None = None,
    *,
    device: str = "cpu",
    progress: Progress = False,
    unit: float | None = None,
    diagonal: float | None = None,
    cancel: Callable[[], bool] | None = None,
    texels: int = TEXELS,
) -> np.ndarray:
    """AO of a normalised volume under a normalised-space TF, by method name.

    Args:
        volume: intensities already in ``[0, 1]`` (:func:`dvao.volume.normalize`).
        tf: transfer function over normalised intensity; its opacity table has ``texels`` texels.
        method: a key of :data:`AO_METHODS`.
        settings: default per method (:data:`DEFAULT_SETTINGS`).
    """
    if method not in AO_METHODS:
        raise DvaoError(f"unknown AO method {method!r}; choose one of {sorted(AO_METHODS)}")
    settings = DEFAULT_SETTINGS[method] if settings is None else settings
    return AO_METHODS[method](
        volume.data,
        tf.lookup_table(texels),
        volume.spacing,
        settings,
        unit=unit,
        diagonal=diagonal,
        device=device,
        progress=progress,
        cancel=cancel,
    )
