"""The guided filter (dvao.ao.filter) against its closed-form limits."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import uniform_filter

from dvao.ao.filter import guided_filter
from dvao.errors import DvaoError


def test_a_constant_volume_stays_constant(rng):
    guide = rng.random((12, 13, 14)).astype(np.float32)
    ao = np.full(guide.shape, 0.37, np.float32)
    np.testing.assert_allclose(guided_filter(ao, guide, 2, 1e-2), 0.37, atol=1e-6)


def test_huge_eps_is_two_box_filters(rng):
    # a → 0, b → ⟨p⟩, q → ⟨⟨p⟩⟩
    guide = rng.random((12, 13, 14)).astype(np.float32)
    ao = rng.random(guide.shape).astype(np.float32)
    want = uniform_filter(uniform_filter(ao, 5, mode="nearest"), 5, mode="nearest")
    np.testing.assert_allclose(guided_filter(ao, guide, 2, 1e9), want, atol=1e-5)


def test_small_eps_keeps_an_input_that_is_linear_in_the_guide(rng):
    # p = 0.2 + 0.5 I is reproduced exactly when ε → 0 (the filter's defining property)
    guide = rng.random((12, 13, 14)).astype(np.float32)
    ao = (0.2 + 0.5 * guide).astype(np.float32)
    np.testing.assert_allclose(guided_filter(ao, guide, 2, 1e-8), ao, atol=2e-3)


def test_edges_of_the_guide_are_kept():
    guide = np.zeros((16, 16, 16), np.float32)
    guide[:, :, 8:] = 1.0
    ao = np.where(guide > 0, 0.2, 0.9).astype(np.float32)
    out = guided_filter(ao, guide, 2, 1e-4)
    assert abs(out[8, 8, 7] - 0.9) < 0.01 and abs(out[8, 8, 8] - 0.2) < 0.01
    box = uniform_filter(ao, 5, mode="nearest")
    assert abs(box[8, 8, 8] - 0.2) > 0.2  # plain smoothing would blur the step


def test_bad_arguments(rng):
    a = rng.random((4, 4, 4)).astype(np.float32)
    with pytest.raises(DvaoError):
        guided_filter(a, a[:3], 1, 1e-2)
    with pytest.raises(DvaoError):
        guided_filter(a, a, -1, 1e-2)
    with pytest.raises(DvaoError):
        guided_filter(a, a, 1, 0.0)
