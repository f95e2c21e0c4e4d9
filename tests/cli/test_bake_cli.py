"""``dvao bake``: the files it writes, their geometry, and its refusals."""

from __future__ import annotations

import numpy as np
import SimpleITK as sitk
from cli_cases import assert_one_line_error, snapshot


def test_bake_with_an_ao_file_writes_rgba_with_the_volumes_geometry(work, dvao):
    rc, out, err = dvao(
        "bake",
        work / "vol.nrrd",
        "--tf",
        work / "tf.json",
        "--ao",
        work / "ao.nrrd",
        "--strength",
        "0.5",
        "-o",
        work / "baked.nrrd",
    )
    assert rc == 0, err
    assert "rgba, uint8" in out and "AO from" in out
    image = sitk.ReadImage(str(work / "baked.nrrd"))
    assert image.GetNumberOfComponentsPerPixel() == 4
    assert image.GetSpacing() == (1.0, 1.0, 1.5)
    rgba = sitk.GetArrayFromImage(image).astype(float) / 255
    from dvao.tf.formats import read_tf
    from dvao.volume.io import load_volume

    volume = load_volume(work / "vol.nrrd")
    tf = read_tf(work / "tf.json")
    # AO 0.8 everywhere at strength 0.5: the colour is 0.9 of the TF's (white here), A the TF's.
    np.testing.assert_allclose(rgba[..., 0], 0.9, atol=1 / 255)
    np.testing.assert_allclose(rgba[..., 3], tf.opacity(volume.data), atol=1 / 255)


def test_bake_computes_the_ao_and_writes_the_two_component_variant(work, dvao):
    rc, out, err = dvao(
        "bake",
        work / "vol.nrrd",
        "--tf",
        work / "tf.json",
        "--method",
        "mc-4",
        "--components",
        "intensity-ao",
        "-o",
        work / "ia.vti",
    )
    assert rc == 0, err
    assert "intensity-ao, float32" in out and "mc-4" in out
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkIOXML import vtkXMLImageDataReader

    reader = vtkXMLImageDataReader()
    reader.SetFileName(str(work / "ia.vti"))
    reader.Update()
    arr = vtk_to_numpy(reader.GetOutput().GetPointData().GetArray("intensity_ao"))
    assert arr.shape == (16**3, 2) and 0 <= arr[:, 1].min() < arr[:, 1].max() <= 1


def test_bake_refusals_are_one_line_and_write_nothing(work, dvao):
    before = snapshot(work)
    cases = [
        (("--ao", work / "ao.nrrd", "-o", work / "b.png"), "multi-component"),
        (("--ao", work / "ao.nrrd", "--strength", "2", "-o", work / "b.nrrd"), "strength"),
        (("--method", "nope", "-o", work / "b.nrrd"), "unknown AO method"),
        (("--ao", work / "missing.nrrd", "-o", work / "b.nrrd"), "missing.nrrd"),
        (("--ao", work / "ao.nrrd", "-o", work / "vol.nrrd"), "vol.nrrd"),
    ]
    for extra, words in cases:
        rc, _, err = dvao("bake", work / "vol.nrrd", "--tf", work / "tf.json", *extra)
        assert_one_line_error(rc, err, words)
    assert snapshot(work) == before
