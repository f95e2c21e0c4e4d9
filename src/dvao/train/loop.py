"""The training loop (paper Sect. 3.5): RAdam + Lookahead, batch size 1, mixed precision,
ReduceLROnPlateau and early stopping on the validation loss (as in the authors' code).

One explicit loop, step by step. Everything random is a function of the seeds and the step: weights
from ``seed``; the order of items in epoch ``e`` from ``DistributedSampler(seed, epoch=e)`` (also
with one process); augmentation from ``(seed, epoch, index)``. A run resumed from a checkpoint
therefore continues bit for bit as if it had never stopped (same threads, same machine).

Data-parallel training: start with ``torchrun --nproc-per-node P -m dvao.cli train ...``
(gloo on CPU, NCCL on CUDA); each process takes every P-th item of an epoch, gradients are averaged
by ``DistributedDataParallel``, validation items are shared out and the metrics summed; only rank 0
writes files.
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from dvao._version import __version__
from dvao.atomic import atomic_write_text
from dvao.data.dataset import AODataset, collate, open_split
from dvao.errors import DvaoError
from dvao.train.checkpoint import (
    CONFIG_FILE,
    has_checkpoint,
    load_checkpoint,
    save_checkpoint,
    save_model_dir,
)
from dvao.train.config import TrainConfig
from dvao.train.optim import ranger

LOG_FILE = "log.jsonl"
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


def _autocast(device: torch.device, amp: str):
    if amp == "off":
        return torch.autocast(device.type, enabled=False)
    dtype = torch.bfloat16 if amp == "bf16" else torch.float16
    return torch.autocast(device.type, dtype=dtype)


def model_inputs(model, batch: dict[str, Any], device) -> dict[str, torch.Tensor]:
    return {k: batch[k].to(device, non_blocking=True) for k in model.inputs}


@torch.no_grad()
def validate(model, dataset: AODataset, loss_fn, device, amp: str, dist: Dist) -> dict[str, float]:
    """Mean loss, SSIM-2D, SSIM-3D and MSE over ``dataset`` (shared out over processes)."""
    from dvao.metrics import mse, ssim2d, ssim3d

    was_training = model.training
    model.eval()
    sums = [0.0, 0.0, 0.0, 0.0, 0.0]
    for i in range(dist.rank, len(dataset), dist.world):
        batch = collate([dataset[i]])
        with _autocast(device, amp):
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
        old = json.loads((run / CONFIG_FILE).read_text())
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
    a = {k: v for k, v in old.get("train", {}).items() if k not in RESUME_MAY_CHANGE}
    b = {k: v for k, v in doc["train"].items() if k not in RESUME_MAY_CHANGE}
    if a != b:
        diff = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
        raise DvaoError(
            f"{run}: --resume with other training settings ({', '.join(diff)}); "
            f"only {', '.join(RESUME_MAY_CHANGE)} may change"
        )
    if old.get("manifest_hash") != doc["manifest_hash"]:
        raise DvaoError(
            f"{run}: the dataset changed since this run started (manifest hash differs)"
        )


def _truncate_log(path: Path, step: int) -> None:
    """Drop log lines written after the checkpoint we resume from."""
    if not path.exists():
        return
    keep = []
    for line in path.read_text().splitlines():
        try:
            if json.loads(line).get("step", 0) <= step:
                keep.append(line)
        except json.JSONDecodeError:
            break  # a torn last line of a killed run
    atomic_write_text(path, "".join(line + "\n" for line in keep))


def train(
    model_config,
    config: TrainConfig,
    out: str | Path,
    *,
    resume: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """Train a model on ``config.data``, writing the run folder ``out``; returns a summary."""
    from torch.optim.lr_scheduler import ReduceLROnPlateau
    from torch.utils.data import DistributedSampler

    from dvao.infer import resolve_device
    from dvao.metrics import loss_by_name
    from dvao.nn import build_model, count_parameters

    out = Path(out)
    resolve_device(config.device)
    if config.amp == "fp16" and config.device != "cuda":
        raise DvaoError("amp fp16 needs CUDA; use bf16 (or off) on the CPU")
    dist = init_distributed(config.device)
    device = torch.device(f"cuda:{dist.local_rank}" if config.device == "cuda" else "cpu")
    if config.device == "cuda":
        torch.cuda.set_device(device)
    if config.threads:
        torch.set_num_threads(config.threads)
    loss_fn = loss_by_name(config.loss)

    manifest, split = open_split(config.data, config.split_seed, config.val_fraction)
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

    doc = {
        "format": "dvao-run",
        "model": model_config.to_dict(),
        "train": config.to_dict(),
        "manifest_hash": manifest["hash"],
        "build": manifest.get("build"),
        "split": split.to_dict(),
        "world_size": dist.world,
        "dvao_version": __version__,
        "torch_version": torch.__version__,
    }
    if resume and has_checkpoint(out):
        _check_resume_config(out, doc)
    elif out.exists() and has_checkpoint(out):
        raise DvaoError(
            f"{out} already holds a run; pass --resume to continue it or pick another --out"
        )
    if dist.main:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / CONFIG_FILE, json.dumps(doc, indent=2) + "\n")

    torch.manual_seed(config.seed)
    model = build_model(model_config).to(device)
    optimizer = ranger(
        model.parameters(), lr=config.lr, k=config.lookahead_k, alpha=config.lookahead_alpha
    )
    scheduler = ReduceLROnPlateau(
        optimizer.inner, mode="min", factor=config.plateau_factor, patience=config.plateau_patience
    )
    scaler = torch.amp.GradScaler("cuda") if config.amp == "fp16" else None

    train_set = AODataset(
        config.data, split.train, augment_seed=config.seed if config.augment else None
    )
    val_names = split.val[: config.val_items] if config.val_items else split.val
    val_set = AODataset(config.data, val_names)
    sampler = DistributedSampler(
        train_set,
        num_replicas=dist.world,
        rank=dist.rank,
        shuffle=True,
        seed=config.seed,
        drop_last=True,
    )
    steps_per_epoch = len(sampler) // config.batch_size
    val_every = config.val_every or steps_per_epoch
    total = config.steps or steps_per_epoch * config.epochs

    loop: dict[str, Any] = {
        "epoch": 0,
        "pos": 0,
        "best": None,
        "bad": 0,
        "stopped": None,
        "seconds": 0.0,
    }
    step = 0
    resumed = False
    if resume and has_checkpoint(out):
        resumed = True
        restored = load_checkpoint(out, model, optimizer)
        step = restored.pop("step")
        scheduler.load_state_dict(restored.pop("scheduler"))
        if scaler is not None and restored.get("scaler"):
            scaler.load_state_dict(restored.pop("scaler"))
        loop.update({k: v for k, v in restored.items() if k in loop})
        if dist.main:
            _truncate_log(out / LOG_FILE, step)
        if loop["stopped"] == "early-stop":
            return {"steps": step, "stopped": "early-stop", "best": loop["best"], "out": str(out)}

    net = model
    if dist.world > 1:
        from torch.nn.parallel import DistributedDataParallel

        net = DistributedDataParallel(
            model, device_ids=[device.index] if device.type == "cuda" else None
        )
    # A fresh run starts its log afresh: lines of a run killed before its first checkpoint are
    # not continued (a resumed run's log was cut back to its checkpoint above).
    log_mode = "a" if resumed else "w"
    log_file = open(out / LOG_FILE, log_mode) if dist.main else None

    def log(entry: dict[str, Any]) -> None:
        if log_file is not None:
            log_file.write(json.dumps(entry) + "\n")
            log_file.flush()

    def checkpoint() -> None:
        if dist.main:
            state = {
                **loop,
                "scheduler": scheduler.state_dict(),
                "scaler": scaler.state_dict() if scaler is not None else None,
            }
            save_checkpoint(out, step, model, model_config, optimizer, state)

    def run_validation() -> bool:
        """Validate, step the scheduler, keep the best weights; True when early stopping triggers."""
        metrics = validate(model, val_set, loss_fn, device, config.amp, dist)
        scheduler.step(metrics["loss"])
        improved = loop["best"] is None or metrics["loss"] < loop["best"]["loss"]
        if improved:
            loop["best"] = {**metrics, "step": step, "epoch": loop["epoch"]}
            loop["bad"] = 0
            if dist.main:
                save_model_dir(
                    out / "best",
                    model,
                    model_config,
                    meta={"step": step, "validation": metrics, "run": doc},
                )
        else:
            loop["bad"] += 1
        log(
            {
                "step": step,
                "epoch": loop["epoch"],
                "val": metrics,
                "lr": optimizer.param_groups[0]["lr"],
                "seconds": loop["seconds"],
            }
        )
        return loop["bad"] >= config.early_stop_patience

    from tqdm import tqdm

    bar = tqdm(
        total=total,
        initial=step,
        disable=not (progress and dist.main),
        desc="train",
        unit="step",
        file=sys.stderr,
        dynamic_ncols=True,
    )
    t_start = time.perf_counter() - loop["seconds"]
    stop_reason = None
    model.train()
    while step < total and stop_reason is None:
        if loop["pos"] >= steps_per_epoch:
            loop["epoch"] += 1
            loop["pos"] = 0
        sampler.set_epoch(loop["epoch"])
        train_set.set_epoch(loop["epoch"])
        order = list(sampler)
        while loop["pos"] < steps_per_epoch and step < total:
            b = loop["pos"] * config.batch_size
            batch = collate([train_set[i] for i in order[b : b + config.batch_size]])
            optimizer.zero_grad(set_to_none=True)
            with _autocast(device, config.amp):
                pred = net(**model_inputs(model, batch, device))
            loss = loss_fn(pred.float(), batch["ao"].to(device))
            if not torch.isfinite(loss):
                raise DvaoError(
                    f"training loss became {float(loss)} at step {step}; lower --lr or use --amp off"
                )
            if scaler is not None:
                scaler.scale(loss).backward()
                scaler.step(optimizer.inner)
                scaler.update()
                optimizer.after_inner_step()
            else:
                loss.backward()
                optimizer.step()
            step += 1
            loop["pos"] += 1
            loop["seconds"] = time.perf_counter() - t_start
            train_loss = _all_sum([float(loss.detach())], dist, device)[0] / dist.world
            log(
                {
                    "step": step,
                    "epoch": loop["epoch"],
                    "loss": train_loss,
                    "seconds": loop["seconds"],
                }
            )
            bar.update(1)
            bar.set_postfix(loss=f"{train_loss:.4f}", lr=f"{optimizer.param_groups[0]['lr']:.1e}")
            over_time = config.max_minutes is not None and loop["seconds"] > 60 * config.max_minutes
            over_time = bool(_all_sum([float(over_time)], dist, device)[0])
            if step % val_every == 0:
                if run_validation():
                    stop_reason = loop["stopped"] = "early-stop"
                checkpoint()
            elif over_time:
                run_validation()
                checkpoint()
            elif step % config.checkpoint_every == 0 or step == total:
                checkpoint()
            if over_time and stop_reason is None:
                stop_reason = loop["stopped"] = "time-budget"
            if stop_reason:
                break
    bar.close()
    if step >= total and stop_reason is None:
        stop_reason = "steps" if config.steps else "epochs"
    if loop["best"] is None:  # never validated: do it once so the run has a best model
        run_validation()
        checkpoint()
    if log_file is not None:
        log_file.close()
    summary = {
        "out": str(out),
        "steps": step,
        "epochs": loop["epoch"] + loop["pos"] / max(steps_per_epoch, 1),
        "stopped": stop_reason,
        "best": loop["best"],
        "seconds": loop["seconds"],
        "parameters": count_parameters(model),
        "train_items": len(split.train),
        "val_items": len(val_set),
        "world_size": dist.world,
    }
    if dist.world > 1:
        import torch.distributed as td

        td.barrier()
    return summary
