"""The ``.vti`` reader on files written by VTK 9.7 itself (``data/make_vti_fixtures.py``) in every
encoding, plus broken variants of them."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from dvao.errors import DvaoError
from dvao.volume.io import read_volume

FIXTURES = Path(__file__).parent / "data" / "vti"
NAMES = sorted(p.name for p in FIXTURES.glob("*.vti"))
A = np.deg2rad(30.0)
DIRECTION = np.array([[np.cos(A), -np.sin(A), 0], [np.sin(A), np.cos(A), 0], [0, 0, 1]])


def expected() -> np.ndarray:
    k, j, i = np.meshgrid(np.arange(3), np.arange(4), np.arange(5), indexing="ij")
    return (i + 10 * j + 100 * k - 50).astype(np.float32)


def test_all_encodings_are_present():
    joined = " ".join(NAMES)
    for part in (
        "ascii",
        "binary",
        "binary_zlib",
        "appended_raw",
        "appended_raw_zlib",
        "appended_base64",
        "appended_base64_zlib",
        "uint32",
        "bigendian",
        "lzma",
        "pieces",
    ):
        assert part in joined


@pytest.mark.parametrize("name", NAMES)
def test_vtk_written_file(name):
    v = read_volume(FIXTURES / name)
    np.testing.assert_array_equal(v.data, expected())
    assert v.meta["dtype"] == "int16"
    assert v.meta["scalars"] == "density"  # the active scalars, not the first array
    np.testing.assert_allclose(v.spacing, (2.0, 0.75, 0.5))
    np.testing.assert_allclose(np.reshape(v.direction, (3, 3)), DIRECTION, atol=1e-12)
    # WholeExtent starts at (2, 0, 1): the first point lies at Origin + D @ (2·0.5, 0, 1·2)
    np.testing.assert_allclose(v.origin, np.array([1.0, -2.0, 3.0]) + DIRECTION @ [1.0, 0, 2.0])
    assert v.meta["value_range"] == (-50.0, 184.0)


def _variant(tmp_path, name: str, edit) -> Path:
    raw = (FIXTURES / name).read_bytes()
    out = tmp_path / f"x_{name}"
    out.write_bytes(edit(raw))
    return out


@pytest.mark.parametrize("name", NAMES)
def test_truncated_files_fail_cleanly(tmp_path, name):
    size = (FIXTURES / name).stat().st_size
    for cut in (size // 4, size // 2, size - 40):
        path = _variant(tmp_path, name, lambda raw, c=cut: raw[:c])
        with pytest.raises(DvaoError):
            read_volume(path)


def test_wrong_extent_for_data(tmp_path):
    path = _variant(
        tmp_path,
        "appended_raw.vti",
        lambda raw: raw.replace(b'Extent="2 6 0 3 1 3"', b'Extent="2 7 0 3 1 3"'),
    )
    with pytest.raises(DvaoError):
        read_volume(path)


def test_multi_component_is_refused(tmp_path):
    path = _variant(
        tmp_path,
        "ascii.vti",
        lambda raw: raw.replace(
            b'type="Int16" Name="density"', b'type="Int16" Name="density" NumberOfComponents="3"'
        ),
    )
    with pytest.raises(DvaoError, match="3 components"):
        read_volume(path)


def test_lz4_is_refused_with_a_clear_message(tmp_path):
    path = _variant(
        tmp_path,
        "binary_zlib.vti",
        lambda raw: raw.replace(b"vtkZLibDataCompressor", b"vtkLZ4DataCompressor"),
    )
    with pytest.raises(DvaoError, match="LZ4DataCompressor is not supported"):
        read_volume(path)


def test_not_image_data(tmp_path):
    path = _variant(
        tmp_path, "ascii.vti", lambda raw: raw.replace(b'type="ImageData"', b'type="PolyData"')
    )
    with pytest.raises(DvaoError, match="not a VTK ImageData"):
        read_volume(path)


def test_cell_data_only_is_refused(tmp_path):
    def to_cells(raw: bytes) -> bytes:
        raw = re.sub(rb"<PointData[^>]*>", b"<CellData>", raw, count=1)
        return raw.replace(b"</PointData>", b"</CellData>").replace(
            b"<CellData>\n    </CellData>\n", b""
        )

    with pytest.raises(DvaoError, match="no point data"):
        read_volume(_variant(tmp_path, "ascii.vti", to_cells))


def test_nan_voxels_are_refused(tmp_path):
    def nan(raw: bytes) -> bytes:
        raw = raw.replace(b'type="Int16" Name="density"', b'type="Float32" Name="density"')
        return raw.replace(b"-50 -49", b"nan -49", 1)

    with pytest.raises(DvaoError, match="NaN"):
        read_volume(_variant(tmp_path, "ascii.vti", nan))
