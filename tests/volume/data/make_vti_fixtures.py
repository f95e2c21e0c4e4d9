"""Regenerate the .vti fixtures with VTK itself (an independent writer for the reader's tests).

Run with a Python that has ``vtk`` (9.x) and ``numpy``: ``python make_vti_fixtures.py``. Not part
of the test suite; the files it writes are committed. The voxel values follow ``expected()`` in
``tests/volume/test_vti.py``: value[k, j, i] = i + 10 j + 100 k - 50 (int16), on a grid with
WholeExtent 2..6 × 0..3 × 1..3, spacing (0.5, 0.75, 2.0), origin (1, -2, 3) and a rotation.
"""

from pathlib import Path

import numpy as np
import vtk
from vtk.util.numpy_support import numpy_to_vtk

HERE = Path(__file__).parent / "vti"
ANGLE = np.deg2rad(30.0)
DIRECTION = [np.cos(ANGLE), -np.sin(ANGLE), 0.0, np.sin(ANGLE), np.cos(ANGLE), 0.0, 0.0, 0.0, 1.0]


def image() -> vtk.vtkImageData:
    img = vtk.vtkImageData()
    img.SetExtent(2, 6, 0, 3, 1, 3)
    img.SetSpacing(0.5, 0.75, 2.0)
    img.SetOrigin(1.0, -2.0, 3.0)
    img.SetDirectionMatrix(DIRECTION)
    k, j, i = np.meshgrid(np.arange(3), np.arange(4), np.arange(5), indexing="ij")
    values = (i + 10 * j + 100 * k - 50).astype(np.int16)
    arr = numpy_to_vtk(values.ravel(), deep=True, array_type=vtk.VTK_SHORT)
    arr.SetName("density")
    other = numpy_to_vtk(np.zeros(values.size, dtype=np.float32), deep=True)
    other.SetName("decoy")
    img.GetPointData().AddArray(other)  # first array; the active scalars come second
    img.GetPointData().SetScalars(arr)
    return img


def write(name, mode, encode=True, compressor=None, header="UInt64", order="little", pieces=1):
    w = vtk.vtkXMLImageDataWriter()
    w.SetFileName(str(HERE / name))
    w.SetInputData(image())
    {
        "ascii": w.SetDataModeToAscii,
        "binary": w.SetDataModeToBinary,
        "appended": w.SetDataModeToAppended,
    }[mode]()
    w.SetEncodeAppendedData(encode)
    if compressor == "zlib":
        w.SetCompressorTypeToZLib()
        w.SetBlockSize(64)  # several blocks per array
    elif compressor == "lzma":
        w.SetCompressorTypeToLZMA()
        w.SetBlockSize(64)
    else:
        w.SetCompressorTypeToNone()
    w.SetHeaderTypeToUInt64() if header == "UInt64" else w.SetHeaderTypeToUInt32()
    w.SetByteOrderToBigEndian() if order == "big" else w.SetByteOrderToLittleEndian()
    w.SetNumberOfPieces(pieces)
    assert w.Write() == 1, name


if __name__ == "__main__":
    HERE.mkdir(exist_ok=True)
    write("ascii.vti", "ascii")
    write("binary.vti", "binary")
    write("binary_zlib.vti", "binary", compressor="zlib")
    write("appended_raw.vti", "appended", encode=False)
    write("appended_raw_zlib.vti", "appended", encode=False, compressor="zlib")
    write("appended_base64.vti", "appended", encode=True)
    write("appended_base64_zlib.vti", "appended", encode=True, compressor="zlib")
    write("binary_uint32.vti", "binary", header="UInt32")
    write("binary_zlib_uint32.vti", "binary", compressor="zlib", header="UInt32")
    write(
        "appended_raw_zlib_uint32.vti", "appended", encode=False, compressor="zlib", header="UInt32"
    )
    write("appended_base64_uint32.vti", "appended", encode=True, header="UInt32")
    write("appended_raw_bigendian.vti", "appended", encode=False, order="big")
    write("appended_raw_lzma.vti", "appended", encode=False, compressor="lzma")
    write("appended_raw_pieces.vti", "appended", encode=False, compressor="zlib", pieces=3)
