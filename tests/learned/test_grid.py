"""resample_to_grid: a resampled volume covers the same world box as its source."""

from __future__ import annotations

import numpy as np
import pytest

from dvao.errors import DvaoError
from dvao.volume import Volume
from dvao.volume.grid import grid_shape, resample_to_grid


def test_box_and_first_voxel_centre_are_kept():
    v = Volume(np.zeros((10, 20, 40), np.float32), spacing=(3.0, 2.0, 1.0), origin=(5.0, 6.0, 7.0))
    r = resample_to_grid(v, 20)
    assert r.shape == (5, 10, 20)
    assert r.extent_mm == pytest.approx(v.extent_mm)
    # box start = origin - spacing/2 along each index axis (x, y, z) is unchanged
    start = np.array(v.origin) - np.array(v.spacing[::-1]) / 2
    assert np.array(r.origin) - np.array(r.spacing[::-1]) / 2 == pytest.approx(start)
    assert r.meta["grid"] == 20


def test_upsampling_and_the_same_shape():
    v = Volume(np.arange(8, dtype=np.float32).reshape(2, 2, 2))
    assert resample_to_grid(v, 4).shape == (4, 4, 4)
    assert resample_to_grid(v, 2).data is v.data or np.array_equal(
        resample_to_grid(v, 2).data, v.data
    )


def test_bad_grids():
    for bad in (1, 0, -5, 2.5, True):
        with pytest.raises(DvaoError):
            grid_shape((4, 4, 4), bad)
