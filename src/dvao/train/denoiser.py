"""Training the AO denoiser (:mod:`dvao.nn.denoiser`) on items of :mod:`dvao.data.denoise`.

Random patches (``patch³``, biased to where something is visible) of whole-volume items, random
flips and axis permutations, on the CPU in ``precision`` (:mod:`dvao.nn.precision`: ``auto`` is
bf16 autocast with the channels-last layout where oneDNN has AMX, float32 elsewhere), Adam with a
cosine learning-rate decay over a fixed step budget, loss ``DSSIM-2D + w · MSE``. Every
``eval_every`` steps the model is scored on the tune items (whole volumes, never the validation
set) in the same precision; the best weights are kept.

Trained in the one training loop (:func:`dvao.train.loop.fit`), with its run folder and
checkpoint format (:mod:`dvao.train.checkpoint`): a checkpoint (a denoiser model folder, Adam's
moments, the RNG states and the scores so far) at every scoring; ``resume=True`` continues from it,
with the run's own settings (``RUN/settings.json``; only ``steps``, ``threads`` and ``eval_every``
may change), bit for bit in the precision ``auto`` picks (bf16 asked for on a CPU without AMX warns
that it continues within bf16's tolerance only). ``RUN/best/`` is a model folder
(:func:`dvao.models.save_denoiser`) that records ``precision_resolved``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dvao.atomic import atomic_write_text
from dvao.errors import DvaoError
from dvao.models.folder import LAST_FILE
from dvao.nn.denoiser import AODenoiser, DenoiserConfig, hint_key
from dvao.nn.precision import (
    DEFAULT_PRECISION,
    autocast,
    reproducibility_warning,
    resolve_precision,
)
from dvao.train.checkpoint import check_resume_precision, has_checkpoint
from dvao.train.loop import Progress, Task, fit


@dataclass
class DenoiserTraining:
    """Training settings (recorded in the run and the exported model)."""

    steps: int = 3000
    batch: int = 4
    patch: int = 48
    lr: float = 1e-3
    warmup: int = 100
    lr_final: float = 5e-5
    mse_weight: float = 10.0
    eval_every: int = 250
    seed: int = 0
    threads: int = 2
    augment: bool = False
    precision: str = DEFAULT_PRECISION
    """Arithmetic of training and tune scoring (:data:`dvao.nn.precision.PRECISIONS`; the CPU
    takes auto, float32 or bf16)."""
    model: dict[str, Any] = field(default_factory=lambda: DenoiserConfig().to_dict())

    def __post_init__(self) -> None:
        whole = {
            "steps": 1,
            "batch": 1,
            "patch": MIN_PATCH,
            "eval_every": 1,
            "seed": 0,
            "threads": 1,
            "warmup": 0,
        }
        for name, low in whole.items():
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                raise DvaoError(f"{name} must be a whole number ≥ {low}, got {v!r}")
        if self.patch > MAX_PATCH:
            raise DvaoError(f"patch must be at most {MAX_PATCH} voxels, got {self.patch}")
        for name in ("lr", "lr_final", "mse_weight"):  # 0 is allowed: a run that holds still
            v = getattr(self, name)
            if not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
                raise DvaoError(f"{name.replace('_', '-')} must be a finite number ≥ 0, got {v!r}")


MIN_PATCH = 16
"""Smallest training patch: the SSIM window (11) and the network's coarsest level need it."""
MAX_PATCH = 256

TRAIN_BYTES_PER_VOXEL = 600
"""Memory of one training step per patch voxel (activations, gradients; measured: batch 4 of
200³ patches grew to 18 GB)."""


def load_items(
    folder: str | Path, hint_rays: int, hint_step: float = 0.5, hint_coarsen: int = 1
) -> list[dict[str, Any]]:
    """Items of a folder as float16 arrays ``opacity``, ``hint``, ``ao`` (+ ``meta``)."""
    from dvao.data.denoise import read_item
    from dvao.data.item import item_files
    from dvao.data.pinned import check_training_sources

    files = item_files(folder)
    if not files:
        raise DvaoError(f"{folder}: no denoiser items (*.safetensors)")
    items = []
    for f in files:
        it = read_item(f)
        check_training_sources([(f.name, it["meta"].get("sha256", ""))])
        a = it["arrays"]
        key = hint_key(hint_rays, hint_step, hint_coarsen)
        if key not in a:
            raise DvaoError(f"{f}: no {key} (the item has {sorted(a)})")
        items.append(
            {
                "opacity": a["opacity"].astype(np.float16),
                "hint": a[key].astype(np.float16),
                "ao": a["ao"].astype(np.float16),
                "meta": it["meta"],
                "name": f.name,
            }
        )
    return items


