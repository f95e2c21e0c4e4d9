"""Atomic file output: write to a temporary file beside the target, then rename.

An interrupted or failed write never leaves a half-written file under the final name, and never
destroys a file already there. Outputs get the usual mode (``0666`` less the umask), also when the
writer (safetensors, say) replaced the temporary file by one of its own.

The temporary file is ``.NAME.part-PID-XXXXXXXX.EXT`` (same folder; ``EXT`` is the final ending
of ``NAME`` only, :func:`temporary_suffix`, so that a writer choosing its format by the ending
sees the same format and nothing else): a process killed mid-write leaves it behind, and :func:`remove_stale_temporaries` deletes those whose
writer is gone (its PID no longer runs) on the next run, never those of a writer still running.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import shutil
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

STALE_MARGIN_S = 10.0
"""Temporaries without a PID (other writers' naming) are stale this long before the run started."""

_PART = re.compile(r"^\.(?P<name>.+)\.part-(?:(?P<pid>\d+)-)?[^/]*$")
_SAFETENSORS_TMP = re.compile(r"^\.tmp[A-Za-z0-9]{6}$")  # safetensors' own temporary beside a file


COMPRESSION_SUFFIXES = (".gz", ".bz2", ".xz", ".zst")
"""Endings that belong to the one before them (``.nii.gz``, ``.raw.gz``)."""


def temporary_suffix(path: str | os.PathLike) -> str:
    """The ending a temporary for ``path`` keeps: the last suffix, with the one before it when the
    last is a compression (``.nii.gz``); never inner suffixes, which some writers read as a
    format of their own (ITK writes ``a.img.nii`` as an Analyze ``.hdr``/``.img`` pair).

    >>> temporary_suffix("ao.nii.gz"), temporary_suffix("a.img.nii"), temporary_suffix("x.nii.gz.nii")
    ('.nii.gz', '.nii', '.nii')
    >>> temporary_suffix("model"), temporary_suffix("a.hdr.nii.gz")
    ('', '.nii.gz')
    """
    suffixes = Path(path).suffixes
    if not suffixes:
        return ""
    if suffixes[-1].lower() in COMPRESSION_SUFFIXES and len(suffixes) >= 2:
        return "".join(suffixes[-2:])
    return suffixes[-1]


@contextlib.contextmanager
def atomic_path(
    path: str | os.PathLike, verify: Callable[[Path], None] | None = None
) -> Iterator[Path]:
    """Yield a temporary path (same folder, :func:`temporary_suffix`) that replaces ``path`` on
    success.

    Before the rename the temporary is flushed to the disk (``fsync``: a full disk shows here at
    the latest) and, with ``verify``, checked by ``verify(tmp)``, which raises when the file does
    not hold what was meant to be written; then ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(
        prefix=f".{path.name}.part-{os.getpid()}-", suffix=temporary_suffix(path), dir=path.parent
    )
    os.close(fd)
    tmp_path = Path(tmp)
    mode = 0o666 & ~_umask()
    os.chmod(tmp_path, mode)  # mkstemp makes 0600; outputs get the usual mode
    try:
        try:
            yield tmp_path
            os.chmod(tmp_path, mode)  # the writer may have replaced the file (safetensors: 0600)
            _fsync(tmp_path)
        except OSError as exc:  # name the output, not the temporary (or nothing, as torch does)
            if exc.filename not in (None, str(tmp_path)) or exc.errno is None:
                raise
            raise OSError(exc.errno, f"cannot write {path}: {exc.strerror or exc}") from exc
        if verify is not None:
            verify(tmp_path)
        os.replace(tmp_path, path)
    finally:
        tmp_path.unlink(missing_ok=True)


def _fsync_tree(folder: Path) -> None:
    for p in sorted(folder.rglob("*")):
        if p.is_file() and not p.is_symlink():
            _fsync(p)


def commit_folder(src: str | os.PathLike, dst: str | os.PathLike) -> None:
    """Put the finished folder ``src`` (beside ``dst``) under the name ``dst``.

    A folder cannot be renamed over a non-empty one, so an existing ``dst`` is first moved to a
    hidden name, then ``src`` is renamed (the commit), then the old one is deleted: a kill between
    the two renames leaves the old output under the hidden ``.NAME.part-PID-replaced`` name.
    """
    src, dst = Path(src), Path(dst)
    _fsync_tree(src)
    old = None
    if dst.exists() or dst.is_symlink():
        old = dst.with_name(f".{dst.name}.part-{os.getpid()}-replaced")
        os.rename(dst, old)
    try:
        os.replace(src, dst)
    except BaseException:
        if old is not None and not dst.exists():
            os.rename(old, dst)
        raise
    if old is not None:
        if old.is_dir() and not old.is_symlink():
            shutil.rmtree(old, ignore_errors=True)
        else:
            old.unlink(missing_ok=True)


@contextlib.contextmanager
def atomic_folder(
    path: str | os.PathLike, verify: Callable[[Path], None] | None = None
) -> Iterator[Path]:
    """Yield a temporary folder beside ``path`` (a folder format: ``.zarr``) that replaces it on
    success (:func:`commit_folder`), after ``verify(tmp)`` when given; on failure it is deleted
    and ``path`` left as it was."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.part-{os.getpid()}-", dir=path.parent))
    os.chmod(tmp, 0o777 & ~_umask())
    try:
        try:
            yield tmp
        except OSError as exc:
            if exc.errno is None:
                raise
            raise OSError(exc.errno, f"cannot write {path}: {exc.strerror or exc}") from exc
        if verify is not None:
            verify(tmp)
        commit_folder(tmp, path)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


