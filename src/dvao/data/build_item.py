"""Building one training item: (volume, random TF, ground-truth AO) (paper Sect. 3.1).

Per volume, ``tfs_per_volume`` random TFs (the paper's generator); the seed of TF ``k`` is derived
from the dataset seed, the volume file's sha256 and ``k`` (:func:`item_seed`), so an item does not
depend on which other volumes or workers took part. Per (volume, TF):

1. normalise the volume (min–max, or a ``window``) and classify it at full resolution;
2. crop to the TF's non-transparent bounding box (:func:`dvao.tf.opacity_bounding_box` on the
   full-resolution opacity); a box thinner than 2 voxels along an axis is skipped with a reason;
3. resize the cropped intensity to ``size³`` (trilinear, cell-centred) and classify it there: that
   opacity is the network's Preclassified input;
4. ground truth on a ``gt_resolution³`` resampling of the same box, in the *original* world units
   (``docs/ao.md``, "Other resolutions"): ``unit = min(original spacing)``,
   ``diagonal = original full diagonal``, the resampled voxel size as spacing, and optionally a
   longer step with opacity correction; then resized to ``size³``.

This is pure computation: :mod:`dvao.data.workers` runs it in worker processes and
:mod:`dvao.data.build` writes the results.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dvao._version import __version__
from dvao.atomic import file_sha256
from dvao.data.item import Item
from dvao.errors import DvaoError

MAX_SIZE = 256


@dataclass(frozen=True)
class BuildConfig:
    """Settings shared by every item of one dataset folder (recorded in ``build.json``)."""

    size: int = 64
    """N: items are N³ (the network's input grid)."""
    gt_resolution: int | None = None
    """M: ground truth is computed on an M³ resampling of the crop box (None = N), then resized to N³."""
    seed: int = 0
    """Dataset seed; each item's TF seed is derived from it (see :func:`item_seed`)."""
    rays: int = 512
    """Rays per voxel of the ground truth (paper 512)."""
    step: float = 0.5
    """Ray step in original world units (0.5 = the definition; longer steps get opacity correction)."""
    step_voxels: float | None = None
    """If set, the step is this fraction of the ground-truth grid's smallest voxel (in world units),
    but never below ``step``: a resampled grid cannot resolve finer steps (0.5 = Nyquist)."""
    tf_variant: str = "paper"
    """Random TF generator: "paper" or "authors-code" (``dvao.tf.random``)."""

    def __post_init__(self) -> None:
        for name in ("size", "rays"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 2:
                raise DvaoError(f"{name} must be an integer ≥ 2, got {v!r}")
        if self.size > MAX_SIZE:
            raise DvaoError(
                f"item size {self.size} is absurdly large for training (at most {MAX_SIZE})"
            )
        if self.gt_resolution is not None and not (2 <= self.gt_resolution <= 4 * MAX_SIZE):
            raise DvaoError(
                f"gt resolution must be between 2 and {4 * MAX_SIZE}, got {self.gt_resolution}"
            )
        if not (np.isfinite(self.step) and 0 < self.step <= 64):
            raise DvaoError(f"ray step must be a positive number of world units, got {self.step}")
        if self.step_voxels is not None and not (
            np.isfinite(self.step_voxels) and 0 < self.step_voxels <= 4
        ):
            raise DvaoError(f"step in voxels must be in (0, 4], got {self.step_voxels}")

    @property
    def gt_size(self) -> int:
        return self.gt_resolution or self.size

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class VolumeSource:
    """A volume to draw items from: its path, optional intensity window, and file checksum."""

    path: str
    sha256: str
    window: tuple[float, float] | None = None

    @property
    def stem(self) -> str:
        name = Path(self.path).name
        for suffix in (
            ".nii.gz",
            ".tif",
            ".tiff",
            ".nii",
            ".nrrd",
            ".nhdr",
            ".mha",
            ".mhd",
            ".vti",
            ".npz",
            ".npy",
            ".dat",
            ".raw",
        ):
            if name.lower().endswith(suffix):
                name = name[: -len(suffix)]
                break
        return "".join(c if c.isalnum() or c in "-_" else "_" for c in name) or "volume"

    def item_name(self, k: int) -> str:
        """File stem of item ``k``: readable name, checksum prefix, TF index."""
        return f"{self.stem}-{self.sha256[:10]}-tf{k:03d}"


@dataclass(frozen=True)
class Task:
    """One item to build: a source and a TF index."""

    source: VolumeSource
    k: int
    config: BuildConfig

    @property
    def name(self) -> str:
        return self.source.item_name(self.k)


@dataclass
class Result:
    """What a worker returns: an item, or the reason why the TF was skipped."""

    name: str
    item: Item | None = None
    skip_reason: str | None = None
    error: str | None = None
    """Set when the volume could not be loaded: reported, not recorded (a re-run tries again)."""
    seconds: float = 0.0
    meta: dict[str, Any] = field(default_factory=dict)


def source_sha256(path: str | Path) -> str:
    """sha256 of a volume file, or of a folder's files (sorted names and contents, e.g. DICOM)."""
    path = Path(path)
    h = hashlib.sha256()
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.is_file() and not p.name.startswith("."))
        if not files:
            raise DvaoError(f"{path}: empty folder")
        for p in files:
            h.update(p.name.encode() + b"\0")
            h.update(bytes.fromhex(file_sha256(p)))
        return h.hexdigest()
    if not path.is_file():
        raise DvaoError(f"{path}: no such file or folder")
    return file_sha256(path)


def item_seed(dataset_seed: int, volume_sha256: str, k: int) -> int:
    """The TF seed of item ``k`` of a volume: the first 63 bits of sha256("seed:sha:k")."""
    digest = hashlib.sha256(f"{int(dataset_seed)}:{volume_sha256}:{int(k)}".encode()).digest()
    return int.from_bytes(digest[:8], "little") & (2**63 - 1)


def build_item(volume, source: VolumeSource, k: int, config: BuildConfig) -> Result:
    """Build item ``k`` of a normalised ``volume`` (pure computation; no file is written).

    Returns a :class:`Result` with the item, or with ``skip_reason`` when the TF cannot be used
    (no histogram peak, a transparent or degenerate crop box).
    """
    from dvao.ao import AOSettings, monte_carlo_ao
    from dvao.tf.crop import crop_to_tf
    from dvao.tf.random import random_transfer_function
    from dvao.volume import box_spacing, crop, resize_trilinear

    t0 = time.perf_counter()
    name = source.item_name(k)
    seed = item_seed(config.seed, source.sha256, k)
    try:
        tf = random_transfer_function(volume.data, seed, variant=config.tf_variant)
    except DvaoError as exc:
        return Result(name, skip_reason=f"no random TF: {exc}")
    lut = tf.lookup_table()
    n, m = config.size, config.gt_size
    tfc = crop_to_tf(volume.data, tf, n)  # the same rule as prediction (dvao.infer)
    if tfc is None:
        return Result(name, skip_reason="the TF makes the whole volume transparent")
    box, intensity, opacity = tfc.box, tfc.intensity, tfc.opacity
    extents = [hi - lo for lo, hi in box]
    if min(extents) < 2:
        return Result(
            name, skip_reason=f"degenerate crop box {list(map(list, box))} (extent {extents})"
        )

    unit = float(min(volume.spacing))
    diagonal = float(np.linalg.norm(np.multiply(volume.shape, volume.spacing)))
    gt_spacing = tuple(float(s) for s in box_spacing(box, volume.spacing, (m, m, m)))
    gt_intensity = (
        intensity
        if m == n
        else np.clip(resize_trilinear(crop(volume.data, box), (m, m, m)), 0.0, 1.0)
    )
    step = config.step
    if config.step_voxels is not None:
        step = max(step, config.step_voxels * min(gt_spacing) / unit)
    settings = AOSettings(rays=config.rays, step=step)
    t_gt = time.perf_counter()
    ao_m = monte_carlo_ao(gt_intensity, lut, gt_spacing, settings, unit=unit, diagonal=diagonal)
    gt_seconds = time.perf_counter() - t_gt
    ao = ao_m if m == n else resize_trilinear(ao_m, (n, n, n))
    ao = np.clip(ao, 0.0, 1.0).astype(np.float32)

    meta = {
        "name": name,
        "source": {
            "path": str(source.path),
            "sha256": source.sha256,
            "window": list(source.window) if source.window is not None else None,
            "normalization": volume.meta.get("normalization"),
            "shape": list(volume.shape),
            "spacing": list(volume.spacing),
            "modality": volume.meta.get("modality"),
        },
        "tf_index": k,
        "seed": {"dataset": config.seed, "tf": seed},
        "tf": {
            "opacity_points": tf.opacity_points.tolist(),
            "color_points": tf.color_points.tolist(),
            "meta": tf.meta,
        },
        "crop_box": [list(b) for b in box],
        "size": n,
        "spacing": [float(s) for s in box_spacing(box, volume.spacing, (n, n, n))],
        "opacity_rule": "classify(resized intensity, tf) in float32, stored as float16",
        "storage_dtype": "float16",
        "gt": {
            "resolution": m,
            "spacing": list(gt_spacing),
            "unit_mm": unit,
            "diagonal_mm": diagonal,
            "settings": settings.to_dict(),
            "seconds": gt_seconds,
        },
        "build": config.to_dict(),
        "dvao_version": __version__,
    }
    item = Item(intensity, opacity, ao, lut, tf.opacity_points.astype(np.float32), meta)
    return Result(name, item=item, seconds=time.perf_counter() - t0)
