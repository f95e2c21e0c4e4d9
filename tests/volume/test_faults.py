"""Writes under faults: a full disk never replaces a good file with a broken one, and odd output
names (inner suffixes) still get their data."""

from __future__ import annotations

import numpy as np
import pytest

from dvao.atomic import temporary_suffix
from dvao.errors import DvaoError
from dvao.volume import Volume, read_volume, write_volume

FORMATS = (".nii.gz", ".nii", ".nrrd", ".nhdr", ".mha", ".mhd", ".npy", ".npz")


def _volume(seed: int, n: int) -> Volume:
    data = np.random.default_rng(seed).random((n, n, n), np.float32)
    return Volume(data, spacing=(1.5, 1.0, 0.5))


@pytest.mark.parametrize("ending", FORMATS)
def test_a_full_disk_keeps_the_old_file_and_says_so(full_disk, ending):
    target = full_disk.path / f"keep{ending}"
    good = _volume(0, 16)  # 16 KB of voxels
    write_volume(good, target)
    full_disk.fill(leave=40_000)
    with pytest.raises(DvaoError, match="cannot write"):
        write_volume(_volume(1, 40), target)  # 256 KB of voxels
    back = read_volume(target)
    np.testing.assert_array_equal(back.data, good.data)
    if ending != ".npy":  # .npy holds the voxels alone
        assert back.spacing == pytest.approx(good.spacing)
    assert not [p.name for p in full_disk.path.iterdir() if ".part-" in p.name]


@pytest.mark.parametrize(
    "name", ["a.img.nii", "a.hdr.nii.gz", "x.nii.gz.nii.gz", "x.nii.gz.nii", "b.tar.nrrd"]
)
def test_inner_suffixes_do_not_change_the_format(tmp_path, name):
    v = _volume(2, 8)
    write_volume(v, tmp_path / name)
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]
    np.testing.assert_array_equal(read_volume(tmp_path / name).data, v.data)


def test_temporaries_keep_only_the_final_ending():
    assert temporary_suffix("a.img.nii") == ".nii"
    assert temporary_suffix("ao.nii.gz") == ".nii.gz"
    assert temporary_suffix("x.nii.gz.nii.gz") == ".nii.gz"
    assert temporary_suffix("weights.v2.safetensors") == ".safetensors"
    assert temporary_suffix("README") == ""


def _npy_header(path, shape):
    with open(path, "wb") as f:
        header = {"descr": "<f4", "fortran_order": False, "shape": shape}
        np.lib.format.write_array_header_1_0(f, header)
        f.write(b"\0" * 1024)


@pytest.mark.parametrize("kind", ["npy", "npz", "mhd", "mhd-compressed"])
def test_a_truncated_file_is_refused_before_its_volume_is_allocated(tmp_path, kind):
    """Headers claiming 1200³ float32 (6.9 GB) over 1 KB of data are refused before the volume
    is allocated (a compressed MetaImage too, which is not returned)."""
    import resource
    import zipfile

    if kind == "npy":
        path = tmp_path / "t.npy"
        _npy_header(path, (1200, 1200, 1200))
    elif kind == "npz":
        _npy_header(tmp_path / "data.npy", (1200, 1200, 1200))
        path = tmp_path / "t.npz"
        with zipfile.ZipFile(path, "w") as zf:
            zf.write(tmp_path / "data.npy", "data.npy")
    else:
        compressed = kind == "mhd-compressed"
        (tmp_path / "t.raw").write_bytes(np.random.default_rng(0).bytes(1024))
        extra = "CompressedData = True\nCompressedDataSize = 1024\n" if compressed else ""
        path = tmp_path / "t.mhd"
        path.write_text(
            "ObjectType = Image\nNDims = 3\nDimSize = 1200 1200 1200\nElementType = MET_FLOAT\n"
            f"{extra}ElementDataFile = t.raw\n"
        )
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(DvaoError, match="truncated or its header is wrong"):
        read_volume(path)
    grown = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before
    assert grown < 200 * 1024  # KiB: nothing of the claimed 6.9 GB was allocated
