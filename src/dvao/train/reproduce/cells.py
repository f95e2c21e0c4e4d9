"""Cells: one trained model each (strategy, loss, F, seed, subset), trained, resumed and scored on
the test items (:func:`run_cell`, :func:`score_model`), and the statistics over cells."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dvao._version import __version__
from dvao.errors import DvaoError
from dvao.nn.precision import DEFAULT_PRECISION, autocast, parse_precision, resolve_precision
from dvao.train.reproduce.files import _log, _read_json, _write_json
from dvao.train.reproduce.study import Study


@dataclass(frozen=True)
class Cell:
    strategy: str
    loss: str
    filters: int
    seed: int
    subset: str = "all"
    """Training items: "all" (the whole ``train`` folder) or "ct" (its CT volumes)."""

    @property
    def rel(self) -> str:
        return f"{self.subset}/{self.strategy}/{self.loss}/F{self.filters}/seed{self.seed}"


def _current(settings: Any) -> Any:
    """Recorded settings in today's words: a former ``amp`` (``bf16``, ``fp16``, ``off``) is
    ``precision`` (``off`` = ``float32``), also in Table 3's list of cells."""
    if not isinstance(settings, dict):
        return settings
    out = dict(settings)
    if "amp" in out and "precision" not in out:
        try:
            out["precision"] = parse_precision(out.pop("amp"))
        except DvaoError:
            return settings
    if isinstance(out.get("cells"), list):
        out["cells"] = [_current(c) for c in out["cells"]]
    return out


def cell_settings(study: Study, cell: Cell, data_hash: str, test_hash: str) -> dict[str, Any]:
    return {
        **dataclasses.asdict(cell),
        "size": study.size,
        "max_filters": study.max_filters,
        "steps": study.steps,
        "lr": study.lr,
        "precision": study.resolved_precision(),
        "device": study.device,
        "val_every": study.resolved_val_every(),
        "val_items": study.val_items,
        "early_stopping": "off" if study.early_stop is None else study.early_stop,
        "train_manifest": data_hash,
        "test_manifest": test_hash,
    }


def run_cell(study: Study, cell: Cell, data_dir: Path, progress: bool = False) -> dict[str, Any]:
    """Train (or resume) and score one cell; a finished cell is read back, nothing is written."""
    from dvao.data.manifest import read_manifest
    from dvao.nn import ModelConfig
    from dvao.train.checkpoint import has_checkpoint
    from dvao.train.config import TrainConfig
    from dvao.train.paper import train

    folder = study.work_dir / "cells" / cell.rel
    result_path = folder / "cell.json"
    settings = cell_settings(
        study, cell, read_manifest(data_dir)["hash"], read_manifest(study.test_dir)["hash"]
    )
    done = _read_json(result_path)
    if done is not None and _current(done.get("settings")) == settings:
        return {**done, "settings": settings}
    model_config = ModelConfig(
        injection=cell.strategy,
        filters=cell.filters,
        max_filters=study.max_filters,
        size=study.size,
    )
    config = TrainConfig(
        data=str(data_dir),
        loss=cell.loss,
        lr=study.lr,
        steps=study.steps,
        epochs=10**6,
        val_every=study.resolved_val_every(),
        val_items=study.val_items,
        early_stop_patience=study.early_stop or 10**9,
        precision=settings["precision"],
        seed=cell.seed,
        checkpoint_every=max(study.resolved_val_every(), 50),
        threads=study.threads,
        device=study.device,
    )
    run = folder / "run"
    budget = f"{study.steps} steps" if study.early_stop is None else f"at most {study.steps} steps"
    _log(f"cell {cell.rel}: training {budget}")
    t0 = time.perf_counter()
    summary = train(model_config, config, run, resume=has_checkpoint(run), progress=progress)
    wall = time.perf_counter() - t0
    test = score_model(
        run / "best", study.test_dir, device=study.device, precision=settings["precision"]
    )
    result = {
        "format": "dvao-reproduce-cell",
        "settings": settings,
        "seeds": {"weights_data_order_augmentation": cell.seed, "split": config.split_seed},
        "train": {
            "steps": summary["steps"],
            "stopped": summary["stopped"],
            "seconds": summary["seconds"],
            "seconds_per_step": summary["seconds"] / max(summary["steps"], 1),
            "wall_seconds_this_call": wall,
            "parameters": summary["parameters"],
            "train_items": summary["train_items"],
            "val_items": summary["val_items"],
            "best_validation": summary["best"],
        },
        "test": test,
        "run": str(run),
        "dvao_version": __version__,
    }
    _write_json(result_path, result)
    _log(
        f"cell {cell.rel}: test SSIM-2D {test['mean']['ssim2d']:.4f}, MSE "
        f"{test['mean']['mse']:.2e}, {test['ms_median']:.1f} ms"
    )
    return result


