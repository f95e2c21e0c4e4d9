"""Helpers shared by the sub-commands: JSON output, and the checks every output passes first.

Every command calls :func:`check_outputs` with all the files it will write (the ``OUT.json``
record included) and all the files it reads, before any work: an output that would land on an
input (same real path, same file through a link, or inside an input folder such as a DICOM or TIFF
series) is refused, as is an output whose folder is missing its way (a file in the path), is not
writable, or that is itself a folder. :func:`volume_output`, :func:`png_output` and
:func:`tf_output` check the format an output's name asks for.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from dvao.errors import DvaoError
from dvao.serialize import json_default

PathLike = str | os.PathLike

_MAX_FOLDER_FILES = 200_000
"""Files looked at inside one input folder (a DICOM series has thousands, never this many)."""


def print_json(obj: Any) -> None:
    """Print one JSON object on stdout."""
    json.dump(obj, sys.stdout, indent=2, default=json_default)
    sys.stdout.write("\n")


# -- output checks ---------------------------------------------------------------------------------


def volume_output(path: PathLike) -> list[Path]:
    """The files writing an AO volume to ``path`` creates: the volume (format checked), the data
    file of two-file formats, and the ``PATH.json`` record."""
    from dvao.volume.io import SUPPORTED_WRITE, _ending

    path = Path(path)
    if _ending(path, SUPPORTED_WRITE) is None:
        raise DvaoError(
            f"{path.name}: cannot write this format; writable: {', '.join(SUPPORTED_WRITE)}"
        )
    name = path.name.lower()
    files = [path]
    if name.endswith(".mhd"):
        stem = path.name[: -len(".mhd")]
        files += [path.with_name(stem + ".zraw"), path.with_name(stem + ".raw")]
    elif name.endswith(".nhdr"):
        stem = path.name[: -len(".nhdr")]
        files += [path.with_name(stem + ".raw.gz"), path.with_name(stem + ".raw")]
    return files + [Path(str(path) + ".json")]


def png_output(path: PathLike, what: str = "the image") -> Path:
    """``path``, after checking that it names a PNG file."""
    if not str(path).lower().endswith(".png"):
        raise DvaoError(f"{path}: {what} is written as PNG; give a .png file name")
    return Path(path)


def tf_output(path: PathLike, fmt: str | None = None) -> Path:
    """``path``, after checking that a TF can be written there in ``fmt`` (default: by name)."""
    from dvao.tf.formats import format_for_path

    implied = format_for_path(path, writing=True)
    if fmt is not None and (fmt == "itf") != (implied == "itf"):
        raise DvaoError(
            f"{Path(path).name}: format {fmt!r} does not match the extension "
            "(.json for dvao / paraview, .itf for itf)"
        )
    return Path(path)


def check_outputs(
    outputs: Iterable[PathLike | None],
    inputs: Iterable[PathLike | None],
    *,
    models: Iterable[PathLike | None] = (),
) -> None:
    """Refuse, before any work, outputs that would replace an input or cannot be written.

    ``outputs``: every file the command will write (``None`` entries are skipped). ``inputs``:
    every file or folder it reads (volumes, TFs, AO files; ``file.npz:KEY`` and preset names are
    understood; ``None`` and names that are not files are skipped); nothing may be written inside
    an input folder (a new file would join a DICOM or TIFF series). ``models``: model files and
    folders, whose files are protected (a new file beside them is harmless). Two outputs on the
    same file are refused too. Each refusal is a :class:`DvaoError` naming the file.
    """
    protected = _Protected(inputs, models)
    seen: dict[str, Path] = {}
    for out in outputs:
        if out is None:
            continue
        out = Path(out)
        hit = protected.hit(out)
        if hit is not None:
            raise DvaoError(
                f"{out}: this output would overwrite the input {hit}; choose another output name"
            )
        real = os.path.realpath(out)
        if real in seen:
            raise DvaoError(f"{out}: two outputs of this command are the same file ({seen[real]})")
        seen[real] = out
        check_writable(out)


def check_writable(path: PathLike) -> None:
    """Refuse an output that is a folder (but for a folder format, ``.zarr``), whose folder is
    blocked by a file or is not writable."""
    from dvao.volume.zarr_store import is_zarr

    path = Path(path)
    if path.is_dir() and not is_zarr(path):
        raise DvaoError(f"{path}: is a folder; give a file name for this output")
    if is_zarr(path) and path.exists():
        if not path.is_dir():
            raise DvaoError(f"{path}: a .zarr output is a folder, and a file is in its place")
        if not any((path / name).is_file() for name in (".zgroup", ".zarray", "zarr.json")):
            raise DvaoError(
                f"{path}: this folder is not a zarr store, and writing the output would replace "
                "it; choose another output name"
            )
    folder = path.parent if str(path.parent) else Path(".")
    existing = folder
    while not existing.exists():
        if existing.parent == existing:
            break
        existing = existing.parent
    if not existing.is_dir():
        raise DvaoError(f"{path}: cannot write there, {existing} is a file, not a folder")
    if existing != folder:  # the folders are created; the first existing one must be writable
        if not os.access(existing, os.W_OK | os.X_OK):
            raise DvaoError(f"{path}: cannot create its folder, {existing} is not writable")
        return
    try:  # a real probe: os.access says yes to root on a read-only file system
        fd, probe = tempfile.mkstemp(prefix=".dvao-probe-", dir=folder)
    except OSError as exc:
        raise DvaoError(
            f"{path}: cannot write in {folder} ({exc.strerror or type(exc).__name__})"
        ) from None
    os.close(fd)
    os.unlink(probe)


class _Protected:
    """The input files and folders of a command, by real path and by (device, inode)."""

    def __init__(self, inputs: Iterable[PathLike | None], models: Iterable[PathLike | None] = ()):
        self.files: dict[str, Path] = {}  # real path → the input it belongs to
        self.inodes: dict[tuple[int, int], Path] = {}
        self.folders: dict[str, Path] = {}
        for items, closed in ((inputs, True), (models, False)):
            for item in items:
                if item is None:
                    continue
                if str(item) == "default" and not Path("default").exists():
                    item = _default_model()
                    if item is None:
                        continue
                for path in _input_paths(item):
                    self._add(path, Path(item), closed)

    def _add(self, path: Path, origin: Path, closed: bool = True) -> None:
        if path.is_dir():
            if closed:
                self.folders.setdefault(os.path.realpath(path), origin)
            for n, p in enumerate(path.rglob("*")):
                if n >= _MAX_FOLDER_FILES:
                    break
                if p.is_file():
                    self._add_file(p, origin)
        elif path.is_file():
            self._add_file(path, origin)

    def _add_file(self, path: Path, origin: Path) -> None:
        self.files.setdefault(os.path.realpath(path), origin)
        try:
            st = path.stat()
        except OSError:
            return
        self.inodes.setdefault((st.st_dev, st.st_ino), origin)

    def hit(self, out: Path) -> Path | None:
        """The input that ``out`` would overwrite (or land inside), or ``None``."""
        real = os.path.realpath(out)
        if real in self.files:
            return self.files[real]
        try:
            st = out.stat()
        except OSError:
            st = None
        if st is not None and (st.st_dev, st.st_ino) in self.inodes:
            return self.inodes[(st.st_dev, st.st_ino)]
        for folder, origin in self.folders.items():
            if real == folder or real.startswith(folder.rstrip(os.sep) + os.sep):
                return origin
        return None


def _default_model() -> Path | None:
    try:
        from dvao.models import default_model_dir

        return default_model_dir()
    except Exception:  # no default model here: nothing to protect (the loader reports it)
        return None


def check_output_folder(
    folder: PathLike, inputs: Iterable[PathLike | None], files: Iterable[str] = ()
) -> None:
    """Refuse an output folder (``--out``) that is, or lies inside, an input, or is a file, or
    cannot be created or written; ``files`` are names the command writes in it."""
    folder = Path(folder)
    protected = _Protected(inputs)
    hit = protected.hit(folder)
    if hit is not None:
        raise DvaoError(
            f"{folder}: this output folder would overwrite or join the input {hit}; "
            "choose another folder"
        )
    if folder.exists() and not folder.is_dir():
        raise DvaoError(f"{folder}: is a file; give a folder for this output")
    check_outputs([folder / name for name in files], inputs)
    if not folder.exists():
        return
    try:
        fd, probe = tempfile.mkstemp(prefix=".dvao-probe-", dir=folder)
    except OSError as exc:
        raise DvaoError(
            f"{folder}: cannot write in this folder ({exc.strerror or type(exc).__name__})"
        ) from None
    os.close(fd)
    os.unlink(probe)


def _input_paths(item: PathLike) -> list[Path]:
    """The files and folders that reading ``item`` touches (a header's data file included)."""
    from dvao.volume.io import split_npz_key

    path, _ = split_npz_key(item)
    if not path.exists():
        return []  # a preset name, "default", or a missing file that the reader reports
    paths = [path]
    if path.is_file():
        data = _data_file(path)
        if data is not None:
            paths.append(data)
        if _is_dicom_file(path):  # a DICOM file stands for its series: the whole folder
            paths += [p for p in path.parent.iterdir() if p.is_file()]
    return paths


_NEVER_DICOM = (".json", ".safetensors", ".itf", ".vp", ".xml", ".txt", ".csv", ".png")
"""Endings of inputs that are not volumes (TFs, models): no DICOM check (it imports pydicom)."""


def _is_dicom_file(path: Path) -> bool:
    from dvao.volume.io import _READ_KINDS, _ending

    ending = _ending(path, _READ_KINDS)
    if ending is not None:
        return _READ_KINDS[ending] == "dicom"
    if path.name.lower().endswith(_NEVER_DICOM):
        return False
    try:
        from dvao.volume.dicom import is_dicom_file

        return is_dicom_file(path)
    except Exception:  # a protection check never fails a command on its own
        return False


_DATA_FILE_KEYS = {
    ".nhdr": (":", ("data file", "datafile")),
    ".mhd": ("=", ("elementdatafile",)),
    ".dat": (":", ("objectfilename", "rawfile")),
}


def _data_file(path: Path) -> Path | None:
    """The data file a detached header (``.nhdr``, ``.mhd``, ``.dat``) names, when it names one."""
    name = path.name.lower()
    ending = next((e for e in _DATA_FILE_KEYS if name.endswith(e)), None)
    if ending is None:
        return None
    sep, keys = _DATA_FILE_KEYS[ending]
    try:
        with open(path, "rb") as f:
            head = f.read(65536).decode("latin-1")
    except OSError:
        return None
    for line in head.splitlines():
        key, found, value = line.partition(sep)
        if found and key.strip().lower() in keys and value.strip():
            name = value.strip()
            if name.upper() in ("LIST", "LOCAL"):
                return None
            return path.parent / name
    return None


# -- writing ---------------------------------------------------------------------------------------


def write_ao_output(volume, ao, path, record: dict[str, Any]) -> None:
    """Write an AO volume on ``volume``'s grid and its record as a sidecar ``PATH.json``.

    The sidecar holds the method, settings, seeds and timings that made the volume, for every
    output format (``.npy`` has no room for them inside). AO that is not finite everywhere (a model
    with NaN weights, say) is refused: the output is documented as float32 in ``[0, 1]``.
    Temporaries that a killed earlier write of this output left behind are removed first. The new
    sidecar is written before the volume, the old one set aside while the volume is committed
    (:func:`dvao.atomic.set_aside`): a kill between the two commits leaves a volume without a
    record, never a volume beside the record of another run.
    """
    import numpy as np

    from dvao.atomic import atomic_path, remove_stale_temporaries, set_aside
    from dvao.volume.io import write_volume

    bad = int(np.size(ao) - np.count_nonzero(np.isfinite(ao)))
    if bad:
        raise DvaoError(
            f"the AO for {path} holds {bad} NaN or infinite value(s) of {np.size(ao)}; "
            "nothing was written"
        )
    path = Path(path)
    sidecar = Path(str(path) + ".json")
    remove_stale_temporaries(path.parent, [f.name for f in volume_output(path)] + [sidecar.name])
    with atomic_path(sidecar) as tmp:  # written first: a full disk shows before anything moves
        tmp.write_text(json.dumps(record, indent=2, default=json_default) + "\n", encoding="utf-8")
        with set_aside(sidecar):
            write_volume(volume.with_data(ao, ao=record), path)
