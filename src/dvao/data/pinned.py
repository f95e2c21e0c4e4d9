"""The pinned validation set (``docs/benchmarks/validation.json``, the quality benchmark's): its
volumes, and the same-subject files it ``excludes``, are for scoring only. Every command that takes
volumes or items for training (``dataset build``, ``train``, ``denoiser items``, ``denoiser
train``, ``reproduce``) refuses them, by the sha256 of the file (:func:`source_sha256`), so a
renamed copy is refused too.

A checkout that has no ``docs/benchmarks/validation.json`` (an installed package) pins nothing;
the ``excluded`` files are checked where ``../shared/data`` (or ``DVAO_SHARED_DATA``) holds them.
"""

from __future__ import annotations

import functools
import json
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from dvao.errors import DvaoError

REPO = Path(__file__).resolve().parents[3]
VALIDATION_FILE = REPO / "docs" / "benchmarks" / "validation.json"
"""The pinned validation set: test volumes, never training ones."""
DATA_ROOT = Path(os.environ.get("DVAO_SHARED_DATA", REPO.parent / "shared" / "data"))
"""Where the pinned set's paths (relative) are found."""


def pinned_set(validation_file: str | Path = VALIDATION_FILE) -> dict[str, Any]:
    """The pinned set's document, checked: ``volumes`` (each with ``name``, ``path`` and
    ``sha256``; the quality benchmark also reads their ``tfs``), ``excluded`` paths."""
    path = Path(validation_file)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DvaoError(f"{path}: the pinned validation set is missing") from None
    except (OSError, ValueError) as exc:
        raise DvaoError(f"{path}: unreadable pinned validation set ({exc})") from None
    volumes = doc.get("volumes") if isinstance(doc, dict) else None
    keys = ("name", "path", "sha256")
    if not isinstance(volumes, list) or not all(
        isinstance(v, dict) and all(k in v for k in keys) for v in volumes
    ):
        raise DvaoError(
            f"{path}: not a pinned validation set (a JSON object whose 'volumes' each have "
            f"{', '.join(keys)})"
        )
    if not isinstance(doc.get("excluded", []), list):
        raise DvaoError(f"{path}: not a pinned validation set ('excluded' must be a list)")
    return doc


def forbidden_checksums(
    data_root: str | Path = DATA_ROOT, validation_file: str | Path = VALIDATION_FILE
) -> dict[str, str]:
    """sha256 → file of every pinned volume and every ``excluded`` file that exists here."""
    from dvao.data.build_item import source_sha256

    doc = pinned_set(validation_file)
    out = {v["sha256"]: v["path"] for v in doc.get("volumes", []) if v.get("sha256")}
    for rel in doc.get("excluded", []):
        p = Path(data_root) / rel
        if p.exists():
            out.setdefault(source_sha256(p), rel)
    return out


@functools.lru_cache(maxsize=1)
def _default_forbidden() -> dict[str, str]:
    return forbidden_checksums() if VALIDATION_FILE.exists() else {}


def check_training_sources(
    sources: Iterable[tuple[str, str]],
    data_root: str | Path | None = None,
    validation_file: str | Path | None = None,
) -> None:
    """Refuse a training source ``(name, sha256)`` that is a pinned or excluded file (default:
    this checkout's pinned set, none when it has no ``validation.json``)."""
    if data_root is None and validation_file is None:
        forbidden = _default_forbidden()
        validation_file = VALIDATION_FILE
    else:
        forbidden = forbidden_checksums(
            data_root if data_root is not None else DATA_ROOT,
            validation_file if validation_file is not None else VALIDATION_FILE,
        )
    for name, sha in sources:
        if sha in forbidden:
            raise DvaoError(
                f"{name}: is {forbidden[sha]} of the pinned validation set "
                f"({validation_file}); it must never be used for training or tuning"
            )


__all__ = ["VALIDATION_FILE", "check_training_sources", "forbidden_checksums", "pinned_set"]
