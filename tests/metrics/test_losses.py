"""The five losses of the paper, selected by name."""

from __future__ import annotations

import pytest
import torch

from dvao.errors import DvaoError
from dvao.metrics import LOSSES, loss_by_name, mse, ssim2d, ssim3d

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_losses_by_name_compose():
    torch.manual_seed(0)
    t = torch.rand(2, 1, 12, 12, 12, dtype=torch.float64)
    p = (t + 0.1 * torch.randn_like(t)).clamp(0, 1)
    e, s2, s3 = float(mse(p, t)), float(ssim2d(p, t)), float(ssim3d(p, t))
    expected = {
        "mse": e,
        "dssim2d": 1 - s2,
        "dssim3d": 1 - s3,
        "dssim2d+mse": 1 - s2 + 5 * e,
        "dssim3d+mse": 1 - s3 + 5 * e,
    }
    assert set(LOSSES) == set(expected)
    for name in LOSSES:
        assert float(loss_by_name(name)(p, t)) == pytest.approx(expected[name], abs=1e-12)
    assert float(loss_by_name("dssim2d+mse", alpha=2.0)(p, t)) == pytest.approx(1 - s2 + 2 * e)
    for name in LOSSES:  # a perfect prediction costs nothing
        assert float(loss_by_name(name)(t, t)) == pytest.approx(0.0, abs=1e-12)


def test_unknown_loss():
    with pytest.raises(DvaoError, match="unknown loss"):
        loss_by_name("ssim")
