"""The paper's experiments, one resumable function per study.

- :func:`table1`: the six injection strategies × losses, equal step budgets, several seeds per cell;
- :func:`table2`: the number of filters F of the first ConvBlock, for one strategy;
- :func:`table3`: DVAO against LAO (Hernell's spread light) and Monte Carlo with few rays
  (the project's "boundary LAO"), SSIM, MSE and time;
- :func:`generalization`: Sect. 4.4, a model trained on CT volumes only, tested per modality.

**One dataset, built once, in the paper's way** (:func:`prepare_data`): per volume K random TFs of
the paper's generator, the crop to the TF's box resized to N³, and the 512-ray ground truth on that
grid (:func:`dvao.data.build.build_dataset`, ``gt_resolution = N``). Two folders of it: ``train``
(the training volumes; the run's own validation items, for the learning-rate schedule and the
choice of the best weights, are a split *by volume* of it) and ``test`` (the volumes of the pinned
validation set ``docs/benchmarks/validation.json``, K' TFs each): every score of these tables is
measured on ``test`` only, and no training or tuning decision reads it. :func:`check_training_sources`
refuses a training volume that is a pinned volume or one of its ``excluded`` same-subject files (by
file checksum, so a copy under another name is refused too).

**Resumable.** Every trained model is a *cell* (strategy, loss, F, seed, training subset) in its own
run folder under ``WORK/cells``; its result (settings, seeds, training summary, test scores) is
written atomically to ``cell.json`` beside it once it is scored. A rerun returns finished cells from
their ``cell.json`` (when the recorded settings equal the requested ones) without touching any
file; a cell killed mid-training continues from its last checkpoint (:func:`dvao.train.loop.train`
``resume=True``). Cells are shared between studies: Table 2's F of Table 1 and Sect. 4.4's all-data
model are Table 1's cells. Each study writes ``WORK/<study>.json`` and ``WORK/<study>.md``.

**Equal step budgets.** Every cell trains for exactly ``steps`` optimiser steps (early stopping is
off; ReduceLROnPlateau on the validation loss stays on, as in the authors' code); the weights
scored are those with the best validation loss.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dvao._version import __version__
from dvao.ao.devices import training_device
from dvao.atomic import atomic_write_text
from dvao.data.pinned import VALIDATION_FILE, check_training_sources, pinned_set
from dvao.errors import DvaoError
from dvao.nn.config import INJECTIONS
from dvao.nn.precision import DEFAULT_PRECISION, autocast, parse_precision, resolve_precision
from dvao.paper import (
    PAPER_GENERALIZATION,
    PAPER_TABLE1,
    PAPER_TABLE1_MS,
    PAPER_TABLE2,
    PAPER_TABLE3,
)

HU_WINDOW = (-1024.0, 3071.0)


@dataclass(frozen=True)
class VolumeSpec:
    """A volume of the study: file (relative to the data root, or absolute), modality, window."""

    path: str
    modality: str
    window: tuple[float, float] | None = None
    name: str = ""

    def resolve(self, root: str | Path) -> Path:
        p = Path(self.path)
        return p if p.is_absolute() else Path(root) / p


TRAIN_VOLUMES: tuple[VolumeSpec, ...] = (
    VolumeSpec("lidc2-chest-ct/LIDC2.mha", "CT", None, "lidc2-chest-ct"),
    VolumeSpec("imageio-stent-ct/stent.npz", "CT", None, "stent-ct"),
    VolumeSpec("bonelab-leg-ct", "CT", HU_WINDOW, "bonelab-leg-ct"),
    VolumeSpec("scivis-bonsai/bonsai.vti", "CT", None, "bonsai-ct"),
    VolumeSpec("qim3d-examples/bone_128x128x128.tif", "micro-CT", None, "bone"),
    VolumeSpec("qim3d-examples/NT_128x128x128.tif", "micro-CT", None, "NT"),
    VolumeSpec("qim3d-examples/fibers_150x150x150.tif", "micro-CT", None, "fibers"),
    VolumeSpec("qim3d-examples/fly_150x256x256.tif", "micro-CT", None, "fly"),
    VolumeSpec("qim3d-examples/shell_225x128x128.tif", "micro-CT", None, "shell"),
    VolumeSpec("vrd-stroke-mri/T1.nii.gz", "MR", None, "stroke-t1"),
    VolumeSpec("seg3d-chest-mr", "MR", None, "seg3d-chest-mr"),
    VolumeSpec("totalsegmentator-example/example_mr_sm.nii.gz", "MR", None, "totalseg-mr"),
    VolumeSpec("vtk-examples/HeadMRVolume.mhd", "MR", None, "vtk-head-mr"),
    VolumeSpec("vtk-examples/ironProt.vtk", "simulation", None, "ironprot"),
    VolumeSpec("opensci-vis-sims/heptane.nii.gz", "simulation", None, "heptane"),
    VolumeSpec("opensci-vis-sims/fuel.nii.gz", "simulation", None, "fuel"),
)
"""Training volumes of ``../shared/data`` (none of them pinned or excluded): 4 CT (3 clinical, 1
industrial), 5 micro-CT, 4 MR (one file per subject: the stroke T2/FLAIR are left out), 3
simulations."""

DEFAULT_LOSSES = ("dssim2d+mse", "mse", "dssim2d")
BEST_LOSS = "dssim2d+mse"
"""The paper's chosen loss (Sect. 4.1): Tables 2, 3 and Sect. 4.4 use it."""


