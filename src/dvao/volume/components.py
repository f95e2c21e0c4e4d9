"""Volumes of several components per voxel (a baked RGBA volume, intensity and AO), written with
the geometry of a scalar :class:`Volume` in the formats other renderers read:

==========  ==============================================  =======================  ==========
ending      written by                                      components               types
==========  ==============================================  =======================  ==========
``.vti``    VTK's XML ImageData writer (``pip install       a point-data array of C  uint8,
            'dvao[pyvista]'``); zlib                        components               float32
``.nrrd``   SimpleITK (a vector image; gzip)                C-vector                 uint8,
                                                                                     float32
``.nii``,   nibabel: RGBA as NIfTI's ``RGBA32`` type with   RGBA / vector            uint8 RGBA;
``.nii.gz`` the RGBA-vector intent; other components as a                            float32
            5-D vector-intent image
==========  ==============================================  =======================  ==========

Geometry: the spacing, origin (LPS, voxel centre of ``[0, 0, 0]``) and direction of the scalar
volume, as :func:`dvao.volume.io.write_volume` writes them (VTK's ``Origin``, ``Spacing`` and
``Direction`` take them as they are, NIfTI's affine turns LPS into RAS). Every file is written
to a temporary name, read back and compared (values, shape, components and geometry) and only
then renamed over ``path``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from dvao.atomic import atomic_path
from dvao.errors import DvaoError
from dvao.volume._io_common import one_line
from dvao.volume.volume import Volume

COMPONENT_WRITE: dict[str, str] = {
    ".vti": "VTK XML ImageData (needs vtk)",
    ".nrrd": "NRRD vector image (gzip)",
    ".nii": "NIfTI (RGBA32 for uint8 RGBA, else a vector image)",
    ".nii.gz": "NIfTI, gzip",
}
"""Formats :func:`write_components` writes: name ending → description."""


def component_ending(path: str | os.PathLike) -> str:
    """The ending of ``path`` among :data:`COMPONENT_WRITE` (refused otherwise)."""
    name = Path(path).name.lower()
    for ending in sorted(COMPONENT_WRITE, key=len, reverse=True):
        if name.endswith(ending):
            return ending
    raise DvaoError(
        f"{Path(path).name}: cannot write a multi-component volume in this format; use "
        + ", ".join(COMPONENT_WRITE)
    )


def write_components(
    data: np.ndarray, like: Volume, path: str | os.PathLike, name: str = "rgba"
) -> None:
    """Write ``data`` (``[z, y, x, C]``, uint8 or float32) on ``like``'s grid and geometry.

    ``name`` names VTK's point-data array (``rgba``, ``intensity_ao``)."""
    path = Path(path)
    ending = component_ending(path)
    data = np.ascontiguousarray(data)
    if data.ndim != 4 or data.shape[:3] != like.shape or not 1 <= data.shape[3] <= 4:
        raise DvaoError(
            f"components {list(data.shape)} must be [z, y, x, 1…4] on the grid {list(like.shape)}"
        )
    if data.dtype not in (np.uint8, np.float32):
        raise DvaoError(f"components are written as uint8 or float32, not {data.dtype}")
    try:
        if ending == ".vti":
            _write_vti(data, like, path, name)
        elif ending == ".nrrd":
            _write_nrrd(data, like, path)
        else:
            _write_nifti(data, like, path)
    except OSError as exc:
        raise DvaoError(f"cannot write {path}: {exc.strerror or one_line(exc)}") from None


def _geometry_matches(spacing, origin, direction, like: Volume, what: Path) -> None:
    ok = (
        np.allclose(spacing, tuple(reversed(like.spacing)), rtol=1e-6, atol=1e-9)
        and np.allclose(origin, like.origin, rtol=1e-6, atol=1e-6)
        and np.allclose(direction, like.direction, atol=1e-6)
    )
    if not ok:
        raise DvaoError(f"cannot write {what}: its geometry does not read back as written")


def _vtk():
    try:
        import vtk  # noqa: F401
        from vtkmodules.util import numpy_support
        from vtkmodules.vtkCommonDataModel import vtkImageData
        from vtkmodules.vtkIOXML import vtkXMLImageDataReader, vtkXMLImageDataWriter
    except ImportError:
        raise DvaoError(
            "writing .vti needs VTK: pip install 'dvao[pyvista]' (or write .nrrd / .nii.gz)"
        ) from None
    return numpy_support, vtkImageData, vtkXMLImageDataReader, vtkXMLImageDataWriter


def vtk_image(data: np.ndarray, like: Volume, name: str = "rgba"):
    """A ``vtkImageData`` of ``data`` (``[z, y, x, C]``) with ``like``'s geometry."""
    numpy_support, vtkImageData, _, _ = _vtk()
    z, y, x, c = data.shape
    image = vtkImageData()
    image.SetDimensions(x, y, z)
    image.SetSpacing(*reversed(like.spacing))
    image.SetOrigin(*like.origin)
    image.SetDirectionMatrix(*like.direction)
    array = numpy_support.numpy_to_vtk(data.reshape(-1, c), deep=True)
    array.SetName(name)
    image.GetPointData().SetScalars(array)
    return image


