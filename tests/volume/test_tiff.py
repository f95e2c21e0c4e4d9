"""TIFF stacks written with tifffile: multi-page files, folders of slices, and the spacing rule."""

from __future__ import annotations

import numpy as np
import pytest
import tifffile

from dvao.errors import DvaoError
from dvao.volume.io import read_volume


def _stack(dtype=np.uint16) -> np.ndarray:
    k, j, i = np.meshgrid(np.arange(4), np.arange(5), np.arange(6), indexing="ij")
    return (i + 10 * j + 100 * k).astype(dtype)


def test_multipage_round_trip_without_resolution_is_unit_spacing(tmp_path):
    tifffile.imwrite(tmp_path / "s.tif", _stack(), photometric="minisblack")
    v = read_volume(tmp_path / "s.tif")
    np.testing.assert_array_equal(v.data, _stack())
    assert v.spacing == (1.0, 1.0, 1.0)
    assert v.meta["dtype"] == "uint16" and v.meta["spacing_source"] == "unset (1)"


def test_compressed_multipage(tmp_path):
    tifffile.imwrite(
        tmp_path / "s.tiff", _stack(np.uint8), compression="zlib", photometric="minisblack"
    )
    np.testing.assert_array_equal(read_volume(tmp_path / "s.tiff").data, _stack(np.uint8))


def test_imagej_calibration_in_microns(tmp_path):
    # 4 pixels per µm in-plane → 0.25 µm; slices 0.5 µm apart
    tifffile.imwrite(
        tmp_path / "ij.tif",
        _stack(),
        imagej=True,
        resolution=(4.0, 4.0),
        metadata={"spacing": 0.5, "unit": "um", "axes": "ZYX"},
    )
    v = read_volume(tmp_path / "ij.tif")
    np.testing.assert_array_equal(v.data, _stack())
    np.testing.assert_allclose(v.spacing, (0.5e-3, 0.25e-3, 0.25e-3))
    assert v.meta["spacing_source"] == "tags"


def test_imagej_without_unit_is_unit_spacing(tmp_path):
    tifffile.imwrite(
        tmp_path / "ij.tif",
        _stack(),
        imagej=True,
        resolution=(4.0, 2.0),
        metadata={"spacing": 3.0, "axes": "ZYX"},
    )
    assert read_volume(tmp_path / "ij.tif").spacing == (1.0, 1.0, 1.0)


def test_resolution_in_centimetres_gives_mm_and_cubic_voxels(tmp_path):
    # 50 pixels per cm = 0.2 mm; 20 per cm = 0.5 mm; no z information → dz = dx
    tifffile.imwrite(
        tmp_path / "cm.tif",
        _stack(),
        resolution=(50.0, 20.0),
        resolutionunit="CENTIMETER",
        photometric="minisblack",
    )
    np.testing.assert_allclose(read_volume(tmp_path / "cm.tif").spacing, (0.2, 0.5, 0.2))


def test_folder_of_slices_in_natural_order(tmp_path):
    stack = _stack()
    for k in range(stack.shape[0]):  # slice10-style names must sort numerically
        tifffile.imwrite(tmp_path / f"slice{k * 5}.tif", stack[k])
    (tmp_path / "notes.txt").write_text("ignored")
    v = read_volume(tmp_path)
    np.testing.assert_array_equal(v.data, stack)


def test_folder_with_mismatched_slice(tmp_path):
    tifffile.imwrite(tmp_path / "a1.tif", np.zeros((5, 6), np.uint8))
    tifffile.imwrite(tmp_path / "a2.tif", np.zeros((5, 7), np.uint8))
    with pytest.raises(DvaoError, match="differs"):
        read_volume(tmp_path)


def test_single_page_or_rgb_is_refused(tmp_path):
    tifffile.imwrite(tmp_path / "one.tif", np.zeros((5, 6), np.uint8))
    with pytest.raises(DvaoError):
        read_volume(tmp_path / "one.tif")
    tifffile.imwrite(tmp_path / "rgb.tif", np.zeros((3, 5, 6, 3), np.uint8), photometric="rgb")
    with pytest.raises(DvaoError):
        read_volume(tmp_path / "rgb.tif")
    tifffile.imwrite(
        tmp_path / "planar.tif", _stack(np.uint8), photometric="rgb", planarconfig="separate"
    )
    with pytest.raises(DvaoError, match="colour"):
        read_volume(tmp_path / "planar.tif")


def test_truncated_tiff(tmp_path):
    tifffile.imwrite(tmp_path / "s.tif", np.tile(_stack(), (1, 10, 10)), photometric="minisblack")
    raw = (tmp_path / "s.tif").read_bytes()
    (tmp_path / "cut.tif").write_bytes(raw[: len(raw) // 3])  # inside the pixel data
    with pytest.raises(DvaoError):
        read_volume(tmp_path / "cut.tif")