@dataclass(frozen=True)
class Study:
    """Settings shared by every study of one work folder (recorded in every result)."""

    work: str
    """Work folder: ``dataset/``, ``cells/`` and the tables' JSON and Markdown."""
    data_root: str = ""
    """Folder the relative volume paths refer to (``../shared/data``)."""
    size: int = 32
    """N: the item grid, the network's input and the ground truth's grid (paper 128)."""
    rays: int = 512
    """Rays of the ground truth (paper 512)."""
    tfs_per_volume: int = 8
    """Random TFs per training volume."""
    test_tfs: int = 5
    """Random TFs per test (pinned) volume."""
    dataset_seed: int = 0
    steps: int = 1000
    """Optimiser steps of every cell (equal budgets)."""
    seeds: tuple[int, ...] = (0, 1)
    filters: int = 8
    """F of Table 1, Table 3 and Sect. 4.4 (paper 16)."""
    max_filters: int = 512
    strategies: tuple[str, ...] = INJECTIONS
    losses: tuple[str, ...] = DEFAULT_LOSSES
    lr: float = 1e-3
    precision: str = DEFAULT_PRECISION
    """Arithmetic of training and scoring (:mod:`dvao.nn.precision`); results record the concrete
    one (:meth:`resolved_precision`), so a cell trained in bf16 is not reused for float32."""
    device: str = "cpu"
    threads: int | None = None
    """torch (and numba) threads; None: the libraries' defaults."""
    workers: int = 1
    """Processes of the dataset build."""
    val_every: int | None = None
    """Validate (and keep the best weights) every this many steps; None: steps // 10."""
    val_items: int | None = 16
    """Validation items of the training split used at each validation (the same ones each time)."""
    train_volumes: tuple[VolumeSpec, ...] = TRAIN_VOLUMES
    test_volumes: tuple[VolumeSpec, ...] | None = None
    """None: the pinned validation set's volumes (``validation_file``)."""
    validation_file: str = str(VALIDATION_FILE)

    def __post_init__(self) -> None:
        for name in ("size", "rays", "tfs_per_volume", "test_tfs", "steps", "filters", "workers"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise DvaoError(f"{name} must be a positive integer, got {v!r}")
        if not self.seeds:
            raise DvaoError("at least one seed is needed")
        for seed in self.seeds:
            if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
                raise DvaoError(f"seeds must be whole numbers ≥ 0, got {seed!r}")
        for name in ("threads", "val_every", "val_items", "max_filters"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
                raise DvaoError(f"{name.replace('_', '-')} must be a positive integer, got {v!r}")
        if not (isinstance(self.lr, int | float) and math.isfinite(self.lr) and self.lr > 0):
            raise DvaoError(f"lr must be a positive number, got {self.lr!r}")
        for s in self.strategies:
            if s not in INJECTIONS:
                raise DvaoError(f"unknown strategy {s!r}; choose from {', '.join(INJECTIONS)}")
        from dvao.metrics.losses import LOSSES

        for loss in self.losses:
            if loss not in LOSSES:
                raise DvaoError(f"unknown loss {loss!r}; choose from {', '.join(LOSSES)}")
        training_device(self.device)
        object.__setattr__(self, "precision", parse_precision(self.precision))
        if self.precision == "fp16" and self.device != "cuda":
            raise DvaoError("fp16 needs CUDA; on the CPU use auto, float32 or bf16")

    def resolved_precision(self) -> str:
        """The concrete precision of :attr:`precision` on :attr:`device` here."""
        from dvao.nn.precision import resolve_precision

        return resolve_precision(self.precision, self.device)

    @property
    def work_dir(self) -> Path:
        return Path(self.work)

    @property
    def train_dir(self) -> Path:
        return self.work_dir / "dataset" / "train"

    @property
    def test_dir(self) -> Path:
        return self.work_dir / "dataset" / "test"

    def build_config(self):
        from dvao.data.build_item import BuildConfig

        # step_voxels 0.5: half a grid voxel (never below 0.5 units), as the default dataset.
        return BuildConfig(
            size=self.size, rays=self.rays, seed=self.dataset_seed, step=0.5, step_voxels=0.5
        )

    def common(self) -> dict[str, Any]:
        """The settings every result records."""
        return {
            "size": self.size,
            "rays": self.rays,
            "tfs_per_volume": self.tfs_per_volume,
            "test_tfs": self.test_tfs,
            "dataset_seed": self.dataset_seed,
            "steps": self.steps,
            "seeds": list(self.seeds),
            "filters": self.filters,
            "max_filters": self.max_filters,
            "lr": self.lr,
            "precision": self.resolved_precision(),
            "device": self.device,
            "threads": self.threads,
            "val_every": self.resolved_val_every(),
            "val_items": self.val_items,
        }

    def resolved_val_every(self) -> int:
        return self.val_every or max(1, self.steps // 10)


# --- the pinned validation set ---------------------------------------------------------------------


def pinned_test_volumes(validation_file: str | Path) -> tuple[VolumeSpec, ...]:
    """The pinned volumes as test volumes (min–max normalised, as the benchmark does)."""
    doc = pinned_set(validation_file)
    out = []
    for v in doc["volumes"]:
        kind = str(v.get("kind", ""))
        modality = "CT" if kind.startswith("CT") else kind
        out.append(VolumeSpec(v["path"], modality, None, v["name"]))
    return tuple(out)


# --- the dataset -----------------------------------------------------------------------------------


def _log(msg: str) -> None:
    import sys

    print(f"dvao reproduce: {msg}", file=sys.stderr, flush=True)


def set_threads(threads: int | None) -> None:
    if threads:
        from dvao.data.workers import set_worker_threads

        set_worker_threads(threads)


def _resolve(specs: Iterable[VolumeSpec], root: str | Path) -> list[tuple[VolumeSpec, Path, str]]:
    from dvao.data.build_item import source_sha256

    out = []
    for spec in specs:
        p = spec.resolve(root)
        if not p.exists():
            raise DvaoError(f"{p}: volume of the study is missing (is --data-root right?)")
        out.append((spec, p.resolve(), source_sha256(p)))
    return out


def prepare_data(study: Study, progress: bool = False) -> dict[str, Any]:
    """Build (or finish) ``train`` and ``test`` once; returns and records ``dataset.json``."""
    from dvao.data.build import build_dataset
    from dvao.data.manifest import read_manifest

    record_path = study.work_dir / "dataset.json"
    test_specs = study.test_volumes or pinned_test_volumes(study.validation_file)
    train = _resolve(study.train_volumes, study.data_root)
    test = _resolve(test_specs, study.data_root)
    check_training_sources(
        [(s.path, sha) for s, _, sha in train], study.data_root, study.validation_file
    )
    overlap = {sha for *_, sha in train} & {sha for *_, sha in test}
    if overlap:
        raise DvaoError("a volume is both a training and a test volume")
    config = study.build_config()
    old = _read_json(record_path) or {}
    builds = dict(old.get("builds", {}))
    for role, entries, tfs, folder in (
        ("train", train, study.tfs_per_volume, study.train_dir),
        ("test", test, study.test_tfs, study.test_dir),
    ):
        windows = sorted({spec.window for spec, *_ in entries}, key=lambda w: (w is not None, w))
        for window in windows:
            group = [(p, sha) for spec, p, sha in entries if spec.window == window]
            paths = [str(p) for p, _ in group]
            key = f"{role}:{window}"
            if key in builds and _complete(folder, group, window, config, tfs):
                continue  # finished: not even the manifest is rewritten
            t0 = time.perf_counter()
            summary = build_dataset(
                paths,
                folder,
                config,
                tfs,
                window=window,
                workers=study.workers,
                progress=progress,
                for_training=role == "train",
            )
            summary["wall_seconds"] = time.perf_counter() - t0
            if summary["pending_before"] or key not in builds:
                builds[key] = summary
            _log(f"{role} items ({window or 'min-max'}): {summary['items']} in {folder}")
    volumes = [
        {"name": spec.name or Path(spec.path).name, "path": str(p), "sha256": sha, "role": role}
        | {"modality": spec.modality, "window": list(spec.window) if spec.window else None}
        for role, entries in (("train", train), ("test", test))
        for spec, p, sha in entries
    ]
    record = {
        "format": "dvao-reproduce-dataset",
        "build": config.to_dict(),
        "tfs_per_volume": study.tfs_per_volume,
        "test_tfs": study.test_tfs,
        "train_manifest": read_manifest(study.train_dir)["hash"],
        "test_manifest": read_manifest(study.test_dir)["hash"],
        "volumes": volumes,
        "builds": builds,
        "validation_file": str(study.validation_file),
        "dvao_version": __version__,
    }
    _write_json_if_changed(record_path, record)
    return record


def _complete(folder: Path, group, window, config, tfs: int) -> bool:
    """Whether every item (or skip record) of these volumes exists, built with ``config``."""
    from dvao.data.build import plan
    from dvao.data.build_item import VolumeSource
    from dvao.data.manifest import BUILD_FILE, MANIFEST

    build = _read_json(folder / BUILD_FILE)
    if build is None or build.get("config") != config.to_dict():
        return False  # build_dataset then refuses other settings, or builds afresh
    if not (folder / MANIFEST).exists():
        return False
    w = tuple(window) if window is not None else None
    sources = [VolumeSource(str(p), sha, w) for p, sha in group]
    return not plan(sources, folder, config, tfs)


def subset_folder(data_dir: Path, out: Path, keep: Callable[[dict[str, Any]], bool]) -> Path:
    """A dataset folder of some of ``data_dir``'s items (symbolic links, its own manifest)."""
    from dvao.data.manifest import BUILD_FILE, read_manifest, rebuild_manifest

    manifest = read_manifest(data_dir)
    out.mkdir(parents=True, exist_ok=True)
    wanted = {it["file"] for it in manifest["items"] if keep(it)}
    if not wanted:
        raise DvaoError(f"no item of {data_dir} is in the subset")
    have = {p.name for p in out.glob("*.safetensors")}
    for name in have - wanted:
        (out / name).unlink()
    for name in wanted - have:
        os.symlink(os.path.relpath(data_dir / name, out), out / name)
    build = (data_dir / BUILD_FILE).read_text(encoding="utf-8")
    if not (out / BUILD_FILE).exists() or (out / BUILD_FILE).read_text(encoding="utf-8") != build:
        atomic_write_text(out / BUILD_FILE, build)
    old = _read_json(out / "manifest.json")
    fresh = {it["file"] for it in (old or {}).get("items", [])} == wanted
    if not fresh:
        rebuild_manifest(out)
    return out


def ct_folder(study: Study, record: dict[str, Any]) -> Path:
    """The CT items of ``train`` (Sect. 4.4), as their own dataset folder."""
    ct = {v["sha256"] for v in record["volumes"] if v["role"] == "train" and v["modality"] == "CT"}
    if len(ct) < 2:
        raise DvaoError("training on CT only needs at least two CT training volumes")
    return subset_folder(
        study.train_dir,
        study.work_dir / "dataset" / "train-ct",
        lambda it: it["source_sha256"] in ct,
    )


# --- cells -----------------------------------------------------------------------------------------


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
        "early_stopping": "off",
        "train_manifest": data_hash,
        "test_manifest": test_hash,
    }


def run_cell(study: Study, cell: Cell, data_dir: Path, progress: bool = False) -> dict[str, Any]:
    """Train (or resume) and score one cell; a finished cell is read back, nothing is written."""
    from dvao.data.manifest import read_manifest
    from dvao.nn import ModelConfig
    from dvao.train.checkpoint import has_checkpoint
    from dvao.train.config import TrainConfig
    from dvao.train.loop import train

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
        early_stop_patience=10**9,
        precision=settings["precision"],
        seed=cell.seed,
        checkpoint_every=max(study.resolved_val_every(), 50),
        threads=study.threads,
        device=study.device,
    )
    run = folder / "run"
    _log(f"cell {cell.rel}: training {study.steps} steps")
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
    from dvao.models.folder import load_model

    dev = torch.device(device)
    model, config, _ = load_model(model_dir, device=dev)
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


# --- the studies ---------------------------------------------------------------------------------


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
    loss = BEST_LOSS if BEST_LOSS in cells else next(iter(cells))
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
    from dvao.models.folder import load_model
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
    models = [load_model(Path(c["run"]) / "best", device=dev)[0] for c in cells]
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


# --- tables ----------------------------------------------------------------------------------------


def _pm(s: dict[str, float], fmt: str) -> str:
    if s["n"] == 1:
        return format(s["mean"], fmt)
    return f"{format(s['mean'], fmt)} [{format(s['min'], fmt)}–{format(s['max'], fmt)}]"


def format_table1(r: dict[str, Any]) -> str:
    strategies = r["settings"]["strategies"]
    head = "| loss | " + " | ".join(strategies) + " |\n|---|" + "---|" * len(strategies)
    lines = [
        f"Table 1 at {r['settings']['size']}³, F = {r['settings']['filters']}, "
        f"{r['settings']['steps']} steps, seeds {r['settings']['seeds']}: test SSIM-2D mean "
        "[min–max over seeds] (paper's SSIM in brackets)",
        "",
        head,
    ]
    for loss, by in r["cells"].items():
        cells = []
        for s in strategies:
            paper = PAPER_TABLE1.get(loss, {}).get(s)
            p = f" ({paper[0]:.3f})" if paper else ""
            cells.append(_pm(by[s]["ssim2d"], ".3f") + p)
        lines.append(f"| {loss} | " + " | ".join(cells) + " |")
    lines += ["", "Test MSE mean [min–max] (paper's MSE in brackets)", "", head]
    for loss, by in r["cells"].items():
        cells = []
        for s in strategies:
            paper = PAPER_TABLE1.get(loss, {}).get(s)
            p = f" ({paper[1]:.3f})" if paper else ""
            cells.append(_pm(by[s]["mse"], ".2e") + p)
        lines.append(f"| {loss} | " + " | ".join(cells) + " |")
    first = next(iter(r["cells"].values()))
    ms = [f"{first[s]['ms']['mean']:.1f} ({PAPER_TABLE1_MS[s]})" for s in strategies]
    dec = [
        f"{first[s]['decode_ms']['mean']:.1f}" if first[s]["decode_ms"] else "—" for s in strategies
    ]
    step = [f"{first[s]['seconds_per_step']['mean']:.3f}" for s in strategies]
    lines += [
        "",
        "| | " + " | ".join(strategies) + " |",
        "|---|" + "---|" * len(strategies),
        "| inference ms, full pass (paper) | " + " | ".join(ms) + " |",
        "| ms, decoder only (TF edit) | " + " | ".join(dec) + " |",
        "| training s/step | " + " | ".join(step) + " |",
        "",
        "Kendall's τ of the strategies' SSIM order against the paper's, per loss:",
        "",
        "| loss | τ of seed means | τ per seed | mean [min–max] |",
        "|---|---|---|---|",
    ]
    for loss, a in r["rank_agreement"].items():
        per = ", ".join(f"{t:.2f}" for t in a["tau_per_seed"])
        lines.append(
            f"| {loss} | {a['tau_of_means']:.2f} | {per} | {_pm(a['tau_spread'], '.2f')} |"
        )
    lines += ["", f"Best strategy (mean SSIM-2D, {BEST_LOSS}): {r['best_strategy']}"]
    return "\n".join(lines) + "\n"


def format_table2(r: dict[str, Any]) -> str:
    lines = [
        f"Table 2 ({r['settings']['strategy']}, {r['settings']['loss']}) at "
        f"{r['settings']['size']}³, {r['settings']['steps']} steps, seeds {r['settings']['seeds']}",
        "",
        "| F | parameters | SSIM-2D | MSE | ms | s/step | paper SSIM | paper MSE | paper ms |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for f, row in r["rows"].items():
        p = PAPER_TABLE2.get(int(f))
        ps = f"{p[0]:.3f} | {p[1]:.3f} | {p[2]}" if p else "— | — | —"
        lines.append(
            f"| {f} | {row['parameters']:,} | {_pm(row['ssim2d'], '.3f')} | {_pm(row['mse'], '.2e')} "
            f"| {row['ms']['mean']:.1f} | {row['seconds_per_step']['mean']:.3f} | {ps} |"
        )
    return "\n".join(lines) + "\n"


def format_table3(r: dict[str, Any]) -> str:
    s = r["summary"]
    lines = [
        f"Table 3 at {r['settings']['size']}³ on {r['items']} test items (DVAO: "
        f"{r['settings']['strategy']}, F = {r['settings']['filters']}, seeds "
        f"{r['settings']['seeds']}); ground truth {r['settings']['rays']} rays, median "
        f"{r['gt_seconds_median']:.3f} s",
        "",
        "| method | SSIM-2D | SSIM-3D | MSE | median ms | paper SSIM | paper MSE | paper ms |",
        "|---|---|---|---|---|---|---|---|",
    ]
    d = s["dvao"]
    p = PAPER_TABLE3["dvao"]
    lines.append(
        f"| DVAO | {_pm(d['ssim2d'], '.3f')} | {_pm(d['ssim3d'], '.3f')} | {_pm(d['mse'], '.2e')} | "
        f"{d['ms_median']['mean']:.1f} | {p[0]} | {p[1]:g} | {p[2]} |"
    )
    for m in [k for k in s if k.startswith(("lao-", "mc-"))]:
        p = PAPER_TABLE3.get(m)
        ps = f"{p[0]} | {p[1]:g} | {p[2]}" if p else "— | — | —"
        name = f"LAO-{m[4:]} (spread)" if m.startswith("lao") else f"MC-{m[3:]} (boundary LAO)"
        lines.append(
            f"| {name} | {s[m]['ssim2d']:.3f} | {s[m]['ssim3d']:.3f} | {s[m]['mse']:.2e} | "
            f"{s[m]['ms_median']:.1f} | {ps} |"
        )
    if "constant" in s:  # absent from results written before the floor row existed
        c = s["constant"]
        lines.append(
            f"| constant {r['constant_ao']:.3f} (training mean; floor) | {c['ssim2d']:.3f} | "
            f"{c['ssim3d']:.3f} | {c['mse']:.2e} | — | — | — | — |"
        )
    return "\n".join(lines) + "\n"


def format_generalization(r: dict[str, Any]) -> str:
    m = r["models"]
    lines = [
        f"Sect. 4.4 ({r['settings']['strategy']}, {r['settings']['loss']}, "
        f"{r['settings']['size']}³, F = {r['settings']['filters']}, {r['settings']['steps']} steps, "
        f"seeds {r['settings']['seeds']}); CT volumes with items: {', '.join(r['ct_training_volumes'])}"
        + (
            f" (no usable random TF: {', '.join(r['ct_volumes_without_items'])})"
            if r.get("ct_volumes_without_items")
            else ""
        ),
        "",
        "| test volume | modality | CT-only SSIM-2D | CT-only MSE | all-data SSIM-2D | all-data MSE |",
        "|---|---|---|---|---|---|",
    ]
    for name, ct in m["ct"]["per_volume"].items():
        al = m["all"]["per_volume"][name]
        lines.append(
            f"| {name} | {ct['modality']} | {_pm(ct['ssim2d'], '.3f')} | {_pm(ct['mse'], '.2e')} | "
            f"{_pm(al['ssim2d'], '.3f')} | {_pm(al['mse'], '.2e')} |"
        )
    lines.append(
        f"| own validation split (held-out training volume) | CT / all | "
        f"{_pm(m['ct']['own_validation_ssim2d'], '.3f')} | {_pm(m['ct']['own_validation_mse'], '.2e')} | "
        f"{_pm(m['all']['own_validation_ssim2d'], '.3f')} | {_pm(m['all']['own_validation_mse'], '.2e')} |"
    )
    return "\n".join(lines) + "\n"


# --- files -----------------------------------------------------------------------------------------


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


__all__ = [
    "PAPER_TABLE1",
    "PAPER_TABLE2",
    "PAPER_TABLE3",
    "TRAIN_VOLUMES",
    "Cell",
    "Study",
    "VolumeSpec",
    "generalization",
    "kendall_tau",
    "prepare_data",
    "rank_agreement",
    "run_cell",
    "score_model",
    "table1",
    "table2",
    "table3",
]
