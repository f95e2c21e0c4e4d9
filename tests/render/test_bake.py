"""Baked AO (``dvao.render.bake``) and multi-component volume files (``dvao.volume.components``):
values against the renderer's AO term, and files that VTK, SimpleITK and nibabel read back with
the input's geometry."""

from __future__ import annotations

import numpy as np
import pytest

from dvao.errors import DvaoError
from dvao.render.bake import bake_rgba, intensity_and_ao, to_uint8
from dvao.tf import TransferFunction
from dvao.volume import Volume
from dvao.volume.components import nifti_affine, write_components

TF = TransferFunction([(0.0, 0.0), (1.0, 0.8)], [(0.0, 1.0, 0.0, 0.0), (1.0, 0.0, 0.0, 1.0)])


def volume() -> Volume:
    data = np.linspace(0, 1, 4 * 5 * 6, dtype=np.float32).reshape(4, 5, 6)
    # An oblique frame: index x runs along world y, y along x, z along −z (a permutation).
    return Volume(
        data,
        spacing=(3.0, 0.8, 0.7),
        origin=(10.0, 20.0, -5.0),
        direction=(0, 1, 0, 1, 0, 0, 0, 0, -1),
    )


def test_rgb_is_the_tf_colour_times_the_renderers_ao_term():
    v = volume()
    ao = np.linspace(0, 1, v.data.size, dtype=np.float32).reshape(v.shape)
    for strength in (0.0, 0.5, 1.0):
        rgba = bake_rgba(v.data, TF, ao, strength)
        term = 1 - strength * (1 - ao)  # docs/rendering.md: AO_s = 1 − s·(1 − AO)
        x = v.data
        np.testing.assert_allclose(rgba[..., 0], (1 - x) * term, atol=2e-4)  # red → blue ramp
        np.testing.assert_allclose(rgba[..., 1], 0.0, atol=1e-7)
        np.testing.assert_allclose(rgba[..., 2], x * term, atol=2e-4)
        np.testing.assert_allclose(rgba[..., 3], 0.8 * x, atol=2e-4)  # opacity: no AO in it
    plain = bake_rgba(v.data, TF)
    np.testing.assert_array_equal(plain, bake_rgba(v.data, TF, np.ones(v.shape, np.float32)))
    two = intensity_and_ao(v.data, ao)
    assert two.shape == (*v.shape, 2)
    np.testing.assert_array_equal(two[..., 0], v.data)
    np.testing.assert_array_equal(two[..., 1], ao)
    assert to_uint8(np.array([0.0, 0.5, 1.0, 1.2])).tolist() == [0, 128, 255, 255]


@pytest.mark.parametrize(
    "ao, words",
    [
        (np.full((4, 5, 6), np.nan, np.float32), "NaN"),
        (np.full((4, 5, 6), 1.5, np.float32), "[0, 1]"),
        (np.ones((4, 5, 7), np.float32), "the volume's grid"),
    ],
)
def test_bad_ao_is_refused(ao, words):
    with pytest.raises(DvaoError, match=words.replace("[", r"\[").replace("]", r"\]")):
        bake_rgba(volume().data, TF, ao)
    with pytest.raises(DvaoError, match="strength"):
        bake_rgba(volume().data, TF, None, 1.5)


def _geometry(v: Volume):
    return tuple(reversed(v.spacing)), v.origin, v.direction


