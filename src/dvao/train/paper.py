"""Training the paper's network (paper Sect. 3.5): RAdam + Lookahead, batch size 1, mixed
precision, ReduceLROnPlateau and early stopping on the validation loss (as in the authors' code),
in the one training loop (:func:`dvao.train.loop.fit`).

Everything random is a function of the seeds and the step: weights from ``seed``; the order of
items in epoch ``e`` from ``DistributedSampler(seed, epoch=e)`` (also with one process);
augmentation from ``(seed, epoch, index)``. A run resumed from a checkpoint therefore continues
bit for bit as if it had never stopped (same threads, same machine), in the precision that
``auto`` picks (:mod:`dvao.nn.precision`). bf16 asked for by name on a CPU without AMX is the
exception: oneDNN's bf16 kernels there do not repeat bit for bit, so such a run warns once and a
resume continues within bf16's tolerance. The run records its concrete precision
(``precision_resolved`` in ``config.json``); a resume must resolve to the same one.

Data-parallel training: start with ``torchrun --nproc-per-node P -m dvao.cli train ...``
(gloo on CPU, NCCL on CUDA); each process takes every P-th item of an epoch, gradients are averaged
by ``DistributedDataParallel``, validation items are shared out and the metrics summed; only rank 0
writes files.
"""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from dvao._version import __version__
from dvao.atomic import atomic_write_text
from dvao.data.dataset import AODataset, collate, open_split
from dvao.errors import DvaoError
from dvao.models import CONFIG_FILE
from dvao.models.folder import save_model_dir
from dvao.nn.precision import autocast, reproducibility_warning, resolve_precision
from dvao.train.checkpoint import check_resume_precision, has_checkpoint
from dvao.train.config import TrainConfig
from dvao.train.loop import Progress, Task, fit
from dvao.train.optim import ranger

RESUME_MAY_CHANGE = ("steps", "epochs", "max_minutes", "threads", "checkpoint_every")


@dataclass
class Dist:
    """Process-group facts (one process: rank 0 of 1)."""

    rank: int = 0
    world: int = 1
    local_rank: int = 0

    @property
    def main(self) -> bool:
        return self.rank == 0


