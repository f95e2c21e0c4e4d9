"""The Volume type, normalisation, cropping and resizing."""

import numpy as np
import pytest

from dvao.errors import DvaoError
from dvao.volume import Volume, box_spacing, crop, normalize, resize_trilinear


def test_volume_keeps_float32_c_order_and_geometry():
    data = np.arange(2 * 3 * 4, dtype=np.int16).reshape(2, 3, 4)
    v = Volume(data, spacing=(2.5, 1.4, 1.4), origin=(1, 2, 3))
    assert v.data.dtype == np.float32 and v.data.flags.c_contiguous
    assert v.shape == (2, 3, 4)
    assert v.world_spacing == pytest.approx((2.5 / 1.4, 1.0, 1.0))
    assert v.extent_mm == pytest.approx((5.0, 4.2, 5.6))


@pytest.mark.parametrize(
    "data, message",
    [
        (np.zeros((4, 4)), "3 dimensions"),
        (np.zeros((1, 4, 4)), "at least 2 voxels"),
        (np.zeros((4, 4, 4), dtype=np.complex64), "real number"),
    ],
)
def test_volume_rejects_bad_arrays(data, message):
    with pytest.raises(DvaoError, match=message):
        Volume(data)


def test_volume_rejects_bad_spacing():
    with pytest.raises(DvaoError, match="spacing"):
        Volume(np.zeros((2, 2, 2)), spacing=(1, 0, 1))


def test_normalize_minmax_and_window():
    data = (
        np.array([-1024, 0, 1000, 3071], dtype=np.float32)
        .reshape(1, 1, 4)
        .repeat(2, 0)
        .repeat(2, 1)
    )
    v = Volume(data)
    n = normalize(v)
    assert n.data.min() == 0 and n.data.max() == 1
    assert n.meta["normalization"] == {"rule": "minmax", "low": -1024.0, "high": 3071.0}
    w = normalize(v, window=(-1024, 3071))
    # The authors' rule: stored value (HU + 1024) / 4095.
    np.testing.assert_allclose(w.data[0, 0], (data[0, 0] + 1024) / 4095, rtol=1e-6)
    c = normalize(v, window=(0, 1000))
    assert c.data[0, 0, 0] == 0 and c.data[0, 0, 3] == 1  # clipped


def test_normalize_refuses_nan_and_constant_maps_to_zero():
    data = np.zeros((2, 2, 2), dtype=np.float32)
    assert normalize(Volume(data + 7)).data.max() == 0
    data[0, 0, 0] = np.nan
    with pytest.raises(DvaoError, match="NaN"):
        normalize(Volume(data))
    with pytest.raises(DvaoError, match="window"):
        normalize(Volume(np.zeros((2, 2, 2))), window=(1, 1))


def test_crop_and_box_spacing():
    data = np.arange(4 * 5 * 6, dtype=np.float32).reshape(4, 5, 6)
    box = ((1, 3), (0, 5), (2, 6))
    c = crop(data, box)
    np.testing.assert_array_equal(c, data[1:3, :, 2:6])
    assert box_spacing(box, (2.0, 1.0, 1.0), (4, 10, 8)) == pytest.approx((1.0, 0.5, 0.5))


def test_resize_trilinear_cell_centred():
    # A linear ramp along x stays a linear ramp with cell-centred sampling: values at the new
    # centres x' = (i + 0.5) * 8/16 - 0.5 in old index units, clamped at the borders.
    ramp = np.tile(np.arange(8, dtype=np.float32), (2, 2, 1))
    out = resize_trilinear(ramp, (2, 2, 16))
    expected = np.clip((np.arange(16) + 0.5) * 0.5 - 0.5, 0, 7)
    np.testing.assert_allclose(out[0, 0], expected, atol=1e-6)
    # Downsampling by 2 of a ramp averages neighbours.
    down = resize_trilinear(ramp, (2, 2, 4))
    np.testing.assert_allclose(down[0, 0], [0.5, 2.5, 4.5, 6.5], atol=1e-6)
    assert resize_trilinear(ramp, ramp.shape) is not None


def test_atomic_write_keeps_old_file_on_failure_and_uses_umask(tmp_path):
    from dvao.atomic import atomic_path, atomic_write_text

    target = tmp_path / "out.json"
    atomic_write_text(target, "old")
    assert oct(target.stat().st_mode & 0o777) == oct(0o666 & ~_umask())
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("boom")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]


def _umask():
    import os

    m = os.umask(0)
    os.umask(m)
    return m


def test_a_volume_larger_than_memory_is_refused_before_the_copy(monkeypatch):
    """A 2048³ view of one voxel (32 GiB as float32) is made without a MemoryError."""
    import numpy as np
    import pytest

    from dvao import resources
    from dvao.errors import DvaoError
    from dvao.volume import Volume

    monkeypatch.setattr(resources, "available_memory", lambda: 2**30)  # 1 GiB free
    with pytest.raises(DvaoError, match="4.0 GiB as float32"):
        Volume(np.broadcast_to(np.uint8(0), (1024, 1024, 1024)))
    assert Volume(np.zeros((64, 64, 64), np.uint8)).data.dtype == np.float32  # 1 MiB: fine
