"""Read and write volumes; the format follows the file name.

>>> volume = read_volume("scan.nii.gz")          # float32 [z, y, x], spacing (dz, dy, dx) mm
>>> write_volume(volume.with_data(ao), "ao.nrrd")  # same grid, overlays the scan in Slicer
>>> volume = load_volume("head/", window=(-1024, 3071))  # read, then normalise to [0, 1]

Readers return a :class:`~dvao.volume.volume.Volume` whose ``meta`` holds ``source``, ``dtype``
(the type stored in the file), ``value_range`` (min and max of the values read, after any rescale
slope/intercept, before normalisation), ``format`` and ``modality`` when the file says. Every
failure (missing or corrupt file, unknown format, absurd sizes, NaN voxels) is a
:class:`~dvao.errors.DvaoError` with one line of text.
"""

from __future__ import annotations

import contextlib
import logging
import os
import warnings
from pathlib import Path
from typing import Any

from dvao.errors import DvaoError
from dvao.volume._io_common import one_line
from dvao.volume.volume import Volume, normalize

SUPPORTED_READ: dict[str, str] = {
    ".nii": "NIfTI",
    ".nii.gz": "NIfTI (gzip)",
    ".nrrd": "NRRD",
    ".nhdr": "NRRD detached header",
    ".mha": "MetaImage",
    ".mhd": "MetaImage header + raw",
    ".tif": "TIFF stack",
    ".tiff": "TIFF stack",
    ".vti": "VTK XML ImageData",
    ".vtk": "legacy VTK (STRUCTURED_POINTS)",
    ".dat": "raw volume with QVis or Inviwo .dat header",
    ".npy": "NumPy array",
    ".npz": "NumPy archive (key 'data', the only array, or file.npz:key)",
    ".dcm": "DICOM file (any name; reads the file's series from its folder)",
    ".zarr": "Zarr array or OME-Zarr image (folder; read in bricks where dvao can)",
    "folder/": "DICOM series, or a folder of single-page TIFFs",
}
"""Readable formats: name ending → description."""

SUPPORTED_WRITE: dict[str, str] = {
    ".nrrd": "NRRD (gzip)",
    ".nhdr": "NRRD detached header + .raw.gz",
    ".nii": "NIfTI",
    ".nii.gz": "NIfTI (gzip)",
    ".mha": "MetaImage (zlib)",
    ".mhd": "MetaImage header + .zraw",
    ".npy": "NumPy array (data only)",
    ".npz": "NumPy archive: data, spacing, origin, direction",
    ".zarr": "OME-Zarr 0.4 image (folder; written in bricks by dvao ao)",
}
"""Writable formats: name ending → description."""

_READ_KINDS = {
    ".nii": "nifti",
    ".nii.gz": "nifti",
    ".nrrd": "nrrd",
    ".nhdr": "nrrd",
    ".mha": "metaimage",
    ".mhd": "metaimage",
    ".tif": "tiff",
    ".tiff": "tiff",
    ".vti": "vti",
    ".vtk": "vtk",
    ".dat": "dat",
    ".npy": "numpy",
    ".npz": "numpy",
    ".dcm": "dicom",
    ".dicom": "dicom",
    ".ima": "dicom",
}


def _ending(path: Path, table) -> str | None:
    name = path.name.lower()
    for ending in sorted(table, key=len, reverse=True):
        if ending.startswith(".") and name.endswith(ending):
            return ending
    return None


def split_npz_key(path: str | os.PathLike) -> tuple[Path, str | None]:
    """``"scan.npz:ct"`` → ``(Path("scan.npz"), "ct")``; other paths come back unchanged."""
    text = os.fspath(path)
    if not Path(text).exists() and ":" in text:
        base, _, key = text.rpartition(":")
        if base.lower().endswith(".npz") and key:
            return Path(base), key
    return Path(text), None


def read_volume(path: str | os.PathLike, **options: Any) -> Volume:
    """Read a volume file or folder (formats: :data:`SUPPORTED_READ`).

    Args:
        path: file, or folder (DICOM series or single-page TIFFs). ``file.npz:key`` picks an
            array of an ``.npz``.
        **options: ``key`` (array name in an ``.npz``).

    Returns:
        The :class:`Volume` as stored (not normalised).
    """
    path, key = split_npz_key(path)
    key = options.pop("key", None) or key
    if options:
        raise DvaoError(f"unknown read option(s) {sorted(options)}; the only option is 'key'")
    if not path.exists():
        raise DvaoError(f"no such file or folder: {path}")
    if key is not None and _ending(path, _READ_KINDS) != ".npz":
        raise DvaoError(f"{path.name}: an array key ({key!r}) only applies to .npz files")
    try:
        with _quiet_libraries():
            return _read(path, key)
    except DvaoError:
        raise
    except MemoryError:
        raise DvaoError(f"{path.name}: not enough memory to load it") from None
    except Exception as exc:  # last line of defence: the readers convert what they expect
        raise DvaoError(
            f"cannot read {path}: unexpected {type(exc).__name__}: {one_line(exc)}"
        ) from None


