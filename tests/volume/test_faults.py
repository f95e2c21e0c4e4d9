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
