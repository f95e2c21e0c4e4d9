"""Every real volume in ``shared/data`` loads with the shape, spacing, type and range of its README
table; the DICOM and NIfTI readers agree voxel for voxel with SimpleITK's own readers."""

from __future__ import annotations

import numpy as np
import pytest

from dvao.volume.io import load_volume, read_volume

# relative path, shape [z, y, x], spacing (dz, dy, dx), stored dtype, (min, max) or None, modality
TABLE = [
    ("qim3d-examples/bone_128x128x128.tif", (128, 128, 128), (1, 1, 1), "uint8", None, None),
    ("qim3d-examples/cement_128x128x128.tif", (128, 128, 128), (1, 1, 1), "uint8", None, None),
    ("qim3d-examples/NT_128x128x128.tif", (128, 128, 128), (1, 1, 1), "uint8", None, None),
    ("qim3d-examples/fibers_150x150x150.tif", (150, 150, 150), (1, 1, 1), "uint8", None, None),
    ("qim3d-examples/fly_150x256x256.tif", (150, 256, 256), (1, 1, 1), "uint8", None, None),
    ("qim3d-examples/shell_225x128x128.tif", (225, 128, 128), (1, 1, 1), "uint8", None, None),
    (
        "totalsegmentator-example/example_ct.nii.gz",
        (112, 101, 122),
        (3, 3, 3),
        "int32",
        (-1207, 3382),
        None,
    ),
    (
        "totalsegmentator-example/example_ct_sm.nii.gz",
        (30, 101, 122),
        (3, 3, 3),
        "int16",
        (-1100, 1207),
        None,
    ),
    (
        "totalsegmentator-example/example_mr_sm.nii.gz",
        (20, 91, 117),
        (3, 3, 3),
        "int16",
        None,
        None,
    ),
    ("totalsegmentator-example/example_seg.nii.gz", (30, 101, 122), (3, 3, 3), "uint8", None, None),
    ("lidc2-chest-ct/LIDC2.mha", (133, 256, 256), (2.5, 1.40625, 1.40625), "uint8", (0, 255), None),
    ("bonelab-leg-ct", (46, 512, 512), (3.0, 0.84, 0.84), None, (-1000, 3095), "CT"),
    ("imageio-stent-ct/stent.npz", (256, 128, 128), (1, 1, 1), "int16", (0, 2000), None),
    ("scivis-bonsai/bonsai.vti", (256, 256, 256), (1, 1, 1), "uint8", (0, 255), None),
    (
        "nilearn-mni152/mni_icbm152_t1_tal_nlin_sym_09a_converted.nii.gz",
        (189, 233, 197),
        (1, 1, 1),
        "uint8",
        None,
        None,
    ),
    (
        "nilearn-mni152/mni_icbm152_gm_tal_nlin_sym_09a_converted.nii.gz",
        (189, 233, 197),
        (1, 1, 1),
        "uint8",
        None,
        None,
    ),
    (
        "nilearn-mni152/mni_icbm152_wm_tal_nlin_sym_09a_converted.nii.gz",
        (189, 233, 197),
        (1, 1, 1),
        "uint8",
        None,
        None,
    ),
    ("vrd-stroke-mri/T1.nii.gz", (140, 160, 124), (1, 1, 1), "uint8", None, None),
    ("vrd-stroke-mri/T2.nii.gz", (140, 160, 124), (1, 1, 1), "uint8", None, None),
    ("vrd-stroke-mri/FLAIR.nii.gz", (140, 160, 124), (1, 1, 1), "uint8", None, None),
    ("seg3d-chest-mr", (44, 640, 640), (2.5, 0.625, 0.625), "uint16", None, "MR"),
]


@pytest.mark.parametrize(
    "rel, shape, spacing, dtype, value_range, modality",
    TABLE,
    ids=[t[0].split("/")[-1] for t in TABLE],
)
def test_shared_volume_loads_as_documented(
    shared_data, rel, shape, spacing, dtype, value_range, modality
):
    v = read_volume(shared_data / rel)
    assert v.shape == shape
    np.testing.assert_allclose(v.spacing, spacing, rtol=1e-6)
    assert v.data.dtype == np.float32
    if dtype is not None:
        assert v.meta["dtype"] == dtype
    lo, hi = v.meta["value_range"]
    assert (lo, hi) == (float(v.data.min()), float(v.data.max()))
    if value_range is not None:
        assert (lo, hi) == value_range
    elif v.meta["dtype"] == "uint8" and "rescale" not in v.meta:
        assert 0 <= lo < hi <= 255
    if modality is not None:
        assert v.meta["modality"] == modality


@pytest.mark.parametrize("folder", ["bonelab-leg-ct", "seg3d-chest-mr"])
def test_dicom_series_agrees_with_simpleitk(shared_data, folder):
    import SimpleITK as sitk

    reader = sitk.ImageSeriesReader()
    reader.SetFileNames(reader.GetGDCMSeriesFileNames(str(shared_data / folder)))
    ref = reader.Execute()
    v = read_volume(shared_data / folder)
    np.testing.assert_array_equal(v.data, sitk.GetArrayFromImage(ref).astype(np.float32))
    np.testing.assert_allclose(v.spacing, ref.GetSpacing()[::-1], rtol=1e-6)
    np.testing.assert_allclose(v.origin, ref.GetOrigin(), atol=1e-6)
    np.testing.assert_allclose(v.direction, ref.GetDirection(), atol=1e-6)


def test_dicom_file_path_reads_its_series(shared_data):
    one = sorted((shared_data / "bonelab-leg-ct").iterdir())[5]
    assert read_volume(one).shape == (46, 512, 512)


@pytest.mark.parametrize(
    "rel",
    [
        "totalsegmentator-example/example_ct.nii.gz",
        "vrd-stroke-mri/T2.nii.gz",  # uint8 with scl_slope ≈ 2.008
        "vrd-stroke-mri/FLAIR.nii.gz",  # oblique direction
        "lidc2-chest-ct/LIDC2.mha",
    ],
)
def test_nifti_and_metaimage_agree_with_simpleitk(shared_data, rel):
    import SimpleITK as sitk

    ref = sitk.ReadImage(str(shared_data / rel))
    v = read_volume(shared_data / rel)
    np.testing.assert_allclose(v.data, sitk.GetArrayFromImage(ref), rtol=1e-6)
    np.testing.assert_allclose(v.spacing, ref.GetSpacing()[::-1], rtol=1e-6)
    np.testing.assert_allclose(v.origin, ref.GetOrigin(), atol=1e-5)
    np.testing.assert_allclose(v.direction, ref.GetDirection(), atol=1e-6)


def test_ct_in_hounsfield_units_with_the_authors_window(shared_data):
    v = load_volume(shared_data / "bonelab-leg-ct", window=(-1024, 3071))
    # stored = HU + 1024, divided by 4095: air (-1000 HU) → 24 / 4095
    assert v.data.min() == pytest.approx(24 / 4095, abs=1e-6)
    assert v.meta["value_range"] == (-1000.0, 3095.0)
    assert v.meta["normalization"]["rule"] == "window"
    assert v.meta["rescale"] == {"slope": 1.0, "intercept": -1000.0}
