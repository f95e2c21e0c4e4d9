"""NIfTI, NRRD, MetaImage and legacy VTK through SimpleITK, which returns ``[z, y, x]`` arrays with
LPS geometry.

SimpleITK handles the geometry the way 3D Slicer does (NIfTI's RAS q/s-form and NRRD's ``space``
are converted to LPS; ``scl_slope``/``scl_inter`` are applied). Before a file reaches SimpleITK its
header is checked by a pure-Python parser (nibabel, pynrrd, our own MetaImage and legacy VTK
header readers), so that random or truncated bytes fail with a clear message and the claimed size
is checked before allocation: against the bytes present in the file (compressed data: against the
most it can expand to) and against the memory available.

Legacy VTK (``.vtk``): only ``DATASET STRUCTURED_POINTS`` with point ``SCALARS`` of one
component (the first scalars array when there are several); no direction (identity).
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from dvao.atomic import atomic_path
from dvao.errors import DvaoError
from dvao.volume._io_common import check_bytes_present, check_size, make_volume, one_line
from dvao.volume.volume import Volume

_IO = {
    "nifti": "NiftiImageIO",
    "nrrd": "NrrdImageIO",
    "metaimage": "MetaImageIO",
    "vtk": "VTKImageIO",
}

_VTK_TYPES = {
    "unsigned_char": "u1",
    "char": "i1",
    "signed_char": "i1",
    "unsigned_short": "u2",
    "short": "i2",
    "unsigned_int": "u4",
    "int": "i4",
    "unsigned_long": "u8",
    "long": "i8",
    "vtktypeuint64": "u8",
    "vtktypeint64": "i8",
    "float": "f4",
    "double": "f8",
}

_MET_TYPES = {
    "MET_CHAR": "i1",
    "MET_UCHAR": "u1",
    "MET_SHORT": "i2",
    "MET_USHORT": "u2",
    "MET_INT": "i4",
    "MET_UINT": "u4",
    "MET_LONG": "i4",
    "MET_ULONG": "u4",
    "MET_LONG_LONG": "i8",
    "MET_ULONG_LONG": "u8",
    "MET_FLOAT": "f4",
    "MET_DOUBLE": "f8",
}


def _sitk():
    import SimpleITK as sitk

    return sitk


def _read_nifti_data(path: Path) -> tuple[np.ndarray, np.dtype, dict, object]:
    """NIfTI voxels ``[z, y, x]`` with ``scl_slope``/``scl_inter`` applied, via nibabel.

    nibabel checks that the file holds all the bytes its header promises (ITK silently fills a
    truncated ``.nii`` with zeros); the array is in the file's index order, as ITK's is, and
    SimpleITK supplies the geometry.
    """
    import nibabel as nib

    try:
        img = nib.load(str(path))
        header = img.header
        dtype = np.dtype(header.get_data_dtype())
        shape = tuple(int(s) for s in header.get_data_shape())
    except Exception as exc:  # nibabel raises many types for bad headers
        raise DvaoError(f"{path.name}: not a readable NIfTI file ({one_line(exc)})") from None
    if dtype.names is not None or dtype.kind not in "iuf":
        raise DvaoError(f"{path.name}: NIfTI voxel type {dtype} is not a scalar number type")
    if len(shape) < 3 or (len(shape) > 3 and int(np.prod(shape[3:])) != 1):
        raise DvaoError(
            f"{path.name}: NIfTI image has shape {list(shape)}; only 3D scalar volumes are supported"
        )
    try:
        offset = int(header["vox_offset"])
        size = path.stat().st_size
    except (OSError, KeyError, TypeError, ValueError) as exc:
        raise DvaoError(f"{path.name}: not a readable NIfTI file ({one_line(exc)})") from None
    if path.name.lower().endswith(".gz"):
        check_bytes_present(path.name, shape, dtype.itemsize, size, "gzip")
    else:
        check_bytes_present(path.name, shape, dtype.itemsize, size - offset)
    check_size(shape[:3], dtype.itemsize, path.name)
    try:
        data = np.asanyarray(img.dataobj)
        slope, inter = img.dataobj.slope, img.dataobj.inter
    except Exception as exc:
        raise DvaoError(f"{path.name}: cannot read the voxel data ({one_line(exc)})") from None
    data = data.reshape(shape[:3], order="A").transpose(2, 1, 0)
    extra = {}
    if (slope, inter) != (1.0, 0.0):
        extra["rescale"] = {"slope": float(slope), "intercept": float(inter)}
    return data, dtype, extra, img


def _nifti_geometry(img) -> tuple[tuple, tuple, tuple]:
    """Spacing ``(dz, dy, dx)``, LPS origin and direction from nibabel's (RAS) affine.

    Used when ITK refuses a file whose s-form is not a rotation times a scaling (a shear):
    the direction then keeps the shear, its columns normalised.
    """
    ras_to_lps = np.diag([-1.0, -1.0, 1.0])
    linear = ras_to_lps @ np.asarray(img.affine, dtype=np.float64)[:3, :3]
    origin = ras_to_lps @ np.asarray(img.affine, dtype=np.float64)[:3, 3]
    spacing_xyz = np.linalg.norm(linear, axis=0)
    if not np.all(np.isfinite(linear)) or np.any(spacing_xyz <= 0):
        raise DvaoError("NIfTI affine is singular or not finite")
    return tuple(spacing_xyz[::-1]), tuple(origin), tuple((linear / spacing_xyz).ravel())


def _nrrd_header(path: Path) -> np.dtype:
    import nrrd

    try:
        with open(path, "rb") as fh:
            header = nrrd.read_header(fh)
            data_start = fh.tell()
        sizes = [int(s) for s in np.atleast_1d(header["sizes"])]
        dtype = np.dtype(nrrd.reader._determine_datatype(header))
    except StopIteration:  # the header ends before its blank line (or the file is empty)
        raise DvaoError(
            f"{path.name}: not a readable NRRD file (the header is incomplete)"
        ) from None
    except KeyError as exc:
        raise DvaoError(
            f"{path.name}: not a readable NRRD file (the header is incomplete: no {exc.args[0]!r})"
        ) from None
    except Exception as exc:
        raise DvaoError(f"{path.name}: not a readable NRRD file ({one_line(exc)})") from None
    if len(sizes) != 3:
        raise DvaoError(
            f"{path.name}: NRRD image has sizes {sizes}; only 3D scalar volumes are supported"
        )
    _nrrd_check_bytes(path, header, sizes, dtype, data_start)
    check_size(sizes, dtype.itemsize, path.name)
    return dtype


def _nrrd_check_bytes(path: Path, header: dict, sizes, dtype: np.dtype, data_start: int) -> None:
    """The claimed voxels against the data bytes there are (attached or one detached file)."""
    encoding = str(header.get("encoding", "raw")).lower()
    kind = {
        "raw": "raw",
        "gzip": "gzip",
        "gz": "gzip",
        "bzip2": "bzip2",
        "bz2": "bzip2",
        "ascii": "text",
        "text": "text",
        "txt": "text",
        "hex": "hex",
    }.get(encoding)
    if kind is None:
        return  # SimpleITK refuses it with its own message
    datafile = header.get("data file", header.get("datafile"))
    if datafile is None:
        data_path, start = path, data_start
    elif isinstance(datafile, str) and not any(c.isspace() for c in datafile.strip()):
        data_path = Path(datafile.strip())
        data_path = data_path if data_path.is_absolute() else path.parent / data_path
        start = 0
        if not data_path.is_file():
            raise DvaoError(f"{path.name}: its data file {data_path.name} is missing")
    else:
        return  # lists or patterns of data files: SimpleITK checks them
    try:
        skip = int(header.get("byte skip", header.get("byteskip", 0)))
    except (TypeError, ValueError):
        skip = 0
    present = data_path.stat().st_size - start - (skip if kind == "raw" and skip > 0 else 0)
    if kind == "bzip2":
        with open(data_path, "rb") as fh:
            fh.seek(start)
            check_bytes_present(path.name, sizes, dtype.itemsize, present, kind, stream=fh)
    else:
        check_bytes_present(path.name, sizes, dtype.itemsize, max(present, 0), kind)


def _vtk_header(path: Path) -> np.dtype:
    """Check a legacy VTK header (``# vtk DataFile Version``, title, ``ASCII``/``BINARY``,
    ``DATASET STRUCTURED_POINTS``, ``DIMENSIONS``, …, ``POINT_DATA n``, ``SCALARS name type
    [ncomp]``, ``LOOKUP_TABLE``) and the bytes its scalars need."""
    try:
        with open(path, "rb") as f:
            head = f.read(65536)
        size = path.stat().st_size
    except OSError as exc:
        raise DvaoError(f"{path.name}: cannot read ({one_line(exc)})") from None
    lines = head.split(b"\n")
    if not lines[0].startswith(b"# vtk DataFile Version") or len(lines) < 3:
        raise DvaoError(f"{path.name}: not a legacy VTK file (no '# vtk DataFile Version' line)")
    dims = dtype = form = None
    ncomp, points, offset = 1, None, len(lines[0]) + len(lines[1]) + 2
    for raw in lines[2:]:
        offset += len(raw) + 1
        words = raw.decode("latin-1").split()
        if not words:
            continue
        key = words[0].upper()
        if form is None:  # the first line after the title (blank lines allowed)
            form = key
            if form not in ("ASCII", "BINARY"):
                raise DvaoError(f"{path.name}: legacy VTK format must be ASCII or BINARY")
            continue
        try:
            if key == "DATASET" and (len(words) < 2 or words[1].upper() != "STRUCTURED_POINTS"):
                raise DvaoError(
                    f"{path.name}: legacy VTK dataset {' '.join(words[1:2]) or '?'} is not "
                    "supported; only STRUCTURED_POINTS (an image) is a volume"
                )
            if key == "DIMENSIONS":
                dims = [int(v) for v in words[1:4]]
            elif key == "POINT_DATA":
                points = int(words[1])
            elif key == "SCALARS":
                dtype = np.dtype(_VTK_TYPES[words[2].lower()])
                ncomp = int(words[3]) if len(words) > 3 else 1
            elif key == "LOOKUP_TABLE" and dtype is not None:
                break
        except (IndexError, ValueError, KeyError):
            raise DvaoError(f"{path.name}: malformed legacy VTK line {raw[:60]!r}") from None
    else:
        raise DvaoError(f"{path.name}: the legacy VTK file holds no point SCALARS")
    if dims is None or len(dims) != 3 or points is None:
        raise DvaoError(f"{path.name}: the legacy VTK header lacks DIMENSIONS or POINT_DATA")
    if points != int(np.prod(dims)):
        raise DvaoError(
            f"{path.name}: POINT_DATA {points} does not match DIMENSIONS {' '.join(map(str, dims))}"
        )
    if ncomp != 1:
        raise DvaoError(f"{path.name}: the scalars have {ncomp} components; only 1 is supported")
    check_bytes_present(
        path.name,
        tuple(dims[::-1]),
        dtype.itemsize,
        size - offset,
        "raw" if form == "BINARY" else "text",
    )
    check_size(dims, dtype.itemsize, path.name)
    return dtype


def _metaimage_data_bytes(path: Path, head: bytes, data_file: str) -> int | None:
    """Bytes of voxel data a MetaImage has: after the header (``LOCAL``) or in its one data file;
    None for file lists and patterns, and for a missing data file (ITK says which)."""
    if data_file.upper() == "LOCAL":
        at = head.lower().find(b"elementdatafile")
        end = head.find(b"\n", at)
        return path.stat().st_size - (end + 1) if at >= 0 and end >= 0 else None
    if not data_file or data_file.upper().startswith("LIST") or "%" in data_file:
        return None
    data = path.parent / data_file
    return data.stat().st_size if data.is_file() else None


def _metaimage_header(path: Path) -> tuple[np.dtype, dict]:
    """Check a MetaImage header (``key = value`` lines up to ``ElementDataFile``).

    Returns the stored type and, when the header names one (``Modality = MET_MOD_CT``), the
    modality.
    """
    try:
        with open(path, "rb") as f:
            head = f.read(65536)
    except OSError as exc:
        raise DvaoError(f"{path.name}: cannot read ({one_line(exc)})") from None
    fields: dict[str, str] = {}
    for raw in head.split(b"\n"):
        line = raw.decode("latin-1").strip()
        if not line:
            continue
        key, sep, value = line.partition("=")
        if not sep:
            raise DvaoError(f"{path.name}: not a MetaImage header (line {line[:40]!r})")
        fields[key.strip().lower()] = value.strip()
        if key.strip().lower() == "elementdatafile":
            break
    else:
        raise DvaoError(f"{path.name}: MetaImage header has no ElementDataFile line")
    try:
        ndims = int(fields.get("ndims", "0"))
        dims = [int(v) for v in fields.get("dimsize", "").split()]
        ncomp = int(fields.get("elementnumberofchannels", "1"))
        dtype = np.dtype(_MET_TYPES[fields.get("elementtype", "").upper()])
    except (ValueError, KeyError):
        raise DvaoError(
            f"{path.name}: MetaImage header lacks a valid NDims, DimSize or ElementType"
        ) from None
    if ndims != 3 or len(dims) != 3:
        raise DvaoError(f"{path.name}: MetaImage has NDims {ndims}; only 3D volumes are supported")
    if ncomp != 1:
        raise DvaoError(f"{path.name}: MetaImage has {ncomp} channels; only scalar volumes work")
    check_size(dims, dtype.itemsize, path.name)
    present = _metaimage_data_bytes(path, head, fields["elementdatafile"])
    if present is not None:  # a truncated file is refused before ITK allocates the volume
        compressed = fields.get("compresseddata", "false").lower() == "true"
        kind = "gzip" if compressed else "raw"
        check_bytes_present(path.name, tuple(dims[::-1]), dtype.itemsize, present, kind)
    modality = fields.get("modality", "").upper().removeprefix("MET_MOD_")
    return dtype, ({"modality": modality} if modality and modality != "UNKNOWN" else {})


def read_itk(path: str | os.PathLike, kind: str) -> Volume:
    """Read a NIfTI (``kind="nifti"``), NRRD/NHDR (``"nrrd"``), MetaImage (``"metaimage"``) or
    legacy VTK (``"vtk"``) file."""
    path = Path(path)
    extra: dict = {}
    data = nifti = None
    if kind == "nifti":
        data, stored, extra, nifti = _read_nifti_data(path)
    elif kind == "nrrd":
        stored = _nrrd_header(path)
    elif kind == "metaimage":
        stored, extra = _metaimage_header(path)
    elif kind == "vtk":
        stored = _vtk_header(path)
    else:  # pragma: no cover - programming error
        raise ValueError(kind)
    sitk = _sitk()
    with _captured_stderr() as messages:
        try:
            reader = sitk.ImageFileReader()
            reader.SetImageIO(_IO[kind])
            reader.SetFileName(str(path))
            reader.ReadImageInformation()
            if reader.GetNumberOfComponents() != 1:
                raise DvaoError(
                    f"{path.name}: has {reader.GetNumberOfComponents()} components "
                    "per voxel; only scalar volumes are supported"
                )
            ndim = reader.GetDimension()
            if ndim not in (3, 4) or (ndim == 4 and reader.GetSize()[3] != 1):
                raise DvaoError(
                    f"{path.name}: image has size {list(reader.GetSize())}; only 3D "
                    "volumes are supported"
                )
            spacing = tuple(reversed(reader.GetSpacing()[:3]))
            origin = reader.GetOrigin()[:3]
            direction = np.reshape(reader.GetDirection(), (ndim, ndim))[:3, :3].ravel()
            if data is None:
                image = reader.Execute()
                if ndim == 4:
                    image = image[:, :, :, 0]
                data = sitk.GetArrayFromImage(image)
        except DvaoError:
            raise
        except RuntimeError as exc:
            if nifti is not None and "orthonormal" in str(exc):
                spacing, origin, direction = _nifti_geometry(nifti)
                extra["geometry"] = "nibabel affine (sheared, not orthonormal)"
            else:
                detail = one_line(exc) + (f" ({messages()})" if messages() else "")
                raise DvaoError(f"{path.name}: cannot read ({detail})") from None
    return make_volume(
        data,
        path,
        spacing=spacing,
        origin=origin,
        direction=direction,
        stored_dtype=stored,
        format=kind,
        **extra,
    )


@contextlib.contextmanager
def _captured_stderr():
    """Keep ITK's own C++ warnings (written straight to file descriptor 2) off the terminal.

    Yields a function that returns what was written so far, on one line, for error messages.
    """
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no usable descriptor 2: nothing to capture
        yield lambda: ""
        return
    with tempfile.TemporaryFile() as tmp:

        def written() -> str:
            tmp.seek(0)
            return " ".join(tmp.read(2000).decode("utf-8", "replace").split())

        os.dup2(tmp.fileno(), 2)
        try:
            yield written
        finally:
            os.dup2(saved, 2)
            os.close(saved)


def itk_image(volume: Volume, data=None):
    """A SimpleITK image of ``data`` (default ``volume.data``; ``[z, y, x, C]`` for a vector image)
    with ``volume``'s spacing, origin and direction."""
    sitk = _sitk()
    data = volume.data if data is None else data
    image = sitk.GetImageFromArray(data, isVector=data.ndim == 4)
    image.SetSpacing(tuple(float(s) for s in reversed(volume.spacing)))
    image.SetOrigin(tuple(volume.origin))
    try:
        image.SetDirection(tuple(volume.direction))
    except RuntimeError as exc:
        raise DvaoError(f"direction {volume.direction} is not valid: {one_line(exc)}") from None
    return image


