"""The studies' configuration: the volumes (:class:`VolumeSpec`), the study settings
(:class:`Study`) and the pinned test volumes."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dvao.ao.devices import training_device
from dvao.data.pinned import VALIDATION_FILE, pinned_set
from dvao.errors import DvaoError
from dvao.nn.config import INJECTIONS
from dvao.nn.precision import DEFAULT_PRECISION, parse_precision, resolve_precision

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


def ranking_loss(losses) -> str:
    """The loss Table 1's best strategy is chosen by: the paper's, or the first one run."""
    return BEST_LOSS if BEST_LOSS in losses else next(iter(losses))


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
    """Optimiser steps of every cell (equal budgets); with :attr:`early_stop`, the most a cell gets."""
    early_stop: int | None = None
    """Stop a cell after this many validations in a row without a lower validation loss (the
    authors' early stopping; each cell then trains until it converges, at most :attr:`steps`);
    None: off, every cell gets exactly :attr:`steps`."""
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
        for name in ("threads", "val_every", "val_items", "max_filters", "early_stop"):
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
            "early_stop": self.early_stop,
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