@pytest.mark.parametrize("dtype", [np.uint8, np.float32])
def test_vti_reads_back_in_vtk_as_a_four_component_volume_with_the_geometry(tmp_path, dtype):
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkIOXML import vtkXMLImageDataReader

    v = volume()
    rgba = bake_rgba(v.data, TF, np.full(v.shape, 0.5, np.float32))
    data = to_uint8(rgba) if dtype == np.uint8 else rgba
    write_components(data, v, tmp_path / "baked.vti")
    reader = vtkXMLImageDataReader()
    reader.SetFileName(str(tmp_path / "baked.vti"))
    reader.Update()
    image = reader.GetOutput()
    arr = image.GetPointData().GetArray("rgba")
    assert arr.GetNumberOfComponents() == 4 and image.GetDimensions() == (6, 5, 4)
    np.testing.assert_array_equal(vtk_to_numpy(arr).reshape(data.shape), data)
    assert image.GetSpacing() == pytest.approx((0.7, 0.8, 3.0))
    assert image.GetOrigin() == pytest.approx((10.0, 20.0, -5.0))
    m = image.GetDirectionMatrix()
    assert [m.GetElement(i, j) for i in range(3) for j in range(3)] == list(v.direction)
    # The point of voxel (x, y, z) = (1, 2, 3) is where ITK puts it for the scalar volume.
    import SimpleITK as sitk

    scalar = sitk.Image(6, 5, 4, sitk.sitkFloat32)
    scalar.SetSpacing(_geometry(v)[0])
    scalar.SetOrigin(v.origin)
    scalar.SetDirection(v.direction)
    point = [0.0, 0.0, 0.0]
    image.TransformIndexToPhysicalPoint(1, 2, 3, point)
    assert point == pytest.approx(scalar.TransformIndexToPhysicalPoint((1, 2, 3)))


@pytest.mark.parametrize("name", ["baked.nrrd", "baked.nii.gz", "baked.nii"])
def test_nrrd_and_nifti_read_back_in_simpleitk_with_the_geometry(tmp_path, name):
    import SimpleITK as sitk

    v = volume()
    data = to_uint8(bake_rgba(v.data, TF, np.full(v.shape, 0.25, np.float32)))
    write_components(data, v, tmp_path / name)
    image = sitk.ReadImage(str(tmp_path / name))
    assert image.GetNumberOfComponentsPerPixel() == 4
    np.testing.assert_array_equal(sitk.GetArrayFromImage(image), data)
    assert image.GetSpacing() == pytest.approx((0.7, 0.8, 3.0))
    assert image.GetOrigin() == pytest.approx((10.0, 20.0, -5.0))
    assert image.GetDirection() == pytest.approx(v.direction)


def test_nifti_rgba_has_the_rgba_type_and_intent(tmp_path):
    import nibabel as nib

    v = volume()
    data = to_uint8(bake_rgba(v.data, TF))
    write_components(data, v, tmp_path / "baked.nii.gz")
    image = nib.load(tmp_path / "baked.nii.gz")
    assert image.header.get_data_dtype().names == ("R", "G", "B", "A")
    assert image.header.get_intent()[0] == "rgba vector"
    np.testing.assert_allclose(image.affine, nifti_affine(v))
    got = np.asarray(image.dataobj)
    assert got.shape == (6, 5, 4) and got["A"][1, 2, 3] == data[3, 2, 1, 3]
    # The 2-component variant is a float vector image.
    write_components(
        intensity_and_ao(v.data, np.ones(v.shape, np.float32)), v, tmp_path / "ia.nii.gz"
    )
    two = nib.load(tmp_path / "ia.nii.gz")
    assert two.shape == (6, 5, 4, 1, 2) and two.header.get_intent()[0] == "vector"


def test_unwritable_requests_are_refused_and_write_nothing(tmp_path):
    v = volume()
    data = to_uint8(bake_rgba(v.data, TF))
    with pytest.raises(DvaoError, match="multi-component"):
        write_components(data, v, tmp_path / "baked.png")
    with pytest.raises(DvaoError, match="grid"):
        write_components(data[:2], v, tmp_path / "baked.nrrd")
    with pytest.raises(DvaoError, match="uint8 or float32"):
        write_components(data.astype(np.int16), v, tmp_path / "baked.nrrd")
    with pytest.raises(DvaoError, match="NIfTI takes"):
        write_components(data[..., :3].copy(), v, tmp_path / "baked.nii.gz")
    assert list(tmp_path.iterdir()) == []
