"""The typed training configuration (paper Sect. 3.5 and the authors' code)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from dvao.ao.devices import training_device
from dvao.errors import DvaoError
from dvao.nn.precision import DEFAULT_PRECISION, parse_precision

HEAD_BIASES = ("default", "mean")
"""How a new run's head bias starts (:attr:`TrainConfig.head_bias`)."""


@dataclass
class TrainConfig:
    """How a model is trained; saved with every run (``config.json``)."""

    data: str = ""
    """Dataset folder (built by ``dvao dataset build``)."""
    loss: str = "dssim2d+mse"
    """Loss by name (``dvao.metrics.loss_by_name``): mse, dssim2d, dssim3d, dssim2d+mse, dssim3d+mse."""
    lr: float = 1e-3
    """Learning rate of RAdam (paper 1e-3)."""
    lookahead_k: int = 6
    """Lookahead: synchronise the slow weights every k steps (Ranger's 6)."""
    lookahead_alpha: float = 0.5
    """Lookahead: slow-weight step size (Ranger's 0.5)."""
    batch_size: int = 1
    """Items per step and process (paper 1)."""
    steps: int | None = None
    """Stop after this many optimiser steps (None: run ``epochs``)."""
    epochs: int = 100
    """Stop after this many passes over the training items (if ``steps`` does not stop first)."""
    val_every: int | None = None
    """Validate every this many steps (None: once per epoch)."""
    val_items: int | None = None
    """Validate on at most this many validation items (None: all), the same ones each time."""
    plateau_factor: float = 0.5
    """ReduceLROnPlateau factor on the validation loss (authors' code 0.5)."""
    plateau_patience: int = 2
    """ReduceLROnPlateau patience, in validations (authors' code 2)."""
    early_stop_patience: int = 5
    """Stop when the validation loss has not improved for this many validations (authors' code 5)."""
    precision: str = DEFAULT_PRECISION
    """Arithmetic (:mod:`dvao.nn.precision`): "auto" (bf16 on a CPU with AMX or a GPU with bf16,
    float32 elsewhere), "float32", "bf16" autocast, "fp16" autocast + GradScaler (CUDA). The run
    records what "auto" became (``precision_resolved`` in its ``config.json``)."""
    seed: int = 0
    """Seed of weight initialisation, data order and augmentation."""
    split_seed: int = 0
    """Seed of the split by volume."""
    val_fraction: float = 0.2
    """Share of volumes held out for validation."""
    augment: bool = True
    """Random permutations and flips of the spatial axes (paper Sect. 3.1)."""
    checkpoint_every: int = 200
    """Write a resumable checkpoint every this many steps (and at every validation and the end)."""
    threads: int | None = None
    """torch intra-op threads (None: torch's default)."""
    device: str = "cpu"
    """"cpu" or "cuda" (chosen once, at the entry point)."""
    max_minutes: float | None = None
    """Wall-clock budget: stop cleanly (validate, checkpoint) after this many minutes."""
    init: str | None = None
    """A model (shipped name, model folder or run) whose weights a new run starts from, so that
    training continues from an exported model rather than from a checkpoint. Its architecture
    must equal the run's; a resumed run ignores it."""
    head_bias: str = "default"
    """The head's bias at the start: "default" (PyTorch's initialisation, the paper's) or "mean"
    (the logit of the training split's mean AO, so the first prediction has the data's level;
    docs/reproduction.md, "The target's offset"). A resumed or ``init`` run keeps its weights."""

    def __post_init__(self) -> None:
        self.precision = parse_precision(self.precision)
        if not (self.lr > 0):
            raise DvaoError(f"learning rate must be positive, got {self.lr}")
        for name in (
            "lookahead_k",
            "batch_size",
            "epochs",
            "plateau_patience",
            "early_stop_patience",
            "checkpoint_every",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise DvaoError(f"train config: {name} must be a positive integer, got {v!r}")
        for name in ("steps", "val_every", "val_items", "threads"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
                raise DvaoError(f"train config: {name} must be a positive integer, got {v!r}")
        if not 0 < self.lookahead_alpha <= 1:
            raise DvaoError(f"lookahead alpha must be in (0, 1], got {self.lookahead_alpha}")
        training_device(self.device)
        if self.head_bias not in HEAD_BIASES:
            raise DvaoError(
                f"train config: head_bias must be one of {HEAD_BIASES}, got {self.head_bias!r}"
            )
        if self.head_bias != "default" and self.init is not None:
            raise DvaoError("train config: head_bias and init both set the weights; give one")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        """The config of a ``config.json``'s ``"train"``; a former ``amp`` key (``bf16``, ``fp16``,
        ``off``) reads as ``precision``."""
        d = dict(d)
        if "amp" in d:
            if "precision" in d:
                raise DvaoError("train config: give precision or the former amp, not both")
            d["precision"] = d.pop("amp")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise DvaoError(f"train config: unknown field(s) {', '.join(unknown)}")
        return cls(**d)