@contextlib.contextmanager
def set_aside(path: str | os.PathLike) -> Iterator[None]:
    """Move ``path`` (when it exists) to a hidden temporary name for the block: put back when the
    block raises, deleted when it succeeds.

    For a record that describes another file: set the old record aside, commit the file, then
    commit the new record; a kill in between leaves the file without a record (the aside is a stale
    temporary that :func:`remove_stale_temporaries` deletes), never beside the record of the file
    it replaced.
    """
    path = Path(path)
    aside = path.with_name(f".{path.name}.part-{os.getpid()}-aside")
    try:
        os.rename(path, aside)  # a move, not a commit (commits are the os.replace calls)
    except FileNotFoundError:
        yield
        return
    try:
        yield
    except BaseException:
        os.rename(aside, path)
        raise
    aside.unlink(missing_ok=True)


def _fsync(path: Path) -> None:
    """Flush a written file to the disk (folders, which some writers make, are left alone)."""
    if path.is_dir():
        return
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


def _pid_running(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: it runs
        return True
    except OverflowError:
        return False
    return True


def _newest_mtime(path: Path) -> float:
    newest = path.lstat().st_mtime
    if path.is_dir() and not path.is_symlink():
        for p in path.rglob("*"):
            with contextlib.suppress(OSError):
                newest = max(newest, p.lstat().st_mtime)
    return newest


def is_stale_temporary(path: Path, started: float) -> bool:
    """Whether ``path`` is a temporary of dvao's naming whose writer is gone.

    ``.NAME.part-PID-...``: when process PID no longer runs. ``.NAME.part-...`` without a PID
    (folders of two-file writers) and safetensors' ``.tmpXXXXXX``: when nothing in it changed since
    :data:`STALE_MARGIN_S` before ``started`` (the current run's start, ``time.time()``).
    """
    name = path.name
    match = _PART.match(name)
    if match is None and not _SAFETENSORS_TMP.match(name):
        return False
    if match is not None and match.group("pid") is not None:
        return not _pid_running(int(match.group("pid")))
    try:
        return _newest_mtime(path) < started - STALE_MARGIN_S
    except OSError:
        return False


def remove_stale_temporaries(
    folder: str | os.PathLike,
    names: Iterable[str] | None = None,
    *,
    started: float | None = None,
    safetensors: bool = False,
) -> int:
    """Delete the stale temporaries (:func:`is_stale_temporary`) in ``folder``; returns how many.

    ``names``: only the temporaries of these output names (``None``: of any name).
    ``safetensors``: also safetensors' ``.tmpXXXXXX`` files (folders only dvao writes into).
    ``started``: the run's start time (default now). A missing folder has none.
    """
    folder = Path(folder)
    started = time.time() if started is None else started
    wanted = None if names is None else set(names)
    removed = 0
    try:
        entries = list(folder.iterdir())
    except OSError:
        return 0
    for p in entries:
        match = _PART.match(p.name)
        if match is not None:
            if wanted is not None and match.group("name") not in wanted:
                continue
        elif not (safetensors and _SAFETENSORS_TMP.match(p.name)):
            continue
        if not is_stale_temporary(p, started):
            continue
        with contextlib.suppress(OSError):
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            else:
                p.unlink()
            removed += 1
    return removed


def file_sha256(path: str | os.PathLike) -> str:
    """The SHA-256 of a file's bytes (hex), read in 1 MiB blocks: the fingerprint of an input
    volume or of a model's weights."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
