"""A dataset folder's ``manifest.json``: always rebuilt from the item and skip files, so it cannot
disagree with them."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from dvao.atomic import atomic_write_text
from dvao.data.item import ITEM_SUFFIX, SKIP_SUFFIX, item_files, read_item_meta
from dvao.errors import DvaoError

MANIFEST = "manifest.json"
BUILD_FILE = "build.json"


def rebuild_manifest(out: str | Path) -> dict[str, Any]:
    """Scan the item and skip files of ``out`` and write ``manifest.json`` from them alone."""
    out = Path(out)
    items, skipped = [], []
    for p in item_files(out):
        meta = read_item_meta(p)
        items.append(
            {
                "name": p.name[: -len(ITEM_SUFFIX)],
                "file": p.name,
                "bytes": p.stat().st_size,
                "source_path": meta["source"]["path"],
                "source_sha256": meta["source"]["sha256"],
                "tf_index": meta["tf_index"],
                "tf_seed": meta["seed"]["tf"],
                "size": meta["size"],
                "gt_seconds": meta["gt"]["seconds"],
            }
        )
    for p in item_files(out, SKIP_SUFFIX):
        try:
            rec = json.loads(p.read_text(encoding="utf-8"))
            skipped.append({"name": rec.get("name"), "reason": rec.get("reason")})
        except (OSError, json.JSONDecodeError):
            skipped.append(
                {"name": p.name[: -len(SKIP_SUFFIX)], "reason": "unreadable skip record"}
            )
    build = None
    if (out / BUILD_FILE).exists():
        build = json.loads((out / BUILD_FILE).read_text(encoding="utf-8")).get("config")
    # Identity of the item set: names, sources, seeds and build settings (not timings).
    content = [{k: it[k] for k in ("name", "source_sha256", "tf_seed", "size")} for it in items]
    digest = hashlib.sha256(json.dumps([build, content], sort_keys=True).encode()).hexdigest()
    manifest = {
        "format": "dvao-dataset-manifest",
        "build": build,
        "hash": digest,
        "volumes": sorted({it["source_sha256"] for it in items}),
        "items": items,
        "skipped": skipped,
    }
    atomic_write_text(out / MANIFEST, json.dumps(manifest, indent=2) + "\n")
    return manifest


def read_manifest(data_dir: str | Path) -> dict[str, Any]:
    """The manifest of a dataset folder (rebuilt if missing)."""
    data_dir = Path(data_dir)
    if not data_dir.is_dir():
        raise DvaoError(f"{data_dir}: no such dataset folder")
    path = data_dir / MANIFEST
    if not path.exists():
        return rebuild_manifest(data_dir)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise DvaoError(f"{path}: corrupt manifest ({exc}); delete it to rebuild") from None
