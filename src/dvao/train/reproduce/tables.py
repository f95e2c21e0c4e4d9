"""The studies: Tables 1–3 and Sect. 4.4 (:func:`table1`, :func:`table2`, :func:`table3`,
:func:`generalization`), each resumable."""

from __future__ import annotations

import json
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from dvao._version import __version__
from dvao.errors import DvaoError
from dvao.nn.precision import autocast
from dvao.paper import (
    PAPER_GENERALIZATION,
    PAPER_TABLE1,
    PAPER_TABLE1_MS,
    PAPER_TABLE2,
    PAPER_TABLE3,
)
from dvao.train.reproduce.cells import Cell, _current, kendall_tau, run_cell, spread
from dvao.train.reproduce.data import ct_folder, prepare_data, set_threads
from dvao.train.reproduce.files import (
    _dataset_brief,
    _finish,
    _item_source,
    _read_json,
    _stored_ao,
    _total_seconds,
)
from dvao.train.reproduce.report import (
    format_generalization,
    format_table1,
    format_table2,
    format_table3,
)
from dvao.train.reproduce.study import BEST_LOSS, Study, ranking_loss


def _cells_summary(results: list[dict[str, Any]]) -> dict[str, Any]:
    return {
        "ssim2d": spread(r["test"]["mean"]["ssim2d"] for r in results),
        "ssim3d": spread(r["test"]["mean"]["ssim3d"] for r in results),
        "mse": spread(r["test"]["mean"]["mse"] for r in results),
        "ms": spread(r["test"]["ms_median"] for r in results),
        "decode_ms": (
            spread(r["test"]["decode_ms_median"] for r in results)
            if results[0]["test"].get("decode_ms_median") is not None
            else None
        ),
        "seconds_per_step": spread(r["train"]["seconds_per_step"] for r in results),
        "steps": spread(r["train"]["steps"] for r in results),
        "best_step": spread(r["train"]["best_validation"]["step"] for r in results),
        "converged": sum(r["train"]["stopped"] == "early-stop" for r in results),
        "train_seconds": spread(r["train"]["seconds"] for r in results),
        "seeds": [r["settings"]["seed"] for r in results],
        "per_seed_ssim2d": [r["test"]["mean"]["ssim2d"] for r in results],
        "per_seed_mse": [r["test"]["mean"]["mse"] for r in results],
        "per_cell_train_seconds": [r["train"]["seconds"] for r in results],
        "cells": [str(Path(r["run"]).parent) for r in results],
    }


def _begin(study: Study, progress: bool) -> dict[str, Any]:
    set_threads(study.threads)
    study.work_dir.mkdir(parents=True, exist_ok=True)
    return prepare_data(study, progress=progress)


def table1(study: Study, progress: bool = False) -> dict[str, Any]:
    """Every strategy × loss × seed; means with their spread, and the rank agreement with Table 1."""
    record = _begin(study, progress)
    cells: dict[str, dict[str, Any]] = {}
    for loss in study.losses:
        for strategy in study.strategies:
            results = [
                run_cell(
                    study, Cell(strategy, loss, study.filters, seed), study.train_dir, progress
                )
                for seed in study.seeds
            ]
            cells.setdefault(loss, {})[strategy] = _cells_summary(results)
    agreement = rank_agreement(cells, study.seeds)
    best = best_strategy(cells)
    result = {
        "format": "dvao-reproduce-table1",
        "settings": study.common() | {"strategies": list(study.strategies)},
        "losses": list(study.losses),
        "dataset": _dataset_brief(record),
        "cells": cells,
        "rank_agreement": agreement,
        "best_strategy": best,
        "paper": {"table1": PAPER_TABLE1, "ms": PAPER_TABLE1_MS},
        "train_seconds_total": _total_seconds(cells),
        "dvao_version": __version__,
    }
    _finish(study, "table1", result, format_table1(result))
    return result


def best_strategy(cells: dict[str, dict[str, Any]]) -> str:
    """Highest mean test SSIM-2D with the paper's loss (or the first loss run)."""
    loss = ranking_loss(cells)
    return max(cells[loss], key=lambda s: cells[loss][s]["ssim2d"]["mean"])


