"""The paper's data pipeline step: crop to the TF's non-transparent box, resize to N³, classify.

Shared by dataset building (:mod:`dvao.data.build`) and prediction (:mod:`dvao.infer`), so that the
network sees at inference exactly what it saw in training.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dvao.tf.transfer_function import TransferFunction, classify, opacity_bounding_box
from dvao.volume import Box, crop, resize_trilinear


@dataclass
class TFCrop:
    """A volume cropped to a TF's non-transparent box and resized to ``size³``.

    Attributes:
        box: the crop box on the full grid (half-open index ranges per axis ``[z, y, x]``).
        intensity: float32 ``[N, N, N]`` normalised intensity, trilinear, cell-centred, in [0, 1].
        opacity: float32 ``[N, N, N]`` = ``classify(intensity, tf)`` (classification after resizing).
    """

    box: Box
    intensity: np.ndarray
    opacity: np.ndarray


def crop_to_tf(intensity: np.ndarray, tf: TransferFunction, size: int) -> TFCrop | None:
    """Crop ``intensity`` (normalised ``[z, y, x]``) to ``tf``'s non-transparent box, resize to ``size³``.

    Returns ``None`` when the TF makes every voxel transparent (then AO ≡ 1 everywhere).
    """
    box = opacity_bounding_box(classify(intensity, tf))
    if box is None:
        return None
    cropped = crop(intensity, box)
    resized = np.clip(resize_trilinear(cropped, (size, size, size)), 0.0, 1.0)
    return TFCrop(box, resized, classify(resized, tf))