def _write_vti(data: np.ndarray, like: Volume, path: Path, name: str) -> None:
    numpy_support, _, Reader, Writer = _vtk()
    image = vtk_image(data, like, name)

    def verify(tmp: Path) -> None:
        reader = Reader()
        reader.SetFileName(str(tmp))
        reader.Update()
        back = reader.GetOutput()
        arr = back.GetPointData().GetArray(name)
        m = back.GetDirectionMatrix()
        direction = [m.GetElement(i, j) for i in range(3) for j in range(3)]
        if (
            arr is None
            or tuple(back.GetDimensions()) != tuple(reversed(data.shape[:3]))
            or arr.GetNumberOfComponents() != data.shape[3]
            or not np.array_equal(numpy_support.vtk_to_numpy(arr).reshape(data.shape), data)
        ):
            raise DvaoError(f"cannot write {path}: it does not read back as written (disk full?)")
        _geometry_matches(back.GetSpacing(), back.GetOrigin(), direction, like, path)

    with atomic_path(path, verify=verify) as tmp:
        writer = Writer()
        writer.SetFileName(str(tmp))
        writer.SetInputData(image)
        writer.SetCompressorTypeToZLib()
        writer.SetDataModeToAppended()
        writer.EncodeAppendedDataOff()
        if writer.Write() != 1:
            raise DvaoError(f"cannot write {path}: VTK's writer failed (disk full?)")


def _write_nrrd(data: np.ndarray, like: Volume, path: Path) -> None:
    import SimpleITK as sitk

    from dvao.volume.itk_formats import itk_image

    image = itk_image(like, data)  # the scalar writer's geometry, as a vector image

    def verify(tmp: Path) -> None:
        try:
            back = sitk.ReadImage(str(tmp))
        except RuntimeError:
            raise DvaoError(f"cannot write {path}: it does not read back (disk full?)") from None
        arr = sitk.GetArrayViewFromImage(back)
        if arr.shape != data.shape or not np.array_equal(arr, data):
            raise DvaoError(f"cannot write {path}: it does not read back as written (disk full?)")
        _geometry_matches(back.GetSpacing(), back.GetOrigin(), back.GetDirection(), like, path)

    with atomic_path(path, verify=verify) as tmp:
        try:
            sitk.WriteImage(image, str(tmp), useCompression=True)
        except RuntimeError as exc:
            raise DvaoError(f"cannot write {path}: {one_line(exc)}") from None


def nifti_affine(like: Volume) -> np.ndarray:
    """The RAS affine of ``like``'s grid for index order ``(i, j, k) = (x, y, z)``."""
    lps = np.eye(4)
    lps[:3, :3] = np.asarray(like.direction, float).reshape(3, 3) @ np.diag(
        tuple(reversed(like.spacing))
    )
    lps[:3, 3] = like.origin
    return np.diag([-1.0, -1.0, 1.0, 1.0]) @ lps


def _write_nifti(data: np.ndarray, like: Volume, path: Path) -> None:
    import nibabel as nib

    xyz = np.ascontiguousarray(data.transpose(2, 1, 0, 3))  # (x, y, z, C): NIfTI's index order
    rgba = data.shape[3] == 4 and data.dtype == np.uint8
    if rgba:
        body = xyz.view([("R", "u1"), ("G", "u1"), ("B", "u1"), ("A", "u1")])[..., 0]
        intent = "rgba vector"
    elif data.dtype == np.float32:
        body = xyz[:, :, :, None, :]  # a 5-D vector image: NIfTI's vector dimension is the 5th
        intent = "vector"
    else:
        raise DvaoError(
            f"{path.name}: NIfTI takes uint8 RGBA (RGBA32) or float32 components, not "
            f"{data.shape[3]} × {data.dtype}"
        )
    affine = nifti_affine(like)
    image = nib.Nifti1Image(body, affine)
    image.header.set_intent(intent)
    image.header.set_xyzt_units("mm")
    image.header.set_qform(affine, code=1)
    image.header.set_sform(affine, code=1)

    def verify(tmp: Path) -> None:
        try:
            back = nib.load(str(tmp))
            arr = np.asarray(back.dataobj)
        except Exception as exc:  # nibabel raises many kinds for a cut file
            raise DvaoError(
                f"cannot write {path}: it does not read back ({one_line(exc)})"
            ) from None
        if arr.shape != body.shape or not np.array_equal(arr, body):
            raise DvaoError(f"cannot write {path}: it does not read back as written (disk full?)")
        if not np.allclose(back.affine, affine, atol=1e-5):
            raise DvaoError(f"cannot write {path}: its geometry does not read back as written")

    with atomic_path(path, verify=verify) as tmp:
        nib.save(image, str(tmp))


__all__ = ["COMPONENT_WRITE", "component_ending", "nifti_affine", "vtk_image", "write_components"]
