"""The PyTorch ray marcher (GPU path), exercised on the CPU against the plain oracles."""

from __future__ import annotations

import numpy as np
import pytest

from dvao.ao import AOSettings, local_ambient_occlusion, monte_carlo_ao, plain_monte_carlo_ao
from dvao.ao.reference import plain_local_ambient_occlusion

pytest.importorskip("torch")

TEXELS = 4096
LUT = np.interp(np.linspace(0, 1, TEXELS), [0, 0.3, 0.6, 1], [0, 0, 0.6, 0.3]).astype(np.float32)


def volume(rng):
    vol = rng.random((10, 9, 11)).astype(np.float32)
    return (vol + np.roll(vol, 1, 2)) / 2


@pytest.mark.parametrize("spacing", [(1.0, 1.0, 1.0), (3.0, 0.84, 0.84)])
def test_torch_ground_truth_matches_oracle(rng, spacing):
    vol = volume(rng)
    st = AOSettings(rays=128, ray_length_factor=0.5)
    got = monte_carlo_ao(vol, LUT, spacing, st, device="torch-cpu")
    want = plain_monte_carlo_ao(vol, LUT, spacing, st)
    assert got.dtype == np.float32 and np.abs(got - want).max() <= 1e-4


def test_torch_lao_spread_matches_oracle(rng):
    vol = volume(rng)
    st = AOSettings(rays=128, ray_length_factor=0.5)
    got = local_ambient_occlusion(vol, LUT, (1, 1, 1), st, device="torch-cpu")
    want = plain_local_ambient_occlusion(vol, LUT, (1, 1, 1), st)
    assert np.abs(got - want).max() <= 1e-4


@pytest.mark.gpu
def test_cuda_matches_cpu_kernel(rng):
    torch = pytest.importorskip("torch")
    if not torch.cuda.is_available():
        pytest.skip("no CUDA GPU")
    vol = rng.random((32, 30, 28)).astype(np.float32)
    st = AOSettings(rays=64)
    got = monte_carlo_ao(vol, LUT, (2.5, 1.4, 1.4), st, device="cuda")
    want = monte_carlo_ao(vol, LUT, (2.5, 1.4, 1.4), st)
    assert np.abs(got - want).max() <= 1e-4
