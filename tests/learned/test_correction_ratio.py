"""``dvao.nn.denoiser.correction_ratio``: known values, and the hint it is computed from."""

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


def test_mc_16_at_1_is_the_denoisers_hint_bit_for_bit():
    """The script computes the ratio from ``mc-16@1``: it must be the hint the network saw."""
    import dvao
    from dvao.infer import _denoiser, ambient_occlusion, resolve_model
    from dvao.volume import Volume
    from dvao.volume.resample import resize_trilinear
    from dvao.volume.volume import normalize

    sample = dvao.load_volume(dvao.samples.SAMPLE_VOLUME)
    v = normalize(Volume(resize_trilinear(sample.data, (40, 40, 40))))
    tf = dvao.read_tf("ramp", v)
    net = _denoiser(str(resolve_model("default")), "cpu", "float32")
    assert (net.hint_rays, net.hint_step) == (16, 1.0)
    out, hint = np.empty(v.shape, np.float32), np.empty(v.shape, np.float32)
    net.run(lambda s: v.data[s], v.shape, v.spacing, tf, out, hint)
    np.testing.assert_array_equal(hint, ambient_occlusion(v, tf, "mc-16@1").ao)
