"""Evaluation of a model on dataset items, beside LAO-16 and LAO-32 on the same items.

For each item: the model's prediction (timed: forward pass only, after one warm-up item) and
SSIM-2D, SSIM-3D and MSE against the item's ground truth; then LAO with 16 and 32 rays, with
Hernell's spread light and with the light at the ray's end (``lao-boundary-K``), computed on
the item's own grid with the world-space rules of its ground truth (the item's spacing, the original
volume's unit and diagonal, the ground truth's step, offset and reach; only the ray count and the
light model differ), scored the same way.

The items are the validation items of the split that the model was trained with when its run is
recorded beside it and matches the dataset; otherwise the split by volume with seed 0.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dvao.data.dataset import AODataset, collate, split_by_volume
from dvao.data.manifest import read_manifest
from dvao.errors import DvaoError
from dvao.nn.precision import DEFAULT_PRECISION, autocast, resolve_precision

LAO_METHODS = ("lao-16", "lao-32", "lao-boundary-16", "lao-boundary-32")
"""``lao-K``: Hernell's spread light; ``lao-boundary-K``: light at the ray's end (the ground truth's
model with K rays, the variant whose numbers track the paper's Table 3, docs/ao.md)."""


def evaluation_items(
    meta: dict[str, Any], manifest: dict[str, Any], split: str
) -> tuple[list[str], str]:
    """Names of the items to evaluate and where that choice came from."""
    if split == "all":
        return [it["name"] for it in manifest["items"]], "all items"
    if split != "val":
        raise DvaoError(f"split must be 'val' or 'all', got {split!r}")
    run = (meta.get("config") or {}).get("meta", {}).get("run") or meta.get("run") or {}
    names = {it["name"] for it in manifest["items"]}
    recorded = run.get("split", {}).get("val")
    if recorded and run.get("manifest_hash") == manifest["hash"]:
        return list(recorded), "the model's recorded validation split"
    if recorded and set(recorded) <= names:
        return list(recorded), "the model's recorded validation split (dataset has grown since)"
    seed = run.get("split", {}).get("seed", 0)
    return list(split_by_volume(manifest, seed).val), f"split by volume, seed {seed}"


def lao_on_item(
    meta: dict[str, Any], intensity: np.ndarray, lut: np.ndarray, method: str
) -> np.ndarray:
    """LAO (``lao-16``, ``lao-boundary-32``, any name of :func:`dvao.infer.parse_method` but a
    learned one) with the item's ground-truth world-space rules."""
    from dvao.ao import AOSettings
    from dvao.infer.methods import march_method, parse_method

    gt = meta["gt"]
    m = parse_method(method)
    base = AOSettings(**gt["settings"]) if isinstance(gt.get("settings"), dict) else AOSettings()
    return march_method(
        m,
        intensity,
        lut,
        tuple(meta["spacing"]),
        base,
        unit=gt["unit_mm"],
        diagonal=gt["diagonal_mm"],
    )


def evaluate(
    model_path: str | Path,
    data_dir: str | Path,
    *,
    split: str = "val",
    lao: tuple[str, ...] = LAO_METHODS,
    precision: str = DEFAULT_PRECISION,
    limit: int | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """Scores of the model (in ``precision``, resolved for the CPU) and of each LAO variant over
    the chosen items (means and per item)."""
    from dvao.metrics import ao_metrics
    from dvao.models import PAPER, load

    precision = resolve_precision(precision, "cpu")

    loaded = load(model_path, kind=PAPER, use="dvao evaluate")
    model, config, meta = loaded.network, loaded.config, loaded.doc
    manifest = read_manifest(data_dir)
    names, source = evaluation_items(meta, manifest, split)
    if limit:
        names = names[:limit]
    if not names:
        raise DvaoError("no items to evaluate")
    sizes = {it["size"] for it in manifest["items"] if it["name"] in set(names)}
    if sizes != {config.size}:
        raise DvaoError(f"items are {sorted(sizes)}³ but the model expects {config.size}³")
    data = AODataset(data_dir, names, cache=False)
    methods = ("model", *lao)
    per_item: list[dict[str, Any]] = []
    from tqdm import tqdm

    with torch.no_grad():
        warm = collate([data[0]])
        with autocast("cpu", precision):
            model(**{k: warm[k] for k in model.inputs})
        for i in tqdm(range(len(data)), disable=not progress, desc="evaluate", unit="item"):
            batch = collate([data[i]])
            item_meta = data.meta(i)
            target = batch["ao"][0, 0].numpy()
            row: dict[str, Any] = {"name": names[i]}
            t0 = time.perf_counter()
            with autocast("cpu", precision):
                pred = model(**{k: batch[k] for k in model.inputs})
            row["model"] = {
                **ao_metrics(pred.float()[0, 0].numpy(), target),
                "ms": 1e3 * (time.perf_counter() - t0),
            }
            intensity = batch["intensity"][0, 0].numpy()
            lut = batch["tf_texture"][0].numpy()
            for method in lao:
                t0 = time.perf_counter()
                ao = lao_on_item(item_meta, intensity, lut, method)
                row[method] = {**ao_metrics(ao, target), "ms": 1e3 * (time.perf_counter() - t0)}
            per_item.append(row)
    summary = {
        m: {
            k: float(np.mean([r[m][k] for r in per_item]))
            for k in ("ssim2d", "ssim3d", "mse", "ms")
        }
        for m in methods
    }
    for m in methods:
        summary[m]["ms_median"] = float(np.median([r[m]["ms"] for r in per_item]))
    return {
        "items": len(per_item),
        "items_from": source,
        "model_path": meta.get("path"),
        "threads": torch.get_num_threads(),
        "precision": precision,
        "summary": summary,
        "per_item": per_item,
    }


def format_table(result: dict[str, Any]) -> str:
    """A plain-text table of the mean scores."""
    lines = [
        f"{result['items']} items ({result['items_from']}), {result['threads']} thread(s), "
        f"model in {result['precision']}",
        f"{'method':<16} {'SSIM-2D':>8} {'SSIM-3D':>8} {'MSE':>10} {'ms (median)':>12}",
    ]
    for m, s in result["summary"].items():
        lines.append(
            f"{m:<16} {s['ssim2d']:8.4f} {s['ssim3d']:8.4f} {s['mse']:10.2e} {s['ms_median']:12.1f}"
        )
    return "\n".join(lines)
