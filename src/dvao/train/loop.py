"""The training loop (paper Sect. 3.5): RAdam + Lookahead, batch size 1, mixed precision,
ReduceLROnPlateau and early stopping on the validation loss (as in the authors' code).

One explicit loop, step by step. Everything random is a function of the seeds and the step: weights
from ``seed``; the order of items in epoch ``e`` from ``DistributedSampler(seed, epoch=e)`` (also
with one process); augmentation from ``(seed, epoch, index)``. A run resumed from a checkpoint
therefore continues bit for bit as if it had never stopped (same threads, same machine), in the
precision that ``auto`` picks (:mod:`dvao.nn.precision`). bf16 asked for by name on a CPU without
AMX is the exception: oneDNN's bf16 kernels there do not repeat bit for bit, so such a run warns
once and a resume continues within bf16's tolerance. The run records its concrete precision
(``precision_resolved`` in ``config.json``); a resume must resolve to the same one.

Data-parallel training: start with ``torchrun --nproc-per-node P -m dvao.cli train ...``
(gloo on CPU, NCCL on CUDA); each process takes every P-th item of an epoch, gradients are averaged
by ``DistributedDataParallel``, validation items are shared out and the metrics summed; only rank 0
writes files.

Structure: a :class:`Run` holds the handles (model, optimiser, scheduler, data, log) and the step;
its :class:`LoopState` holds the counters a checkpoint saves. :func:`train_step` is one optimisation
step, :func:`validate_and_checkpoint` what follows it; :func:`train` sets up and loops over them.
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import IO, Any

import torch

from dvao._version import __version__
from dvao.atomic import atomic_write_text
from dvao.data.dataset import AODataset, collate, open_split
from dvao.errors import DvaoError
from dvao.models import CONFIG_FILE
from dvao.models.folder import save_model_dir
from dvao.nn.precision import autocast, reproducibility_warning, resolve_precision
from dvao.train.checkpoint import has_checkpoint, load_checkpoint, save_checkpoint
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
    was = old.get("precision_resolved")
    if was is not None and was != doc["precision_resolved"]:
        raise DvaoError(
            f"{run}: the run trained in {was}, but precision {doc['train']['precision']} is "
            f"{doc['precision_resolved']} here; resume it with --precision {was}"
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
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            if json.loads(line).get("step", 0) <= step:
                keep.append(line)
        except json.JSONDecodeError:
            break  # a torn last line of a killed run
    atomic_write_text(path, "".join(line + "\n" for line in keep))


@dataclass
class LoopState:
    """The loop's counters: saved as JSON with every checkpoint (``state.json``'s ``"loop"``)."""

    epoch: int = 0
    pos: int = 0
    """Steps done in ``epoch``."""
    best: dict[str, Any] | None = None
    """Validation metrics (with step and epoch) of the best weights so far."""
    bad: int = 0
    """Validations in a row without improvement (early stopping)."""
    stopped: str | None = None
    seconds: float = 0.0
    """Training time so far, over all sessions of the run."""

    def to_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def restore(self, saved: dict[str, Any]) -> None:
        """Take the counters a checkpoint holds (those it lacks keep their defaults)."""
        for f in fields(self):
            if f.name in saved:
                setattr(self, f.name, saved[f.name])


@dataclass
class Run:
    """One training run in progress: what a step needs, and the state the steps advance."""

    out: Path
    config: TrainConfig
    model_config: Any
    doc: dict[str, Any]
    """The run config (``config.json``), also kept with the best weights."""
    precision: str
    """The concrete arithmetic of every step and validation (``config.precision`` resolved)."""
    dist: Dist
    device: torch.device
    model: torch.nn.Module
    optimizer: Any
    scheduler: Any
    scaler: Any
    loss_fn: Any
    train_set: AODataset
    val_set: AODataset
    sampler: Any
    steps_per_epoch: int
    val_every: int
    total: int
    step: int = 0
    state: LoopState = field(default_factory=LoopState)
    net: torch.nn.Module | None = None
    """``model``, or its ``DistributedDataParallel`` wrapper."""
    log_file: IO[str] | None = None
    t_start: float = 0.0

    def log(self, entry: dict[str, Any]) -> None:
        if self.log_file is not None:
            self.log_file.write(json.dumps(entry) + "\n")
            self.log_file.flush()

    def checkpoint(self) -> None:
        if self.dist.main:
            state = {
                **self.state.to_dict(),
                "scheduler": self.scheduler.state_dict(),
                "scaler": self.scaler.state_dict() if self.scaler is not None else None,
            }
            save_checkpoint(
                self.out, self.step, self.model, self.model_config, self.optimizer, state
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


def _build_run(
    out: Path, model_config, config: TrainConfig, doc, split, dist, device, loss_fn, init_weights
):
    """Model (seeded), optimiser, scheduler, datasets and sampler of a run at step 0."""
    from torch.optim.lr_scheduler import ReduceLROnPlateau
    from torch.utils.data import DistributedSampler

    from dvao.nn import build_model

    torch.manual_seed(config.seed)
    model = build_model(model_config).to(device)
    if init_weights is not None:
        model.load_state_dict(init_weights)
    optimizer = ranger(
        model.parameters(), lr=config.lr, k=config.lookahead_k, alpha=config.lookahead_alpha
    )
    scheduler = ReduceLROnPlateau(
        optimizer.inner, mode="min", factor=config.plateau_factor, patience=config.plateau_patience
    )
    train_set = AODataset(
        config.data, split.train, augment_seed=config.seed if config.augment else None
    )
    val_names = split.val[: config.val_items] if config.val_items else split.val
    sampler = DistributedSampler(
        train_set,
        num_replicas=dist.world,
        rank=dist.rank,
        shuffle=True,
        seed=config.seed,
        drop_last=True,
    )
    steps_per_epoch = len(sampler) // config.batch_size
    return Run(
        out=out,
        config=config,
        model_config=model_config,
        doc=doc,
        precision=doc["precision_resolved"],
        dist=dist,
        device=device,
        model=model,
        optimizer=optimizer,
        scheduler=scheduler,
        scaler=torch.amp.GradScaler("cuda") if doc["precision_resolved"] == "fp16" else None,
        loss_fn=loss_fn,
        train_set=train_set,
        val_set=AODataset(config.data, val_names),
        sampler=sampler,
        steps_per_epoch=steps_per_epoch,
        val_every=config.val_every or steps_per_epoch,
        total=config.steps or steps_per_epoch * config.epochs,
    )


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


def _restore(run: Run) -> None:
    """Continue from the run's last checkpoint: weights, optimiser, RNG, scheduler, counters."""
    restored = load_checkpoint(run.out, run.model, run.optimizer)
    run.step = restored.pop("step")
    run.scheduler.load_state_dict(restored.pop("scheduler"))
    if run.scaler is not None and restored.get("scaler"):
        run.scaler.load_state_dict(restored.pop("scaler"))
    run.state.restore(restored)
    if run.dist.main:
        _truncate_log(run.out / LOG_FILE, run.step)


