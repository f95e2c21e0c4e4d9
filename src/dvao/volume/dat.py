"""Raw volumes described by a ``.dat`` text header, in two dialects.

QVis / ImageVis3D::

    ObjectFileName: bonsai.raw
    Resolution:     256 256 256          (x y z)
    SliceThickness: 1.0 1.0 1.0          (dx dy dz)
    Format:         UCHAR                (CHAR UCHAR SHORT USHORT INT UINT FLOAT DOUBLE)

Inviwo::

    RawFile:      bonsai.raw
    Resolution:   256 256 256
    Format:       UINT8                  (INT8..INT64, UINT8..UINT64, FLOAT16/32/64)
    ByteOrder:    LittleEndian           (or BigEndian)
    Spacing:      1 1 1                  (or BasisVector1/2/3: the volume's edges, x y z each)
    Offset:       0 0 0                  (corner of the volume)

Keys are case-insensitive, ``#`` starts a comment, the raw file's path is relative to the header.
``ByteOffset`` skips a header in the raw file; ``Endianess``/``Endianness: BIG`` is accepted too.
Geometry: with basis vectors ``a, b, c`` (Inviwo's convention: they span the whole volume) the
spacing is ``|a|/X, |b|/Y, |c|/Z``, the direction's columns are ``a/|a|, b/|b|, c/|c|``, and the
origin (centre of the first voxel) is ``Offset`` plus half a voxel along each edge. Without
``Offset`` the origin is ``(0, 0, 0)``. Multi-component formats (``Vec3UINT8``, ``ObjectModel:
RGBA``) are refused.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from dvao.errors import DvaoError
from dvao.volume._io_common import check_size, make_volume
from dvao.volume.volume import Volume

_FORMATS = {
    # QVis
    "CHAR": "i1",
    "UCHAR": "u1",
    "SHORT": "i2",
    "USHORT": "u2",
    "USHORT_12": "u2",
    "INT": "i4",
    "UINT": "u4",
    "FLOAT": "f4",
    "DOUBLE": "f8",
    # Inviwo
    "INT8": "i1",
    "UINT8": "u1",
    "INT16": "i2",
    "UINT16": "u2",
    "INT32": "i4",
    "UINT32": "u4",
    "INT64": "i8",
    "UINT64": "u8",
    "FLOAT16": "f2",
    "FLOAT32": "f4",
    "FLOAT64": "f8",
}

_MAX_HEADER = 1 << 20


def parse_dat(path: Path) -> dict[str, str]:
    """The ``key: value`` entries of a ``.dat`` header, keys lower-cased."""
    try:
        with open(path, "rb") as f:
            raw = f.read(_MAX_HEADER + 1)
    except OSError as exc:
        raise DvaoError(f"{path.name}: cannot read ({exc.strerror or exc})") from None
    if len(raw) > _MAX_HEADER or b"\x00" in raw:
        raise DvaoError(f"{path.name}: not a .dat text header")
    fields: dict[str, str] = {}
    for line in raw.decode("latin-1").splitlines():
        line = line.split("#", 1)[0].strip()
        if not line or line.startswith("/"):
            continue
        key, sep, value = line.partition(":")
        if sep and value.strip():
            fields[key.strip().lower()] = value.strip()
    return fields


def _floats(fields: dict[str, str], key: str, n: int, name: str) -> np.ndarray | None:
    if key not in fields:
        return None
    try:
        values = np.array([float(v) for v in fields[key].split()[:n]], dtype=np.float64)
    except ValueError:
        values = np.zeros(0)
    if values.size != n or not np.all(np.isfinite(values)):
        raise DvaoError(f"{name}: '{key}' must hold {n} numbers, got {fields[key]!r}")
    return values


def read_dat(path: str | os.PathLike) -> Volume:
    """Read a ``.dat`` header and the raw file it names (see the module docstring)."""
    path = Path(path)
    name = path.name
    fields = parse_dat(path)
    raw_name = fields.get("objectfilename") or fields.get("rawfile")
    if not raw_name:
        raise DvaoError(f"{name}: header names no raw file (ObjectFileName: or RawFile:)")
    res = _floats(fields, "resolution", 3, name)
    if res is None:
        res = _floats(fields, "dimensions", 3, name)
    if res is None:
        raise DvaoError(f"{name}: header has no Resolution: X Y Z")
    if not np.all(res == np.round(res)) or np.any(res < 1):
        raise DvaoError(
            f"{name}: Resolution must be three positive integers, got {fields['resolution']!r}"
        )
    nx, ny, nz = (int(v) for v in res)
    fmt = fields.get("format", "").split()
    if not fmt:
        raise DvaoError(f"{name}: header has no Format:")
    if fmt[0].upper() not in _FORMATS:
        if fmt[0].lower().startswith("vec"):
            raise DvaoError(
                f"{name}: Format {fmt[0]} has several components; only scalar volumes are supported"
            )
        raise DvaoError(
            f"{name}: unknown Format {fmt[0]!r}; expected one of {', '.join(sorted(_FORMATS))}"
        )
    model = fields.get("objectmodel", "I").split()[0].upper()
    if model not in ("I", "SCALAR"):
        raise DvaoError(
            f"{name}: ObjectModel {model} has several components; only scalar volumes are supported"
        )
    order = (
        (fields.get("byteorder") or fields.get("endianess") or fields.get("endianness") or "little")
        .strip()
        .lower()
    )
    if order in ("littleendian", "little"):
        endian = "<"
    elif order in ("bigendian", "big"):
        endian = ">"
    else:
        raise DvaoError(f"{name}: unknown byte order {order!r} (LittleEndian or BigEndian)")
    dtype = np.dtype(endian + _FORMATS[fmt[0].upper()])
    try:
        offset = int(fields.get("byteoffset", "0"))
    except ValueError:
        raise DvaoError(f"{name}: ByteOffset must be an integer") from None
    if offset < 0:
        raise DvaoError(f"{name}: ByteOffset must not be negative")
    check_size((nz, ny, nx), dtype.itemsize, name)

    raw_path = Path(raw_name)
    if not raw_path.is_absolute():
        raw_path = path.parent / raw_path
    if not raw_path.is_file():
        raise DvaoError(f"{name}: its raw file {raw_path} does not exist")
    need = nx * ny * nz * dtype.itemsize
    have = raw_path.stat().st_size - offset
    if have != need:
        raise DvaoError(
            f"{raw_path.name}: holds {max(have, 0)} bytes after offset {offset}, but "
            f"{nx}x{ny}x{nz} {fmt[0]} voxels need {need}"
        )
    data = np.fromfile(raw_path, dtype=dtype, count=nx * ny * nz, offset=offset)
    data = data.reshape(nz, ny, nx)
    spacing, origin, direction = _geometry(fields, (nx, ny, nz), name)
    return make_volume(
        data,
        path,
        spacing=spacing,
        origin=origin,
        direction=direction,
        stored_dtype=dtype.newbyteorder("="),
        format="dat",
        raw_file=str(raw_path),
    )


def _geometry(fields: dict[str, str], dims: tuple[int, int, int], name: str):
    nx, ny, nz = dims
    step = _floats(fields, "spacing", 3, name)
    if step is None:
        step = _floats(fields, "slicethickness", 3, name)
    basis = [_floats(fields, f"basisvector{i}", 3, name) for i in (1, 2, 3)]
    if all(b is not None for b in basis):
        edges = np.stack(basis, axis=1)  # columns a, b, c
        lengths = np.linalg.norm(edges, axis=0)
        if np.any(lengths <= 0):
            raise DvaoError(f"{name}: basis vectors must not be zero")
        direction = edges / lengths
        dx, dy, dz = lengths / np.array([nx, ny, nz], dtype=np.float64)
    else:
        dx, dy, dz = step if step is not None else (1.0, 1.0, 1.0)
        direction = np.eye(3)
    offset = _floats(fields, "offset", 3, name)
    if offset is None:
        origin = np.zeros(3)
    else:
        origin = offset + direction @ (0.5 * np.array([dx, dy, dz]))
    return (dz, dy, dx), tuple(origin), tuple(direction.ravel())
