"""Bad input → one-line DvaoError: missing, unknown, NaN, too small, absurd sizes; and property
tests that feed random and mutated bytes to every reader."""

from __future__ import annotations

import gzip
import struct
import zlib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dvao.errors import DvaoError
from dvao.volume import Volume
from dvao.volume.io import SUPPORTED_READ, read_volume, write_volume


def _one_line(exc: pytest.ExceptionInfo) -> str:
    text = str(exc.value)
    assert "\n" not in text and text.strip()
    return text


def test_missing_file(tmp_path):
    with pytest.raises(DvaoError, match="no such file") as exc:
        read_volume(tmp_path / "nope.nii.gz")
    _one_line(exc)


def test_unknown_format_lists_supported(tmp_path):
    (tmp_path / "scan.xyz").write_bytes(b"hello")
    with pytest.raises(DvaoError) as exc:
        read_volume(tmp_path / "scan.xyz")
    text = _one_line(exc)
    for ending in (".nii.gz", ".nrrd", ".mha", ".vti", ".dat", ".npz", ".tif"):
        assert ending in text


def test_unknown_option(tmp_path):
    np.save(tmp_path / "a.npy", np.zeros((2, 2, 2)))
    with pytest.raises(DvaoError, match="unknown read option"):
        read_volume(tmp_path / "a.npy", window=(0, 1))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("suffix", [".npy", ".nrrd", ".nii.gz", ".mha"])
def test_non_finite_voxels(tmp_path, bad, suffix):
    data = np.zeros((3, 4, 5), dtype=np.float32)
    data[1, 2, 3] = bad
    path = tmp_path / f"v{suffix}"
    if suffix == ".npy":
        np.save(path, data)
    else:
        import SimpleITK as sitk

        sitk.WriteImage(sitk.GetImageFromArray(data), str(path))
    with pytest.raises(DvaoError, match="NaN or infinite") as exc:
        read_volume(path)
    _one_line(exc)


def test_float64_that_overflows_float32(tmp_path):
    np.save(tmp_path / "big.npy", np.full((2, 2, 2), 1e300))
    with pytest.raises(DvaoError, match="NaN or infinite"):
        read_volume(tmp_path / "big.npy")


@pytest.mark.parametrize("shape", [(1, 4, 4), (4, 1, 4), (4, 4, 1), (4, 4), (2, 2, 2, 2)])
def test_too_few_voxels_or_wrong_rank(tmp_path, shape):
    np.save(tmp_path / "a.npy", np.zeros(shape, dtype=np.uint8))
    with pytest.raises(DvaoError) as exc:
        read_volume(tmp_path / "a.npy")
    _one_line(exc)


def test_empty_npy(tmp_path):
    np.save(tmp_path / "a.npy", np.zeros((0, 4, 4)))
    with pytest.raises(DvaoError):
        read_volume(tmp_path / "a.npy")


def _npy_header_only(path, shape, dtype="<f8"):
    header = f"{{'descr': '{dtype}', 'fortran_order': False, 'shape': {shape}, }}"
    header = header + " " * (118 - len(header)) + "\n"
    path.write_bytes(b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode())


def test_absurd_sizes_are_refused_before_allocating(tmp_path):
    _npy_header_only(tmp_path / "huge.npy", (4096, 4096, 4096))
    with pytest.raises(DvaoError, match="limit"):
        read_volume(tmp_path / "huge.npy")
    # below the voxel limit, but 2.1e9 float64 voxels need ~25 GB
    _npy_header_only(tmp_path / "big.npy", (1024, 1024, 2000))
    with pytest.raises(DvaoError):
        read_volume(tmp_path / "big.npy")

    (tmp_path / "h.nrrd").write_bytes(
        b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 100000 100000 100000\nencoding: raw\n\n"
    )
    with pytest.raises(DvaoError, match="limit"):
        read_volume(tmp_path / "h.nrrd")

    (tmp_path / "h.mha").write_bytes(
        b"ObjectType = Image\nNDims = 3\nDimSize = 100000 100000 100000\n"
        b"ElementType = MET_UCHAR\nElementDataFile = LOCAL\n"
    )
    with pytest.raises(DvaoError, match="limit"):
        read_volume(tmp_path / "h.mha")

    vti = (
        b'<VTKFile type="ImageData" version="1.0"><ImageData WholeExtent="0 99999 0 99999 '
        b'0 99999" Origin="0 0 0" Spacing="1 1 1"><Piece Extent="0 99999 0 99999 0 99999">'
        b'<PointData Scalars="a"><DataArray type="UInt8" Name="a" format="ascii">1 2'
        b"</DataArray></PointData></Piece></ImageData></VTKFile>"
    )
    (tmp_path / "h.vti").write_bytes(vti)
    with pytest.raises(DvaoError, match="limit"):
        read_volume(tmp_path / "h.vti")


def test_absurd_nifti_header(tmp_path):
    import nibabel as nib

    img = nib.Nifti1Image(np.zeros((2, 2, 2), np.uint8), np.eye(4))
    raw = bytearray(gzip.decompress(gzip.compress(img.to_bytes())))
    struct.pack_into("<8h", raw, 40, 3, 30000, 30000, 30000, 1, 1, 1, 1)  # dim[]
    (tmp_path / "h.nii").write_bytes(bytes(raw))
    with pytest.raises(DvaoError, match="limit"):
        read_volume(tmp_path / "h.nii")


