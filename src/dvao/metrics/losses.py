"""Training losses (paper Sect. 3.5, Eq. 3), selected by name.

``L(p, t) = DSSIM(p, t) + α · MSE(p, t)`` with ``DSSIM = 1 − SSIM`` and α = 5. The five losses
compared in the paper's Table 1: ``mse``, ``dssim2d``, ``dssim3d``, ``dssim2d+mse``,
``dssim3d+mse``.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

import torch

from dvao.errors import DvaoError
from dvao.metrics.ssim import mse, ssim2d, ssim3d

ALPHA = 5.0
"""Weight of the MSE term in the combined losses (paper: α = 5)."""

LOSSES = ("mse", "dssim2d", "dssim3d", "dssim2d+mse", "dssim3d+mse")

Loss = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


def dssim2d(p: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """1 − SSIM-2D (z-slices)."""
    return 1.0 - ssim2d(p, t)


def dssim3d(p: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """1 − SSIM-3D."""
    return 1.0 - ssim3d(p, t)


def dssim_mse(p: torch.Tensor, t: torch.Tensor, dssim: Loss, alpha: float = ALPHA) -> torch.Tensor:
    """DSSIM + α · MSE."""
    return dssim(p, t) + alpha * mse(p, t)


def loss_by_name(name: str, alpha: float = ALPHA) -> Loss:
    """The loss ``loss(prediction, target) -> scalar`` called ``name`` (one of :data:`LOSSES`)."""
    if name == "mse":
        return mse
    if name == "dssim2d":
        return dssim2d
    if name == "dssim3d":
        return dssim3d
    if name == "dssim2d+mse":
        return partial(dssim_mse, dssim=dssim2d, alpha=alpha)
    if name == "dssim3d+mse":
        return partial(dssim_mse, dssim=dssim3d, alpha=alpha)
    raise DvaoError(f"unknown loss {name!r}; choose one of {', '.join(LOSSES)}")