def write_itk(volume: Volume, path: str | os.PathLike) -> None:
    """Write ``volume`` as ``.nii``, ``.nii.gz``, ``.nrrd``, ``.nhdr``, ``.mha`` or ``.mhd``.

    Spacing, origin and direction are kept. Two-file formats (``.mhd`` + ``.raw``, ``.nhdr`` +
    ``.raw.gz``) are written into a temporary folder and moved into place data file first, then
    header, each move atomic. Every file is read back and compared with ``volume`` before it
    replaces anything (:func:`_verify_written`): ITK's NIfTI writer does not raise on a short
    write (a full disk), it only prints ``** ERROR: NWAD``.
    """
    sitk = _sitk()
    path = Path(path)
    name = path.name.lower()
    image = itk_image(volume)
    compress = not name.endswith(".nii")

    def verify(written: Path) -> None:
        _verify_written(written, volume, path, messages())

    with _captured_stderr() as messages:
        try:
            if name.endswith((".mhd", ".nhdr")):
                path.parent.mkdir(parents=True, exist_ok=True)
                with tempfile.TemporaryDirectory(
                    prefix=f".{path.name}.part-", dir=path.parent
                ) as tmp:
                    header = Path(tmp) / path.name
                    sitk.WriteImage(image, str(header), useCompression=compress)
                    verify(header)
                    for part in sorted(Path(tmp).iterdir()):
                        if part != header:
                            os.replace(part, path.parent / part.name)
                    os.replace(header, path)
            else:
                with atomic_path(path, verify=verify) as tmp:
                    sitk.WriteImage(image, str(tmp), useCompression=compress)
        except RuntimeError as exc:
            raise DvaoError(f"cannot write {path}: {one_line(exc)}") from None


def _verify_written(written: Path, volume: Volume, path: Path, itk_messages: str) -> None:
    """Raise unless ``written`` reads back as ``volume``'s voxels (shape and every value)."""
    sitk = _sitk()
    why = itk_messages or "it does not read back as written"
    try:
        image = sitk.ReadImage(str(written))
    except RuntimeError:
        raise DvaoError(f"cannot write {path}: {why} (disk full?)") from None
    back = sitk.GetArrayViewFromImage(image)  # a view: ``image`` must stay referenced
    if back.shape != volume.data.shape or not np.array_equal(back, volume.data, equal_nan=True):
        raise DvaoError(f"cannot write {path}: {why} (disk full?)")


__all__ = ["itk_image", "read_itk", "write_itk"]
