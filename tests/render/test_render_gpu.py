"""The CUDA path gives the CPU image (device and dtype follow the input tensor)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy import ndimage

from dvao.render import Camera, RenderSettings, render, render_tensors
from dvao.tf import TransferFunction

pytestmark = [
    pytest.mark.gpu,
    pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU"),
]


def test_cuda_matches_cpu(rng):
    v = ndimage.gaussian_filter(rng.random((20, 24, 28)), 2.0)
    vol = ((v - v.min()) / (v.max() - v.min())).astype(np.float32)
    ao = rng.random((10, 12, 14)).astype(np.float32)
    tf = TransferFunction(
        [[0, 0], [0.4, 0], [0.6, 0.7], [1, 0.9]], [[0, 0.9, 0.3, 0.2], [1, 0.9, 0.9, 0.8]]
    )
    cam = Camera(azimuth=25, elevation=35, zoom=0.8)
    st = RenderSettings(width=64, height=48, background=(0.1, 0.2, 0.3), light=(1, -1, 1))
    cpu = render(vol, (2, 1, 1), tf, ao=ao, camera=cam, settings=st)
    rgb, alpha = render_tensors(
        torch.from_numpy(vol).cuda(), (2, 1, 1), tf, ao=ao, camera=cam, settings=st
    )
    assert rgb.is_cuda and alpha.is_cuda
    np.testing.assert_allclose(rgb.cpu().numpy(), cpu, atol=1e-4)
    again, _ = render_tensors(
        torch.from_numpy(vol).cuda(), (2, 1, 1), tf, ao=ao, camera=cam, settings=st
    )
    assert torch.equal(rgb, again)  # deterministic on the GPU too
