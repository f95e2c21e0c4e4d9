"""Shared pieces of the volume readers: size limits, building the :class:`Volume`, error text."""

from __future__ import annotations

import bz2
import math
import os
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np

from dvao.errors import DvaoError
from dvao.resources import available_memory
from dvao.volume.volume import IDENTITY_DIRECTION, Volume, check_finite

MAX_VOXELS = 2**31
"""Largest voxel count a reader accepts (a header claiming more is refused before allocating)."""


DEFLATE_MAX_RATIO = 1032
"""Deflate (gzip, zlib) never expands data more than about 1032-fold: a compressed stream of
``n`` bytes holds at most ``1032 n`` bytes."""


def warn(message: str) -> None:
    """One warning line on stderr (``dvao: warning: ...``)."""
    print(f"dvao: warning: {' '.join(str(message).split())}", file=sys.stderr)


def check_bytes_present(
    name: str,
    dims: tuple[int, ...],
    itemsize: int,
    present: int,
    encoding: str = "raw",
    stream=None,
) -> None:
    """Refuse a header whose claimed voxels cannot be in the ``present`` bytes of data, before
    anything is allocated (a 1 KB file claiming 1200³ voxels is corrupt, not too big).

    ``encoding``: ``raw`` (the voxels as stored), ``gzip`` (deflate: bounded expansion), ``text``
    (at least one character per value), ``hex`` (two characters per byte) or ``bzip2``
    (``stream``, an open binary file at the data, is decompressed in chunks and counted, never
    more than the claim).
    """
    check_voxel_count(dims, name)  # an absurd count is reported as such first
    count = math.prod(int(d) for d in dims)
    claimed = count * int(itemsize)
    if encoding == "bzip2" and stream is not None:
        got = _bz2_length(stream, claimed)
        if got < claimed:
            raise DvaoError(
                f"{name}: the header claims {list(dims)} voxels ({claimed} bytes) but the "
                f"bzip2 data unpacks to only {got} bytes: the file is truncated or its header "
                "is wrong"
            )
        return
    need = {
        "raw": claimed,
        "gzip": -(-claimed // DEFLATE_MAX_RATIO),
        "text": count,
        "hex": 2 * claimed,
    }.get(encoding, 0)
    if present < need:
        what = {"gzip": "compressed ", "text": "text ", "hex": "hex "}.get(encoding, "")
        raise DvaoError(
            f"{name}: the header claims {list(dims)} voxels ({claimed} bytes) but the file holds "
            f"only {present} bytes of {what}data: it is truncated or its header is wrong"
        )


def _bz2_length(stream, limit: int) -> int:
    d = bz2.BZ2Decompressor()
    total = 0
    while total < limit and not d.eof:
        chunk = stream.read(1 << 20) if d.needs_input else b""
        if d.needs_input and not chunk:
            break
        try:
            total += len(d.decompress(chunk, max_length=min(1 << 24, limit - total)))
        except (OSError, ValueError, EOFError):
            break
    return total


def check_size(shape: tuple[int, ...], itemsize: int, what: str) -> None:
    """Refuse a claimed array size that is absurd, before anything is allocated.

    ``itemsize`` is the stored voxel size in bytes; the float32 copy that :class:`Volume` keeps is
    counted too.
    """
    dims = [int(s) for s in shape]
    voxels = check_voxel_count(dims, what)
    need = voxels * (int(itemsize) + 4)
    avail = available_memory()
    if avail is not None and need > avail:
        raise DvaoError(
            f"{what}: loading {dims} needs about {need / 2**30:.1f} GiB, but only "
            f"{avail / 2**30:.1f} GiB of memory is available"
        )


def check_voxel_count(shape, what: str) -> int:
    """The voxel count of ``shape``; refused when negative or over :data:`MAX_VOXELS`."""
    dims = [int(s) for s in shape]
    if any(d < 0 for d in dims):
        raise DvaoError(f"{what}: negative size {dims} in the header")
    voxels = math.prod(dims)
    if voxels > MAX_VOXELS:
        raise DvaoError(
            f"{what}: the header claims {voxels} voxels {dims}, more than the limit of "
            f"{MAX_VOXELS}; crop or downsample the volume first"
        )
    return voxels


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
    name = Path(source).name
    try:
        sp = [float(v) for v in spacing]
    except (TypeError, ValueError):
        raise DvaoError(f"{name}: the voxel spacing {spacing!r} is not three numbers") from None
    if len(sp) != 3 or not all(math.isfinite(v) and v > 0 for v in sp):
        shown = ", ".join(f"{v:g}" for v in reversed(sp))  # (dz, dy, dx) → the files' x, y, z
        raise DvaoError(
            f"{name}: the voxel spacing must be three positive numbers, got (x, y, z) = ({shown})"
        )
    try:
        volume = Volume(arr, spacing=tuple(sp), origin=tuple(origin), direction=direction, meta=m)
    except DvaoError as exc:
        raise DvaoError(f"{name}: {exc}") from None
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
