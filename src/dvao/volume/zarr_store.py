"""Zarr and OME-Zarr volumes: read and write whole, or open lazily for work in bricks.

A ``.zarr`` folder is either a plain 3-D zarr array (v2 or v3) or an OME-Zarr image (NGFF 0.4,
zarr v2; or 0.5, zarr v3, where the metadata sit under ``"ome"``): the first multiscale level is
read, its ``scale`` transform gives the spacing (units converted to mm), its ``translation`` the
origin; leading axes of size 1 (``t``, ``c``) are dropped. OME-Zarr has no rotation, so dvao
keeps the direction matrix (and the origin) in an attribute ``"dvao"`` of its own beside the
OME metadata; other readers see the OME scale and translation.

dvao writes OME-Zarr 0.4 (zarr v2: what napari, Fiji/MoBIE, Neuroglancer and ``ome-zarr-py`` read)
with one level, axes ``z, y, x`` in millimetres, float32 chunks compressed with zstd (zarr's
default). :class:`ChunkedVolume` reads boxes of a volume without loading the rest; its value range
is computed chunk by chunk with Dask (``dask.array.from_zarr``).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dvao.errors import DvaoError
from dvao.volume.volume import IDENTITY_DIRECTION, Volume, normalized_values

ENDING = ".zarr"

_UNITS_MM = {
    None: 1.0,
    "": 1.0,
    "millimeter": 1.0,
    "micrometer": 1e-3,
    "nanometer": 1e-6,
    "centimeter": 10.0,
    "meter": 1000.0,
    "angstrom": 1e-7,
}
DEFAULT_CHUNK = 128
"""Chunk edge of the zarr arrays dvao writes (2 MiB of float32 per chunk)."""


def is_zarr(path: str | os.PathLike) -> bool:
    """Whether ``path`` names a zarr store (by its ``.zarr`` ending)."""
    return Path(path).name.lower().rstrip("/").endswith(ENDING)


def _zarr():
    import zarr

    return zarr


def _open(path: Path):
    if not path.exists():
        raise DvaoError(f"no such file or folder: {path}")
    if not path.is_dir():
        raise DvaoError(f"{path.name}: a .zarr store is a folder, this is a file")
    zarr = _zarr()
    try:
        return zarr.open(str(path), mode="r")
    except Exception as exc:  # zarr raises several kinds for a folder that is not a store
        raise DvaoError(f"{path}: not a zarr store ({type(exc).__name__}: {exc})") from None


def _image(path: Path) -> tuple[Any, tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    """The 3-D array of a store and its spacing, origin and direction."""
    node = _open(path)
    zarr = _zarr()
    attrs = dict(node.attrs)
    own = attrs.get("dvao", {})
    if isinstance(node, zarr.Array):
        array, scale, translation, axes = node, None, None, None
    else:
        ome = attrs.get("ome", attrs)
        multiscales = ome.get("multiscales")
        if not multiscales:
            raise DvaoError(f"{path}: a zarr group without OME-Zarr 'multiscales' metadata")
        image = multiscales[0]
        try:
            level = image["datasets"][0]
            array = node[level["path"]]
        except (KeyError, IndexError, TypeError):
            raise DvaoError(f"{path}: OME-Zarr metadata name no readable dataset") from None
        axes = image.get("axes")
        scale, translation = _transforms(level.get("coordinateTransformations", []))
        outer_scale, outer_translation = _transforms(image.get("coordinateTransformations", []))
        if outer_scale is not None:
            scale = [a * b for a, b in zip(scale or [1.0] * len(outer_scale), outer_scale)]
        if outer_translation is not None:
            translation = outer_translation
    ndim = len(array.shape)
    keep = [i for i in range(ndim) if not (array.shape[i] == 1 and ndim - i > 3)]
    if len(keep) != 3 or keep != list(range(ndim - 3, ndim)):
        raise DvaoError(
            f"{path}: a volume needs 3 spatial axes, got an array of shape {list(array.shape)}"
        )
    unit = 1.0
    if axes:
        names = [a.get("unit") if isinstance(a, dict) else None for a in axes[-3:]]
        factors = [_UNITS_MM.get(n) for n in names]
        if any(f is None for f in factors):
            raise DvaoError(f"{path}: unknown axis unit(s) {names}")
        unit = factors
    else:
        unit = [1.0, 1.0, 1.0]
    spacing = tuple(
        float(s) * u for s, u in zip((scale or [1.0] * ndim)[-3:], unit)
    )  # z, y, x in mm
    if not all(math.isfinite(s) and s > 0 for s in spacing):
        raise DvaoError(f"{path}: the scale {list(spacing)} is not three positive numbers")
    origin = own.get("origin")
    if origin is None and translation is not None:
        t = [float(v) * u for v, u in zip(translation[-3:], unit)]
        origin = (t[2], t[1], t[0])
    origin = tuple(float(v) for v in (origin or (0.0, 0.0, 0.0)))
    direction = tuple(float(v) for v in own.get("direction", IDENTITY_DIRECTION))
    if ndim > 3:
        array = _Squeezed(array, ndim - 3)
    return array, spacing, origin, direction


def _transforms(items) -> tuple[list[float] | None, list[float] | None]:
    scale = translation = None
    for t in items or []:
        if not isinstance(t, dict):
            continue
        if t.get("type") == "scale":
            scale = [float(v) for v in t.get("scale", [])]
        elif t.get("type") == "translation":
            translation = [float(v) for v in t.get("translation", [])]
    return scale, translation


class _Squeezed:
    """A view of an array whose leading axes have size 1, indexed as 3-D."""

    def __init__(self, array, lead: int) -> None:
        self.array, self.lead = array, lead
        self.shape = tuple(array.shape[lead:])
        self.dtype = array.dtype
        self.chunks = tuple(array.chunks[lead:])

    def __getitem__(self, key):
        return self.array[(0,) * self.lead + tuple(key)]


def _check_dtype(path: Path, dtype) -> None:
    dtype = np.dtype(dtype)
    if not np.issubdtype(dtype, np.number) or np.issubdtype(dtype, np.complexfloating):
        raise DvaoError(f"{path}: voxel type {dtype} is not a real number type")


@dataclass
class ChunkedVolume:
    """A volume read box by box from a zarr store (:func:`open_chunked`).

    ``read(slices)`` gives float32 stored values of a box; :meth:`value_range` the stored min and
    max (computed once, chunk by chunk); ``normalized(slices, low, high)`` the box under
    :func:`dvao.volume.volume.normalized_values`, exactly as :func:`dvao.volume.normalize` maps
    the whole volume.
    """

    array: Any
    spacing: tuple[float, float, float]
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    direction: tuple[float, ...] = IDENTITY_DIRECTION
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(int(n) for n in self.array.shape)  # type: ignore[return-value]

    def read(self, slices: tuple[slice, slice, slice]) -> np.ndarray:
        return np.ascontiguousarray(self.array[tuple(slices)], dtype=np.float32)

    def value_range(self) -> tuple[float, float]:
        """Stored min and max; NaN or infinite voxels are refused (as for whole volumes)."""
        if "value_range" not in self.meta:
            import dask.array as da

            arr = self.array.array if isinstance(self.array, _Squeezed) else self.array
            d = da.from_array(arr, chunks=arr.chunks)
            if isinstance(self.array, _Squeezed):
                d = d[(0,) * self.array.lead]
            if np.issubdtype(d.dtype, np.floating):
                bad = int(da.count_nonzero(~da.isfinite(d)).compute())
                if bad:
                    raise DvaoError(
                        f"{self.meta.get('source', 'volume')} holds {bad} NaN or infinite "
                        "voxel(s); replace them before using it"
                    )
            lo, hi = da.compute(d.min(), d.max())
            self.meta["value_range"] = (float(lo), float(hi))
        return tuple(self.meta["value_range"])  # type: ignore[return-value]

    def normalized(self, slices, low: float, high: float) -> np.ndarray:
        return normalized_values(self.read(slices), low, high)

    def geometry_of(self, data: np.ndarray) -> Volume:
        """A whole :class:`Volume` of ``data`` on this grid (for writers of small outputs)."""
        return Volume(data, self.spacing, self.origin, self.direction, dict(self.meta))


def open_chunked(path: str | os.PathLike) -> ChunkedVolume:
    """Open a ``.zarr`` volume for reading box by box (nothing is loaded yet)."""
    path = Path(path)
    array, spacing, origin, direction = _image(path)
    _check_dtype(path, array.dtype)
    if min(array.shape) < 2:
        raise DvaoError(
            f"a volume needs at least 2 voxels along every axis, got shape {list(array.shape)}"
        )
    meta = {"source": str(path), "dtype": str(np.dtype(array.dtype)), "format": "zarr"}
    return ChunkedVolume(array, spacing, origin, direction, meta)


def read_zarr(path: str | os.PathLike) -> Volume:
    """Read a whole ``.zarr`` volume into memory (the :class:`Volume` checks its size first)."""
    chunked = open_chunked(path)
    from dvao.resources import available_memory

    need, have = math.prod(chunked.shape) * 4, available_memory()
    if have is not None and need > have:
        raise DvaoError(
            f"{Path(path).name}: a {list(chunked.shape)} volume takes {need / 2**30:.1f} GiB as "
            f"float32, but only {have / 2**30:.1f} GiB are available; use it where dvao works "
            "in bricks (dvao ao --method dvao|mc-N -o OUT.zarr)"
        )
    from dvao.volume._io_common import make_volume

    meta = dict(chunked.meta)
    return make_volume(
        chunked.array[(slice(None),) * 3],
        path,
        spacing=chunked.spacing,
        origin=chunked.origin,
        direction=chunked.direction,
        stored_dtype=meta.pop("dtype"),
        format="zarr",
    )


def ome_attributes(
    spacing: tuple[float, float, float],
    origin: tuple[float, float, float],
    direction: tuple[float, ...],
    name: str,
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The group attributes of a one-level OME-Zarr 0.4 image in mm, and dvao's geometry."""
    axes = [{"name": a, "type": "space", "unit": "millimeter"} for a in "zyx"]
    transforms = [{"type": "scale", "scale": [float(s) for s in spacing]}]
    if tuple(float(v) for v in direction) == IDENTITY_DIRECTION:
        transforms.append({"type": "translation", "translation": [float(v) for v in origin[::-1]]})
    own = {"origin": [float(v) for v in origin], "direction": [float(v) for v in direction]}
    return {
        "multiscales": [
            {
                "version": "0.4",
                "name": name,
                "axes": axes,
                "datasets": [{"path": "0", "coordinateTransformations": transforms}],
            }
        ],
        "dvao": own | (extra or {}),
    }