def _start(run: Run, resumed: bool) -> None:
    """Wrap the model for data-parallel training and open the log."""
    run.net = run.model
    if run.dist.world > 1:
        from torch.nn.parallel import DistributedDataParallel

        run.net = DistributedDataParallel(
            run.model, device_ids=[run.device.index] if run.device.type == "cuda" else None
        )
    # A fresh run starts its log afresh: lines of a run killed before its first checkpoint are
    # not continued (a resumed run's log was cut back to its checkpoint in _restore).
    if run.dist.main:
        run.log_file = open(run.out / LOG_FILE, "a" if resumed else "w", encoding="utf-8")


def _batches(run: Run):
    """This process's batches, epoch after epoch, from the state's epoch and position on."""
    config, state = run.config, run.state
    while True:
        if state.pos >= run.steps_per_epoch:
            state.epoch += 1
            state.pos = 0
        run.sampler.set_epoch(state.epoch)
        run.train_set.set_epoch(state.epoch)
        order = list(run.sampler)
        while state.pos < run.steps_per_epoch:
            b = state.pos * config.batch_size
            yield collate([run.train_set[i] for i in order[b : b + config.batch_size]])


def train_step(run: Run, batch: dict[str, Any]) -> float:
    """One optimisation step on ``batch`` (logged); returns the training loss, averaged over
    processes."""
    device = run.device
    run.optimizer.zero_grad(set_to_none=True)
    with autocast(device, run.precision):
        pred = run.net(**model_inputs(run.model, batch, device))
    loss = run.loss_fn(pred.float(), batch["ao"].to(device))
    if not torch.isfinite(loss):
        raise DvaoError(
            f"training loss became {float(loss)} at step {run.step} ({run.precision}); "
            "lower --lr or use --precision float32"
        )
    if run.scaler is not None:
        run.scaler.scale(loss).backward()
        run.scaler.step(run.optimizer.inner)
        run.scaler.update()
        run.optimizer.after_inner_step()
    else:
        loss.backward()
        run.optimizer.step()
    run.step += 1
    run.state.pos += 1
    run.state.seconds = time.perf_counter() - run.t_start
    train_loss = _all_sum([float(loss.detach())], run.dist, device)[0] / run.dist.world
    run.log(
        {
            "step": run.step,
            "epoch": run.state.epoch,
            "loss": train_loss,
            "seconds": run.state.seconds,
        }
    )
    return train_loss


