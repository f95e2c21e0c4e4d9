"""Monte Carlo AO marched on a coarser grid (:mod:`dvao.ao.coarse`): the averaging and the
trilinear read-back are exact where their answer is known, any box reads the whole grid's values
bit for bit, and the coarse march keeps the ground truth's limits and follows it on smooth data."""

from __future__ import annotations

import numpy as np
import pytest

from dvao.ao import GROUND_TRUTH, monte_carlo_ao
from dvao.ao.coarse import (
    block_mean,
    check_factor,
    coarse_settings,
    coarse_shape,
    march_coarse,
    monte_carlo_ao_coarse,
    upsample,
)
from dvao.errors import DvaoError

HINT = GROUND_TRUTH.replace(rays=32, step=1.0)
RAMP = np.linspace(0.0, 1.0, 4096, dtype=np.float32)  # opacity = intensity


def test_block_mean_averages_whole_and_cut_blocks():
    a = np.random.default_rng(0).random((7, 6, 5)).astype(np.float32)
    m = block_mean(a, 2)
    assert m.shape == coarse_shape(a.shape, 2) == (4, 3, 3)
    np.testing.assert_allclose(m[1, 2, 0], a[2:4, 4:6, 0:2].mean(), rtol=1e-6)
    np.testing.assert_allclose(m[3, 2, 2], a[6, 4:6, 4].mean(), rtol=1e-6)  # a block cut by 3 faces
    np.testing.assert_allclose(block_mean(a, 4)[1, 1, 1], a[4:, 4:, 4:].mean(), rtol=1e-6)
    assert np.array_equal(block_mean(a, 1), a)


@pytest.mark.parametrize("factor", [2, 4])
def test_upsample_reproduces_linear_functions_inside_and_constants_everywhere(factor):
    shape = (8 * factor + 3, 5 * factor, 6 * factor + 1)
    small = coarse_shape(shape, factor)
    # a linear function of the fine index, sampled at the coarse voxels' centres
    centres = [(np.arange(n) + 0.5) * factor - 0.5 for n in small]
    zc, yc, xc = np.meshgrid(*centres, indexing="ij")
    coarse = (0.01 * zc - 0.02 * yc + 0.005 * xc + 0.3).astype(np.float32)
    fine = upsample(coarse, factor, shape)
    z, y, x = np.meshgrid(*[np.arange(n, dtype=np.float64) for n in shape], indexing="ij")
    want = 0.01 * z - 0.02 * y + 0.005 * x + 0.3
    inner = tuple(slice(factor, (m - 1) * factor - factor) for m in small)
    np.testing.assert_allclose(fine[inner], want[inner], atol=1e-5)
    flat = upsample(np.full(small, 0.625, np.float32), factor, shape)
    assert flat.shape == shape and np.all(flat == np.float32(0.625))


def test_any_box_reads_the_whole_grids_values_bit_for_bit():
    shape = (37, 30, 21)
    coarse = np.random.default_rng(1).random(coarse_shape(shape, 2)).astype(np.float32)
    whole = upsample(coarse, 2, shape)
    for box in [
        (slice(0, 37), slice(0, 30), slice(0, 21)),
        (slice(5, 22), slice(3, 30), slice(1, 2)),
        (slice(36, 37), slice(0, 1), slice(13, 21)),
    ]:
        assert np.array_equal(upsample(coarse, 2, shape, box), whole[box])
    with pytest.raises(DvaoError, match="does not belong"):
        upsample(coarse, 2, (40, 30, 21))


def test_the_coarse_march_keeps_the_ground_truths_limits():
    empty = np.zeros((40, 36, 32), np.float32)
    assert np.all(monte_carlo_ao_coarse(empty, RAMP, (1, 1, 1), HINT, 2) == 1.0)
    solid = np.ones((48, 48, 48), np.float32)
    deep = monte_carlo_ao_coarse(solid, RAMP, (1, 1, 1), HINT, 2)[16:32, 16:32, 16:32]
    assert deep.max() <= 0.02  # deep inside an opaque solid: (nearly) fully occluded
    half = np.zeros((48, 48, 48), np.float32)
    half[:24] = 1.0  # an opaque half-space below z = 24
    face = monte_carlo_ao_coarse(half, RAMP, (1, 1, 1), HINT, 2)[26, 16:32, 16:32]
    assert 0.4 <= face.mean() <= 0.6  # just outside a flat face: about half the sphere is free


def test_the_coarse_hint_follows_the_fine_one_on_smooth_data_at_a_sixteenth_of_the_samples():
    z, y, x = np.mgrid[:96, :96, :96].astype(np.float32)
    r = np.sqrt((z - 48) ** 2 + (y - 44) ** 2 + (x - 50) ** 2)
    data = np.clip((30 - r) / 8, 0, 1).astype(np.float32)  # a soft ball
    lut = np.clip((RAMP - 0.2) * 0.8, 0, 1).astype(np.float32)
    fine = monte_carlo_ao(data, lut, (1.0, 1.0, 1.0), HINT)
    coarse = monte_carlo_ao_coarse(data, lut, (1.0, 1.0, 1.0), HINT, 2)
    assert fine.min() < 0.6  # the ball occludes
    assert np.abs(coarse - fine).mean() <= 0.02
    assert abs(float(coarse.mean() - fine.mean())) <= 0.01
    marched = coarse_settings(HINT, 2)
    assert marched.step == 2.0 and marched.offset == HINT.offset + 1  # one step per coarse voxel


def test_the_coarse_march_reads_the_volume_in_slabs_of_whole_blocks():
    data = np.random.default_rng(2).random((45, 20, 18)).astype(np.float32)
    reads = []

    def read(z0, z1):
        reads.append((z0, z1))
        return data[z0:z1]

    lut = (RAMP * 0.3).astype(np.float32)
    slabbed = march_coarse(read, data.shape, lut, (1.0, 1.0, 1.0), HINT, 2, slab_slices=10)
    assert reads == [(0, 10), (10, 20), (20, 30), (30, 40), (40, 45)]
    whole = march_coarse(lambda a, b: data[a:b], data.shape, lut, (1.0, 1.0, 1.0), HINT, 2)
    assert np.array_equal(slabbed, whole)


@pytest.mark.parametrize("factor", [0, 3, 8, True])
def test_a_bad_factor_is_refused(factor):
    with pytest.raises(DvaoError, match="coarsening factor"):
        check_factor(factor)
