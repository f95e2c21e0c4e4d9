"""Monte Carlo AO of some slices, and of a volume slab by slab, equals the whole grid's there:
every voxel casts the same rays, so a sub-volume holding the rays' reach gives the same sums."""

from __future__ import annotations

import numpy as np
import pytest

from dvao.ao import GROUND_TRUTH, monte_carlo_ao, monte_carlo_ao_in_slabs, ray_reach
from dvao.ao.monte_carlo import slab_for
from dvao.errors import DvaoError
from dvao.tf import TransferFunction


def _scan(shape=(60, 40, 36)) -> np.ndarray:
    z, y, x = np.mgrid[: shape[0], : shape[1], : shape[2]].astype(np.float32)
    data = np.sin(z / 5.0) * np.cos(y / 4.0) * np.sin(x / 3.5) + 0.004 * z
    return ((data - data.min()) / (data.max() - data.min())).astype(np.float32)


LUT = TransferFunction([(0.0, 0.0), (0.5, 0.0), (0.7, 0.8), (1.0, 0.9)]).lookup_table()
SETTINGS = GROUND_TRUTH.replace(rays=12, step=1.0)
SPACING = (1.4, 1.0, 0.8)


@pytest.fixture(scope="module")
def whole():
    data = _scan()
    return data, monte_carlo_ao(data, LUT, SPACING, SETTINGS)


def test_some_slices_are_the_whole_grids_values_there(whole):
    data, ao = whole
    assert ao.min() < 0.8  # the TF occludes
    np.testing.assert_array_equal(
        monte_carlo_ao(data, LUT, SPACING, SETTINGS, slices=(9, 31)), ao[9:31]
    )


@pytest.mark.parametrize("slab", [1, 7, 16, 60])
def test_slab_by_slab_equals_the_whole(whole, slab):
    data, ao = whole
    out = np.full_like(ao, -1.0)
    reads = []

    def read(z0, z1):
        reads.append((z0, z1))
        return data[z0:z1]

    monte_carlo_ao_in_slabs(read, data.shape, LUT, SPACING, SETTINGS, out, slab=slab)
    np.testing.assert_array_equal(out, ao)
    reach = ray_reach(data.shape, SPACING, SETTINGS)[0]
    assert reach < data.shape[0]  # the slabs really read sub-volumes
    assert max(z1 - z0 for z0, z1 in reads) <= slab + 2 * reach


def test_a_sub_volume_one_voxel_short_of_the_reach_differs(whole):
    """The reach is needed: slabs reading one slice less beyond them give other values."""
    data, ao = whole
    reach = ray_reach(data.shape, SPACING, SETTINGS)[0]
    z0, z1 = 24, 32
    short = data[z0 - reach + 3 : z1 + reach - 3]
    part = monte_carlo_ao(
        short,
        LUT,
        SPACING,
        SETTINGS,
        unit=min(SPACING),
        diagonal=float(np.sqrt(sum((n * s) ** 2 for n, s in zip(data.shape, SPACING)))),
        slices=(reach - 3, reach - 3 + z1 - z0),
    )
    assert not np.array_equal(part, ao[z0:z1])


def test_skip_and_done_resume_a_slab_run(whole):
    data, ao = whole
    out = np.full_like(ao, -1.0)
    done = []
    monte_carlo_ao_in_slabs(
        lambda a, b: data[a:b], data.shape, LUT, SPACING, SETTINGS, out, slab=16,
        skip=lambda a, b: a == 16, done=lambda a, b: done.append((a, b)),
    )  # fmt: skip
    assert done == [(0, 16), (32, 48), (48, 60)]
    assert (out[16:32] == -1).all()
    np.testing.assert_array_equal(out[:16], ao[:16])


def test_slab_for_takes_the_whole_depth_when_it_fits_and_bounds_it_otherwise():
    assert slab_for((64, 64, 64), (1.0, 1.0, 1.0), SETTINGS) == 64
    slab = slab_for((512, 512, 512), (1.0, 1.0, 1.0), SETTINGS)
    assert 8 <= slab < 512


def test_bad_slices_and_slabs_are_refused(whole):
    data, _ = whole
    with pytest.raises(DvaoError, match="slices"):
        monte_carlo_ao(data, LUT, SPACING, SETTINGS, slices=(5, 99))
    with pytest.raises(DvaoError, match="slab"):
        monte_carlo_ao_in_slabs(lambda a, b: data[a:b], data.shape, LUT, SPACING, SETTINGS,
                                np.empty_like(data), slab=0)  # fmt: skip