def create_image(
    folder: str | os.PathLike,
    shape: tuple[int, int, int],
    spacing: tuple[float, float, float],
    origin: tuple[float, float, float],
    direction: tuple[float, ...],
    chunks: tuple[int, int, int] | int = DEFAULT_CHUNK,
    extra: dict[str, Any] | None = None,
):
    """Create an empty float32 OME-Zarr image in ``folder`` (a new or empty folder); returns its
    array, written by slice assignment."""
    zarr = _zarr()
    chunks = (chunks,) * 3 if isinstance(chunks, int) else tuple(chunks)
    chunks = tuple(max(1, min(int(c), int(n))) for c, n in zip(chunks, shape))
    group = zarr.open_group(str(folder), mode="a", zarr_format=2)
    array = group.create_array(
        "0", shape=tuple(int(n) for n in shape), chunks=chunks, dtype="float32", fill_value=0.0
    )
    group.attrs.update(ome_attributes(spacing, origin, direction, Path(folder).stem, extra))
    return array


def open_image_for_writing(folder: str | os.PathLike):
    """The array of an OME-Zarr image made by :func:`create_image`, opened to go on writing it."""
    zarr = _zarr()
    return zarr.open_group(str(folder), mode="r+")["0"]


def write_zarr(volume: Volume, path: str | os.PathLike, chunks: int = DEFAULT_CHUNK) -> None:
    """Write ``volume`` (float32) as a one-level OME-Zarr image; atomic (a folder renamed into
    place after it was read back and compared)."""
    from dvao.atomic import atomic_folder

    path = Path(path)

    def verify(tmp: Path) -> None:
        back = read_zarr(tmp)
        if back.shape != volume.shape or not np.array_equal(back.data, volume.data):
            raise DvaoError(f"cannot write {path}: what was written does not read back")

    with atomic_folder(path, verify=verify) as tmp:
        out = create_image(
            tmp, volume.shape, volume.spacing, volume.origin, volume.direction, chunks
        )
        out[...] = np.asarray(volume.data, dtype=np.float32)
