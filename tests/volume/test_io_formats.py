"""Round trips through NIfTI, NRRD, MetaImage and NumPy, each checked against an independent
library (nibabel, pynrrd, a hand-written MetaImage header) as well as through our own writer."""

from __future__ import annotations

import gzip
import zipfile
from pathlib import Path

import nibabel as nib
import nrrd
import numpy as np
import pytest

from dvao.errors import DvaoError
from dvao.volume import Volume
from dvao.volume.io import SUPPORTED_WRITE, load_volume, read_volume, split_npz_key, write_volume

SHAPE = (4, 5, 6)  # [z, y, x]
SPACING = (2.5, 0.75, 0.5)  # (dz, dy, dx)
ORIGIN = (-10.0, 20.0, 3.25)  # (x, y, z) LPS
ANGLE = np.deg2rad(20.0)
# rotation about z: columns are the physical directions of the i, j, k axes
ROT = np.array(
    [[np.cos(ANGLE), -np.sin(ANGLE), 0.0], [np.sin(ANGLE), np.cos(ANGLE), 0.0], [0.0, 0.0, 1.0]]
)


def _data(dtype=np.int16) -> np.ndarray:
    k, j, i = np.meshgrid(*(np.arange(n) for n in SHAPE), indexing="ij")
    return (i + 10 * j + 100 * k - 37).astype(dtype)


def _volume() -> Volume:
    return Volume(
        _data().astype(np.float32), spacing=SPACING, origin=ORIGIN, direction=tuple(ROT.ravel())
    )


def _assert_geometry(v: Volume, spacing=SPACING, origin=ORIGIN, direction=ROT) -> None:
    np.testing.assert_allclose(v.spacing, spacing, rtol=1e-6)
    np.testing.assert_allclose(v.origin, origin, atol=1e-5)
    np.testing.assert_allclose(np.reshape(v.direction, (3, 3)), direction, atol=1e-6)


def _lps_affine() -> np.ndarray:
    """The 4x4 index (i, j, k) → LPS affine of the test geometry."""
    affine = np.eye(4)
    affine[:3, :3] = ROT @ np.diag(SPACING[::-1])
    affine[:3, 3] = ORIGIN
    return affine


