"""Local Ambient Occlusion: lao.md §5 checks, and the kernel against a plain one-ray-at-a-time LAO."""

from __future__ import annotations

import numpy as np
import pytest

from dvao.ao import LAO_PRESETS, AOSettings, local_ambient_occlusion, monte_carlo_ao, ray_geometry
from dvao.ao.reference import plain_local_ambient_occlusion
from dvao.errors import DvaoError

TEXELS = 4096


def smooth_random_volume(rng, shape=(12, 11, 13)):
    vol = rng.random(shape).astype(np.float32)
    return (vol + np.roll(vol, 1, 0) + np.roll(vol, 1, 1)) / 3


def ramp_lut(lo=0.35, hi=0.7, top=0.7):
    return np.interp(np.linspace(0, 1, TEXELS), [0, lo, hi, 1], [0, 0, top, top]).astype(np.float32)


def test_presets_are_the_papers_ray_counts():
    assert {k: v.rays for k, v in LAO_PRESETS.items()} == {
        "lao-16": 16,
        "lao-32": 32,
        "lao-190": 190,
    }
    assert LAO_PRESETS["lao-32"].step == 0.5 and LAO_PRESETS["lao-32"].ray_length_factor == 0.1


@pytest.mark.parametrize("light", ["spread", "boundary"])
@pytest.mark.parametrize("spacing", [(1.0, 1.0, 1.0), (2.5, 1.4, 1.4)])
def test_kernel_matches_plain_lao(rng, light, spacing):
    vol = smooth_random_volume(rng)
    st = AOSettings(rays=128, ray_length_factor=0.5)
    fast = local_ambient_occlusion(vol, ramp_lut(), spacing, st, light=light)
    plain = plain_local_ambient_occlusion(vol, ramp_lut(), spacing, st, light=light)
    assert np.abs(fast - plain).max() <= 1e-4
    assert 0.0 < fast.min() < fast.max() < 1.0


def test_empty_volume_is_one_and_deep_solid_is_zero(rng):
    vol = rng.random((10, 10, 10)).astype(np.float32)
    assert np.all(local_ambient_occlusion(vol, np.zeros(TEXELS, np.float32), (1, 1, 1)) == 1.0)
    solid = np.ones((24, 24, 24), np.float32)
    lao = local_ambient_occlusion(
        solid,
        np.linspace(0, 1, TEXELS, dtype=np.float32),
        (1, 1, 1),
        AOSettings(rays=16, ray_length_factor=0.2),
    )
    assert np.all(lao[3:-3, 3:-3, 3:-3] == 0.0)


def test_boundary_light_with_ground_truth_sampling_is_ground_truth(rng):
    vol = smooth_random_volume(rng, (16, 14, 15))
    st = AOSettings(rays=512)
    lao = local_ambient_occlusion(vol, ramp_lut(), (1.0, 0.8, 0.8), st, light="boundary")
    gt = monte_carlo_ao(vol, ramp_lut(), (1.0, 0.8, 0.8), st)
    assert np.abs(lao - gt).max() <= 1e-6


def test_spread_light_is_never_darker_than_boundary(rng):
    vol = smooth_random_volume(rng, (16, 16, 16))
    st = AOSettings(rays=32, ray_length_factor=0.4)
    spread = local_ambient_occlusion(vol, ramp_lut(), (1, 1, 1), st, light="spread")
    boundary = local_ambient_occlusion(vol, ramp_lut(), (1, 1, 1), st, light="boundary")
    assert np.all(spread >= boundary - 1e-6)
    assert (spread - boundary).mean() > 0.01  # and strictly brighter on average


def test_opaque_wall_gives_samples_before_it_over_m():
    # One ray (Fibonacci N = 1 is +x). Voxels x ≥ 30 are opaque; the step TF makes any sample
    # that reads them opaque. Voxel i = 10's samples sit at index q = 11.5 + 0.5 m.
    vol = np.zeros((4, 4, 40), np.float32)
    vol[:, :, 30:] = 1.0
    lut = (np.linspace(0, 1, TEXELS) >= 0.25).astype(np.float32)
    st = AOSettings(rays=1, ray_length_factor=0.5)
    M = ray_geometry(vol.shape, (1, 1, 1), st).samples
    n = sum(1 for m in range(M) if 11.5 + 0.5 * m <= 29.0)  # samples that read only zeros
    assert 0 < n < M and 10.5 + 1.5 + 0.5 * (M - 1) < 40  # the wall is reached inside the box
    spread = local_ambient_occlusion(vol, lut, (1, 1, 1), st, light="spread")
    boundary = local_ambient_occlusion(vol, lut, (1, 1, 1), st, light="boundary")
    assert spread[2, 2, 10] == pytest.approx(n / M, abs=1e-6)
    assert boundary[2, 2, 10] == 0.0


def test_unknown_light_is_refused(rng):
    with pytest.raises(DvaoError):
        local_ambient_occlusion(rng.random((4, 4, 4)), ramp_lut(), (1, 1, 1), light="sideways")