def rank_agreement(cells: dict[str, dict[str, Any]], seeds: Iterable[int]) -> dict[str, Any]:
    """Kendall's τ between the paper's SSIM ordering of the strategies and ours, per loss: of the
    seed means, and per seed (its spread)."""
    out: dict[str, Any] = {}
    for loss, by_strategy in cells.items():
        strategies = [s for s in by_strategy if s in PAPER_TABLE1.get(loss, {})]
        if len(strategies) < 2:
            continue
        paper = [PAPER_TABLE1[loss][s][0] for s in strategies]
        mean = kendall_tau(paper, [by_strategy[s]["ssim2d"]["mean"] for s in strategies])
        n = min(len(by_strategy[s]["per_seed_ssim2d"]) for s in strategies)
        per_seed = [
            kendall_tau(paper, [by_strategy[s]["per_seed_ssim2d"][i] for s in strategies])
            for i in range(n)
        ]
        out[loss] = {
            "strategies": strategies,
            "tau_of_means": mean,
            "tau_per_seed": per_seed,
            "tau_spread": spread(per_seed),
        }
    return out


def table2(
    study: Study,
    strategy: str | None = None,
    filters: tuple[int, ...] = (8, 16, 24),
    progress: bool = False,
) -> dict[str, Any]:
    """F of the first ConvBlock for one strategy (default: Table 1's best, else preclassified)."""
    record = _begin(study, progress)
    if strategy is None:
        t1 = _read_json(study.work_dir / "table1.json")
        strategy = (t1 or {}).get("best_strategy") or "preclassified"
    rows = {}
    for f in filters:
        results = [
            run_cell(study, Cell(strategy, BEST_LOSS, f, seed), study.train_dir, progress)
            for seed in study.seeds
        ]
        rows[str(f)] = _cells_summary(results) | {"parameters": results[0]["train"]["parameters"]}
    result = {
        "format": "dvao-reproduce-table2",
        "settings": study.common() | {"strategy": strategy, "loss": BEST_LOSS},
        "filters": list(filters),
        "dataset": _dataset_brief(record),
        "rows": rows,
        "paper": PAPER_TABLE2,
        "train_seconds_total": _total_seconds(rows),
        "dvao_version": __version__,
    }
    _finish(study, "table2", result, format_table2(result))
    return result


