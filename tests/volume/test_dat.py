"""Raw volumes with ``.dat`` headers in the QVis and Inviwo dialects, written here by hand."""

from __future__ import annotations

import numpy as np
import pytest

from dvao.errors import DvaoError
from dvao.volume.io import read_volume

NX, NY, NZ = 6, 5, 4


def _data(dtype) -> np.ndarray:
    k, j, i = np.meshgrid(np.arange(NZ), np.arange(NY), np.arange(NX), indexing="ij")
    return (i + 10 * j + 100 * k).astype(dtype)


@pytest.mark.parametrize(
    "fmt, dtype",
    [("UCHAR", np.uint8), ("USHORT", np.uint16), ("SHORT", np.int16), ("FLOAT", np.float32)],
)
def test_qvis_dialect(tmp_path, fmt, dtype):
    data = _data(dtype) if dtype != np.uint8 else _data(np.uint16).astype(np.uint8)
    (tmp_path / "vol.raw").write_bytes(data.astype(np.dtype(dtype).newbyteorder("<")).tobytes())
    (tmp_path / "vol.dat").write_text(
        "ObjectFileName: vol.raw\nTaggedFileName: ---\n"
        f"Resolution:     {NX} {NY} {NZ}\nSliceThickness: 0.5 0.25 2.0\nFormat:         {fmt}\n"
        "NbrTags:        0\nObjectType:     TEXTURE_VOLUME_OBJECT\nObjectModel:    I\n"
        "GridType:       EQUIDISTANT\n"
    )
    v = read_volume(tmp_path / "vol.dat")
    np.testing.assert_array_equal(v.data, data)
    assert v.spacing == (2.0, 0.25, 0.5)
    assert v.origin == (0.0, 0.0, 0.0)
    assert v.meta["dtype"] == str(np.dtype(dtype))


def test_inviwo_dialect_big_endian_with_basis_and_offset(tmp_path):
    data = _data(np.uint16)
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "v.raw").write_bytes(b"HEAD" + data.astype(">u2").tobytes())
    # basis vectors span the whole volume: x edge along +y, y edge along -x (90° rotation)
    (tmp_path / "v.dat").write_text(
        "# Inviwo volume\nRawFile: sub/v.raw\nResolution: 6 5 4\nFormat: UINT16\n"
        "ByteOrder: BigEndian\nByteOffset: 4\n"
        "BasisVector1: 0 3 0\nBasisVector2: -5 0 0\nBasisVector3: 0 0 8\nOffset: 10 20 30\n"
    )
    v = read_volume(tmp_path / "v.dat")
    np.testing.assert_array_equal(v.data, data)
    np.testing.assert_allclose(v.spacing, (2.0, 1.0, 0.5))  # (8/4, 5/5, 3/6)
    np.testing.assert_allclose(np.reshape(v.direction, (3, 3)), [[0, -1, 0], [1, 0, 0], [0, 0, 1]])
    # corner + half a voxel along each edge: (10, 20, 30) + (-0.5, 0.25, 1.0)
    np.testing.assert_allclose(v.origin, (9.5, 20.25, 31.0))


def test_inviwo_spacing_and_float32(tmp_path):
    data = _data(np.float32) / 7
    (tmp_path / "f.raw").write_bytes(data.astype("<f4").tobytes())
    (tmp_path / "f.dat").write_text(
        "RawFile: f.raw\nResolution: 6 5 4\nFormat: FLOAT32\nByteOrder: LittleEndian\n"
        "Spacing: 1 2 3\n"
    )
    v = read_volume(tmp_path / "f.dat")
    np.testing.assert_array_equal(v.data, data)
    assert v.spacing == (3.0, 2.0, 1.0)


@pytest.mark.parametrize(
    "extra, match",
    [
        (b"", "need"),  # one byte short
        (b"\x00\x00", "need"),  # one byte too many
    ],
)
def test_raw_size_must_match_header(tmp_path, extra, match):
    raw = _data(np.uint16).astype("<u2").tobytes()
    raw = raw[:-1] if not extra else raw + extra[:1]
    (tmp_path / "v.raw").write_bytes(raw)
    (tmp_path / "v.dat").write_text("ObjectFileName: v.raw\nResolution: 6 5 4\nFormat: USHORT\n")
    with pytest.raises(DvaoError, match=match):
        read_volume(tmp_path / "v.dat")


@pytest.mark.parametrize(
    "header, match",
    [
        ("Resolution: 6 5 4\nFormat: UCHAR\n", "names no raw file"),
        ("ObjectFileName: v.raw\nFormat: UCHAR\n", "Resolution"),
        ("ObjectFileName: v.raw\nResolution: 6 5\nFormat: UCHAR\n", "3 numbers"),
        ("ObjectFileName: v.raw\nResolution: 6 5 4\nFormat: COMPLEX\n", "unknown Format"),
        ("ObjectFileName: v.raw\nResolution: 6 5 4\nFormat: Vec3UINT8\n", "components"),
        (
            "ObjectFileName: v.raw\nResolution: 6 5 4\nFormat: UCHAR\nObjectModel: RGBA\n",
            "components",
        ),
        ("ObjectFileName: missing.raw\nResolution: 6 5 4\nFormat: UCHAR\n", "does not exist"),
        ("ObjectFileName: v.raw\nResolution: 100000 100000 100000\nFormat: UCHAR\n", "limit"),
        (
            "ObjectFileName: v.raw\nResolution: 6 5 4\nFormat: UCHAR\nByteOrder: Middle\n",
            "byte order",
        ),
        (
            "ObjectFileName: v.raw\nResolution: 6 5 4\nFormat: UCHAR\nSliceThickness: 1 0 1\n",
            "spacing",
        ),
    ],
)
def test_bad_headers(tmp_path, header, match):
    (tmp_path / "v.raw").write_bytes(bytes(NX * NY * NZ))
    (tmp_path / "v.dat").write_text(header)
    with pytest.raises(DvaoError, match=match):
        read_volume(tmp_path / "v.dat")
