"""Headers claiming more voxels than the file's bytes can hold are
refused before any voxel is read (NIfTI, NRRD, VTI, legacy VTK); one-line messages that name the
file; legacy VTK STRUCTURED_POINTS files read through SimpleITK."""

from __future__ import annotations

import bz2
import gzip
import struct

import nibabel as nib
import numpy as np
import pytest

import dvao.volume._io_common as io_common
from dvao.errors import DvaoError
from dvao.volume.io import read_volume

BIG = (1200, 1200, 1200)  # 6.9 GB of float32


@pytest.fixture
def plenty_of_memory(monkeypatch):
    """As on a large machine: the memory check passes, so only the byte check can stop it."""
    monkeypatch.setattr(io_common, "available_memory", lambda: 1 << 50)


@pytest.fixture
def no_voxel_reading(monkeypatch):
    """Reading voxels would allocate the claim: fail loudly if a reader gets that far."""
    import SimpleITK as sitk
    from nibabel.arrayproxy import ArrayProxy

    def refuse(*args, **kwargs):
        raise AssertionError("voxels were read before the claim was checked")

    monkeypatch.setattr(sitk.ImageFileReader, "Execute", refuse)
    monkeypatch.setattr(ArrayProxy, "__array__", refuse)


def one_line(exc) -> str:
    text = str(exc.value)
    assert "\n" not in text and "np.float64" not in text
    return text


def nifti_bytes(shape, payload: int) -> bytes:
    header = nib.Nifti1Header()
    header.set_data_shape(shape)
    header.set_data_dtype(np.float32)
    header["vox_offset"] = 352
    return header.binaryblock + b"\0" * 4 + b"\0" * payload


@pytest.mark.parametrize("suffix", [".nii", ".nii.gz"])
def test_nifti_claiming_1200_cubed_over_a_tiny_file(
    tmp_path, suffix, plenty_of_memory, no_voxel_reading
):
    raw = nifti_bytes(BIG, 1000)
    path = tmp_path / f"huge{suffix}"
    path.write_bytes(gzip.compress(raw) if suffix.endswith(".gz") else raw)
    assert path.stat().st_size < 2000
    with pytest.raises(DvaoError) as exc:
        read_volume(path)
    text = one_line(exc)
    assert text.startswith(f"huge{suffix}: the header claims [1200, 1200, 1200] voxels")
    assert "truncated" in text


@pytest.mark.parametrize(
    "encoding,payload",
    [
        ("raw", b"\0" * 1000),
        ("gzip", gzip.compress(b"\0" * 1000)),
        ("bzip2", bz2.compress(b"\0" * 100000)),
        ("ascii", b"0 " * 500),
    ],
)
def test_nrrd_claiming_1200_cubed_over_a_tiny_file(
    tmp_path, encoding, payload, plenty_of_memory, no_voxel_reading
):
    path = tmp_path / "huge.nrrd"
    path.write_bytes(
        b"NRRD0004\ntype: float\ndimension: 3\nsizes: 1200 1200 1200\n"
        + f"encoding: {encoding}\nendian: little\n\n".encode()
        + payload
    )
    with pytest.raises(DvaoError) as exc:
        read_volume(path)
    text = one_line(exc)
    assert text.startswith("huge.nrrd: the header claims [1200, 1200, 1200] voxels")


def test_detached_nrrd_data_file_is_measured(tmp_path, plenty_of_memory, no_voxel_reading):
    (tmp_path / "v.raw").write_bytes(b"\0" * 100)
    (tmp_path / "v.nhdr").write_bytes(
        b"NRRD0004\ntype: float\ndimension: 3\nsizes: 1200 1200 1200\nencoding: raw\n"
        b"endian: little\ndata file: v.raw\n\n"
    )
    with pytest.raises(DvaoError, match=r"holds only 100 bytes of data"):
        read_volume(tmp_path / "v.nhdr")


def test_files_that_hold_their_voxels_still_read(tmp_path):
    import SimpleITK as sitk

    data = np.arange(4 * 5 * 6, dtype=np.float32).reshape(4, 5, 6)
    for name, compress in (
        ("a.nrrd", True),
        ("b.nrrd", False),
        ("c.nii.gz", True),
        ("d.nii", False),
    ):
        sitk.WriteImage(sitk.GetImageFromArray(data), str(tmp_path / name), useCompression=compress)
        np.testing.assert_array_equal(read_volume(tmp_path / name).data, data)


# ---------------------------------------------------------------- messages


def test_vti_claiming_1200_cubed_with_3_values_is_corrupt_not_out_of_memory(tmp_path):
    vti = (
        b'<VTKFile type="ImageData" version="1.0"><ImageData WholeExtent="0 1199 0 1199 '
        b'0 1199" Origin="0 0 0" Spacing="1 1 1"><Piece Extent="0 1199 0 1199 0 1199">'
        b'<PointData Scalars="a"><DataArray type="Float32" Name="a" format="ascii">1 2 3'
        b"</DataArray></PointData></Piece></ImageData></VTKFile>"
    )
    (tmp_path / "c.vti").write_bytes(vti)
    with pytest.raises(DvaoError) as exc:
        read_volume(tmp_path / "c.vti")
    text = one_line(exc)
    assert text.startswith("c.vti: ") and "corrupt" in text and "memory" not in text


