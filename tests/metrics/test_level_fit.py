"""level_fit: the slope and correlation of predicted on true per-item AO levels."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import linregress

from dvao.errors import DvaoError
from dvao.metrics import level_fit


def test_an_affine_prediction_has_its_slope_and_correlation_one():
    t = np.array([0.03, 0.2, 0.5, 0.92])
    r = level_fit(t, 0.5 * t + 0.1)
    assert r["slope"] == pytest.approx(0.5, abs=1e-12)
    assert r["correlation"] == pytest.approx(1.0, abs=1e-12)
    assert r["truth_levels"] == [0.03, 0.92]
    assert r["predicted_levels"] == pytest.approx([0.115, 0.56])


def test_one_level_for_every_item_has_slope_zero():
    r = level_fit([0.1, 0.5, 0.9], [0.3, 0.3, 0.3])
    assert r["slope"] == pytest.approx(0.0, abs=1e-12)
    assert math.isnan(r["correlation"])


def test_noisy_levels_match_scipys_regression():
    rng = np.random.default_rng(0)
    t = rng.uniform(0, 1, 30)
    p = 0.3 * t + 0.4 + rng.normal(0, 0.05, 30)
    ref = linregress(t, p)
    r = level_fit(t, p)
    assert r["slope"] == pytest.approx(ref.slope, rel=1e-10)
    assert r["correlation"] == pytest.approx(ref.rvalue, rel=1e-10)


@pytest.mark.parametrize(
    "truth, pred, match",
    [
        ([0.1], [0.2], "two 1-D series"),
        ([0.1, 0.2], [0.2], "two 1-D series"),
        ([0.1, float("nan")], [0.2, 0.3], "NaN"),
        ([0.4, 0.4], [0.2, 0.3], "every true level is the same"),
    ],
)
def test_bad_series_are_refused(truth, pred, match):
    with pytest.raises(DvaoError, match=match):
        level_fit(truth, pred)
