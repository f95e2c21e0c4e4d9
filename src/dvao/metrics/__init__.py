"""dvao.metrics: SSIM (2D on z-slices, 3D), MSE, and the training losses of the paper."""

from dvao.metrics.evaluate import ao_metrics, level_fit
from dvao.metrics.losses import ALPHA, LOSSES, dssim2d, dssim3d, loss_by_name
from dvao.metrics.ssim import mse, ssim2d, ssim3d

__all__ = [
    "ALPHA",
    "LOSSES",
    "ao_metrics",
    "dssim2d",
    "dssim3d",
    "level_fit",
    "loss_by_name",
    "mse",
    "ssim2d",
    "ssim3d",
]
