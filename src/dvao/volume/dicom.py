"""DICOM series: a folder of single-frame slices (or one of its files) → one :class:`Volume`.

Rules:

- every regular file in the folder is tried with ``pydicom.dcmread(force=True)``, so files
  without the 128-byte preamble and file-meta header load; files without pixel data (DICOMDIR,
  reports) and non-DICOM files are skipped;
- when the folder holds several series, the one with the most slices is read (its UID is
  recorded in ``meta["series_uid"]``); pointing at one file reads that file's series;
- slices are sorted by their position along the slice normal, ``n = row × column`` of
  ``ImageOrientationPatient``, i.e. by ``n · ImagePositionPatient``; without position tags, by
  ``InstanceNumber`` with identity direction and origin 0, which a warning line says; a series
  where only some slices have a position is refused;
- ``RescaleSlope``/``RescaleIntercept`` are applied per slice (CT → HU);
- spacing: ``PixelSpacing`` gives ``(dy, dx)`` (row spacing, column spacing); ``dz`` is the
  median difference of the sorted slice positions (``SpacingBetweenSlices`` or
  ``SliceThickness`` only when positions are missing). Slices that coincide or are unevenly
  spaced (more than 10 % off the median) are refused;
- geometry in LPS as DICOM defines it: origin = ``ImagePositionPatient`` of the first sorted
  slice, direction columns = row direction, column direction, slice normal.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from dvao.errors import DvaoError
from dvao.volume._io_common import check_size, make_volume, one_line, warn
from dvao.volume.volume import Volume


def _read_header(path: Path):
    import pydicom

    try:
        ds = pydicom.dcmread(path, force=True, stop_before_pixels=True)
    except Exception:  # not DICOM: pydicom raises many types on foreign bytes
        return None
    try:
        if "Rows" not in ds or "Columns" not in ds:
            return None
        if int(ds.get("NumberOfFrames", 1) or 1) > 1:
            raise DvaoError(
                f"{path.name}: multi-frame DICOM is not supported; convert it to "
                "NIfTI or NRRD (e.g. with dcm2niix)"
            )
    except (TypeError, ValueError, AttributeError, KeyError):
        return None
    return ds


def is_dicom_file(path: Path) -> bool:
    """Whether ``path`` is a DICOM image file (with or without preamble and file meta)."""
    return path.is_file() and _read_header(path) is not None


def is_dicom_folder(folder: Path) -> bool:
    """Whether ``folder`` holds a DICOM image file among its first 256 entries."""
    for i, p in enumerate(sorted(folder.iterdir())):
        if i >= 256:
            break
        if p.is_file() and not p.name.startswith(".") and _read_header(p) is not None:
            return True
    return False


def _floats(ds, keyword: str, n: int) -> np.ndarray | None:
    value = ds.get(keyword)
    if value is None:
        return None
    try:
        arr = np.array([float(v) for v in (value if n > 1 else [value])], dtype=np.float64)
    except (TypeError, ValueError):
        return None
    if arr.size != n or not np.all(np.isfinite(arr)):
        return None
    return arr


def read_dicom(path: str | os.PathLike) -> Volume:
    """Read the DICOM series in folder ``path`` (or the series of file ``path``)."""
    path = Path(path)
    folder = path if path.is_dir() else path.parent
    headers = []
    try:
        entries = sorted(p for p in folder.iterdir() if p.is_file() and not p.name.startswith("."))
    except OSError as exc:
        raise DvaoError(f"{folder}: cannot list ({exc.strerror or exc})") from None
    for p in entries:
        ds = _read_header(p)
        if ds is not None:
            headers.append((p, ds))
    if not headers:
        raise DvaoError(f"{folder}: holds no DICOM image files")
    series: dict[str, list] = {}
    for p, ds in headers:
        series.setdefault(str(ds.get("SeriesInstanceUID", "")), []).append((p, ds))
    if path.is_file():
        wanted = next(
            (uid for uid, items in series.items() if any(p == path for p, _ in items)), None
        )
        if wanted is None:
            raise DvaoError(f"{path.name}: is not a DICOM image file")
    else:
        wanted = max(series, key=lambda uid: len(series[uid]))
    slices = series[wanted]
    if len(slices) < 2:
        raise DvaoError(
            f"{folder}: the series has only {len(slices)} slice; a volume needs at least 2"
        )
    return _assemble(folder, slices, wanted, n_series=len(series))


def _assemble(folder: Path, slices: list, uid: str, n_series: int) -> Volume:
    first = slices[0][1]
    try:
        rows, cols = int(first.Rows), int(first.Columns)
    except (TypeError, ValueError):
        raise DvaoError(f"{slices[0][0].name}: bad Rows/Columns") from None
    for p, ds in slices:
        if (int(ds.Rows), int(ds.Columns)) != (rows, cols):
            raise DvaoError(
                f"{p.name}: slice size {ds.Rows}x{ds.Columns} differs from "
                f"{rows}x{cols} of the rest of the series"
            )
        if int(ds.get("SamplesPerPixel", 1) or 1) != 1:
            raise DvaoError(f"{p.name}: colour DICOM is not supported")
    bits = int(first.get("BitsAllocated", 16) or 16)
    check_size((len(slices), rows, cols), max(bits // 8, 1), folder.name)

    orient = _floats(first, "ImageOrientationPatient", 6)
    positions = [_floats(ds, "ImagePositionPatient", 3) for _, ds in slices]
    if orient is not None and all(pos is not None for pos in positions):
        row_dir, col_dir = orient[:3], orient[3:]
        normal = np.cross(row_dir, col_dir)
        if np.linalg.norm(normal) < 1e-6:
            raise DvaoError(
                f"{folder.name}: ImageOrientationPatient {orient.tolist()} is degenerate"
            )
        normal /= np.linalg.norm(normal)
        along = np.array([float(normal @ pos) for pos in positions])
        order = np.argsort(along, kind="stable")
        gaps = np.diff(along[order])
        dz = float(np.median(gaps))
        if np.any(gaps <= 1e-6 * max(dz, 1.0)) or dz <= 0:
            raise DvaoError(
                f"{folder.name}: several slices share one position; the folder may "
                "hold more than one volume"
            )
        if np.any(np.abs(gaps - dz) > 0.1 * dz):
            raise DvaoError(
                f"{folder.name}: slices are unevenly spaced ({gaps.min():.3g} to "
                f"{gaps.max():.3g} mm); missing slices?"
            )
        origin = positions[order[0]]
        direction = np.stack([row_dir, col_dir, normal], axis=1)
    else:
        missing = sum(pos is None for pos in positions)
        if 0 < missing < len(positions):
            raise DvaoError(
                f"{folder.name}: {missing} of {len(positions)} slices lack ImagePositionPatient; "
                "the series cannot be put in order"
            )
        numbers = [int(ds.get("InstanceNumber", i) or i) for i, (_, ds) in enumerate(slices)]
        order = np.argsort(numbers, kind="stable")
        dz_tag = _floats(first, "SpacingBetweenSlices", 1)
        if dz_tag is None:
            dz_tag = _floats(first, "SliceThickness", 1)
        dz = float(dz_tag[0]) if dz_tag is not None and dz_tag[0] > 0 else 1.0
        origin = np.zeros(3)
        direction = np.eye(3)
        lacking = "ImagePositionPatient" if missing else "ImageOrientationPatient"
        warn(
            f"{folder.name}: the slices have no {lacking}: ordered by InstanceNumber, with "
            f"identity direction, origin 0 and a slice spacing of {dz:g} mm"
        )
    pixel = _floats(first, "PixelSpacing", 2)
    dy, dx = (float(pixel[0]), float(pixel[1])) if pixel is not None else (1.0, 1.0)

    data = np.empty((len(slices), rows, cols), dtype=np.float32)
    stored = None
    rescales = set()
    for k, idx in enumerate(order):
        p, _ = slices[idx]
        pixels, slope, intercept = _pixels(p)
        stored = stored or pixels.dtype
        if pixels.shape != (rows, cols):
            raise DvaoError(
                f"{p.name}: pixel data has shape {list(pixels.shape)}, the header "
                f"says {rows}x{cols}"
            )
        rescales.add((slope, intercept))
        if (slope, intercept) != (1.0, 0.0):
            data[k] = pixels.astype(np.float64) * slope + intercept
        else:
            data[k] = pixels
    extra: dict = {"series_uid": uid}
    if n_series > 1:
        extra["series_in_folder"] = n_series
    if rescales != {(1.0, 0.0)}:
        slope, intercept = next(iter(rescales))
        extra["rescale"] = (
            {"slope": slope, "intercept": intercept} if len(rescales) == 1 else "per slice"
        )
    return make_volume(
        data,
        folder,
        spacing=(dz, dy, dx),
        origin=tuple(origin),
        direction=tuple(direction.ravel()),
        stored_dtype=stored,
        modality=str(first.get("Modality", "") or "") or None,
        format="dicom",
        **extra,
    )


def _pixels(path: Path) -> tuple[np.ndarray, float, float]:
    import pydicom

    try:
        ds = pydicom.dcmread(path, force=True)
        if (
            not hasattr(ds.file_meta, "TransferSyntaxUID")
            or "TransferSyntaxUID" not in ds.file_meta
        ):
            # no file-meta header: the data set itself says how it was encoded
            from pydicom.uid import ExplicitVRLittleEndian, ImplicitVRLittleEndian

            implicit, little = ds.original_encoding
            if little is False:
                raise DvaoError(
                    f"{path.name}: big-endian DICOM without a file-meta header is not supported"
                )
            ds.file_meta.TransferSyntaxUID = (
                ImplicitVRLittleEndian if implicit else ExplicitVRLittleEndian
            )
        pixels = ds.pixel_array
        slope = float(ds.get("RescaleSlope", 1.0) or 1.0)
        intercept = float(ds.get("RescaleIntercept", 0.0) or 0.0)
    except DvaoError:
        raise
    except Exception as exc:  # pydicom and its pixel handlers raise many types
        raise DvaoError(f"{path.name}: cannot decode pixel data ({one_line(exc)})") from None
    if not (np.isfinite(slope) and np.isfinite(intercept)):
        raise DvaoError(f"{path.name}: RescaleSlope/RescaleIntercept are not finite")
    return pixels, slope, intercept
