"""The random trapezoid TF generator: fixed-seed numbers, distributions, geometry, replay."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dvao.errors import DvaoError
from dvao.tf.random import (
    VARIANTS,
    Trapezoid,
    random_transfer_function,
    sample_trapezoids,
    trapezoids_to_tf,
)

PEAKS = [0.3, 0.7, 0.5, 0.12, 0.9, 0.2, 0.05]

# Committed expectations: seed 12345 on PEAKS (center, h_top, h_bottom, w_inner, w_outer).
EXPECTED = {
    "paper": [
        (0.05, 0.7526211227398456, 0.2261480013574227, 0.01106809756304819, 0.021652216855948026),
        (0.3, 0.35340667176780227, 0.30205772672529974, 0.03380406943328701, 0.07086292036758772),
        (0.5, 0.8534422922159498, 0.28703882026329053, 0.066981613873979, 0.09539930366499864),
        (0.7, 0.3662511422931076, 0.25930038908655473, 0.021306389679014166, 0.026806076704334207),
    ],
    "authors-code": [
        (0.12, 0.17671834847528967, 0.15665726730006693, 0.034709170938810305, 0.04976556995510316),
        (0.3, 0.35340667176780227, 0.23899291245753287, 0.031978247617479305, 0.08176289115994607),
        (0.9, 0.3611782912560897, 0.07950796708965398, 0.006205555425985899, 0.076053534699706),
    ],
}


def trapezoid_opacity(t: Trapezoid, x: np.ndarray) -> np.ndarray:
    """Independent evaluation of one trapezoid from its definition (distance from the centre)."""
    d = np.abs(x - t.center)
    out = np.zeros_like(x)
    top = d <= t.w_inner
    side = (d > t.w_inner) & (d <= t.w_outer)
    ramp = (d > t.w_outer) & (d < t.w_outer + t.ramp)
    out[top] = t.h_top
    out[side] = t.h_top + (t.h_bottom - t.h_top) * (d[side] - t.w_inner) / (t.w_outer - t.w_inner)
    out[ramp] = t.h_bottom * (1 - (d[ramp] - t.w_outer) / t.ramp)
    return out


@pytest.mark.parametrize("variant", VARIANTS)
def test_fixed_seed_gives_committed_numbers(variant):
    got = [dataclasses.astuple(t)[:5] for t in sample_trapezoids(PEAKS, 12345, variant)]
    assert len(got) == len(EXPECTED[variant])
    for g, e in zip(got, EXPECTED[variant]):
        assert g == pytest.approx(e, rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("variant", VARIANTS)
def test_distributions_and_geometry(variant):
    counts = np.zeros(6, dtype=int)
    h_top, ratio_bottom, w_outer, ratio_inner = [], [], [], []
    for seed in range(600):
        traps = sample_trapezoids(PEAKS, seed, variant)
        counts[len(traps)] += 1
        for a, b in zip(traps, traps[1:]):
            assert a.center < b.center and a.support[1] <= b.support[0]  # disjoint, sorted
        for t in traps:
            assert t.center in PEAKS
            assert t.support[0] > 0.01 and t.support[1] < 1.0
            assert 0 <= t.h_bottom <= t.h_top and 0 <= t.w_inner <= t.w_outer
            h_top.append(t.h_top)
            w_outer.append(t.w_outer)
            ratio_bottom.append(t.h_bottom / t.h_top)
            ratio_inner.append(t.w_inner / t.w_outer)
        tf = trapezoids_to_tf(traps)
        x = np.linspace(0, 1, 4096)
        ref = np.max([trapezoid_opacity(t, x) for t in traps], axis=0)
        np.testing.assert_allclose(tf.opacity(x), ref, atol=1e-7)  # core nudges steps by 1e-12
    h_top, w_outer = np.array(h_top), np.array(w_outer)
    assert 0.1 <= h_top.min() and h_top.max() <= 0.9
    if variant == "paper":
        assert counts[0] == 0 and counts[5] > 0
        assert 0.01 <= w_outer.min() and w_outer.max() <= 0.1
        assert min(np.array(ratio_bottom) * h_top) >= 0.1 - 1e-12  # h_bottom ≥ 0.1
        assert min(np.array(ratio_inner) * w_outer) >= 0.01 - 1e-12  # w_inner ≥ 0.01
    else:
        assert counts[0] == 0 and counts[5] == 0 and counts[4] > 0
        assert 0.01 <= w_outer.min() and w_outer.max() <= 0.1
        # U(0, 1)·top and U(0, 1)·bottom: the ratios are uniform on [0, 1].
        assert abs(np.mean(ratio_bottom) - 0.5) < 0.03 and abs(np.mean(ratio_inner) - 0.5) < 0.03
    assert abs(np.mean(h_top) - 0.5) < 0.02


def test_paper_bottom_and_inner_ranges():
    # Single central peak: every draw is kept, so the raw distributions are visible.
    hb, ht, wi, wo = [], [], [], []
    for seed in range(2000):
        (t,) = sample_trapezoids([0.5], seed, "paper")
        hb.append(t.h_bottom), ht.append(t.h_top), wi.append(t.w_inner), wo.append(t.w_outer)
    hb, ht, wi, wo = map(np.array, (hb, ht, wi, wo))
    assert np.all(hb >= 0.1) and np.all(wi >= 0.01)
    # E[U(0.1, h_top)] = (0.1 + E[h_top]) / 2 = 0.3; E[U(0.01, w_outer)] = (0.01 + 0.055) / 2.
    assert abs(hb.mean() - 0.3) < 0.01 and abs(wi.mean() - 0.0325) < 0.002
    assert abs(wo.mean() - 0.055) < 0.002


def test_peak_too_close_to_air_or_top_is_rejected():
    with pytest.raises(DvaoError, match="no histogram peak"):
        sample_trapezoids([0.015, 0.999], 0, "paper")


def test_random_tf_records_everything_and_replays():
    levels = np.arange(256)
    counts = (
        2000 * np.exp(-0.5 * ((levels - 77) / 6.0) ** 2)
        + 900 * np.exp(-0.5 * ((levels - 179) / 9.0) ** 2)
    ).astype(np.int64)
    intensity = np.repeat(levels, counts) / 255.0
    tf = random_transfer_function(intensity, 3, data_range=(-1024.0, 3071.0))
    again = random_transfer_function(intensity, 3)
    np.testing.assert_array_equal(tf.opacity_points, again.opacity_points)
    assert tf.data_range == (-1024.0, 3071.0)
    m = tf.meta
    assert m["seed"] == 3 and m["variant"] == "paper" and m["generator"] == "dvao.tf.random"
    rebuilt = trapezoids_to_tf([Trapezoid(**d) for d in m["trapezoids"]])
    np.testing.assert_array_equal(rebuilt.opacity_points, tf.opacity_points)
    centres = sorted(p["position"] for p in m["peaks_used"])
    assert all(min(abs(c - 77 / 255), abs(c - 179 / 255)) < 0.01 for c in centres)
    assert len(tf.color_points) == 2 * len(m["trapezoids"])
    other = [random_transfer_function(intensity, s).opacity_points for s in range(4, 8)]
    assert not all(np.array_equal(o, tf.opacity_points) for o in other)


@pytest.mark.parametrize("data", [np.zeros((8, 8, 8)), (np.arange(512) % 2).reshape(8, 8, 8) * 1.0])
def test_constant_or_binary_volume_is_a_clear_error(data):
    with pytest.raises(DvaoError, match="constant or binary"):
        random_transfer_function(data, 0)


def test_bad_arguments():
    with pytest.raises(DvaoError, match="variant"):
        sample_trapezoids(PEAKS, 0, "nope")
    for seed in (-1, 1.5, "3", True):
        with pytest.raises(DvaoError, match="seed"):
            random_transfer_function(np.full(10, 0.5), seed)
    with pytest.raises(DvaoError):
        sample_trapezoids(["x"], 0)
    with pytest.raises(DvaoError, match="overlap"):
        trapezoids_to_tf(
            [Trapezoid(0.5, 0.5, 0.2, 0.01, 0.05), Trapezoid(0.55, 0.5, 0.2, 0.01, 0.05)]
        )
    with pytest.raises(DvaoError):
        trapezoids_to_tf([])


@pytest.mark.parametrize(
    "name,window",
    [
        ("qim3d-examples/bone_128x128x128.tif", None),
        ("totalsegmentator-example/example_ct.nii.gz", (-1024.0, 3071.0)),
        ("lidc2-chest-ct/LIDC2.mha", None),
    ],
)
def test_random_tfs_on_real_scans_make_structures_visible(shared_data, name, window):
    from dvao.tf import classify
    from dvao.volume.io import load_volume

    volume = load_volume(shared_data / name, window=window)
    for seed in range(8):
        for variant in VARIANTS:
            tf = random_transfer_function(volume.data, seed, variant)
            opacity = classify(volume.data, tf)
            visible = np.count_nonzero(opacity > 0) / opacity.size
            # Every TF shows something, but never the air around the object.
            assert 0 < visible < 0.95, (seed, variant, visible)
            assert tf.opacity(0.0) == 0 and tf.opacity(1.0) == 0
