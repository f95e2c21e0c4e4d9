"""The work folder's files: JSON and Markdown written only when they change, atomically, and the
progress log."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from dvao.atomic import atomic_write_text
from dvao.train.reproduce.study import Study


def _log(msg: str) -> None:
    import sys

    print(f"dvao reproduce: {msg}", file=sys.stderr, flush=True)


def _total_seconds(groups: dict[str, Any]) -> float:
    """Training seconds of every cell behind a table (each cell counted once)."""
    seen: dict[str, float] = {}

    def walk(node: Any) -> None:
        if isinstance(node, dict):
            if "cells" in node and "train_seconds" in node:
                for c, s in zip(node["cells"], node["per_cell_train_seconds"], strict=True):
                    seen[c] = s
                return
            for v in node.values():
                walk(v)

    walk(groups)
    return float(sum(seen.values()))


def _dataset_brief(record: dict[str, Any]) -> dict[str, Any]:
    return {
        k: record[k]
        for k in ("build", "train_manifest", "test_manifest", "tfs_per_volume", "test_tfs")
    } | {"volumes": [(v["name"], v["modality"], v["role"]) for v in record["volumes"]]}


def _item_source(path: Path) -> dict[str, Any]:
    from dvao.data.item import read_item_meta

    return read_item_meta(path)["source"]


def _stored_ao(path: Path) -> np.ndarray:
    from dvao.data.item import read_item

    return read_item(path).ao.astype(np.float32)


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None
    return doc if isinstance(doc, dict) else None


def _dumps(doc: dict[str, Any]) -> str:
    from dvao.serialize import json_default

    return json.dumps(doc, indent=2, default=json_default) + "\n"


def _write_json(path: Path, doc: dict[str, Any]) -> None:
    atomic_write_text(path, _dumps(doc))


def _write_json_if_changed(path: Path, doc: dict[str, Any]) -> bool:
    return _write_text_if_changed(path, _dumps(doc))


def _write_text_if_changed(path: Path, text: str) -> bool:
    """Write atomically, unless the file already holds exactly ``text`` (a rerun writes nothing);
    whether it wrote."""
    try:
        if path.read_text(encoding="utf-8") == text:
            return False
    except OSError:
        pass
    atomic_write_text(path, text)
    return True


def _finish(study: Study, name: str, result: dict[str, Any], table: str) -> None:
    wrote = _write_json_if_changed(study.work_dir / f"{name}.json", result)
    wrote = _write_text_if_changed(study.work_dir / f"{name}.md", table) or wrote
    state = "wrote" if wrote else "up to date:"
    _log(f"{state} {study.work_dir / name}.json and .md")