def init_distributed(device: str) -> Dist:
    """Join the process group that ``torchrun`` describes in the environment, if any."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return Dist()
    import torch.distributed as td

    if not td.is_initialized():
        td.init_process_group(backend="nccl" if device == "cuda" else "gloo")
    return Dist(td.get_rank(), td.get_world_size(), int(os.environ.get("LOCAL_RANK", "0")))


def _all_sum(values: list[float], dist: Dist, device) -> list[float]:
    if dist.world == 1:
        return values
    import torch.distributed as td

    t = torch.tensor(values, dtype=torch.float64, device=device)
    td.all_reduce(t)
    return t.tolist()


def model_inputs(model, batch: dict[str, Any], device) -> dict[str, torch.Tensor]:
    return {k: batch[k].to(device, non_blocking=True) for k in model.inputs}


@torch.no_grad()
def validate(
    model, dataset: AODataset, loss_fn, device, precision: str, dist: Dist
) -> dict[str, float]:
    """Mean loss, SSIM-2D, SSIM-3D and MSE over ``dataset`` (shared out over processes), in
    ``precision`` (a concrete one, :func:`dvao.nn.precision.resolve_precision`)."""
    from dvao.metrics import mse, ssim2d, ssim3d

    was_training = model.training
    model.eval()
    sums = [0.0, 0.0, 0.0, 0.0, 0.0]
    for i in range(dist.rank, len(dataset), dist.world):
        batch = collate([dataset[i]])
        with autocast(device, precision):
            pred = model(**model_inputs(model, batch, device))
        pred, target = pred.float(), batch["ao"].to(device)
        sums[0] += float(loss_fn(pred, target))
        sums[1] += float(ssim2d(pred, target))
        sums[2] += float(ssim3d(pred, target))
        sums[3] += float(mse(pred, target))
        sums[4] += 1
    sums = _all_sum(sums, dist, device)
    model.train(was_training)
    n = max(sums[4], 1)
    return {
        "loss": sums[0] / n,
        "ssim2d": sums[1] / n,
        "ssim3d": sums[2] / n,
        "mse": sums[3] / n,
        "items": int(sums[4]),
    }


def _check_resume_config(run: Path, doc: dict[str, Any]) -> None:
    try:
        old = json.loads((run / CONFIG_FILE).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DvaoError(f"{run}: --resume, but the run has no {CONFIG_FILE}") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DvaoError(f"{run / CONFIG_FILE}: not a readable run config ({exc})") from None
    if not isinstance(old, dict) or not isinstance(old.get("train", {}), dict):
        raise DvaoError(f"{run / CONFIG_FILE}: not a run config (expected a JSON object)")
    if old.get("model") != doc["model"]:
        raise DvaoError(
            f"{run}: --resume with another model config than the run's ({old.get('model')})"
        )
    try:  # a run written with the former "amp" key reads as its precision
        old_train = TrainConfig.from_dict(old.get("train", {})).to_dict()
    except (DvaoError, TypeError):
        old_train = old.get("train", {})
    a = {k: v for k, v in old_train.items() if k not in RESUME_MAY_CHANGE}
    b = {k: v for k, v in doc["train"].items() if k not in RESUME_MAY_CHANGE}
    if a != b:
        diff = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
        hint = f" (the run's precision is {a.get('precision')})" if "precision" in diff else ""
        raise DvaoError(
            f"{run}: --resume with other training settings ({', '.join(diff)}){hint}; "
            f"only {', '.join(RESUME_MAY_CHANGE)} may change"
        )
    if old.get("precision_resolved") is not None:
        check_resume_precision(
            run, old["precision_resolved"], doc["train"]["precision"], doc["precision_resolved"]
        )
    if old.get("manifest_hash") != doc["manifest_hash"]:
        raise DvaoError(
            f"{run}: the dataset changed since this run started (manifest hash differs)"
        )


def _open_device(config: TrainConfig) -> tuple[Dist, torch.device, str]:
    """The process group, this process's device and the concrete precision there."""
    from dvao.infer import resolve_device

    resolve_device(config.device)
    precision = resolve_precision(config.precision, config.device)  # refuses fp16 on the CPU
    dist = init_distributed(config.device)
    device = torch.device(f"cuda:{dist.local_rank}" if config.device == "cuda" else "cpu")
    if config.device == "cuda":
        torch.cuda.set_device(device)
    if config.threads:
        torch.set_num_threads(config.threads)
    return dist, device, precision


def _open_data(config: TrainConfig, model_config, dist: Dist):
    """The dataset's manifest and split, refused when they cannot train this model."""
    from dvao.data.pinned import check_training_sources

    manifest, split = open_split(config.data, config.split_seed, config.val_fraction)
    check_training_sources((it["name"], it["source_sha256"]) for it in manifest["items"])
    sizes = {it["size"] for it in manifest["items"]}
    if sizes != {model_config.size}:
        raise DvaoError(
            f"dataset items are {sorted(sizes)}³ but the model expects {model_config.size}³"
        )
    if not split.val:
        raise DvaoError(
            "the dataset needs items from at least 2 volumes to hold one out for validation"
        )
    if len(split.train) < config.batch_size * dist.world:
        raise DvaoError(
            f"{len(split.train)} training items are too few for batch {config.batch_size} "
            f"× {dist.world} process(es)"
        )
    return manifest, split


def _write_run_config(out: Path, doc: dict[str, Any], resume: bool, dist: Dist) -> None:
    if resume and has_checkpoint(out):
        _check_resume_config(out, doc)
    elif out.exists() and has_checkpoint(out):
        raise DvaoError(
            f"{out} already holds a run; pass --resume to continue it or pick another --out"
        )
    if dist.main:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / CONFIG_FILE, json.dumps(doc, indent=2) + "\n")


def _init_weights(model_config, init: str) -> dict[str, torch.Tensor]:
    """The weights of the exported model ``init``, refused unless its architecture is the run's."""
    from dvao.models import PAPER, require_kind
    from dvao.models.folder import load_model

    path = require_kind(init, PAPER, "dvao train --init (the paper's network)")
    start, start_config, _ = load_model(path)
    if start_config != model_config:
        raise DvaoError(
            f"{init}: its architecture {start_config.to_dict()} differs from the run's "
            f"{model_config.to_dict()}"
        )
    return start.state_dict()