def score_model(
    model_dir: str | Path,
    test_dir: str | Path,
    *,
    device: str = "cpu",
    precision: str = DEFAULT_PRECISION,
) -> dict[str, Any]:
    """SSIM-2D, SSIM-3D, MSE and forward time of a model over every item of ``test_dir``, in
    ``precision`` (resolved for ``device``).

    Time: each item's forward pass after one warm-up pass (synchronised on CUDA); for the
    strategies whose encoder reads the intensity alone (all but Preclassified) also the decoder on
    a cached encoding (``decode_ms``: what a TF edit costs).
    """
    import torch

    from dvao.data.dataset import AODataset, collate
    from dvao.data.manifest import read_manifest
    from dvao.metrics import ao_metrics
    from dvao.models import PAPER, load

    dev = torch.device(device)
    model = load(model_dir, dev, PAPER, "a reproduction cell").network
    manifest = read_manifest(test_dir)
    names = [it["name"] for it in manifest["items"]]
    source = {it["name"]: it["source_sha256"] for it in manifest["items"]}
    if not names:
        raise DvaoError(f"{test_dir}: no test items")
    data = AODataset(test_dir, names, cache=False)
    precision = resolve_precision(precision, dev)
    explicit = model.injection.encoder_input == "intensity"  # the encoding survives a TF edit

    def sync() -> None:
        if dev.type == "cuda":
            torch.cuda.synchronize()

    def inputs(batch, keys):
        return {k: batch[k].to(dev) for k in keys}

    rows = []
    with torch.no_grad(), autocast(dev, precision):
        warm = collate([data[0]])
        model(**inputs(warm, model.inputs))
        for i in range(len(data)):
            batch = collate([data[i]])
            x = inputs(batch, model.inputs)
            sync()
            t0 = time.perf_counter()
            pred = model(**x)
            sync()
            ms = 1e3 * (time.perf_counter() - t0)
            row = {
                "name": names[i],
                "volume": source[names[i]],
                **ao_metrics(pred.float()[0, 0].cpu().numpy(), batch["ao"][0, 0].numpy()),
                "ms": ms,
            }
            if explicit:
                enc = model.encode(intensity=x["intensity"])
                tf = {k: x[k] for k in model.decode_inputs}
                sync()
                t0 = time.perf_counter()
                model.decode(enc, **tf)
                sync()
                row["decode_ms"] = 1e3 * (time.perf_counter() - t0)
            rows.append(row)
    return {
        "items": len(rows),
        "mean": _means(rows),
        "per_volume": {v: _means([r for r in rows if r["volume"] == v]) for v in source.values()},
        "ms_median": float(np.median([r["ms"] for r in rows])),
        "decode_ms_median": (
            float(np.median([r["decode_ms"] for r in rows])) if explicit else None
        ),
        "threads": torch.get_num_threads(),
        "device": device,
        "precision": precision,
        "per_item": rows,
    }


def _means(rows: list[dict[str, Any]]) -> dict[str, float]:
    return {k: float(np.mean([r[k] for r in rows])) for k in ("ssim2d", "ssim3d", "mse")}


def spread(values: Iterable[float]) -> dict[str, float]:
    """Mean, min, max and (population) standard deviation."""
    v = np.asarray(list(values), dtype=np.float64)
    return {
        "mean": float(v.mean()),
        "min": float(v.min()),
        "max": float(v.max()),
        "std": float(v.std()),
        "n": int(v.size),
    }


def kendall_tau(a: Iterable[float], b: Iterable[float]) -> float:
    """Kendall's τ-b of two score lists (scipy's ``kendalltau``): 1 = same order, −1 = reversed."""
    from scipy.stats import kendalltau

    a, b = list(a), list(b)
    if len(a) != len(b) or len(a) < 2:
        raise DvaoError("Kendall's τ needs two lists of the same length ≥ 2")
    return float(kendalltau(a, b).statistic)
