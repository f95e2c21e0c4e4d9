"""NumPy volumes: ``.npy`` (one ``[z, y, x]`` array) and ``.npz``.

An ``.npz`` holds the volume under the key ``data`` or as its only array; another key can be
chosen with ``key=`` (or ``file.npz:key`` on the command line). dvao's own ``.npz`` files also
store ``spacing`` ``(dz, dy, dx)``, ``origin`` and ``direction`` (LPS, ``(x, y, z)``) beside
``data``, so that a round trip keeps the geometry. Pickled objects are never loaded.
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import numpy as np

from dvao.atomic import atomic_path
from dvao.errors import DvaoError
from dvao.volume._io_common import check_bytes_present, check_size, make_volume, one_line
from dvao.volume.volume import Volume

_GEOMETRY = ("spacing", "origin", "direction")


def _header_check(fp, name: str, size: int | None = None) -> None:
    """Check a ``.npy`` stream's shape and dtype before its data is read; with ``size`` (the
    stream's bytes), also that the data the header claims is there (a truncated file is refused
    before its array is allocated)."""
    version = np.lib.format.read_magic(fp)
    if version == (1, 0):
        shape, _, dtype = np.lib.format.read_array_header_1_0(fp)
    else:
        shape, _, dtype = np.lib.format.read_array_header_2_0(fp)
    if dtype.hasobject:
        raise DvaoError(f"{name}: holds Python objects, not numbers")
    check_size(shape, dtype.itemsize, name)
    if size is not None:
        check_bytes_present(name, tuple(shape), dtype.itemsize, size - fp.tell())


def _load_npy(path: Path, name: str) -> np.ndarray:
    with open(path, "rb") as f:
        _header_check(f, name, path.stat().st_size)
        f.seek(0)
        return np.lib.format.read_array(f, allow_pickle=False)


def _load_member(zf: zipfile.ZipFile, member: str, name: str) -> np.ndarray:
    with zf.open(member) as f:
        _header_check(f, name, zf.getinfo(member).file_size)
    with zf.open(member) as f:
        return np.lib.format.read_array(f, allow_pickle=False)


def read_numpy(path: str | os.PathLike, key: str | None = None) -> Volume:
    """Read a ``.npy`` or ``.npz`` volume (see the module docstring)."""
    path = Path(path)
    try:
        if path.suffix.lower() == ".npy":
            if key is not None:
                raise DvaoError(f"{path.name}: a .npy file holds one array; no key {key!r}")
            return make_volume(_load_npy(path, path.name), path, format="numpy")
        return _read_npz(path, key)
    except DvaoError:
        raise
    except Exception as exc:  # numpy's header parser and zipfile raise many types
        raise DvaoError(f"{path.name}: not a readable NumPy file ({one_line(exc)})") from None


def _read_npz(path: Path, key: str | None) -> Volume:
    with zipfile.ZipFile(path) as zf:
        names = {n[:-4]: n for n in zf.namelist() if n.endswith(".npy")}
        if key is None:
            if "data" in names:
                key = "data"
            else:
                arrays = [n for n in names if n not in _GEOMETRY]
                if len(arrays) != 1:
                    raise DvaoError(
                        f"{path.name}: holds arrays {sorted(names)}; choose one with "
                        f"'{path.name}:KEY'"
                    )
                key = arrays[0]
        if key not in names:
            raise DvaoError(f"{path.name}: no array {key!r}; it holds {sorted(names)}")
        data = _load_member(zf, names[key], f"{path.name}:{key}")
        geometry = {}
        for g in _GEOMETRY:
            if g in names:
                geometry[g] = _load_member(zf, names[g], f"{path.name}:{g}")
    kwargs = {}
    if "spacing" in geometry:
        kwargs["spacing"] = tuple(np.asarray(geometry["spacing"], dtype=float).ravel())
    if "origin" in geometry:
        kwargs["origin"] = tuple(np.asarray(geometry["origin"], dtype=float).ravel())
    if "direction" in geometry:
        kwargs["direction"] = tuple(np.asarray(geometry["direction"], dtype=float).ravel())
    for name, want in (("spacing", 3), ("origin", 3), ("direction", 9)):
        if name in kwargs and len(kwargs[name]) != want:
            raise DvaoError(f"{path.name}: '{name}' must hold {want} numbers")
    return make_volume(data, path, format="numpy", npz_key=key, **kwargs)


def write_numpy(volume: Volume, path: str | os.PathLike) -> None:
    """Write ``.npy`` (data only) or ``.npz`` (``data`` with ``spacing``, ``origin``, ``direction``)."""
    path = Path(path)
    npz = path.suffix.lower() != ".npy"

    def verify(tmp: Path) -> None:
        """The written file reads back: the array's shape and type (``.npy``), every member's
        checksum and the data's name (``.npz``)."""
        if npz:
            import zipfile

            with zipfile.ZipFile(tmp) as z:
                if z.testzip() is not None or "data.npy" not in z.namelist():
                    raise DvaoError(f"{path}: the written file does not read back whole")
            return
        back = np.load(tmp, mmap_mode="r", allow_pickle=False)
        if back.shape != volume.data.shape or back.dtype != volume.data.dtype:
            raise DvaoError(f"{path}: the written file does not read back as written")

    with atomic_path(path, verify) as tmp:
        if not npz:
            with open(tmp, "wb") as f:
                np.save(f, volume.data, allow_pickle=False)
        else:
            with open(tmp, "wb") as f:
                np.savez_compressed(
                    f,
                    data=volume.data,
                    spacing=np.asarray(volume.spacing, dtype=np.float64),
                    origin=np.asarray(volume.origin, dtype=np.float64),
                    direction=np.asarray(volume.direction, dtype=np.float64).reshape(3, 3),
                )


__all__ = ["read_numpy", "write_numpy"]
