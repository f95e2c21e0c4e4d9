"""Zarr and OME-Zarr volumes: round trips with their geometry, OME-Zarr written by other tools'
conventions (0.4 and 0.5, units, translation, leading t/c axes, a plain array), lazy reads and
the value range computed chunk by chunk, and clear refusals."""

from __future__ import annotations

import numpy as np
import pytest
import zarr

from dvao.errors import DvaoError
from dvao.volume import Volume, read_volume, write_volume
from dvao.volume.zarr_store import open_chunked


def _data(shape=(12, 14, 16)) -> np.ndarray:
    return np.random.default_rng(0).integers(-1000, 2000, shape).astype(np.int16)


def test_a_written_volume_reads_back_with_its_geometry(tmp_path):
    v = Volume(_data().astype(np.float32), spacing=(2.5, 0.7, 0.6), origin=(-10, 5, 3),
               direction=(0, 1, 0, 1, 0, 0, 0, 0, -1))  # fmt: skip
    write_volume(v, tmp_path / "v.zarr")
    back = read_volume(tmp_path / "v.zarr")
    np.testing.assert_array_equal(back.data, v.data)
    assert back.spacing == v.spacing and back.origin == v.origin and back.direction == v.direction
    attrs = zarr.open_group(str(tmp_path / "v.zarr"), mode="r").attrs["multiscales"][0]
    assert attrs["version"] == "0.4" and [a["unit"] for a in attrs["axes"]] == ["millimeter"] * 3
    assert attrs["datasets"][0]["coordinateTransformations"][0]["scale"] == [2.5, 0.7, 0.6]


def test_rewriting_replaces_the_folder_whole(tmp_path):
    v = Volume(np.ones((4, 5, 6), np.float32))
    write_volume(v, tmp_path / "v.zarr")
    write_volume(v.with_data(np.full((4, 5, 6), 0.25, np.float32)), tmp_path / "v.zarr")
    assert read_volume(tmp_path / "v.zarr").data.max() == 0.25
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.zarr"]  # no temporary left


def _ome(root, version, axes, scale, translation=None, shape=(12, 14, 16), unit="micrometer"):
    fmt = 2 if version == "0.4" else 3
    g = zarr.open_group(str(root), mode="w", zarr_format=fmt)
    a = g.create_array("s0", shape=shape, chunks=(4,) * len(shape), dtype="int16")
    a[...] = _data(shape)
    transforms = [{"type": "scale", "scale": scale}]
    if translation is not None:
        transforms.append({"type": "translation", "translation": translation})
    image = {
        "version": version,
        "axes": [
            {"name": n, "type": t} | ({"unit": unit} if t == "space" else {}) for n, t in axes
        ],
        "datasets": [{"path": "s0", "coordinateTransformations": transforms}],
    }
    if version == "0.4":
        g.attrs["multiscales"] = [image]
    else:
        g.attrs["ome"] = {"version": version, "multiscales": [image]}


ZYX = [("z", "space"), ("y", "space"), ("x", "space")]


@pytest.mark.parametrize("version", ["0.4", "0.5"])
def test_ome_zarr_of_other_tools_reads_in_millimetres(tmp_path, version):
    _ome(tmp_path / "i.zarr", version, ZYX, [4.0, 2.0, 1.0], translation=[30.0, 20.0, 10.0])
    v = read_volume(tmp_path / "i.zarr")
    np.testing.assert_array_equal(v.data, _data())
    assert v.spacing == pytest.approx((0.004, 0.002, 0.001))
    assert v.origin == pytest.approx((0.01, 0.02, 0.03))  # x, y, z
    assert v.meta["value_range"] == (float(_data().min()), float(_data().max()))


def test_leading_time_and_channel_axes_of_size_one_are_dropped(tmp_path):
    axes = [("t", "time"), ("c", "channel"), *ZYX]
    _ome(tmp_path / "i.zarr", "0.4", axes, [1, 1, 3.0, 2.0, 1.0], shape=(1, 1, 12, 14, 16),
         unit="millimeter")  # fmt: skip
    v = read_volume(tmp_path / "i.zarr")
    assert v.shape == (12, 14, 16) and v.spacing == (3.0, 2.0, 1.0)
    chunked = open_chunked(tmp_path / "i.zarr")
    np.testing.assert_array_equal(chunked.read((slice(2, 5), slice(0, 3), slice(1, 2))),
                                  _data()[2:5, 0:3, 1:2])  # fmt: skip


def test_a_plain_zarr_array_reads_with_unit_spacing(tmp_path):
    a = zarr.create_array(str(tmp_path / "a.zarr"), shape=(6, 7, 8), chunks=(3, 3, 3),
                          dtype="uint16", zarr_format=3)  # fmt: skip
    a[...] = np.arange(6 * 7 * 8, dtype=np.uint16).reshape(6, 7, 8)
    v = read_volume(tmp_path / "a.zarr")
    assert v.spacing == (1.0, 1.0, 1.0) and v.data[5, 6, 7] == 6 * 7 * 8 - 1


def test_the_chunked_value_range_is_the_whole_ones(tmp_path):
    write_volume(Volume(_data((40, 20, 30)).astype(np.float32)), tmp_path / "v.zarr")
    lo, hi = open_chunked(tmp_path / "v.zarr").value_range()
    assert (lo, hi) == (float(_data((40, 20, 30)).min()), float(_data((40, 20, 30)).max()))


def test_bad_stores_are_refused_in_one_line(tmp_path):
    (tmp_path / "f.zarr").write_bytes(b"not a folder")
    g = zarr.open_group(str(tmp_path / "g.zarr"), mode="w", zarr_format=2)
    g.create_array("x", shape=(4, 4, 4), dtype="float32")
    flat = zarr.create_array(str(tmp_path / "flat.zarr"), shape=(4, 4), dtype="float32")
    flat[...] = 0
    nan = zarr.create_array(str(tmp_path / "nan.zarr"), shape=(4, 4, 4), dtype="float32")
    nan[...] = np.nan
    cases = {
        "missing.zarr": "no such file",
        "f.zarr": "is a folder",
        "g.zarr": "multiscales",
        "flat.zarr": "3 spatial axes",
        "nan.zarr": "NaN",
    }
    for name, words in cases.items():
        with pytest.raises(DvaoError, match=words):
            read_volume(tmp_path / name)
    with pytest.raises(DvaoError, match="NaN"):
        open_chunked(tmp_path / "nan.zarr").value_range()
