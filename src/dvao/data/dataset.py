"""Loading items for training: a split by volume and the paper's augmentation.

*Split.* No volume contributes to both training and validation: the volumes (by file checksum) are
shuffled with the split seed and the first ``round(val_fraction · n)`` (at least 1 when there are
≥ 2 volumes) go to validation. The split is recorded with every run (:func:`split_by_volume`).

*Augmentation* (paper Sect. 3.1): a random permutation and random flips of the three spatial axes,
applied identically to every volume of an item (input and target). Sampling is kept apart from
applying: :func:`sample_augmentation` draws the parameters from ``(seed, epoch, index)`` alone, so a
resumed or distributed run sees exactly the same augmented samples; :func:`augment` applies them.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dvao.data.item import VOLUME_KEYS, read_item
from dvao.data.manifest import read_manifest
from dvao.errors import DvaoError


@dataclass(frozen=True)
class Split:
    """Item names of the training and validation sets, and the volumes behind each."""

    train: tuple[str, ...]
    val: tuple[str, ...]
    train_volumes: tuple[str, ...]
    val_volumes: tuple[str, ...]
    seed: int

    def to_dict(self) -> dict[str, Any]:
        return {
            "seed": self.seed,
            "train": list(self.train),
            "val": list(self.val),
            "train_volumes": list(self.train_volumes),
            "val_volumes": list(self.val_volumes),
        }


def split_by_volume(manifest: dict[str, Any], seed: int = 0, val_fraction: float = 0.2) -> Split:
    """Split a manifest's items ~80/20 by volume, deterministically from ``seed``."""
    if not 0 <= val_fraction < 1:
        raise DvaoError(f"validation fraction must be in [0, 1), got {val_fraction}")
    items = manifest.get("items", [])
    if not items:
        raise DvaoError("the dataset has no items; build it first (dvao dataset build)")
    volumes = sorted({it["source_sha256"] for it in items})
    order = np.random.default_rng(seed).permutation(len(volumes))
    n_val = int(round(val_fraction * len(volumes)))
    if val_fraction > 0 and len(volumes) >= 2:
        n_val = min(max(n_val, 1), len(volumes) - 1)
    val_vols = {volumes[i] for i in order[:n_val]}
    train = tuple(it["name"] for it in items if it["source_sha256"] not in val_vols)
    val = tuple(it["name"] for it in items if it["source_sha256"] in val_vols)
    paths = {it["source_sha256"]: it["source_path"] for it in items}
    return Split(
        train,
        val,
        tuple(sorted(paths[v] for v in volumes if v not in val_vols)),
        tuple(sorted(paths[v] for v in val_vols)),
        seed,
    )


@dataclass(frozen=True)
class Augmentation:
    """A permutation of the spatial axes ``(z, y, x)`` and which (permuted) axes to flip."""

    permutation: tuple[int, int, int] = (0, 1, 2)
    flips: tuple[bool, bool, bool] = (False, False, False)


def sample_augmentation(seed: int, epoch: int, index: int) -> Augmentation:
    """Random permutation and flips, drawn from ``(seed, epoch, index)`` only."""
    key = hashlib.sha256(f"aug:{seed}:{epoch}:{index}".encode()).digest()
    rng = np.random.default_rng(int.from_bytes(key[:8], "little"))
    perm = tuple(int(i) for i in rng.permutation(3))
    flips = tuple(bool(b) for b in rng.integers(0, 2, size=3))
    return Augmentation(perm, flips)  # type: ignore[arg-type]


def augment(volume: np.ndarray, aug: Augmentation) -> np.ndarray:
    """Apply ``aug`` to a ``[z, y, x]`` array (contiguous copy)."""
    out = np.transpose(volume, aug.permutation)
    flip_axes = tuple(i for i, f in enumerate(aug.flips) if f)
    if flip_axes:
        out = np.flip(out, flip_axes)
    return np.ascontiguousarray(out)


class AODataset:
    """Items of a dataset folder as dicts of torch tensors (a map-style ``torch`` dataset).

    ``dataset[i]`` gives ``intensity``, ``opacity``, ``ao`` (``[1, N, N, N]`` float32),
    ``tf_texture`` (``[4096]``), ``tf_points`` (``[P, 2]``, zero-padded to ``max_points``) and
    ``tf_points_mask`` (``[P]``, 1 for real points). With ``augment_seed`` set, item ``i`` is
    augmented with :func:`sample_augmentation` ``(augment_seed, epoch, i)``; call
    :meth:`set_epoch` at each epoch. ``cache=True`` keeps decoded items in memory (float16).
    """

    def __init__(
        self,
        data_dir: str | Path,
        names: list[str] | tuple[str, ...],
        augment_seed: int | None = None,
        max_points: int = 64,
        cache: bool = True,
    ):
        self.data_dir = Path(data_dir)
        self.names = list(names)
        self.augment_seed = augment_seed
        self.max_points = max_points
        self.epoch = 0
        self._cache: dict[int, Any] = {} if cache else None  # type: ignore[assignment]

    def __len__(self) -> int:
        return len(self.names)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def _load(self, index: int):
        if self._cache is not None and index in self._cache:
            return self._cache[index]
        item = read_item(self.data_dir / f"{self.names[index]}.safetensors")
        if len(item.tf_points) > self.max_points:
            raise DvaoError(
                f"{self.names[index]}: {len(item.tf_points)} TF points exceed {self.max_points}"
            )
        entry = (
            {k: getattr(item, k).astype(np.float16) for k in VOLUME_KEYS},
            item.tf_texture,
            item.tf_points,
            item.meta,
        )
        if self._cache is not None:
            self._cache[index] = entry
        return entry

    def meta(self, index: int) -> dict[str, Any]:
        return self._load(index)[3]

    def __getitem__(self, index: int) -> dict[str, Any]:
        import torch

        vols, texture, points, _ = self._load(index)
        aug = (
            sample_augmentation(self.augment_seed, self.epoch, index)
            if self.augment_seed is not None
            else None
        )
        out: dict[str, Any] = {}
        for k in VOLUME_KEYS:
            v = vols[k].astype(np.float32)
            if aug is not None:
                v = augment(v, aug)
            out[k] = torch.from_numpy(v)[None]
        padded = np.zeros((self.max_points, 2), dtype=np.float32)
        padded[: len(points)] = points
        mask = np.zeros(self.max_points, dtype=np.float32)
        mask[: len(points)] = 1
        out["tf_texture"] = torch.from_numpy(np.ascontiguousarray(texture, dtype=np.float32))
        out["tf_points"] = torch.from_numpy(padded)
        out["tf_points_mask"] = torch.from_numpy(mask)
        out["index"] = index
        return out


def collate(samples: list[dict[str, Any]]) -> dict[str, Any]:
    """Stack samples into a batch (tensors gain a leading batch axis)."""
    import torch

    batch = {k: torch.stack([s[k] for s in samples]) for k in samples[0] if k != "index"}
    batch["index"] = [s["index"] for s in samples]
    return batch


def open_split(data_dir: str | Path, seed: int = 0, val_fraction: float = 0.2):
    """``(manifest, Split)`` of a dataset folder."""
    manifest = read_manifest(data_dir)
    return manifest, split_by_volume(manifest, seed, val_fraction)