def _patch(
    item: dict[str, Any], size: int, rng: np.random.Generator, augment: bool = False
) -> list[np.ndarray]:
    shape = item["ao"].shape
    # Centre on a voxel that is occluded or visible 90 % of the time, anywhere otherwise.
    if rng.random() < 0.9:
        mask = item.get("_interest")
        if mask is None:
            mask = np.flatnonzero((item["ao"] < 0.98) | (item["opacity"] > 0.02))
            item["_interest"] = mask
        if len(mask):
            c = np.unravel_index(mask[rng.integers(len(mask))], shape)
        else:
            c = tuple(rng.integers(0, n) for n in shape)
    else:
        c = tuple(rng.integers(0, n) for n in shape)
    sl = []
    for ci, n in zip(c, shape):
        s = min(size, n)
        lo = int(np.clip(ci - s // 2, 0, n - s))
        sl.append(slice(lo, lo + s))
    out = [np.asarray(item[k][tuple(sl)], np.float32) for k in ("opacity", "hint", "ao")]
    if any(o.shape != (size,) * 3 for o in out[:1]):  # small volume: pad (edge) to the patch size
        pads = [(0, size - n) for n in out[0].shape]
        out = [np.pad(o, pads, mode="edge") for o in out]
    if augment:
        # Flips and axis permutations also turn the hint's direction set, whose artefacts the
        # network learns to remove; at inference the set is fixed, so this is off by default.
        perm = rng.permutation(3)
        flips = tuple(i for i in range(3) if rng.random() < 0.5)
        out = [np.flip(np.transpose(o, perm), flips) for o in out]
    return [np.ascontiguousarray(o) for o in out]


def batch(
    items, size: int, n: int, rng: np.random.Generator, augment: bool = False
) -> list[torch.Tensor]:
    """``[opacity, hint, ao]``, each ``[n, 1, size, size, size]``; items weighted by voxel count."""
    w = np.array([it["ao"].size for it in items], float) ** 0.5
    idx = rng.choice(len(items), size=n, p=w / w.sum())
    parts = [_patch(items[i], size, rng, augment) for i in idx]
    return [torch.from_numpy(np.stack([p[j] for p in parts]))[:, None] for j in range(3)]


def loss_fn(
    pred: torch.Tensor, target: torch.Tensor, mse_weight: float, slices: int = 2
) -> torch.Tensor:
    """``DSSIM-2D + w · MSE``; SSIM-2D over every ``slices``-th z-slice (an unbiased estimate of
    the mean over all slices at a fraction of the cost: SSIM dominates a step's time)."""
    from dvao.metrics.ssim import mse, ssim2d

    s = slice(None, None, slices)
    return 1.0 - ssim2d(pred[:, :, s], target[:, :, s]) + mse_weight * mse(pred, target)


def evaluate(
    model: AODenoiser, items, threads: int | None = None, precision: str = DEFAULT_PRECISION
) -> dict[str, float]:
    """Mean SSIM-2D, SSIM-3D and MSE of the model (in ``precision``, whole volumes) and of the
    hint alone."""
    from dvao.metrics.evaluate import ao_metrics

    precision = resolve_precision(precision, "cpu")

    scores: dict[str, list[float]] = {}
    model.eval()
    for it in items:
        op = torch.from_numpy(it["opacity"].astype(np.float32))[None, None]
        hint = torch.from_numpy(it["hint"].astype(np.float32))[None, None]
        with torch.inference_mode(), autocast("cpu", precision):
            pred = model(op, hint).float()[0, 0].numpy()
        gt = it["ao"].astype(np.float32)
        for prefix, a in (("", pred), ("hint_", hint[0, 0].numpy())):
            for k, v in ao_metrics(a, gt).items():
                scores.setdefault(prefix + k, []).append(v)
    model.train()
    return {k: float(np.mean(v)) for k, v in scores.items()}


def _lr(settings: DenoiserTraining, step: int) -> float:
    """Linear warm-up over ``warmup`` steps, then a cosine decay to ``lr_final``."""
    if step < settings.warmup:
        return settings.lr * (step + 1) / settings.warmup
    t = min(1.0, (step - settings.warmup) / max(1, settings.steps - settings.warmup))
    return settings.lr_final + 0.5 * (settings.lr - settings.lr_final) * (1 + math.cos(math.pi * t))


RESUMABLE_CHANGES = ("steps", "threads", "eval_every")
"""Settings a resumed run may change: how far it goes, on how many threads, how often it scores."""


def check_resume_settings(run: Path, settings: DenoiserTraining, precision: str) -> None:
    """Refuse to resume ``run`` with settings that differ from its own in anything but
    :data:`RESUMABLE_CHANGES` (the learning rate, the model, the seed... make another run), or
    in another arithmetic than it trained in."""
    try:
        old = json.loads((run / "settings.json").read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise DvaoError(f"{run}/settings.json: unreadable ({exc})") from None
    new = asdict(settings)
    changed = [
        f"{k} {old.get(k)!r} → {v!r}"
        for k, v in new.items()
        if k not in RESUMABLE_CHANGES and k != "precision" and old.get(k, v) != v
    ]
    if changed:
        raise DvaoError(
            f"{run}: --resume continues a run with its own settings, and these differ: "
            f"{'; '.join(changed)}; drop them or train a new run (another --out)"
        )
    check_resume_precision(run, old.get("precision_resolved"), settings.precision, precision)


def _check_checkpoint_format(run: Path) -> None:
    """Refuse, in one line, a run folder whose ``last.json`` does not name a checkpoint folder
    (a denoiser run of the ``last-STEP.safetensors`` format cannot be continued)."""
    from dvao.models.folder import read_json_object

    last = read_json_object(run / LAST_FILE)
    if "checkpoint" not in last and "weights" in last:
        raise DvaoError(
            f"{run}: a denoiser run in the last-STEP.safetensors checkpoint format, which this "
            "version cannot continue; its best/ model can start a new run (--init)"
        )


def check_patch(settings: DenoiserTraining, items: list[dict[str, Any]]) -> None:
    """Refuse a patch that no item fills (it would be edge padding) or that does not fit in
    memory, before the first step."""
    from dvao.resources import available_memory

    longest = max(max(it["ao"].shape) for it in items)
    if settings.patch > longest:
        raise DvaoError(
            f"--patch {settings.patch} is larger than every item (the largest is {longest} "
            "voxels along its longest axis); use a patch at most that large"
        )
    need = settings.batch * settings.patch**3 * TRAIN_BYTES_PER_VOXEL
    have = available_memory()
    if have is not None and need > have:
        raise DvaoError(
            f"batch {settings.batch} of {settings.patch}³ patches needs about {need / 2**30:.1f} "
            f"GiB, but {have / 2**30:.1f} GiB are available; use a smaller --patch or --batch"
        )


class DenoiserTask(Task):
    """The denoiser in :func:`dvao.train.loop.fit`: random patches, Adam with the warm-up and
    cosine schedule, tune-split SSIM-2D (higher is better), one printed line per scoring."""

    evaluate_last = True

    def __init__(self, model, settings: DenoiserTraining, items, tune, precision, fmt, doc, log):
        self.model, self.settings, self.items, self.tune = model, settings, items, tune
        self.precision, self.fmt, self.doc, self.echo = precision, fmt, doc, log
        self.optimizer = torch.optim.Adam(model.parameters(), lr=settings.lr)
        self.rng = np.random.default_rng(settings.seed)
        self.losses: list[float] = []
        """Training losses since the last scoring (their mean is printed)."""
        self.history: list[dict[str, Any]] = []
        """One printed line per scoring: step, mean loss, learning rate, minutes, scores."""

    def batches(self):
        s = self.settings
        while True:
            yield batch(self.items, s.patch, s.batch, self.rng, s.augment)

    def step(self, batch: list[torch.Tensor], step: int) -> float:
        for g in self.optimizer.param_groups:
            g["lr"] = _lr(self.settings, step)
        op, hint, gt = batch
        with autocast("cpu", self.precision):
            pred = self.model(op.to(memory_format=self.fmt), hint.to(memory_format=self.fmt))
        loss = loss_fn(pred.float(), gt, self.settings.mse_weight)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        self.losses.append(float(loss.detach()))
        return self.losses[-1]

    def evaluate(self) -> dict[str, float]:
        return evaluate(self.model, self.tune, precision=self.precision)

    def improved(self, scores: dict[str, float], best: dict[str, Any]) -> bool:
        return scores["ssim2d"] > best["ssim2d"]

    def after_evaluation(self, progress: Progress, scores, improved: bool) -> None:
        entry = {
            "step": progress.step,
            "loss": float(np.mean(self.losses)),
            "lr": _lr(self.settings, progress.step),
            "minutes": progress.seconds / 60,
            **scores,
        }
        self.losses = []
        self.history.append(entry)
        self.echo(json.dumps(entry))

    def best_meta(self, step: int, scores: dict[str, float]) -> dict[str, Any]:
        return {**self.doc, "tune": {"step": step, **scores}}

    def save_model(self, folder: Path, meta: dict[str, Any] | None = None) -> None:
        from dvao.models import save_denoiser

        save_denoiser(folder, self.model, {**self.doc, **(meta or {})})

    def state_dict(self) -> dict[str, Any]:
        return {"rng": self.rng.bit_generator.state, "history": self.history}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.rng.bit_generator.state = state["rng"]
        self.history = list(state["history"])

    def resumed(self, step: int) -> None:
        self.echo(f"resumed at step {step}")


def train_denoiser(
    train_dir: str | Path,
    tune_dir: str | Path,
    run: str | Path,
    settings: DenoiserTraining | None = None,
    resume: bool = False,
    max_minutes: float | None = None,
    log=print,
    init: str | Path | None = None,
) -> dict[str, Any]:
    """Train to ``settings.steps`` (or ``max_minutes`` of training over all sessions of the run);
    returns the run's summary.

    ``init``: a model folder (e.g. the committed ``src/dvao/models/denoiser``) whose weights a new
    run starts from, so that training continues from an exported model rather than a checkpoint.
    Its architecture must equal ``settings.model``.
    """
    from dvao.nn.inference import keep_freed_memory, use_channels_last

    settings = DenoiserTraining() if settings is None else settings
    if max_minutes is not None and not (math.isfinite(max_minutes) and max_minutes > 0):
        raise DvaoError(f"max-minutes must be a positive number, got {max_minutes}")
    precision = resolve_precision(settings.precision, "cpu")  # refuses fp16 (the CPU)
    keep_freed_memory()
    run = Path(run)
    for d in (train_dir, tune_dir):
        d = Path(d).resolve()
        if run.resolve() == d or d in run.resolve().parents:
            raise DvaoError(f"{run}: the run folder would join the item folder {d}; pick another")
    resumed = resume and has_checkpoint(run)
    if has_checkpoint(run) and not resume:
        raise DvaoError(f"{run}: a run is already there; pass resume=True (--resume) to continue")
    if resumed:
        _check_checkpoint_format(run)
    torch.set_num_threads(settings.threads)
    torch.manual_seed(settings.seed)
    config = DenoiserConfig.from_dict(settings.model)
    # channels-last on the CPU in every precision (dvao.nn.inference: 2.1× faster float32
    # training steps than the plain layout on an AVX2 CPU)
    cl = use_channels_last(precision, "cpu", "denoiser")
    fmt = torch.channels_last_3d if cl else torch.contiguous_format
    model = AODenoiser(config).to(memory_format=fmt)
    hint = (config.hint_rays, config.hint_step, config.hint_coarsen)
    items = load_items(train_dir, *hint)
    tune = load_items(tune_dir, *hint)
    check_patch(settings, items)
    if init is not None:
        from dvao.models import DENOISER, require_kind

        # a shipped name, a model folder or a run
        init_folder = require_kind(init, DENOISER, "dvao denoiser train --init")
    run.mkdir(parents=True, exist_ok=True)  # only once the items and the model are known
    if init is not None and not resumed:
        from dvao.models import load_denoiser

        start, doc = load_denoiser(init_folder)
        # The hint's rays, step and grid are inputs' settings, not weights: a model may start
        # a run on another hint (the layout must match).
        same_hint = dataclasses.replace(
            start.config,
            hint_rays=config.hint_rays,
            hint_step=config.hint_step,
            hint_coarsen=config.hint_coarsen,
        )
        if same_hint != config:
            raise DvaoError(
                f"{init}: its architecture {doc['model']} differs from the run's {config.to_dict()}"
            )
        model.load_state_dict(start.state_dict())
        log(f"starting from the weights of {init}")
    if resumed:
        check_resume_settings(run, settings, precision)
    warning = reproducibility_warning(precision, "cpu")
    if warning:
        print(warning, file=sys.stderr, flush=True)
    doc = {"training": asdict(settings), "precision_resolved": precision, "train_items": len(items)}
    task = DenoiserTask(model, settings, items, tune, precision, fmt, doc, log)
    atomic_write_text(
        run / "settings.json",
        json.dumps({**asdict(settings), "precision_resolved": precision}, indent=2) + "\n",
    )
    p, stop = fit(
        task,
        run,
        total=settings.steps,
        eval_every=settings.eval_every,
        max_minutes=max_minutes,
        resume=resumed,
        progress=False,
    )
    if stop == "time-budget":
        log(f"stopped at step {p.step}: the {max_minutes}-minute budget is spent")
    return {"step": p.step, "best": p.best, "history": task.history, "precision": precision}
