"""VTK XML ImageData (``.vti``) reader, written from the VTK file-format description.

Supported: every data format VTK writes (``ascii``, inline ``binary`` = base64, and ``appended``
with ``raw`` or ``base64`` encoding), uncompressed or compressed with ``vtkZLibDataCompressor`` or
``vtkLZMADataCompressor``, ``header_type`` ``UInt32`` or ``UInt64``, either ``byte_order``, and
several ``Piece`` elements that tile ``WholeExtent``. The volume is the point data's active
scalars (``PointData Scalars="name"``; otherwise its first array), which must have one component.

Geometry: ``Spacing`` → ``(dz, dy, dx)``; ``Direction`` (row-major, columns = axes, VTK ≥ 9) is
kept as is; the origin is the position of the first point of ``WholeExtent`` (VTK's ``Origin`` is
the position of index ``(0, 0, 0)``, which an extent need not contain). VTK has no anatomical
convention, so coordinates are kept unchanged.

Binary layout (VTK): an uncompressed array is a header integer ``nbytes`` followed by the data. A
compressed array is a header ``[nblocks, block_size, last_block_size, csize_1 … csize_n]``
followed by the independently compressed blocks. In base64 the header and the data may be encoded
as one stream or as two (VTK does the latter when compressing); both are accepted.
"""

from __future__ import annotations

import base64
import binascii
import lzma
import os
import re
import xml.etree.ElementTree as ET
import zlib
from pathlib import Path

import numpy as np

from dvao.errors import DvaoError
from dvao.volume._io_common import check_size, check_voxel_count, make_volume, one_line
from dvao.volume.volume import Volume

_TYPES = {
    "Int8": "i1",
    "UInt8": "u1",
    "Int16": "i2",
    "UInt16": "u2",
    "Int32": "i4",
    "UInt32": "u4",
    "Int64": "i8",
    "UInt64": "u8",
    "Float32": "f4",
    "Float64": "f8",
    "Char": "i1",
}
_COMPRESSORS = {"vtkZLibDataCompressor": "zlib", "vtkLZMADataCompressor": "lzma"}


class _Fail(Exception):
    """A layout interpretation that does not fit (another one may)."""


