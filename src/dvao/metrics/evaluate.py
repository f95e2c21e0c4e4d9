"""Numpy-friendly evaluation of a predicted AO volume against its ground truth."""

from __future__ import annotations

import numpy as np
import torch

from dvao.errors import DvaoError
from dvao.metrics.ssim import WINDOW, _check_pair, _ssim_map, mse, ssim2d, ssim3d

CHUNK_VOXELS = 1 << 22
"""A ``[Z, Y, X]`` volume above this many voxels is scored in slabs of z-slices of at most this
many voxels (plus the 3D window's 10 extra slices): the SSIM maps of a whole 512³ volume in float64
would take tens of GB."""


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
    if np.ndim(prediction) == 3 and np.size(prediction) > CHUNK_VOXELS:
        return _metrics_in_slabs(np.asarray(prediction), np.asarray(target))
    p, t = _as_batch(prediction), _as_batch(target)
    with torch.no_grad():
        return {
            "ssim2d": float(ssim2d(p, t)),
            "ssim3d": float(ssim3d(p, t)),
            "mse": float(mse(p, t)),
        }


def _metrics_in_slabs(a: np.ndarray, b: np.ndarray, voxels: int = CHUNK_VOXELS) -> dict[str, float]:
    """:func:`ao_metrics` of two ``[Z, Y, X]`` arrays, slab by slab: the SSIM maps' sums and
    voxel counts add up to the whole volume's means (2D windows lie within a slice; a slab gives
    the 3D windows that start in it, reading ``WINDOW − 1`` slices beyond), so the values are the
    whole-volume ones up to the order of summation."""
    if a.shape != b.shape:
        raise DvaoError(
            f"prediction and target differ in shape: {list(a.shape)} vs {list(b.shape)}"
        )
    z_len = a.shape[0]
    reach = WINDOW - 1
    step = max(1, voxels // (a.shape[1] * a.shape[2]))

    def tensor(x: np.ndarray, z0: int, z1: int) -> torch.Tensor:
        return _as_batch(np.ascontiguousarray(x[z0:z1], np.float64))

    _check_pair(tensor(a, 0, 1), tensor(b, 0, 1), 2)
    s2 = s3 = se = 0.0
    n2 = n3 = 0
    with torch.no_grad():
        for z0 in range(0, z_len, step):
            z1 = min(z_len, z0 + step)
            p, t = tensor(a, z0, z1), tensor(b, z0, z1)
            m = _ssim_map(p, t, 2, 1.0)
            s2, n2 = s2 + float(m.sum()), n2 + m.numel()
            se += float(((p - t) ** 2).sum())
            keep = min(z1, z_len - reach) - z0  # 3D windows starting in this slab
            if keep > 0:
                m = _ssim_map(
                    tensor(a, z0, z0 + keep + reach), tensor(b, z0, z0 + keep + reach), 3, 1.0
                )
                s3, n3 = s3 + float(m.sum()), n3 + m.numel()
    if n3 == 0:
        raise DvaoError(
            f"SSIM needs at least {WINDOW} voxels along each windowed axis, got shape {list(a.shape)}"
        )
    return {"ssim2d": s2 / n2, "ssim3d": s3 / n3, "mse": se / a.size}


def level_fit(truth_levels, predicted_levels) -> dict[str, float | list[float]]:
    """How well predictions follow each item's overall AO level (its mean, its brightness).

    Over items: the slope of the predicted on the true mean AO by least squares (1: the level is
    followed; 0: one level for every item), their Pearson correlation, and the range of each.
    ``docs/reproduction.md``, "Why the absolute scores are low"."""
    t = np.asarray(truth_levels, dtype=np.float64)
    p = np.asarray(predicted_levels, dtype=np.float64)
    if t.shape != p.shape or t.ndim != 1 or t.size < 2:
        raise DvaoError(f"level fit: needs two 1-D series of ≥ 2 items, got {t.shape}, {p.shape}")
    if not (np.isfinite(t).all() and np.isfinite(p).all()):
        raise DvaoError("level fit: NaN or infinite levels")
    if np.ptp(t) == 0:
        raise DvaoError("level fit: every true level is the same; no slope to fit")
    return {
        "slope": float(np.polyfit(t, p, 1)[0]),
        "correlation": float(np.corrcoef(t, p)[0, 1]) if np.ptp(p) > 0 else float("nan"),
        "truth_levels": [float(t.min()), float(t.max())],
        "predicted_levels": [float(p.min()), float(p.max())],
    }