def table3(
    study: Study,
    strategy: str | None = None,
    lao_rays: tuple[int, ...] = (16, 32, 190),
    mc_rays: tuple[int, ...] = (16, 32, 190),
    progress: bool = False,
) -> dict[str, Any]:
    """DVAO (the cells of ``strategy``, the paper's loss, F) against LAO-K and Monte Carlo with K rays.

    Every method runs on the test items' own grid with the world-space rules of their ground truth
    (spacing, the original volume's unit and diagonal, step, offset, reach; only the ray count and
    the light model differ). The items are rebuilt in memory from their volume and seed
    (:func:`dvao.data.build.build_item`), so the reference is the float32 ground truth, and the
    Monte Carlo row with the ground truth's ray count equals it exactly.
    """
    import torch

    from dvao.ao import AOSettings
    from dvao.data.build_item import BuildConfig, VolumeSource, build_item
    from dvao.data.manifest import read_manifest
    from dvao.infer.methods import march_method, parse_method
    from dvao.metrics import ao_metrics
    from dvao.models import PAPER, load
    from dvao.volume.io import load_volume

    record = _begin(study, progress)
    t0_all = time.perf_counter()
    if strategy is None:
        t1 = _read_json(study.work_dir / "table1.json")
        strategy = (t1 or {}).get("best_strategy") or "preclassified"
    cells = [
        run_cell(study, Cell(strategy, BEST_LOSS, study.filters, seed), study.train_dir, progress)
        for seed in study.seeds
    ]
    settings = (
        study.common()
        | {"strategy": strategy, "loss": BEST_LOSS, "lao_rays": list(lao_rays)}
        | {"mc_rays": list(mc_rays), "lao_light": "spread", "ao_device": study.device}
        | {"floor": "training-mean"}
        | {"cells": [c["settings"] for c in cells], "test_manifest": record["test_manifest"]}
    )
    done = _read_json(study.work_dir / "table3.json")
    if done is not None and _current(done.get("settings")) == settings:
        return {**done, "settings": settings}  # measured already: a rerun writes nothing
    dev = torch.device(study.device)
    models = [load(Path(c["run"]) / "best", dev, PAPER, "Table 3").network for c in cells]
    manifest = read_manifest(study.test_dir)
    build = json.loads((study.test_dir / "build.json").read_text(encoding="utf-8"))["config"]
    config = BuildConfig(**build)
    if config.gt_size != config.size:
        raise DvaoError("Table 3 needs the ground truth on the item grid (gt_resolution = size)")
    methods = [f"lao-{k}" for k in lao_rays] + [f"mc-{k}" for k in mc_rays]
    precision = settings["precision"]
    floor = training_mean_ao(study.train_dir)

    def sync() -> None:
        if dev.type == "cuda":
            torch.cuda.synchronize()

    def run_method(method: str, item) -> np.ndarray:
        gt = item.meta["gt"]
        settings = AOSettings.from_dict(gt["settings"])
        args = (item.intensity, item.tf_texture, tuple(gt["spacing"]), settings)
        # On CUDA, LAO and Monte Carlo run there too (the paper timed its CUDA LAO); the ground
        # truth of the items is the CPU kernel's, so the exact-equality check holds on the CPU.
        kw = {"unit": gt["unit_mm"], "diagonal": gt["diagonal_mm"], "device": study.device}
        ao = march_method(parse_method(method), *args, **kw)
        return np.clip(ao, 0.0, 1.0).astype(np.float32)  # as the builder stores its ground truth

    def run_dvao(model, item) -> np.ndarray:
        x = {
            k: torch.from_numpy(np.ascontiguousarray(getattr(item, k)))[None, None]
            for k in ("intensity", "opacity")
        }
        x["tf_texture"] = torch.from_numpy(np.ascontiguousarray(item.tf_texture))[None]
        pts = np.zeros((64, 2), np.float32)
        pts[: len(item.tf_points)] = item.tf_points
        mask = np.zeros(64, np.float32)
        mask[: len(item.tf_points)] = 1
        x["tf_points"], x["tf_points_mask"] = (
            torch.from_numpy(pts)[None],
            torch.from_numpy(mask)[None],
        )
        x = {k: x[k].to(dev) for k in model.inputs}
        with torch.no_grad(), autocast(dev, precision):
            return model(**x).float()[0, 0].cpu().numpy()

    volumes: dict[str, Any] = {}
    rows = []
    warm = True
    for it in manifest["items"]:
        meta_src = _item_source(study.test_dir / it["file"])
        key = f"{meta_src['path']}|{meta_src['window']}"
        if key not in volumes:
            volumes.clear()
            window = tuple(meta_src["window"]) if meta_src["window"] else None
            volumes[key] = load_volume(meta_src["path"], window=window)
        volume = volumes[key]
        window = tuple(meta_src["window"]) if meta_src["window"] else None
        source = VolumeSource(meta_src["path"], meta_src["sha256"], window)
        t0 = time.perf_counter()
        res = build_item(volume, source, it["tf_index"], config)
        rebuild_s = time.perf_counter() - t0
        if res.item is None:
            raise DvaoError(f"{it['name']}: could not be rebuilt ({res.skip_reason})")
        item, target = res.item, res.item.ao
        stored = _stored_ao(study.test_dir / it["file"])
        row: dict[str, Any] = {
            "name": it["name"],
            "volume": it["source_sha256"],
            "gt_seconds": item.meta["gt"]["seconds"],
            "rebuild_seconds": rebuild_s,
            "rebuilt_vs_stored_max_abs": float(np.max(np.abs(stored - target))),
        }
        if warm:  # one warm-up of each method (numba compilation, oneDNN)
            for m in methods:
                run_method(m, item)
            for model in models:
                run_dvao(model, item)
            warm = False
        for m in methods:
            t0 = time.perf_counter()
            ao = run_method(m, item)
            ms = 1e3 * (time.perf_counter() - t0)
            row[m] = {
                **ao_metrics(ao, target),
                "max_abs": float(np.max(np.abs(ao - target))),
                "ms": ms,
            }
        for seed, model in zip(study.seeds, models, strict=True):
            sync()
            t0 = time.perf_counter()
            pred = run_dvao(model, item)
            sync()
            ms = 1e3 * (time.perf_counter() - t0)
            row[f"dvao/seed{seed}"] = {**ao_metrics(pred, target), "ms": ms}
        row["constant"] = {**ao_metrics(np.full_like(target, floor), target), "ms": 0.0}
        rows.append(row)
    summary: dict[str, Any] = {}
    for m in [*(f"dvao/seed{s}" for s in study.seeds), *methods, "constant"]:
        summary[m] = {
            **{k: float(np.mean([r[m][k] for r in rows])) for k in ("ssim2d", "ssim3d", "mse")},
            "ms_median": float(np.median([r[m]["ms"] for r in rows])),
        }
        if "max_abs" in rows[0][m]:
            summary[m]["max_abs"] = float(max(r[m]["max_abs"] for r in rows))
    dv = [summary[f"dvao/seed{s}"] for s in study.seeds]
    summary["dvao"] = {
        "ssim2d": spread(d["ssim2d"] for d in dv),
        "ssim3d": spread(d["ssim3d"] for d in dv),
        "mse": spread(d["mse"] for d in dv),
        "ms_median": spread(d["ms_median"] for d in dv),
    }
    result = {
        "format": "dvao-reproduce-table3",
        "settings": settings,
        "torch_threads": torch.get_num_threads(),
        "dataset": _dataset_brief(record),
        "items": len(rows),
        "gt_seconds_median": float(np.median([r["gt_seconds"] for r in rows])),
        "rebuilt_vs_stored_max_abs": float(max(r["rebuilt_vs_stored_max_abs"] for r in rows)),
        "constant_ao": floor,
        "summary": summary,
        "per_item": rows,
        "paper": PAPER_TABLE3,
        "wall_seconds_this_call": time.perf_counter() - t0_all,
        "dvao_version": __version__,
    }
    _finish(study, "table3", result, format_table3(result))
    return result