def set_head_bias_to_mean(model, items) -> None:
    """Set ``model``'s head bias to the logit of the mean AO of ``items`` (each item weighs the
    same, as in the loss) instead of PyTorch's random draw."""
    mean = sum(float(items[i]["ao"].double().mean()) for i in range(len(items))) / len(items)
    mean = min(max(mean, 1e-4), 1 - 1e-4)  # a constant-AO split keeps a finite logit
    with torch.no_grad():
        model.head.bias.fill_(math.log(mean / (1 - mean)))


def _run_doc(
    model_config, config: TrainConfig, precision: str, manifest, split, dist: Dist
) -> dict[str, Any]:
    """The run config, ``config.json``: what a resume must match (``precision_resolved``: the
    arithmetic ``config.precision`` became on this machine)."""
    return {
        "format": "dvao-run",
        "model": model_config.to_dict(),
        "train": config.to_dict(),
        "precision_resolved": precision,
        "manifest_hash": manifest["hash"],
        "build": manifest.get("build"),
        "split": split.to_dict(),
        "world_size": dist.world,
        "dvao_version": __version__,
        "torch_version": torch.__version__,
    }


class PaperTask(Task):
    """The paper's network in :func:`dvao.train.loop.fit`: epochs of whole items in the
    sampler's order, validation loss (lower is better), the plateau scheduler, early stopping."""

    def __init__(self, model_config, config: TrainConfig, doc, split, dist, device, loss_fn):
        from torch.optim.lr_scheduler import ReduceLROnPlateau
        from torch.utils.data import DistributedSampler

        from dvao.nn import build_model

        self.model_config, self.config, self.doc = model_config, config, doc
        self.dist, self.device, self.loss_fn = dist, device, loss_fn
        self.precision = doc["precision_resolved"]
        self.main = dist.main
        torch.manual_seed(config.seed)
        self.model = build_model(model_config).to(device)
        self.optimizer = ranger(
            self.model.parameters(),
            lr=config.lr,
            k=config.lookahead_k,
            alpha=config.lookahead_alpha,
        )
        self.scheduler = ReduceLROnPlateau(
            self.optimizer.inner,
            mode="min",
            factor=config.plateau_factor,
            patience=config.plateau_patience,
        )
        self.scaler = torch.amp.GradScaler("cuda") if self.precision == "fp16" else None
        self.train_set = AODataset(
            config.data, split.train, augment_seed=config.seed if config.augment else None
        )
        val_names = split.val[: config.val_items] if config.val_items else split.val
        self.val_set = AODataset(config.data, val_names)
        self.sampler = DistributedSampler(
            self.train_set,
            num_replicas=dist.world,
            rank=dist.rank,
            shuffle=True,
            seed=config.seed,
            drop_last=True,
        )
        self.steps_per_epoch = len(self.sampler) // config.batch_size
        self.epoch = 0
        self.pos = 0
        """Steps done in ``epoch``."""
        self.bad = 0
        """Validations in a row without improvement (early stopping)."""
        self.net = self.model
        """``model``, or its ``DistributedDataParallel`` wrapper (:meth:`wrap`)."""

    def wrap(self) -> None:
        """Wrap the model for data-parallel training (several processes)."""
        if self.dist.world > 1:
            from torch.nn.parallel import DistributedDataParallel

            ids = [self.device.index] if self.device.type == "cuda" else None
            self.net = DistributedDataParallel(self.model, device_ids=ids)

    def batches(self) -> Iterator[dict[str, Any]]:
        while True:
            if self.pos >= self.steps_per_epoch:
                self.epoch += 1
                self.pos = 0
            self.sampler.set_epoch(self.epoch)
            self.train_set.set_epoch(self.epoch)
            order = list(self.sampler)
            while self.pos < self.steps_per_epoch:
                b = self.pos * self.config.batch_size
                idx = order[b : b + self.config.batch_size]
                yield collate([self.train_set[i] for i in idx])

    def step(self, batch: dict[str, Any], step: int) -> float:
        """One optimisation step; returns the training loss averaged over processes."""
        device = self.device
        self.optimizer.zero_grad(set_to_none=True)
        with autocast(device, self.precision):
            pred = self.net(**model_inputs(self.model, batch, device))
        loss = self.loss_fn(pred.float(), batch["ao"].to(device))
        if not torch.isfinite(loss):
            raise DvaoError(
                f"training loss became {float(loss)} at step {step} ({self.precision}); "
                "lower --lr or use --precision float32"
            )
        if self.scaler is not None:
            self.scaler.scale(loss).backward()
            self.scaler.step(self.optimizer.inner)
            self.scaler.update()
            self.optimizer.after_inner_step()
        else:
            loss.backward()
            self.optimizer.step()
        self.pos += 1
        return _all_sum([float(loss.detach())], self.dist, device)[0] / self.dist.world

    def record(self) -> dict[str, Any]:
        return {"epoch": self.epoch}

    def evaluate(self) -> dict[str, float]:
        return validate(
            self.model, self.val_set, self.loss_fn, self.device, self.precision, self.dist
        )

    def improved(self, scores: dict[str, float], best: dict[str, Any]) -> bool:
        return scores["loss"] < best["loss"]

    def after_evaluation(self, progress: Progress, scores, improved: bool) -> str | None:
        self.scheduler.step(scores["loss"])
        self.bad = 0 if improved else self.bad + 1
        return "early-stop" if self.bad >= self.config.early_stop_patience else None

    def best_meta(self, step: int, scores: dict[str, float]) -> dict[str, Any]:
        return {"step": step, "validation": scores, "run": self.doc}

    def save_model(self, folder: Path, meta: dict[str, Any] | None = None) -> None:
        save_model_dir(folder, self.model, self.model_config, meta=meta)

    def anyone(self, flag: bool) -> bool:
        return bool(_all_sum([float(flag)], self.dist, self.device)[0])

    def state_dict(self) -> dict[str, Any]:
        return {
            "epoch": self.epoch,
            "pos": self.pos,
            "bad": self.bad,
            "scheduler": self.scheduler.state_dict(),
            "scaler": self.scaler.state_dict() if self.scaler is not None else None,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.epoch = state.get("epoch", 0)
        self.pos = state.get("pos", 0)
        self.bad = state.get("bad", 0)
        self.scheduler.load_state_dict(state["scheduler"])
        if self.scaler is not None and state.get("scaler"):
            self.scaler.load_state_dict(state["scaler"])


def train(
    model_config,
    config: TrainConfig,
    out: str | Path,
    *,
    resume: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """Train a model on ``config.data``, writing the run folder ``out``; returns a summary."""
    from dvao.metrics import loss_by_name
    from dvao.nn import count_parameters

    out = Path(out)
    dist, device, precision = _open_device(config)
    loss_fn = loss_by_name(config.loss)
    manifest, split = _open_data(config, model_config, dist)
    doc = _run_doc(model_config, config, precision, manifest, split, dist)
    # Checked before anything is written; a resumed run continues its own weights instead.
    fresh = not (resume and has_checkpoint(out))
    init_weights = None
    if config.init is not None and fresh:
        init_weights = _init_weights(model_config, config.init)
    _write_run_config(out, doc, resume, dist)
    warning = reproducibility_warning(precision, device)
    if warning and dist.main:
        print(warning, file=sys.stderr, flush=True)
    task = PaperTask(model_config, config, doc, split, dist, device, loss_fn)
    if init_weights is not None:
        task.model.load_state_dict(init_weights)
    if config.head_bias == "mean" and fresh:
        set_head_bias_to_mean(task.model, task.train_set)
    task.wrap()
    total = config.steps or task.steps_per_epoch * config.epochs
    p, stop = fit(
        task,
        out,
        total=total,
        eval_every=config.val_every or task.steps_per_epoch,
        checkpoint_every=config.checkpoint_every,
        max_minutes=config.max_minutes,
        resume=resume,
        progress=progress,
    )
    if stop == "steps":
        stop = "steps" if config.steps else "epochs"
    summary = {
        "out": str(out),
        "steps": p.step,
        "epochs": task.epoch + task.pos / max(task.steps_per_epoch, 1),
        "stopped": stop,
        "best": p.best,
        "seconds": p.seconds,
        "parameters": count_parameters(task.model),
        "train_items": len(split.train),
        "val_items": len(task.val_set),
        "world_size": dist.world,
        "precision": precision,
    }
    if dist.world > 1:
        import torch.distributed as td

        td.barrier()
    return summary
