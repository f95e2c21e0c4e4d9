"""``dvao.nn.denoiser.correction_ratio``: known values, and the front door's record."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dvao.nn.denoiser import correction_ratio


def test_known_values():
    hint = np.full((8, 8, 8), 0.5)
    opacity = np.zeros((8, 8, 8))
    opacity[2:6, 2:6, 2:6] = 0.3  # the TF's box: the inner 4³
    rays = 16
    noise = math.sqrt((0.25 + 0.25 / rays) / rays)
    assert correction_ratio(hint, hint, rays, opacity) == 0.0
    moved = hint.copy()
    moved[2:6, 2:6, 2:6] += 0.1
    moved[0, 0, 0] = 1.0  # outside the box: not counted
    assert correction_ratio(moved, hint, rays, opacity) == pytest.approx(0.1 / noise)
    # a hint of 0 or 1 still has half a ray's step of noise
    ones = np.ones((8, 8, 8))
    assert correction_ratio(ones - 0.05, ones, rays, opacity) == pytest.approx(
        0.05 / math.sqrt(0.25 / rays / rays)
    )
    assert math.isnan(correction_ratio(hint, hint, rays, np.zeros((8, 8, 8))))


def test_the_front_door_records_it():
    import dvao

    volume = dvao.load_volume(dvao.samples.SAMPLE_VOLUME)
    from dvao.volume import Volume
    from dvao.volume.resample import resize_trilinear
    from dvao.volume.volume import normalize

    small = normalize(Volume(resize_trilinear(volume.data, (32, 32, 32))))
    r = dvao.ambient_occlusion(small, dvao.read_tf("ramp", small), "dvao")
    assert 0 < r.record["correction_ratio"] < 10