def test_truncated_zlib_vti_names_the_file_and_says_truncated(tmp_path):
    import zlib

    data = np.zeros(64 * 64 * 16, dtype=np.float32).tobytes()  # 262144 bytes, one block
    block = zlib.compress(data)
    head = struct.pack("<4I", 1, len(data), len(data), len(block))
    vti = (
        b'<VTKFile type="ImageData" version="1.0" byte_order="LittleEndian" '
        b'compressor="vtkZLibDataCompressor"><ImageData WholeExtent="0 63 0 63 0 15" '
        b'Origin="0 0 0" Spacing="1 1 1"><Piece Extent="0 63 0 63 0 15"><PointData>'
        b'<DataArray type="Float32" Name="a" format="appended" offset="0"/></PointData></Piece>'
        b'</ImageData><AppendedData encoding="raw">_' + head + block[: len(block) // 2]
    )
    (tmp_path / "t.vti").write_bytes(vti)
    with pytest.raises(DvaoError) as exc:
        read_volume(tmp_path / "t.vti")
    text = one_line(exc)
    assert text.startswith("t.vti: ") and "truncated" in text
    assert "unpacks to 262144 bytes, the extent needs 262144" not in text


def test_bad_spacing_names_the_file_in_file_order_without_numpy_reprs(tmp_path):
    path = tmp_path / "s.npz"  # spacing (dz, dy, dx) with dz = 0
    np.savez(path, data=np.zeros((3, 4, 5), np.float32), spacing=np.array([0.0, 2.0, 1.0]))
    with pytest.raises(DvaoError) as exc:
        read_volume(path)
    text = one_line(exc)
    assert text.startswith("s.npz: ") and "(x, y, z) = (1, 2, 0)" in text


def test_empty_nrrd_is_one_clear_line(tmp_path):
    (tmp_path / "e.nrrd").write_bytes(b"")
    with pytest.raises(DvaoError) as exc:
        read_volume(tmp_path / "e.nrrd")
    assert one_line(exc) == "e.nrrd: the file is empty (0 bytes)"
    for body in (b"NRRD0004\n", b"NRRD0004\ntype: float\n"):
        (tmp_path / "m.nrrd").write_bytes(body)
        with pytest.raises(DvaoError) as exc:
            read_volume(tmp_path / "m.nrrd")
        text = one_line(exc)
        assert text.startswith("m.nrrd: not a readable NRRD file (the header is incomplete")


# ---------------------------------------------------------------- legacy VTK


def test_legacy_vtk_structured_points_binary_and_ascii(tmp_path):
    data = np.arange(2 * 3 * 4, dtype=">f4").reshape(2, 3, 4)  # [z, y, x], big-endian as VTK
    header = (
        "# vtk DataFile Version 3.0\ntest\n{fmt}\nDATASET STRUCTURED_POINTS\nDIMENSIONS 4 3 2\n"
        "SPACING 0.5 1 2\nORIGIN 10 20 30\nPOINT_DATA 24\nSCALARS s float\nLOOKUP_TABLE default\n"
    )
    (tmp_path / "b.vtk").write_bytes(header.format(fmt="BINARY").encode() + data.tobytes())
    text = " ".join(f"{v:g}" for v in data.ravel())
    (tmp_path / "a.vtk").write_text(header.format(fmt="ASCII") + text + "\n")
    for name in ("b.vtk", "a.vtk"):
        v = read_volume(tmp_path / name)
        np.testing.assert_array_equal(v.data, data.astype(np.float32))
        assert v.spacing == (2.0, 1.0, 0.5) and v.origin == (10.0, 20.0, 30.0)
        assert v.meta["format"] == "vtk"
    (tmp_path / "short.vtk").write_bytes(header.format(fmt="BINARY").encode() + b"\0" * 10)
    with pytest.raises(DvaoError, match=r"short.vtk: the header claims \[2, 3, 4\] voxels"):
        read_volume(tmp_path / "short.vtk")
    (tmp_path / "grid.vtk").write_text(
        "# vtk DataFile Version 3.0\nx\nASCII\nDATASET UNSTRUCTURED_GRID\nPOINTS 0 float\n"
    )
    with pytest.raises(DvaoError, match="only STRUCTURED_POINTS"):
        read_volume(tmp_path / "grid.vtk")


@pytest.mark.parametrize(
    "name,shape,dtype,origin,value_range",
    [
        ("ironProt.vtk", (68, 68, 68), "uint8", (0.0, 0.0, 0.0), (0.0, 255.0)),
        ("carotid.vtk", (45, 49, 76), "float32", (100.0, 80.0, 1.0), (0.0, 580.0)),
    ],
)
def test_vtk_examples(shared_data, name, shape, dtype, origin, value_range):
    path = shared_data / "vtk-examples" / name
    v = read_volume(path)
    assert v.shape == shape and v.meta["dtype"] == dtype and v.spacing == (1.0, 1.0, 1.0)
    assert v.origin == origin and v.meta["value_range"] == value_range
    # The voxels against the file's own bytes: big-endian scalars right after LOOKUP_TABLE.
    raw = path.read_bytes()
    start = raw.index(b"LOOKUP_TABLE default\n") + len(b"LOOKUP_TABLE default\n")
    ref = np.frombuffer(
        raw, dtype=">" + np.dtype(dtype).str[1:], count=int(np.prod(shape)), offset=start
    )
    np.testing.assert_array_equal(v.data, ref.reshape(shape).astype(np.float32))