# --- property tests: random and mutated bytes never raise anything but DvaoError -----------

READ_SUFFIXES = [s for s in SUPPORTED_READ if s.startswith(".")]


def _valid_files(folder) -> dict[str, bytes]:
    """One small valid file per format, as bytes (two-file formats keep their data beside)."""
    rng = np.random.default_rng(3)
    vol = Volume(
        rng.normal(size=(3, 4, 5)).astype(np.float32), spacing=(2, 1, 0.5), origin=(1, 2, 3)
    )
    out = {}
    for suffix in (".nii", ".nii.gz", ".nrrd", ".mha", ".npy", ".npz"):
        write_volume(vol, folder / f"ok{suffix}")
        out[suffix] = (folder / f"ok{suffix}").read_bytes()
    import tifffile

    tifffile.imwrite(
        folder / "ok.tif", (vol.data * 50 + 100).astype(np.uint8), photometric="minisblack"
    )
    out[".tif"] = (folder / "ok.tif").read_bytes()
    (folder / "ok.raw").write_bytes((vol.data * 10).astype(np.int16).tobytes())
    out[".dat"] = (
        b"ObjectFileName: ok.raw\nResolution: 5 4 3\nSliceThickness: 1 1 2\nFormat: SHORT\n"
    )
    from pathlib import Path

    fixtures = Path(__file__).parent / "data" / "vti"
    out[".vti"] = (fixtures / "appended_raw_zlib.vti").read_bytes()
    out[".vti-b64"] = (fixtures / "binary_zlib.vti").read_bytes()
    out[".mhd"] = (
        b"ObjectType = Image\nNDims = 3\nDimSize = 5 4 3\nElementType = MET_SHORT\n"
        b"ElementDataFile = ok.raw\n"
    )
    return out


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fuzz")
    return folder, _valid_files(folder)


def _check(path) -> None:
    try:
        v = read_volume(path)
    except DvaoError as exc:
        assert "\n" not in str(exc)
        # each reader converts its own failures; read_volume's catch-all is not what caught it
        assert "unexpected" not in str(exc), str(exc)
    else:
        assert isinstance(v, Volume) and np.all(np.isfinite(v.data))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(suffix=st.sampled_from(READ_SUFFIXES + [".nii.gz"]), payload=st.binary(max_size=600))
def test_random_bytes_only_raise_dvao_error(fuzz_dir, suffix, payload):
    folder, _ = fuzz_dir
    path = folder / f"random{suffix}"
    path.write_bytes(payload)
    _check(path)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_mutated_valid_files_only_raise_dvao_error(fuzz_dir, data):
    folder, valid = fuzz_dir
    key = data.draw(st.sampled_from(sorted(valid)))
    raw = bytearray(valid[key])
    op = data.draw(st.sampled_from(["flip", "truncate", "insert", "zero-run"]))
    pos = data.draw(st.integers(0, max(len(raw) - 1, 0)))
    if op == "flip":
        for _ in range(data.draw(st.integers(1, 8))):
            i = data.draw(st.integers(0, len(raw) - 1))
            raw[i] ^= data.draw(st.integers(1, 255))
    elif op == "truncate":
        raw = raw[:pos]
    elif op == "insert":
        raw[pos:pos] = data.draw(st.binary(min_size=1, max_size=16))
    else:
        raw[pos : pos + 32] = bytes(len(raw[pos : pos + 32]))
    suffix = ".vti" if key == ".vti-b64" else key
    path = folder / f"mutated{suffix}"
    path.write_bytes(bytes(raw))
    _check(path)


@settings(max_examples=40, deadline=None)
@given(payload=st.binary(min_size=0, max_size=300))
def test_random_dicom_files_in_a_folder(tmp_path_factory, payload):
    folder = tmp_path_factory.mktemp("dcm")
    (folder / "a.dcm").write_bytes(payload)
    (folder / "b.dcm").write_bytes(b"\x00" * 128 + b"DICM" + payload)
    try:
        read_volume(folder)
    except DvaoError as exc:
        assert "\n" not in str(exc) and "unexpected" not in str(exc)


def test_zlib_bomb_in_vti_is_bounded(tmp_path):
    """A block claiming 64 bytes that inflates to megabytes is refused without inflating it."""
    bomb = zlib.compress(bytes(10_000_000))
    header = np.array([2, 64, 64, len(bomb), len(bomb)], dtype="<u8").tobytes()
    xml = (
        b'<VTKFile type="ImageData" version="1.0" byte_order="LittleEndian" '
        b'header_type="UInt64" compressor="vtkZLibDataCompressor"><ImageData '
        b'WholeExtent="0 3 0 3 0 1" Origin="0 0 0" Spacing="1 1 1"><Piece Extent="0 3 0 3 0 1">'
        b'<PointData Scalars="a"><DataArray type="Float32" Name="a" format="appended" '
        b'offset="0"/></PointData></Piece></ImageData><AppendedData encoding="raw">_'
    )
    (tmp_path / "bomb.vti").write_bytes(xml + header + bomb + bomb + b"</AppendedData></VTKFile>")
    with pytest.raises(DvaoError):
        read_volume(tmp_path / "bomb.vti")