def _validate_step(run: Run) -> bool:
    """Validate, step the scheduler, keep the best weights; True when early stopping triggers."""
    state = run.state
    metrics = validate(run.model, run.val_set, run.loss_fn, run.device, run.precision, run.dist)
    run.scheduler.step(metrics["loss"])
    if state.best is None or metrics["loss"] < state.best["loss"]:
        state.best = {**metrics, "step": run.step, "epoch": state.epoch}
        state.bad = 0
        if run.dist.main:
            save_model_dir(
                run.out / "best",
                run.model,
                run.model_config,
                meta={"step": run.step, "validation": metrics, "run": run.doc},
            )
    else:
        state.bad += 1
    run.log(
        {
            "step": run.step,
            "epoch": state.epoch,
            "val": metrics,
            "lr": run.optimizer.param_groups[0]["lr"],
            "seconds": state.seconds,
        }
    )
    return state.bad >= run.config.early_stop_patience


def validate_and_checkpoint(run: Run) -> str | None:
    """After a step: validate and checkpoint as due (every ``val_every`` steps, and when the time
    budget is spent), checkpoint every ``checkpoint_every`` steps and at the last; returns why the
    run stops now ("early-stop", "time-budget"), or None."""
    config = run.config
    over_time = config.max_minutes is not None and run.state.seconds > 60 * config.max_minutes
    over_time = bool(_all_sum([float(over_time)], run.dist, run.device)[0])
    stop = None
    if run.step % run.val_every == 0:
        if _validate_step(run):
            stop = run.state.stopped = "early-stop"
        run.checkpoint()
    elif over_time:
        _validate_step(run)
        run.checkpoint()
    elif run.step % config.checkpoint_every == 0 or run.step == run.total:
        run.checkpoint()
    # set after the checkpoint: a run stopped for time continues when resumed
    if over_time and stop is None:
        stop = run.state.stopped = "time-budget"
    return stop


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


def _summary(run: Run, stop_reason: str | None, split) -> dict[str, Any]:
    from dvao.nn import count_parameters

    return {
        "out": str(run.out),
        "steps": run.step,
        "epochs": run.state.epoch + run.state.pos / max(run.steps_per_epoch, 1),
        "stopped": stop_reason,
        "best": run.state.best,
        "seconds": run.state.seconds,
        "parameters": count_parameters(run.model),
        "train_items": len(split.train),
        "val_items": len(run.val_set),
        "world_size": run.dist.world,
        "precision": run.precision,
    }


def train(
    model_config,
    config: TrainConfig,
    out: str | Path,
    *,
    resume: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """Train a model on ``config.data``, writing the run folder ``out``; returns a summary."""
    from tqdm import tqdm

    from dvao.metrics import loss_by_name

    out = Path(out)
    dist, device, precision = _open_device(config)
    loss_fn = loss_by_name(config.loss)
    manifest, split = _open_data(config, model_config, dist)
    doc = _run_doc(model_config, config, precision, manifest, split, dist)
    # Checked before anything is written; a resumed run continues its own weights instead.
    init_weights = None
    if config.init is not None and not (resume and has_checkpoint(out)):
        init_weights = _init_weights(model_config, config.init)
    _write_run_config(out, doc, resume, dist)
    warning = reproducibility_warning(precision, device)
    if warning and dist.main:
        print(warning, file=sys.stderr, flush=True)
    run = _build_run(out, model_config, config, doc, split, dist, device, loss_fn, init_weights)
    resumed = resume and has_checkpoint(out)
    if resumed:
        _restore(run)
        if run.state.stopped == "early-stop":
            return {
                "steps": run.step,
                "stopped": "early-stop",
                "best": run.state.best,
                "out": str(out),
            }
    _start(run, resumed)

    bar = tqdm(
        total=run.total,
        initial=run.step,
        disable=not (progress and dist.main),
        desc="train",
        unit="step",
        file=sys.stderr,
        dynamic_ncols=True,
    )
    run.t_start = time.perf_counter() - run.state.seconds
    stop_reason = None
    run.model.train()
    batches = _batches(run)
    while run.step < run.total and stop_reason is None:
        train_loss = train_step(run, next(batches))
        bar.update(1)
        bar.set_postfix(loss=f"{train_loss:.4f}", lr=f"{run.optimizer.param_groups[0]['lr']:.1e}")
        stop_reason = validate_and_checkpoint(run)
    bar.close()
    if run.step >= run.total and stop_reason is None:
        stop_reason = "steps" if config.steps else "epochs"
    if run.state.best is None:  # never validated: do it once so the run has a best model
        _validate_step(run)
        run.checkpoint()
    if run.log_file is not None:
        run.log_file.close()
    summary = _summary(run, stop_reason, split)
    if dist.world > 1:
        import torch.distributed as td

        td.barrier()
    return summary
