"""dvao's 3D convolutions (``dvao.nn.blocks.Conv3d``, ``ConvTranspose3d``) against PyTorch's.

In float32 CPU inference they take another kernel (oneDNN, or a matrix product for the
non-overlapping transposed case) than ``torch.nn``; the results must be those of ``torch.nn``'s
layers with the same weights, on every size and memory layout, and everywhere else (training,
autocast) they must be ``torch.nn``'s own computation.
"""

from __future__ import annotations

import math

import pytest
import torch
from torch import nn

from dvao.nn.blocks import GENERIC_KERNEL_SIZE, Conv3d, ConvTranspose3d, _onednn_inference

SHAPES = [(1, 8, 7, 5, 9), (1, 2, 64, 64, 64), (2, 16, 12, 10, 8), (1, 64, 4, 4, 4)]


def _pair(cls, ref, cin, cout, **kw):
    torch.manual_seed(0)
    ours = cls(cin, cout, **kw)
    theirs = ref(cin, cout, **kw)
    theirs.load_state_dict(ours.state_dict())
    return ours, theirs


def _assert_same_inference(ours, theirs, shape, layout) -> torch.Tensor:
    """Both layers on one random input of ``shape`` in ``layout``, without gradients: the same
    shape and values within 1e-5. Returns our output."""
    x = torch.randn(shape)
    if layout == "channels-last":
        x = x.contiguous(memory_format=torch.channels_last_3d)
    with torch.no_grad():
        got, want = ours(x), theirs(x)
    assert got.shape == want.shape
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-5)
    return got


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("layout", ["contiguous", "channels-last"])
@pytest.mark.parametrize("kw", [dict(kernel_size=3, padding=1), dict(kernel_size=2, stride=2)])
def test_conv3d_is_torch_conv3d(shape, layout, kw):
    _assert_same_inference(*_pair(Conv3d, nn.Conv3d, shape[1], 16, **kw), shape, layout)


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("layout", ["contiguous", "channels-last"])
@pytest.mark.parametrize("k", [2, (1, 2, 3)])
def test_nonoverlapping_transposed_conv3d_is_torchs(shape, layout, k):
    pair = _pair(ConvTranspose3d, nn.ConvTranspose3d, shape[1], 8, kernel_size=k, stride=k)
    got = _assert_same_inference(*pair, shape, layout)
    assert got.is_contiguous(memory_format=torch.channels_last_3d)


def test_overlapping_transposed_and_training_keep_torchs_own_computation():
    """Outside float32 inference (gradients on, an overlapping kernel) the layers are torch's,
    bit for bit, and gradients flow."""
    x = torch.randn(1, 4, 6, 6, 6, requires_grad=True)
    ours, theirs = _pair(Conv3d, nn.Conv3d, 4, 8, kernel_size=3, padding=1)
    assert torch.equal(ours(x), theirs(x))
    ours(x).sum().backward()
    assert x.grad is not None and ours.weight.grad is not None
    t_ours, t_theirs = _pair(
        ConvTranspose3d, nn.ConvTranspose3d, 4, 8, kernel_size=3, stride=2, padding=1
    )
    with torch.no_grad():
        assert torch.equal(t_ours(x), t_theirs(x))
    # Above the generic kernel's bound torch's own (oneDNN) transposed convolution is faster.
    big = torch.randn(1, 8, 48, 64, 8)
    assert math.prod(big.shape[:4]) > GENERIC_KERNEL_SIZE
    t_ours, t_theirs = _pair(ConvTranspose3d, nn.ConvTranspose3d, 8, 4, kernel_size=2, stride=2)
    with torch.no_grad():
        assert torch.equal(t_ours(big), t_theirs(big))


def test_bf16_autocast_is_torchs_own():
    """Under bf16 autocast the layer is torch's (which runs it in bf16), not a float32 call.
    (Only the dtype is compared: oneDNN's bf16 kernels on AVX-512 without AMX can return NaN.)"""
    ours, _ = _pair(Conv3d, nn.Conv3d, 8, 8, kernel_size=3, padding=1)
    x = torch.randn(1, 8, 8, 8, 8)
    with torch.no_grad():
        assert _onednn_inference(x)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            assert not _onednn_inference(x)
            assert ours(x).dtype == torch.bfloat16