def _nibabel_read(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Data ``[z, y, x]`` and the LPS affine of a NIfTI file, via nibabel (RAS, (x, y, z))."""
    img = nib.load(str(path))
    ras_to_lps = np.diag([-1.0, -1.0, 1.0, 1.0])
    return np.asarray(img.dataobj).transpose(2, 1, 0), ras_to_lps @ img.affine


# --- readers against independent writers -------------------------------------------------


@pytest.mark.parametrize("suffix", [".nii", ".nii.gz"])
def test_nifti_written_by_nibabel(tmp_path, suffix):
    ras = np.diag([-1.0, -1.0, 1.0, 1.0]) @ _lps_affine()
    img = nib.Nifti1Image(_data().transpose(2, 1, 0), ras)
    img.header.set_slope_inter(2.0, -5.0)  # scl_slope / scl_inter must be applied
    path = tmp_path / f"scan{suffix}"
    nib.save(img, str(path))
    v = read_volume(path)
    np.testing.assert_array_equal(v.data, _data() * 2.0 - 5.0)
    _assert_geometry(v)
    assert v.meta["dtype"] == "int16"
    assert v.meta["value_range"] == (float(_data().min() * 2 - 5), float(_data().max() * 2 - 5))
    assert v.meta["rescale"] == {"slope": 2.0, "intercept": -5.0}


def test_sheared_nifti_falls_back_to_the_affine(tmp_path):
    """ITK refuses non-orthonormal s-forms; the affine then maps index → position exactly."""
    ras = np.array(
        [[1.0, 0.3, 0.0, 5.0], [0.0, 1.0, 0.0, 6.0], [0.0, 0.0, 2.0, 7.0], [0.0, 0.0, 0.0, 1.0]]
    )
    img = nib.Nifti1Image(_data().transpose(2, 1, 0), ras)
    img.set_qform(None, code=0)
    img.set_sform(ras, code=2)
    nib.save(img, str(tmp_path / "shear.nii"))
    v = read_volume(tmp_path / "shear.nii")
    np.testing.assert_array_equal(v.data, _data())
    lps = np.diag([-1.0, -1.0, 1.0, 1.0]) @ ras
    d = np.reshape(v.direction, (3, 3))
    dz, dy, dx = v.spacing
    for ijk in ([0, 0, 0], [1, 0, 0], [2, 3, 1], [5, 4, 3]):
        np.testing.assert_allclose(
            v.origin + d @ (np.array(ijk) * (dx, dy, dz)), (lps @ [*ijk, 1.0])[:3], atol=1e-12
        )


@pytest.mark.parametrize("detached", [False, True])
def test_nrrd_written_by_pynrrd(tmp_path, detached):
    header = {
        "space": "left-posterior-superior",
        "space directions": (ROT @ np.diag(SPACING[::-1])).T,  # one row per axis i, j, k
        "space origin": np.array(ORIGIN),
        "encoding": "gzip",
    }
    path = tmp_path / ("scan.nhdr" if detached else "scan.nrrd")
    nrrd.write(
        str(path), _data().transpose(2, 1, 0), header, detached_header=detached, index_order="F"
    )
    v = read_volume(path)
    np.testing.assert_array_equal(v.data, _data())
    _assert_geometry(v)
    assert v.meta["dtype"] == "int16"


def test_nrrd_in_ras_space_is_converted_to_lps(tmp_path):
    ras_dirs = np.diag([-1.0, -1.0, 1.0]) @ ROT @ np.diag(SPACING[::-1])
    ras_origin = np.array(ORIGIN) * [-1, -1, 1]
    header = {
        "space": "right-anterior-superior",
        "space directions": ras_dirs.T,
        "space origin": ras_origin,
    }
    path = tmp_path / "ras.nrrd"
    nrrd.write(str(path), _data().transpose(2, 1, 0), header, index_order="F")
    v = read_volume(path)
    np.testing.assert_array_equal(v.data, _data())
    _assert_geometry(v)


@pytest.mark.parametrize("compressed", [False, True])
def test_metaimage_written_by_hand(tmp_path, compressed):
    data = _data(np.uint16)
    payload = data.astype("<u2").tobytes()
    if compressed:
        import zlib

        payload = zlib.compress(payload)
    header = "\n".join(
        [
            "ObjectType = Image",
            "NDims = 3",
            "BinaryData = True",
            "BinaryDataByteOrderMSB = False",
            "Modality = MET_MOD_CT",
            f"CompressedData = {compressed}",
            *([f"CompressedDataSize = {len(payload)}"] if compressed else []),
            "TransformMatrix = " + " ".join(f"{v:.17g}" for v in ROT.T.ravel()),
            "Offset = " + " ".join(f"{v:.17g}" for v in ORIGIN),
            "ElementSpacing = " + " ".join(str(s) for s in SPACING[::-1]),
            "DimSize = " + " ".join(str(n) for n in SHAPE[::-1]),
            "ElementType = MET_USHORT",
            "ElementDataFile = scan.raw",
            "",
        ]
    )
    (tmp_path / "scan.raw").write_bytes(payload)
    (tmp_path / "scan.mhd").write_text(header)
    v = read_volume(tmp_path / "scan.mhd")
    np.testing.assert_array_equal(v.data, data)
    _assert_geometry(v)
    assert v.meta["dtype"] == "uint16"
    assert v.meta["modality"] == "CT"
    # the same, as one .mha file
    mha = header.replace("ElementDataFile = scan.raw", "ElementDataFile = LOCAL").encode()
    (tmp_path / "one.mha").write_bytes(mha + payload)
    np.testing.assert_array_equal(read_volume(tmp_path / "one.mha").data, data)


def test_npy_and_npz_written_by_numpy(tmp_path):
    np.save(tmp_path / "a.npy", _data())
    v = read_volume(tmp_path / "a.npy")
    np.testing.assert_array_equal(v.data, _data())
    assert v.spacing == (1.0, 1.0, 1.0) and v.meta["dtype"] == "int16"

    np.savez(tmp_path / "only.npz", volume=_data(np.uint8))
    np.testing.assert_array_equal(read_volume(tmp_path / "only.npz").data, _data(np.uint8))

    np.savez(tmp_path / "two.npz", ct=_data(), mask=_data() > 0)
    with pytest.raises(DvaoError, match="choose one"):
        read_volume(tmp_path / "two.npz")
    np.testing.assert_array_equal(read_volume(f"{tmp_path / 'two.npz'}:ct").data, _data())
    np.testing.assert_array_equal(
        read_volume(tmp_path / "two.npz", key="mask").data, (_data() > 0).astype(np.float32)
    )
    with pytest.raises(DvaoError, match="no array 'nope'"):
        read_volume(f"{tmp_path / 'two.npz'}:nope")


def test_npz_with_pickled_objects_is_refused(tmp_path):
    np.savez(tmp_path / "obj.npz", data=np.array([{"a": 1}] * 8, dtype=object).reshape(2, 2, 2))
    with pytest.raises(DvaoError):
        read_volume(tmp_path / "obj.npz")


def test_split_npz_key(tmp_path):
    assert split_npz_key("x/scan.npz:ct") == (Path("x/scan.npz"), "ct")
    assert split_npz_key("scan.nii.gz") == (Path("scan.nii.gz"), None)
    odd = tmp_path / "odd:name.npy"  # an existing path with a colon is taken as it is
    np.save(odd, _data())
    assert split_npz_key(odd) == (odd, None)


# --- our writers, read back by us and by independent readers ------------------------------


@pytest.mark.parametrize("suffix", sorted(SUPPORTED_WRITE))
def test_write_read_round_trip_keeps_data_and_geometry(tmp_path, suffix):
    vol = _volume()
    path = tmp_path / f"ao{suffix}"
    write_volume(vol, path)
    back = read_volume(path)
    np.testing.assert_array_equal(back.data, vol.data)
    assert back.meta["dtype"] == "float32"
    if suffix == ".npy":  # data only
        assert back.spacing == (1.0, 1.0, 1.0)
    else:
        _assert_geometry(back)
    leftovers = [p.name for p in tmp_path.iterdir() if ".part-" in p.name]
    assert leftovers == []


@pytest.mark.parametrize("suffix", [".nii", ".nii.gz"])
def test_our_nifti_read_by_nibabel(tmp_path, suffix):
    write_volume(_volume(), tmp_path / f"ao{suffix}")
    data, affine = _nibabel_read(tmp_path / f"ao{suffix}")
    np.testing.assert_array_equal(data, _volume().data)
    np.testing.assert_allclose(affine, _lps_affine(), atol=1e-5)


def test_our_nrrd_read_by_pynrrd(tmp_path):
    write_volume(_volume(), tmp_path / "ao.nrrd")
    data, header = nrrd.read(str(tmp_path / "ao.nrrd"), index_order="C")
    np.testing.assert_array_equal(data, _volume().data)
    assert header["space"] == "left-posterior-superior"
    np.testing.assert_allclose(
        header["space directions"].T, ROT @ np.diag(SPACING[::-1]), atol=1e-6
    )
    np.testing.assert_allclose(header["space origin"], ORIGIN)


def test_our_npz_holds_geometry_arrays(tmp_path):
    write_volume(_volume(), tmp_path / "ao.npz")
    with np.load(tmp_path / "ao.npz") as z:
        assert sorted(z.files) == ["data", "direction", "origin", "spacing"]
        np.testing.assert_array_equal(z["spacing"], SPACING)


def test_write_replaces_atomically_and_keeps_old_file_on_failure(tmp_path):
    path = tmp_path / "ao.nrrd"
    write_volume(_volume(), path)
    before = path.read_bytes()
    bad = _volume()
    bad.direction = (0.0,) * 9  # singular: ITK refuses it
    with pytest.raises(DvaoError):
        write_volume(bad, path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["ao.nrrd"]


def test_mhd_pair_points_at_its_data_file(tmp_path):
    write_volume(_volume(), tmp_path / "ao.mhd")
    header = (tmp_path / "ao.mhd").read_text()
    data_file = [
        ln.split("=")[1].strip() for ln in header.splitlines() if ln.startswith("ElementDataFile")
    ][0]
    assert (tmp_path / data_file).is_file() and data_file.startswith("ao.")


def test_unknown_write_format_lists_supported(tmp_path):
    with pytest.raises(DvaoError, match=r"\.nrrd.*\.nii\.gz"):
        write_volume(_volume(), tmp_path / "ao.png")


def test_load_volume_normalises_and_records_rule(tmp_path):
    write_volume(_volume(), tmp_path / "v.nrrd")
    v = load_volume(tmp_path / "v.nrrd")
    lo, hi = float(_data().min()), float(_data().max())
    np.testing.assert_allclose(v.data, (_data() - lo) / (hi - lo), atol=1e-6)
    assert v.meta["normalization"] == {"rule": "minmax", "low": lo, "high": hi}
    assert v.meta["value_range"] == (lo, hi)
    w = load_volume(tmp_path / "v.nrrd", window=(0.0, 100.0))
    np.testing.assert_allclose(w.data, np.clip(_data() / 100.0, 0, 1), atol=1e-6)
    assert w.meta["normalization"]["rule"] == "window"


def test_nifti_truncated_gzip_is_a_clear_error(tmp_path):
    write_volume(_volume(), tmp_path / "v.nii.gz")
    raw = gzip.decompress((tmp_path / "v.nii.gz").read_bytes())
    (tmp_path / "cut.nii.gz").write_bytes(gzip.compress(raw[: len(raw) - 40]))
    with pytest.raises(DvaoError):
        read_volume(tmp_path / "cut.nii.gz")
    (tmp_path / "cut2.nii.gz").write_bytes((tmp_path / "v.nii.gz").read_bytes()[:-30])
    with pytest.raises(DvaoError):
        read_volume(tmp_path / "cut2.nii.gz")


def test_npz_that_is_not_a_zip(tmp_path):
    (tmp_path / "x.npz").write_bytes(b"PK\x03\x04 not really")
    with pytest.raises(DvaoError):
        read_volume(tmp_path / "x.npz")
    with zipfile.ZipFile(tmp_path / "y.npz", "w") as zf:
        zf.writestr("data.npy", b"\x93NUMPY garbage")
    with pytest.raises(DvaoError):
        read_volume(tmp_path / "y.npz")