def training_mean_ao(train_dir: str | Path) -> float:
    """The mean ground-truth AO of a folder's items: Table 3's floor, the best constant guess
    under MSE that the training data allows (a learned model that does not beat it has learned
    nothing that transfers)."""
    from dvao.data.manifest import read_manifest

    files = [Path(train_dir) / it["file"] for it in read_manifest(train_dir)["items"]]
    if not files:
        raise DvaoError(f"{train_dir}: no training items")
    return float(np.mean([_stored_ao(f).mean(dtype=np.float64) for f in files]))


def generalization(
    study: Study, strategy: str | None = None, progress: bool = False
) -> dict[str, Any]:
    """Sect. 4.4: the CT-only cells beside the all-data cells, per test volume (modality)."""
    record = _begin(study, progress)
    if strategy is None:
        t1 = _read_json(study.work_dir / "table1.json")
        strategy = (t1 or {}).get("best_strategy") or "preclassified"
    ct_dir = ct_folder(study, record)
    out: dict[str, Any] = {}
    for subset, folder in (("ct", ct_dir), ("all", study.train_dir)):
        results = [
            run_cell(study, Cell(strategy, BEST_LOSS, study.filters, s, subset), folder, progress)
            for s in study.seeds
        ]
        per_volume = {}
        for v in record["volumes"]:
            if v["role"] != "test":
                continue
            per_volume[v["name"]] = {
                "modality": v["modality"],
                **{
                    k: spread(r["test"]["per_volume"][v["sha256"]][k] for r in results)
                    for k in ("ssim2d", "ssim3d", "mse")
                },
            }
        out[subset] = {
            "per_volume": per_volume,
            "own_validation_ssim2d": spread(
                r["train"]["best_validation"]["ssim2d"] for r in results
            ),
            "own_validation_mse": spread(r["train"]["best_validation"]["mse"] for r in results),
            "train_items": results[0]["train"]["train_items"],
            "cells": [str(Path(r["run"]).parent) for r in results],
        }
    from dvao.data.manifest import read_manifest

    with_items = {it["source_sha256"] for it in read_manifest(ct_dir)["items"]}
    ct_volumes = sorted(
        v["name"]
        for v in record["volumes"]
        if v["role"] == "train" and v["modality"] == "CT" and v["sha256"] in with_items
    )
    ct_without = sorted(
        v["name"]
        for v in record["volumes"]
        if v["role"] == "train" and v["modality"] == "CT" and v["sha256"] not in with_items
    )
    result = {
        "format": "dvao-reproduce-generalization",
        "settings": study.common() | {"strategy": strategy, "loss": BEST_LOSS},
        "ct_training_volumes": ct_volumes,
        "ct_volumes_without_items": ct_without,
        "dataset": _dataset_brief(record),
        "models": out,
        "paper": PAPER_GENERALIZATION,
        "dvao_version": __version__,
    }
    _finish(study, "generalization", result, format_generalization(result))
    return result
