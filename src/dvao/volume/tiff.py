"""TIFF stacks: one multi-page ``.tif``/``.tiff`` file, or a folder of single-page TIFFs.

Pages are slices along ``z`` (page 0 is ``z = 0``); a folder's files are ordered by name with
numbers compared as numbers (``slice2`` before ``slice10``).

Spacing rule. TIFF has no standard for voxel size, so the spacing is 1 (unitless) unless the file
says, in a physical unit, what it is:

- in-plane ``dx``, ``dy`` come from ``XResolution``/``YResolution`` (pixels per unit) when
  ``ResolutionUnit`` is inch or centimetre, or when the ImageJ description names a length unit
  (``unit=mm``, ``micron``, ``µm``, ``nm``, ``cm``, ``m``, ``inch``); values are converted to mm;
- ``dz`` is the ImageJ ``spacing=`` entry in that same unit; without it ``dz = dx``
  (micro-CT stacks have cubic voxels);
- with no physical unit (``ResolutionUnit`` none and no ImageJ length unit, as in the qim3d
  examples) all three are 1 and ImageJ's unitless ``spacing`` is ignored;
- ImageJ's uncalibrated default, exactly 1 pixel per unit with ``ResolutionUnit`` none and no
  ``spacing=`` entry, counts as unset even when a unit is named (qim3d's ``shell`` file).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from dvao.errors import DvaoError
from dvao.volume._io_common import check_size, make_volume, one_line
from dvao.volume.volume import Volume

TIFF_SUFFIXES = (".tif", ".tiff")

_UNIT_MM = {
    "mm": 1.0,
    "millimeter": 1.0,
    "millimetre": 1.0,
    "cm": 10.0,
    "centimeter": 10.0,
    "m": 1000.0,
    "meter": 1000.0,
    "micron": 1e-3,
    "microns": 1e-3,
    "um": 1e-3,
    "µm": 1e-3,
    "\u03bcm": 1e-3,
    "micrometer": 1e-3,
    "nm": 1e-6,
    "nanometer": 1e-6,
    "inch": 25.4,
    "in": 25.4,
}


def _natural_key(p: Path) -> list:
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", p.name)]


def tiff_files(folder: Path) -> list[Path]:
    """The TIFF files of a folder in slice order."""
    files = [
        p
        for p in folder.iterdir()
        if p.suffix.lower() in TIFF_SUFFIXES and p.is_file() and not p.name.startswith(".")
    ]
    return sorted(files, key=_natural_key)


def _resolution_mm(page) -> tuple[float, float, float] | None:
    """``(dz, dy, dx)`` in mm from a page's tags, or ``None`` (see the spacing rule)."""
    tags = page.tags

    def per_unit(name: str) -> float | None:
        tag = tags.get(name)
        if tag is None:
            return None
        value = tag.value
        try:
            num, den = (value if isinstance(value, tuple) else (value, 1))[:2]
            res = float(num) / float(den)
        except (TypeError, ValueError, ZeroDivisionError):
            return None
        return res if np.isfinite(res) and res > 0 else None

    xres, yres = per_unit("XResolution"), per_unit("YResolution")
    unit_tag = tags.get("ResolutionUnit")
    res_unit = int(unit_tag.value) if unit_tag is not None else 2  # TIFF default is inch
    ij = {}
    if page.parent.is_imagej:
        ij = page.parent.imagej_metadata or {}
    ij_unit = str(ij.get("unit", "")).strip().lower().replace("\\u00b5", "µ")
    if ij_unit in _UNIT_MM:
        mm = _UNIT_MM[ij_unit]
    elif not ij and res_unit == 2 and unit_tag is not None:
        mm = 25.4
    elif not ij and res_unit == 3:
        mm = 10.0
    else:
        return None
    if xres is None or yres is None:
        return None
    if res_unit == 1 and xres == yres == 1.0 and "spacing" not in ij:
        return None  # ImageJ's uncalibrated default (1 pixel per unit), whatever the unit says
    dx, dy = mm / xres, mm / yres
    dz = dx
    try:
        if "spacing" in ij and ij_unit in _UNIT_MM:
            dz = float(ij["spacing"]) * mm
    except (TypeError, ValueError):
        pass
    if not all(np.isfinite(v) and v > 0 for v in (dz, dy, dx)):
        return None
    return (dz, dy, dx)


def read_tiff(path: str | os.PathLike) -> Volume:
    """Read a multi-page TIFF file or a folder of single-page TIFFs as ``[z, y, x]``."""
    import tifffile

    path = Path(path)
    try:
        if path.is_dir():
            files = tiff_files(path)
            if len(files) < 2:
                raise DvaoError(f"{path}: needs at least 2 TIFF slices, found {len(files)}")
            with tifffile.TiffFile(files[0]) as tf:
                first = tf.pages[0]
                shape, dtype = tuple(first.shape), first.dtype
                spacing = _resolution_mm(first)
            if len(shape) != 2:
                raise DvaoError(
                    f"{files[0].name}: slice has shape {list(shape)}; expected one "
                    "grey-value image per file"
                )
            check_size((len(files), *shape), np.dtype(dtype).itemsize, path.name)
            slices = []
            for f in files:
                s = tifffile.imread(f, key=0)
                if s.shape != shape:
                    raise DvaoError(
                        f"{f.name}: slice shape {list(s.shape)} differs from "
                        f"{list(shape)} of {files[0].name}"
                    )
                slices.append(s)
            data = np.stack(slices)
        else:
            with tifffile.TiffFile(path) as tf:
                if int(tf.pages[0].photometric) not in (0, 1):
                    raise DvaoError(
                        f"{path.name}: is a colour TIFF ({tf.pages[0].photometric.name}); "
                        "a volume needs grey values"
                    )
                series = tf.series[0]
                shape, dtype = tuple(series.shape), series.dtype
                check_size(shape, np.dtype(dtype).itemsize, path.name)
                spacing = _resolution_mm(tf.pages[0])
                data = series.asarray()
            data = np.squeeze(data) if data.ndim > 3 else data
            if data.ndim != 3:
                raise DvaoError(
                    f"{path.name}: TIFF holds an array of shape {list(shape)}; a volume needs "
                    "several pages of one grey-value channel"
                )
    except DvaoError:
        raise
    except Exception as exc:  # tifffile raises many types on broken files
        raise DvaoError(f"{path.name}: not a readable TIFF stack ({one_line(exc)})") from None
    return make_volume(
        data,
        path,
        spacing=spacing or (1.0, 1.0, 1.0),
        stored_dtype=dtype,
        format="tiff",
        spacing_source="tags" if spacing else "unset (1)",
    )
