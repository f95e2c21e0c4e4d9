"""Numpy-friendly evaluation of a predicted AO volume against its ground truth."""

from __future__ import annotations

import numpy as np
import torch

from dvao.errors import DvaoError
from dvao.metrics.ssim import mse, ssim2d, ssim3d


def _as_batch(a) -> torch.Tensor:
    if isinstance(a, torch.Tensor):
        t = a.detach()
    else:
        arr = np.asarray(a)
        if not np.issubdtype(arr.dtype, np.number):
            raise DvaoError(f"AO volumes must be numeric, got {arr.dtype}")
        t = torch.from_numpy(np.ascontiguousarray(arr, dtype=np.float64))
    if t.ndim == 3:
        t = t[None, None]
    if t.ndim != 5:
        raise DvaoError(
            f"AO volumes must be [Z, Y, X] or [B, C, Z, Y, X], got shape {list(t.shape)}"
        )
    if not bool(torch.isfinite(t).all()):
        raise DvaoError("AO volume contains NaN or infinite values")
    return t


def ao_metrics(prediction, target) -> dict[str, float]:
    """SSIM-2D, SSIM-3D and MSE of ``prediction`` against ``target`` (data range 1).

    Accepts numpy arrays or tensors, ``[Z, Y, X]`` or ``[B, C, Z, Y, X]``; computed in float64
    for numpy input. Returns plain floats: ``{"ssim2d", "ssim3d", "mse"}``.
    """
    p, t = _as_batch(prediction), _as_batch(target)
    with torch.no_grad():
        return {
            "ssim2d": float(ssim2d(p, t)),
            "ssim3d": float(ssim3d(p, t)),
            "mse": float(mse(p, t)),
        }
