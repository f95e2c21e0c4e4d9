"""Histogram peaks: hand-made histograms with known persistence and a brute-force reference."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dvao.errors import DvaoError
from dvao.tf.peaks import histogram_peaks, persistent_peaks


def brute_force_persistence(h: np.ndarray) -> dict[int, float]:
    """Persistence of each strict local maximum of a sequence of distinct values.

    A peak at ``i`` dies at the highest "saddle" on the way to a higher bin: on each side, the
    lowest value between ``i`` and the nearest higher bin (no higher bin: that side is closed).
    The global maximum dies at 0.
    """
    out = {}
    n = len(h)
    for i in range(n):
        if (i > 0 and h[i - 1] >= h[i]) or (i < n - 1 and h[i + 1] >= h[i]):
            continue
        saddles = []
        for step in (-1, 1):
            j, low = i + step, h[i]
            while 0 <= j < n and h[j] <= h[i]:
                low = min(low, h[j])
                j += step
            if 0 <= j < n:
                saddles.append(low)
        out[i] = h[i] - max(saddles) if saddles else h[i]
    return out


def test_hand_made_histogram():
    #         0  1  2  3  4  5  6
    counts = [0, 3, 1, 5, 2, 4, 0]
    # 5 at bin 3 never dies (5); 4 at bin 5 merges at 2 (2); 3 at bin 1 merges at 1 (2).
    assert persistent_peaks(counts) == [(3, 5.0, 5.0), (5, 4.0, 2.0), (1, 3.0, 2.0)]


def test_plateau_is_one_peak_born_at_its_left_end():
    assert persistent_peaks([0, 2, 2, 2, 0]) == [(1, 2.0, 2.0)]
    assert persistent_peaks([1, 1, 1]) == [(0, 1.0, 1.0)]


def test_equal_peaks_elder_rule():
    # Two peaks of height 4 merging at 1: the left one (swept first) survives.
    assert persistent_peaks([0, 4, 1, 4, 0]) == [(1, 4.0, 4.0), (3, 4.0, 3.0)]


def test_monotone_has_one_peak_at_the_top():
    assert persistent_peaks(np.arange(10.0)) == [(9, 9.0, 9.0)]


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(0, 1000, allow_nan=False), min_size=1, max_size=60, unique=True))
def test_matches_brute_force_on_distinct_values(values):
    h = np.array(values)
    got = {i: p for i, _, p in persistent_peaks(h)}
    ref = brute_force_persistence(h)
    assert got.keys() == ref.keys()
    for i in ref:
        assert got[i] == pytest.approx(ref[i], abs=1e-9)


def test_histogram_peaks_two_modes_and_air():
    rng = np.random.default_rng(0)
    air = np.zeros(500_000)  # the air peak at 0 must be ignored
    x = np.concatenate([air, rng.normal(0.3, 0.02, 100_000), rng.normal(0.7, 0.03, 50_000)])
    peaks = histogram_peaks(np.clip(x, 0, 1), max_peaks=2)
    assert [round(p["position"], 1) for p in peaks] == [0.3, 0.7]
    assert peaks[0]["relative_persistence"] == 1.0
    assert 0.3 < peaks[1]["relative_persistence"] < 0.9
    assert all(p["persistence"] <= p["height"] for p in peaks)
    assert peaks == sorted(peaks, key=lambda p: -p["persistence"])


def test_quantised_data_is_smoothed_automatically():
    rng = np.random.default_rng(1)
    x = np.concatenate([rng.normal(0.3, 0.03, 100_000), rng.normal(0.7, 0.05, 50_000)])
    x8 = np.round(np.clip(x, 0, 1) * 255) / 255  # an 8-bit volume: a comb in 1000 bins
    raw = histogram_peaks(x8, smooth=0)
    auto = histogram_peaks(x8)
    assert len(raw) > 100  # one peak per occupied level
    assert abs(auto[0]["position"] - 0.3) < 0.01 and abs(auto[1]["position"] - 0.7) < 0.01
    assert auto[2]["relative_persistence"] < 0.01


def test_edges_are_excluded_and_sparse_values_stay_apart():
    x = np.array([0.01, 0.01, 1.0, 1.0, 0.5, 0.2], dtype=np.float32)  # 0.01 and 1.0: excluded
    peaks = histogram_peaks(x)
    assert sorted(round(p["position"], 2) for p in peaks) == [0.2, 0.5]
    assert peaks[0]["persistence"] == pytest.approx(peaks[1]["persistence"])


def test_bin_centres_and_range():
    x = np.full(100, 0.5 + 1e-9)
    (p,) = histogram_peaks(x, bins=10, lo=0.0, hi=1.0)
    assert p["bin"] == 5 and p["position"] == pytest.approx(0.55)
    assert p["height"] == 100 and p["persistence"] == 100


@pytest.mark.parametrize(
    "data", [np.zeros((4, 4, 4)), np.ones((4, 4, 4)), np.array([0.0, 1.0] * 10)]
)
def test_constant_and_binary_have_no_peaks(data):
    assert histogram_peaks(data) == []


def test_bad_arguments():
    with pytest.raises(DvaoError):
        histogram_peaks(np.zeros(3), bins=1)
    with pytest.raises(DvaoError):
        histogram_peaks(np.zeros(3), lo=0.5, hi=0.5)
    with pytest.raises(DvaoError):
        histogram_peaks(np.array(["a"]))
    with pytest.raises(DvaoError):
        persistent_peaks([1.0, np.nan])
    # NaN voxels are ignored, not an error.
    assert len(histogram_peaks(np.array([np.nan, 0.5, 0.5]))) == 1
