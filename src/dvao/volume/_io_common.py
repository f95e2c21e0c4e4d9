"""Shared pieces of the volume readers: size limits, building the :class:`Volume`, error text."""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from dvao.errors import DvaoError
from dvao.resources import available_memory
from dvao.volume.volume import IDENTITY_DIRECTION, Volume, check_finite

MAX_VOXELS = 2**31
"""Largest voxel count a reader accepts (a header claiming more is refused before allocating)."""


def check_size(shape: tuple[int, ...], itemsize: int, what: str) -> None:
    """Refuse a claimed array size that is absurd, before anything is allocated.

    ``itemsize`` is the stored voxel size in bytes; the float32 copy that :class:`Volume` keeps is
    counted too.
    """
    dims = [int(s) for s in shape]
    if any(d < 0 for d in dims):
        raise DvaoError(f"{what}: negative size {dims} in the header")
    voxels = 1
    for d in dims:
        voxels *= d
    if voxels > MAX_VOXELS:
        raise DvaoError(
            f"{what}: the header claims {voxels} voxels {dims}, more than the limit of "
            f"{MAX_VOXELS}; crop or downsample the volume first"
        )
    need = voxels * (int(itemsize) + 4)
    avail = available_memory()
    if avail is not None and need > avail:
        raise DvaoError(
            f"{what}: loading {dims} needs about {need / 2**30:.1f} GiB, but only "
            f"{avail / 2**30:.1f} GiB of memory is available"
        )


def make_volume(
    stored: np.ndarray,
    source: str | os.PathLike,
    *,
    spacing: Any = (1.0, 1.0, 1.0),
    origin: Any = (0.0, 0.0, 0.0),
    direction: Any = IDENTITY_DIRECTION,
    stored_dtype: Any = None,
    modality: str | None = None,
    **meta: Any,
) -> Volume:
    """Build a :class:`Volume` from an array ``[z, y, x]`` as read (rescale already applied).

    ``meta`` gets ``source``, ``dtype`` (the type stored in the file, ``stored_dtype`` or the
    array's), ``value_range`` (min and max of the values read, before any normalisation) and
    ``modality`` when known.
    """
    arr = np.asarray(stored)
    if arr.dtype == np.bool_:  # masks load as 0/1
        stored_dtype = stored_dtype if stored_dtype is not None else arr.dtype
        arr = arr.astype(np.uint8)
    if arr.ndim != 3:
        raise DvaoError(f"{Path(source).name}: a volume needs 3 dimensions, got shape {arr.shape}")
    if arr.size == 0:
        raise DvaoError(f"{Path(source).name}: the volume is empty (shape {arr.shape})")
    if not np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.complexfloating):
        raise DvaoError(f"{Path(source).name}: voxel type {arr.dtype} is not a real number type")
    if arr.dtype.kind == "f":
        check_finite(arr, what=Path(source).name)
    m = {
        "source": str(source),
        "dtype": str(np.dtype(stored_dtype if stored_dtype is not None else arr.dtype)),
    }
    if modality:
        m["modality"] = str(modality)
    m.update(meta)
    volume = Volume(arr, spacing=tuple(spacing), origin=tuple(origin), direction=direction, meta=m)
    # float32 conversion can overflow float64 input; check what the Volume holds
    check_finite(volume.data, what=Path(source).name)
    volume.meta["value_range"] = (float(volume.data.min()), float(volume.data.max()))
    return volume


_ITK_NOISE = re.compile(
    r"\S+\.(?:hxx|cxx|h|cpp):\d+:?|\(0x[0-9a-fA-F]+\)|ITK ERROR:|"
    r"Exception thrown in SimpleITK \w+:"
)


def one_line(exc: BaseException) -> str:
    """An exception's message on one line, without ITK's source locations and addresses."""
    text = _ITK_NOISE.sub(" ", str(exc))
    text = " ".join(text.split())
    text = text.strip(" :")
    if len(text) > 300:
        text = text[:297] + "..."
    return text or type(exc).__name__
