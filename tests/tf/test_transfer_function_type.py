"""The TransferFunction type: lookup table, classification, bounding box."""

import numpy as np
import pytest

from dvao.errors import DvaoError
from dvao.tf import TransferFunction, classify, lookup, opacity_bounding_box


def ramp_tf():
    return TransferFunction([[0.2, 0.0], [0.6, 0.8], [1.0, 0.8]])


def test_lookup_table_convention():
    lut = ramp_tf().lookup_table(4096)
    assert lut.shape == (4096,) and lut.dtype == np.float32
    # texel t holds the opacity at t / 4095
    t = 2047
    assert lut[t] == pytest.approx(0.8 * (t / 4095 - 0.2) / 0.4, abs=1e-6)
    assert lut[0] == 0 and lut[-1] == pytest.approx(0.8)


def test_lookup_interpolates_between_texels_and_clamps():
    lut = np.array([0.0, 1.0, 0.5], dtype=np.float32)  # texels at 0, 0.5, 1
    np.testing.assert_allclose(
        lookup(lut, np.array([0.25, 0.75, -1.0, 2.0])), [0.5, 0.75, 0.0, 0.5]
    )


def test_classify_matches_exact_tf_to_rasterisation_error():
    tf = ramp_tf()
    v = np.random.default_rng(0).random((8, 8, 8), dtype=np.float32)
    # piecewise linear with kinks: the 4096-texel LUT is exact except within one texel of a kink
    np.testing.assert_allclose(classify(v, tf), tf.opacity(v), atol=0.8 / 0.4 / 4095)


def test_step_tf_is_allowed_once():
    tf = TransferFunction([[0.0, 0.0], [0.5, 0.0], [0.5, 1.0], [1.0, 1.0]])
    assert tf.opacity(0.49) == 0 and tf.opacity(0.51) == 1
    with pytest.raises(DvaoError, match="more than twice"):
        TransferFunction([[0.5, 0.0], [0.5, 0.5], [0.5, 1.0]])


@pytest.mark.parametrize(
    "points, message",
    [
        ([[0.5, 0.1], [0.2, 0.3]], "sorted"),
        ([[-0.1, 0.1]], r"\[0, 1\]"),
        ([[0.1, 1.5]], "values must lie"),
        ([[0.1, np.nan]], "NaN"),
        ([], "at least one"),
        ([[0.1, 0.2, 0.3]], "rows of 2"),
    ],
)
def test_malformed_tfs_are_refused(points, message):
    with pytest.raises(DvaoError, match=message):
        TransferFunction(points)


def test_to_normalized_reexpresses_data_space_points():
    # A TF made for data range [0, 100] applied to a volume normalised over [-100, 100].
    tf = TransferFunction([[0.0, 0.0], [0.5, 1.0], [1.0, 1.0]], data_range=(0, 100))
    n = tf.to_normalized(-100, 100)
    # data value 50 (old x 0.5) -> new x 0.75; data values below 0 keep the TF's end value 0
    assert n.opacity(0.75) == pytest.approx(1.0)
    assert n.opacity(0.625) == pytest.approx(0.5)
    assert n.opacity(0.25) == pytest.approx(0.0)
    assert n.data_range == (-100, 100)


def test_opacity_bounding_box():
    op = np.zeros((5, 6, 7), dtype=np.float32)
    assert opacity_bounding_box(op) is None
    op[1, 2, 3] = 0.1
    op[3, 4, 5] = 0.5
    assert opacity_bounding_box(op) == ((1, 4), (2, 5), (3, 6))
    assert opacity_bounding_box(op, threshold=0.2) == ((3, 4), (4, 5), (5, 6))


def test_interpolation_matches_numpy_without_steps_and_is_exact_at_steps():
    rng = np.random.default_rng(3)
    x = np.sort(rng.random(12))
    y = rng.random(12)
    tf = TransferFunction(np.column_stack([x, y]))
    v = rng.random(1000)
    np.testing.assert_allclose(tf.opacity(v), np.interp(v, x, y), atol=1e-15)
    step = TransferFunction([[0.0, 0.2], [0.5, 0.4], [0.5, 0.9], [1.0, 0.9]])
    assert step.opacity(0.5) == 0.9  # right-continuous
    assert step.opacity(0.25) == pytest.approx(0.3, abs=1e-15)
    assert step.opacity(np.nextafter(0.5, 0)) == pytest.approx(0.4, abs=1e-12)


def test_the_fast_lookup_gives_the_numpy_passes_bits():
    """Large float32 inputs go through a numba kernel; it must equal the NumPy reading (clamp,
    scale by R − 1, truncate, interpolate, all in float32) bit for bit, out of range included."""
    from dvao.tf.transfer_function import FAST_LOOKUP

    rng = np.random.default_rng(0)
    lut = rng.random(4096).astype(np.float32)
    x = (rng.random(17 * (FAST_LOOKUP // 16)).astype(np.float32) * 1.2 - 0.1).reshape(-1, 17)
    x.flat[:5] = [0.0, 1.0, 0.5, 1 / 4095, np.nextafter(np.float32(1), np.float32(0))]
    pos = np.clip(x, 0.0, 1.0) * np.float32(4095)
    i0 = np.minimum(pos.astype(np.int64), 4094)
    frac = pos - i0.astype(np.float32)
    want = (lut[i0] * (1 - frac) + lut[i0 + 1] * frac).astype(np.float32)
    got = lookup(lut, x)
    assert got.shape == x.shape and got.dtype == np.float32
    assert np.array_equal(got, want)
    assert np.array_equal(lookup(lut, x[:10]), want[:10])  # the NumPy path, small inputs
