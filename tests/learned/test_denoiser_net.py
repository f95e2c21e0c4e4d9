"""The AO denoiser network: any shape, starts as the hint, fully convolutional, learns."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dvao.errors import DvaoError
from dvao.nn.denoiser import AODenoiser, DenoiserConfig, shuffle3d, unshuffle3d

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _inputs(shape, seed=0):
    g = torch.Generator().manual_seed(seed)
    op = torch.rand((1, 1, *shape), generator=g)
    hint = 1 - 0.3 * torch.rand((1, 1, *shape), generator=g)
    return op, hint


@pytest.mark.parametrize("arch", ["fast", "unet"])
@pytest.mark.parametrize("shape", [(9, 13, 17), (16, 16, 16), (5, 40, 3)])
def test_untrained_network_returns_the_hint_on_any_shape(arch, shape):
    model = AODenoiser(DenoiserConfig(arch=arch)).eval()
    op, hint = _inputs(shape)
    with torch.no_grad():
        out = model(op, hint)
    assert out.shape == hint.shape
    torch.testing.assert_close(out, hint.clamp(0, 1))


def test_unshuffle_inverts_shuffle():
    x = torch.rand(2, 3, 8, 6, 4)
    y = unshuffle3d(x, 2)
    assert y.shape == (2, 24, 4, 3, 2)
    torch.testing.assert_close(shuffle3d(y, 2), x)
    assert y[0, 0, 1, 1, 1] == x[0, 0, 2, 2, 2]  # first channel = the block's first voxel


def _perturbed(config, seed=0):
    torch.manual_seed(seed)
    model = AODenoiser(config).eval()
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.05 * torch.randn_like(p))
    return model


def test_output_at_a_voxel_depends_only_on_its_neighbourhood():
    """Fully convolutional: changing the input far away leaves an interior voxel's output alone."""
    model = _perturbed(DenoiserConfig(filters=(4, 8, 8)))
    op, hint = _inputs((48, 48, 48))
    op2 = op.clone()
    op2[..., 40:, :, :] = 0.0  # far from voxel (8, 24, 24)
    with torch.no_grad():
        a, b = model(op, hint), model(op2, hint)
    assert (a - b).abs()[..., :16, :, :].max() < 1e-6
    assert (a - b).abs().max() > 1e-4  # and the change does reach voxels near it


def test_config_round_trip_and_refusals():
    c = DenoiserConfig(hint_rays=4, filters=(4, 8), unshuffle=2, arch="unet", norm=True)
    assert DenoiserConfig.from_dict(c.to_dict()) == c
    for bad in (
        {"hint_rays": 0},
        {"filters": [0, 8]},
        {"filters": [8] * 7},
        {"unshuffle": 3},
        {"arch": "x"},
        {"activation": "tanh"},
        {"bogus": 1},
    ):
        with pytest.raises(DvaoError):
            DenoiserConfig.from_dict({**c.to_dict(), **bad})


def test_it_learns_to_smooth_noise():
    """Overfit one sample: a noisy hint of a smooth field, corrected towards the field."""
    torch.manual_seed(0)
    z, y, x = torch.meshgrid(*(torch.linspace(0, 1, 24),) * 3, indexing="ij")
    target = (0.6 + 0.3 * torch.sin(3 * x + 2 * y))[None, None]
    hint = (target + 0.05 * torch.randn_like(target)).clamp(0, 1)
    op = torch.zeros_like(target)
    model = AODenoiser(DenoiserConfig(filters=(8, 8, 8)))
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    before = float(((hint - target) ** 2).mean())
    for _ in range(150):
        loss = ((model(op, hint) - target) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        after = float(((model(op, hint) - target) ** 2).mean())
    assert after < 0.3 * before, (before, after)
    assert np.isfinite(after)


def test_shape_errors():
    model = AODenoiser()
    with pytest.raises(DvaoError):
        model(torch.zeros(1, 1, 4, 4, 4), torch.zeros(1, 1, 4, 4, 5))