def read_vti(path: str | os.PathLike) -> Volume:
    """Read a ``.vti`` file's active point scalars as a :class:`Volume`."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise DvaoError(f"{path.name}: cannot read ({exc.strerror or exc})") from None
    try:
        return _parse(raw, path)
    except DvaoError as exc:  # every message names the file
        text = str(exc)
        if text.startswith(f"{path.name}:"):
            raise
        raise DvaoError(f"{path.name}: {text}") from None
    except (
        ET.ParseError,
        ValueError,
        TypeError,
        KeyError,
        IndexError,
        OverflowError,
        binascii.Error,
        zlib.error,
        lzma.LZMAError,
        UnicodeDecodeError,
        _Fail,
    ) as exc:
        raise DvaoError(
            f"{path.name}: not a readable VTK ImageData file ({one_line(exc)})"
        ) from None


def _split_appended(raw: bytes) -> tuple[bytes, bytes | None, str | None]:
    """Cut the (possibly binary) ``AppendedData`` section off so the rest parses as XML."""
    m = re.search(rb"<AppendedData\b([^>]*)>", raw)
    if not m:
        return raw, None, None
    enc = re.search(rb"""encoding\s*=\s*["']([^"']*)["']""", m.group(1))
    encoding = enc.group(1).decode("ascii", "replace") if enc else "base64"
    start = raw.find(b"_", m.end())
    if start < 0:
        raise DvaoError("AppendedData has no '_' marker before its data")
    return raw[: m.start()] + b"</VTKFile>", raw[start + 1 :], encoding


def _numbers(text: str | None, n: int, what: str, kind=float) -> list:
    try:
        values = [kind(v) for v in (text or "").split()]
    except ValueError:
        values = []
    if len(values) != n:
        raise DvaoError(f"{what} must hold {n} numbers, got {text!r}")
    if kind is float and not all(np.isfinite(values)):
        raise DvaoError(f"{what} holds non-finite numbers: {text!r}")
    return values


def _parse(raw: bytes, path: Path) -> Volume:
    xml, appended, encoding = _split_appended(raw)
    root = ET.fromstring(xml)
    if root.tag != "VTKFile" or root.get("type") != "ImageData":
        raise DvaoError(
            f"{path.name}: not a VTK ImageData file (root <{root.tag} type={root.get('type')!r}>)"
        )
    order = {"LittleEndian": "<", "BigEndian": ">"}.get(root.get("byte_order", "LittleEndian"))
    if order is None:
        raise DvaoError(f"{path.name}: unknown byte_order {root.get('byte_order')!r}")
    header_type = root.get("header_type", "UInt32")
    if header_type not in ("UInt32", "UInt64"):
        raise DvaoError(f"{path.name}: unknown header_type {header_type!r}")
    hdt = np.dtype(order + _TYPES[header_type])
    compressor = root.get("compressor")
    if compressor and compressor not in _COMPRESSORS:
        raise DvaoError(
            f"{path.name}: compressor {compressor} is not supported (use zlib or "
            "LZMA compression, or none)"
        )
    codec = _COMPRESSORS.get(compressor) if compressor else None

    image = root.find("ImageData")
    if image is None:
        raise DvaoError(f"{path.name}: has no <ImageData> element")
    whole = _numbers(image.get("WholeExtent"), 6, "WholeExtent", int)
    origin = np.array(_numbers(image.get("Origin", "0 0 0"), 3, "Origin"))
    spacing = np.array(_numbers(image.get("Spacing", "1 1 1"), 3, "Spacing"))
    direction = np.array(
        _numbers(image.get("Direction", "1 0 0 0 1 0 0 0 1"), 9, "Direction")
    ).reshape(3, 3)
    nx, ny, nz = (whole[1] - whole[0] + 1, whole[3] - whole[2] + 1, whole[5] - whole[4] + 1)
    if min(nx, ny, nz) < 1:
        raise DvaoError(f"{path.name}: WholeExtent {whole} is empty")

    pieces = image.findall("Piece")
    if not pieces:
        raise DvaoError(f"{path.name}: has no <Piece> element")
    out: np.ndarray | None = None
    covered: np.ndarray | None = None
    stored = None
    for piece in pieces:
        ext = _numbers(piece.get("Extent"), 6, "Piece Extent", int)
        if any(
            ext[2 * a] < whole[2 * a]
            or ext[2 * a + 1] > whole[2 * a + 1]
            or ext[2 * a] > ext[2 * a + 1]
            for a in range(3)
        ):
            raise DvaoError(f"{path.name}: Piece Extent {ext} lies outside WholeExtent {whole}")
        px, py, pz = (ext[1] - ext[0] + 1, ext[3] - ext[2] + 1, ext[5] - ext[4] + 1)
        array = _scalar_array(piece, path)
        if array.get("type") not in _TYPES:
            raise DvaoError(
                f"{path.name}: DataArray type {array.get('type')!r} is not a number type"
            )
        dtype = np.dtype(order + _TYPES[array.get("type")])
        if out is None:
            _check_plausible(path.name, (nz, ny, nx), dtype, array, codec, len(raw))
            check_size((nz, ny, nx), dtype.itemsize, path.name)
            out = np.zeros((nz, ny, nx), dtype=dtype.newbyteorder("="))
            covered = np.zeros((nz, ny, nx), dtype=bool)
            stored = dtype.newbyteorder("=")
        count = px * py * pz
        values = _decode(array, count, dtype, hdt, codec, appended, encoding)
        sl = (
            slice(ext[4] - whole[4], ext[5] - whole[4] + 1),
            slice(ext[2] - whole[2], ext[3] - whole[2] + 1),
            slice(ext[0] - whole[0], ext[1] - whole[0] + 1),
        )
        out[sl] = values.reshape(pz, py, px)
        covered[sl] = True
    if not covered.all():
        raise DvaoError(f"{path.name}: the pieces do not cover WholeExtent {whole}")
    first = origin + direction @ (np.array(whole[0::2], dtype=float) * spacing)
    return make_volume(
        out,
        path,
        spacing=tuple(spacing[::-1]),
        origin=tuple(first),
        direction=tuple(direction.ravel()),
        stored_dtype=stored,
        format="vti",
        scalars=array.get("Name"),
    )


# The most a byte of the file can stand for, by encoding (LZMA: far beyond what it reaches on
# runs of zeros; deflate: its limit of about 1032).
_MAX_EXPANSION = {None: 1, "zlib": 1032, "lzma": 1 << 16}


def _check_plausible(name: str, dims, dtype: np.dtype, array: ET.Element, codec, size: int):
    """Refuse an extent that the file's bytes cannot hold (corrupt, not too big), before the
    memory check: text needs a character per value, binary the bytes themselves (or, compressed,
    a bounded fraction of them)."""
    count = check_voxel_count(dims, name)
    if array.get("format", "ascii") == "ascii":
        need = count
    else:
        need = -(-count * dtype.itemsize // _MAX_EXPANSION.get(codec, 1))
    if size < need:
        raise DvaoError(
            f"{name}: WholeExtent claims {count} values ({' x '.join(map(str, dims[::-1]))}) but "
            f"the file is only {size} bytes: it is corrupt or truncated"
        )


def _scalar_array(piece: ET.Element, path: Path) -> ET.Element:
    point_data = piece.find("PointData")
    arrays = point_data.findall("DataArray") if point_data is not None else []
    if not arrays:
        raise DvaoError(f"{path.name}: has no point data array (cell data is not supported)")
    active = point_data.get("Scalars")
    chosen = (
        next((a for a in arrays if a.get("Name") == active), arrays[0]) if active else arrays[0]
    )
    ncomp = int(chosen.get("NumberOfComponents", "1"))
    if ncomp != 1:
        raise DvaoError(
            f"{path.name}: array {chosen.get('Name')!r} has {ncomp} components; "
            "only scalar volumes are supported"
        )
    return chosen


def _b64(text: bytes) -> bytes:
    return base64.b64decode(text, validate=True)


def _chars(nbytes: int) -> int:
    return 4 * ((nbytes + 2) // 3)


def _decode(
    array: ET.Element,
    count: int,
    dtype: np.dtype,
    hdt: np.dtype,
    codec: str | None,
    appended: bytes | None,
    encoding: str | None,
) -> np.ndarray:
    fmt = array.get("format", "ascii")
    nbytes = count * dtype.itemsize
    if fmt == "ascii":
        tokens = (array.text or "").split()
        if len(tokens) != count:
            raise DvaoError(f"ascii array holds {len(tokens)} values, the extent needs {count}")
        values = np.array(tokens, dtype=np.float64 if dtype.kind == "f" else np.int64)
        return values.astype(dtype.newbyteorder("="))
    if fmt == "binary":
        buf = _base64_array((array.text or "").encode("ascii"), nbytes, hdt, codec, exact=True)
    elif fmt == "appended":
        if appended is None:
            raise DvaoError("array is 'appended' but the file has no AppendedData")
        offset = int(array.get("offset", "0"))
        if offset < 0 or offset > len(appended):
            raise DvaoError(f"appended offset {offset} lies outside the data")
        if encoding == "raw":
            buf = _raw_array(appended, offset, nbytes, hdt, codec)
        elif encoding == "base64":
            text = appended[offset:].split(b"<", 1)[0]
            buf = _base64_array(text, nbytes, hdt, codec, exact=False)
        else:
            raise DvaoError(f"unknown AppendedData encoding {encoding!r}")
    else:
        raise DvaoError(f"unknown DataArray format {fmt!r}")
    return np.frombuffer(buf, dtype=dtype, count=count)


def _header(buf: bytes, hdt: np.dtype, items: int) -> np.ndarray:
    need = hdt.itemsize * items
    if len(buf) < need:
        raise _Fail("the array header is truncated")
    return np.frombuffer(buf[:need], dtype=hdt).astype(np.int64)


def _check_blocks(head: np.ndarray, nbytes: int, header_item: int, available: int) -> None:
    """Refuse a block count that cannot be right before reading that many sizes."""
    nblocks = int(head[0])
    if nblocks < 0 or nblocks > max(nbytes, 1) or header_item * (3 + nblocks) > available:
        raise _Fail(f"implausible block count {nblocks}")


def _inflate(blocks: bytes, head: np.ndarray, nbytes: int, codec: str) -> bytes:
    nblocks, block_size, last_size = (int(v) for v in head[:3])
    sizes = [int(v) for v in head[3:]]
    if nblocks == 0:
        if nbytes:
            raise _Fail("compressed array has no blocks")
        return b""
    full = (nblocks - 1) * block_size + (last_size or block_size)
    if full != nbytes:
        raise _Fail(f"compressed array unpacks to {full} bytes, the extent needs {nbytes}")
    if min(sizes) < 0 or sum(sizes) > len(blocks):
        raise _Fail(
            f"compressed data is truncated: the header lists {sum(sizes)} bytes of blocks, "
            f"{len(blocks)} are there"
        )
    out, pos = [], 0
    for i, size in enumerate(sizes):
        want = last_size if (i == nblocks - 1 and last_size) else block_size
        chunk = blocks[pos : pos + size]
        pos += size
        d = zlib.decompressobj() if codec == "zlib" else lzma.LZMADecompressor()
        piece = d.decompress(chunk, want)  # never inflates more than the header promises
        if len(piece) != want or not d.eof:
            raise _Fail(f"block {i} unpacks to {len(piece)} bytes, expected {want}")
        out.append(piece)
    return b"".join(out)


def _raw_array(data: bytes, offset: int, nbytes: int, hdt: np.dtype, codec: str | None) -> bytes:
    h = hdt.itemsize
    if codec is None:
        (n,) = _header(data[offset:], hdt, 1)
        if n != nbytes:
            raise DvaoError(f"array header says {n} bytes, the extent needs {nbytes}")
        buf = data[offset + h : offset + h + n]
        if len(buf) != n:
            raise DvaoError(f"appended data is truncated ({len(buf)} of {n} bytes)")
        return buf
    head0 = _header(data[offset:], hdt, 1)
    _check_blocks(head0, nbytes, h, len(data) - offset)
    head = _header(data[offset:], hdt, 3 + int(head0[0]))
    start = offset + h * (3 + int(head0[0]))
    try:
        return _inflate(data[start : start + int(sum(head[3:]))], head, nbytes, codec)
    except _Fail as exc:
        raise DvaoError(str(exc)) from None


def _base64_array(text: bytes, nbytes: int, hdt: np.dtype, codec: str | None, exact: bool) -> bytes:
    """Decode a base64 array, header and data encoded jointly or separately."""
    text = b"".join(text.split())
    h = hdt.itemsize
    errors: list[str] = []
    for joint in (True, False):
        try:
            if codec is None:
                hn = h
                (n,) = _header(_b64(text[: _chars(h)]), hdt, 1)
                if n != nbytes:
                    raise _Fail(f"array header says {n} bytes, the extent needs {nbytes}")
                sizes_total = n
            else:
                head0 = _header(_b64(text[: _chars(h)]), hdt, 1)
                _check_blocks(head0, nbytes, h, len(text) * 3 // 4)
                hn = h * (3 + int(head0[0]))
                head = _header(_b64(text[: _chars(hn)]), hdt, 3 + int(head0[0]))
                sizes_total = int(sum(head[3:]))
            if joint:
                end = _chars(hn + sizes_total)
                buf = _b64(text[:end])[hn : hn + sizes_total]
            else:
                end = _chars(hn) + _chars(sizes_total)
                buf = _b64(text[_chars(hn) : end])[:sizes_total]
            if len(buf) != sizes_total or (exact and end != len(text)):
                raise _Fail("base64 data length does not match its header")
            return buf if codec is None else _inflate(buf, head, nbytes, codec)
        except (_Fail, binascii.Error, ValueError) as exc:
            errors.append(one_line(exc))
    raise DvaoError(f"cannot decode base64 array: {errors[0]}")
