import numpy as np
import pytest

from dvao.data.item import Item, read_item, read_item_meta, write_item
from dvao.errors import DvaoError


def test_item_round_trip_float16_volumes_float32_tf(tmp_path, rng):
    vols = [rng.random((8, 9, 10)).astype(np.float32) for _ in range(3)]
    texture = rng.random(4096).astype(np.float32)
    points = np.array([[0.0, 0.0], [0.3, 0.7], [1.0, 0.2]])
    item = Item(*vols, texture, points, meta={"name": "x", "crop_box": [[0, 8], [1, 9], [0, 10]]})
    write_item(tmp_path / "x.safetensors", item)
    back = read_item(tmp_path / "x.safetensors")
    for a, b in zip(vols, (back.intensity, back.opacity, back.ao)):
        assert b.dtype == np.float32 and b.shape == a.shape
        assert np.max(np.abs(a - b)) <= 2.5e-4  # float16 rounding in [0, 1]
    assert np.array_equal(back.tf_texture, texture)
    assert np.array_equal(back.tf_points, points.astype(np.float32))
    assert read_item_meta(tmp_path / "x.safetensors")["crop_box"] == [[0, 8], [1, 9], [0, 10]]
    assert not list(tmp_path.glob(".*part*"))


def test_corrupt_and_mismatched_items_are_refused(tmp_path):
    (tmp_path / "bad.safetensors").write_bytes(b"\x00" * 20)
    with pytest.raises(DvaoError, match="not a readable dataset item"):
        read_item(tmp_path / "bad.safetensors")
    with pytest.raises(DvaoError, match="one 3-D shape"):
        Item(
            np.zeros((4, 4, 4)),
            np.zeros((4, 4, 4)),
            np.zeros((4, 4, 5)),
            np.zeros(4096),
            np.zeros((2, 2)),
        )
