"""Structural similarity (SSIM) on AO volumes, in 2D (per z-slice) and 3D, and MSE.

SSIM follows Wang et al. 2004 as :func:`skimage.metrics.structural_similarity` computes it with
``gaussian_weights=True, sigma=1.5, use_sample_covariance=False, data_range=1``: local means,
variances and covariance from a normalised 11-tap Gaussian window (σ = 1.5, truncated at 3.5 σ),
``C1 = (K1·L)²``, ``C2 = (K2·L)²`` with ``K1 = 0.01``, ``K2 = 0.03`` and data range ``L = 1``
(the paper's Eq. 3 writes c1 = 0.01, c2 = 0.03, but those are K1 and K2), and the SSIM map
averaged over the voxels whose window lies wholly inside the volume (skimage filters with
reflected borders and then crops 5 voxels from every filtered border; we filter 'valid', which
gives the same values on the same region).

* :func:`ssim2d`: windows in (y, x) on every z-slice of ``[B, 1, Z, Y, X]``, averaged over slices
  (the paper's DSSIM-2D; z is the first spatial axis).
* :func:`ssim3d`: 3D windows.

Torch functions, differentiable; device follows the input; computed in float32 (float64 inputs
stay float64).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from dvao.errors import DvaoError

K1, K2 = 0.01, 0.03
SIGMA = 1.5
TRUNCATE = 3.5
WINDOW = 2 * int(TRUNCATE * SIGMA + 0.5) + 1  # 11 taps, as skimage and scipy.ndimage
"""Gaussian window length."""


def gaussian_window(sigma: float = SIGMA, device=None, dtype=torch.float32) -> torch.Tensor:
    """The normalised 1D Gaussian window (scipy.ndimage's: radius ``int(3.5 σ + 0.5)``)."""
    radius = int(TRUNCATE * sigma + 0.5)
    x = torch.arange(-radius, radius + 1, device=device, dtype=torch.float64)
    w = torch.exp(-0.5 * (x / sigma) ** 2)
    return (w / w.sum()).to(dtype)


def _working_dtype(t: torch.Tensor) -> torch.dtype:
    return torch.float64 if t.dtype == torch.float64 else torch.float32


def _check_pair(p: torch.Tensor, t: torch.Tensor, axes: int) -> None:
    if not isinstance(p, torch.Tensor) or not isinstance(t, torch.Tensor):
        raise DvaoError("SSIM needs torch tensors (use dvao.metrics.ao_metrics for numpy arrays)")
    if p.shape != t.shape:
        raise DvaoError(
            f"prediction and target differ in shape: {list(p.shape)} vs {list(t.shape)}"
        )
    if p.ndim != 5:
        raise DvaoError(f"SSIM expects [B, C, Z, Y, X], got shape {list(p.shape)}")
    small = [s for s in p.shape[-axes:] if s < WINDOW]
    if small:
        raise DvaoError(
            f"SSIM needs at least {WINDOW} voxels along each windowed axis, got "
            f"shape {list(p.shape)}"
        )


SHIFTED_SUM_VOXELS = 1 << 22
"""Above this many elements a window pass is a sum of shifted copies instead of a convolution:
the same values to rounding, about 5× faster on large volumes (torch's CPU convolution with a
one-axis kernel is slow there); below it, the convolution (training patches, volumes to 128³)."""


def _filter(x: torch.Tensor, axis: int, w: torch.Tensor) -> torch.Tensor:
    """``x`` correlated with the window ``w`` along ``axis``, 'valid' (no padding)."""
    if x.numel() <= SHIFTED_SUM_VOXELS:
        shape = [1] * x.ndim
        shape[axis] = len(w)
        return F.conv3d(x, w.reshape(shape))
    n = x.shape[axis] - len(w) + 1
    out = x.narrow(axis, 0, n) * w[0]
    for i in range(1, len(w)):
        out = out.add_(x.narrow(axis, i, n), alpha=float(w[i]))
    return out


def _ssim_map(p: torch.Tensor, t: torch.Tensor, axes: int, data_range: float) -> torch.Tensor:
    """SSIM per voxel of the valid region, ``[B, C, Z', Y', X']``, windows over the last ``axes``."""
    dtype = _working_dtype(p)
    p, t = p.to(dtype), t.to(dtype)
    b, c = p.shape[:2]
    stack = torch.stack([p, t, p * p, t * t, p * t], dim=2)  # [B, C, 5, Z, Y, X]
    x = stack.reshape(b * c * 5, 1, *p.shape[2:])
    w = gaussian_window(device=p.device, dtype=dtype)
    for axis in range(5 - axes, 5):  # the last `axes` of (N, 1, Z, Y, X)
        x = _filter(x, axis, w)
    mu_p, mu_t, pp, tt, pt = x.reshape(b, c, 5, *x.shape[2:]).unbind(2)
    var_p, var_t, cov = pp - mu_p * mu_p, tt - mu_t * mu_t, pt - mu_p * mu_t
    c1, c2 = (K1 * data_range) ** 2, (K2 * data_range) ** 2
    num = (2 * mu_p * mu_t + c1) * (2 * cov + c2)
    den = (mu_p * mu_p + mu_t * mu_t + c1) * (var_p + var_t + c2)
    return num / den


def _reduce(s: torch.Tensor, reduction: str) -> torch.Tensor:
    if reduction == "mean":
        return s.mean()
    if reduction == "none":
        return s.flatten(1).mean(dim=1)
    raise ValueError(f"unknown reduction {reduction!r}")


def ssim2d(
    p: torch.Tensor, t: torch.Tensor, data_range: float = 1.0, reduction: str = "mean"
) -> torch.Tensor:
    """Mean SSIM over all z-slices of ``[B, C, Z, Y, X]`` (2D Gaussian windows in y, x).

    ``reduction="none"`` gives one value per batch item ``[B]``.
    """
    _check_pair(p, t, 2)
    return _reduce(_ssim_map(p, t, 2, data_range), reduction)


def ssim3d(
    p: torch.Tensor, t: torch.Tensor, data_range: float = 1.0, reduction: str = "mean"
) -> torch.Tensor:
    """Mean SSIM of ``[B, C, Z, Y, X]`` with 3D Gaussian windows."""
    _check_pair(p, t, 3)
    return _reduce(_ssim_map(p, t, 3, data_range), reduction)


def mse(p: torch.Tensor, t: torch.Tensor, reduction: str = "mean") -> torch.Tensor:
    """Mean squared error (over everything, or per batch item with ``reduction="none"``)."""
    if p.shape != t.shape:
        raise DvaoError(
            f"prediction and target differ in shape: {list(p.shape)} vs {list(t.shape)}"
        )
    dtype = _working_dtype(p)
    d = (p.to(dtype) - t.to(dtype)) ** 2
    return d.mean() if reduction == "mean" else _reduce(d, reduction)