_CHATTY_LOGGERS = ("pydicom", "tifffile", "nibabel", "nibabel.global")


@contextlib.contextmanager
def _quiet_libraries():
    """Silence the warnings and log lines readers emit for odd files (the error says enough)."""
    loggers = [logging.getLogger(name) for name in _CHATTY_LOGGERS]
    levels = [lg.level for lg in loggers]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for lg in loggers:
            lg.setLevel(logging.CRITICAL)
        try:
            yield
        finally:
            for lg, level in zip(loggers, levels):
                lg.setLevel(level)


def _read(path: Path, key: str | None) -> Volume:
    from dvao.volume.zarr_store import is_zarr, read_zarr

    if is_zarr(path):
        return read_zarr(path)
    if path.is_dir():
        from dvao.volume.dicom import is_dicom_folder, read_dicom
        from dvao.volume.tiff import read_tiff, tiff_files

        if tiff_files(path):
            return read_tiff(path)
        if is_dicom_folder(path):
            return read_dicom(path)
        raise DvaoError(f"{path}: folder holds neither DICOM files nor TIFF slices")
    try:
        empty = path.stat().st_size == 0
    except OSError as exc:
        raise DvaoError(f"cannot read {path}: {exc.strerror or one_line(exc)}") from None
    if empty:
        raise DvaoError(f"{path.name}: the file is empty (0 bytes)")
    kind = _READ_KINDS.get(_ending(path, _READ_KINDS) or "")
    if kind is None:
        from dvao.volume.dicom import is_dicom_file

        if is_dicom_file(path):  # DICOM files often have no or odd extensions (IM0001, 1.2.3)
            kind = "dicom"
    if kind is None:
        raise DvaoError(
            f"{path.name}: unknown volume format; readable: {', '.join(SUPPORTED_READ)}"
        )
    if kind in ("nifti", "nrrd", "metaimage", "vtk"):
        from dvao.volume.itk_formats import read_itk

        return read_itk(path, kind)
    if kind == "tiff":
        from dvao.volume.tiff import read_tiff

        return read_tiff(path)
    if kind == "vti":
        from dvao.volume.vti import read_vti

        return read_vti(path)
    if kind == "dat":
        from dvao.volume.dat import read_dat

        return read_dat(path)
    if kind == "numpy":
        from dvao.volume.npy import read_numpy

        return read_numpy(path, key)
    from dvao.volume.dicom import read_dicom

    return read_dicom(path)


def write_volume(volume: Volume, path: str | os.PathLike) -> None:
    """Write ``volume`` (float32) keeping spacing, origin and direction; atomic.

    Formats: :data:`SUPPORTED_WRITE`, chosen by the file name.
    """
    path = Path(path)
    ending = _ending(path, SUPPORTED_WRITE)
    if ending is None:
        raise DvaoError(
            f"{path.name}: cannot write this format; writable: {', '.join(SUPPORTED_WRITE)}"
        )
    if not isinstance(volume, Volume):
        raise DvaoError(f"write_volume needs a Volume, got {type(volume).__name__}")
    try:
        if ending in (".npy", ".npz"):
            from dvao.volume.npy import write_numpy

            write_numpy(volume, path)
        elif ending == ".zarr":
            from dvao.volume.zarr_store import write_zarr

            write_zarr(volume, path)
        else:
            from dvao.volume.itk_formats import write_itk

            write_itk(volume, path)
    except DvaoError:
        raise
    except OSError as exc:
        raise DvaoError(f"cannot write {path}: {exc.strerror or one_line(exc)}") from None


def load_volume(
    path: str | os.PathLike, window: tuple[float, float] | None = None, **options: Any
) -> Volume:
    """Read a volume and normalise it to ``[0, 1]`` (:func:`dvao.volume.normalize`).

    ``window=(low, high)`` in data values (e.g. ``(-1024, 3071)`` for HU); ``None`` uses min–max.
    The rule is recorded in ``meta["normalization"]``; ``meta["value_range"]`` keeps the stored
    range.
    """
    return normalize(read_volume(path, **options), window)


__all__ = [
    "SUPPORTED_READ",
    "SUPPORTED_WRITE",
    "load_volume",
    "read_volume",
    "split_npz_key",
    "write_volume",
]
