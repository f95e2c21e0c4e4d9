"""Building a training set: (volume, random TF, ground-truth AO) items (paper Sect. 3.1).

Per volume, ``tfs_per_volume`` random TFs (the paper's generator); the seed of TF ``k`` is derived
from the dataset seed, the volume file's sha256 and ``k`` (:func:`item_seed`), so an item does not
depend on which other volumes or workers took part. Per (volume, TF):

1. normalise the volume (min–max, or a ``window``) and classify it at full resolution;
2. crop to the TF's non-transparent bounding box (:func:`dvao.tf.opacity_bounding_box` on the
   full-resolution opacity); a box thinner than 2 voxels along an axis is skipped with a reason;
3. resize the cropped intensity to ``size³`` (trilinear, cell-centred) and classify it there: that
   opacity is the network's Preclassified input;
4. ground truth on a ``gt_resolution³`` resampling of the same box, in the *original* world units
   (``shared/spec/ground-truth-ao.md``, "Other resolutions"): ``unit = min(original spacing)``,
   ``diagonal = original full diagonal``, the resampled voxel size as spacing, and optionally a
   longer step with opacity correction; then resized to ``size³``.

Each item is one file written atomically (:mod:`dvao.data.item`); a TF that cannot be used leaves a
small ``*.skip.json`` with the reason, so that re-running skips it too. ``manifest.json`` is always
rebuilt from the files, so it cannot disagree with them. Killing a build (even with SIGKILL) loses
only the items in flight; re-running resumes.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from collections.abc import Iterable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dvao import __version__
from dvao.atomic import atomic_write_text
from dvao.data.item import (
    ITEM_SUFFIX,
    SKIP_SUFFIX,
    Item,
    item_files,
    read_item_meta,
    write_item,
)
from dvao.errors import DvaoError

MANIFEST = "manifest.json"
BUILD_FILE = "build.json"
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
            h.update(_file_digest(p))
        return h.hexdigest()
    if not path.is_file():
        raise DvaoError(f"{path}: no such file or folder")
    return _file_digest(path).hex()


def _file_digest(path: Path) -> bytes:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.digest()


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


# --- workers -------------------------------------------------------------------------------------

_CACHE: dict[str, Any] = {}


def set_worker_threads(threads: int) -> None:
    """Limit numba and torch threads in a worker process (call before heavy work starts)."""
    threads = max(1, int(threads))
    os.environ["NUMBA_NUM_THREADS"] = str(threads)
    os.environ["OMP_NUM_THREADS"] = str(threads)
    try:
        import numba

        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    except (ImportError, ValueError):
        pass
    import torch

    torch.set_num_threads(threads)


def run_task(task: Task) -> Result:
    """Load (with a one-volume cache per process) and build one item; errors become a skip reason."""
    from dvao.volume.io import load_volume

    key = f"{task.source.path}|{task.source.window}"
    try:
        if _CACHE.get("key") != key:
            _CACHE.clear()
            window = tuple(task.source.window) if task.source.window is not None else None
            _CACHE["volume"] = load_volume(task.source.path, window=window)
            _CACHE["key"] = key
    except (DvaoError, OSError) as exc:
        _CACHE.clear()
        return Result(task.name, error=f"{task.source.path}: {exc}")
    return build_item(_CACHE["volume"], task.source, task.k, task.config)


# --- orchestration ---------------------------------------------------------------------------------


def plan(
    sources: Iterable[VolumeSource], out: Path, config: BuildConfig, tfs_per_volume: int
) -> list[Task]:
    """Tasks whose item (or skip record) does not exist yet in ``out``, ordered by volume."""
    tasks = []
    for source in sources:
        for k in range(tfs_per_volume):
            name = source.item_name(k)
            if (
                not (out / f"{name}{ITEM_SUFFIX}").exists()
                and not (out / f"{name}{SKIP_SUFFIX}").exists()
            ):
                tasks.append(Task(source, k, config))
    return tasks


def check_build_file(out: Path, config: BuildConfig) -> None:
    """Write ``build.json`` or check that the folder was built with the same settings."""
    path = out / BUILD_FILE
    want = {"format": "dvao-dataset", "config": config.to_dict()}
    if path.exists():
        try:
            have = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise DvaoError(f"{path}: unreadable ({exc}); remove it or use another --out") from None
        if have.get("config") != want["config"]:
            raise DvaoError(
                f"{out} was built with other settings {have.get('config')}; use another --out "
                "to build with these"
            )
    else:
        atomic_write_text(path, json.dumps(want, indent=2) + "\n")


def remove_partial_files(out: Path, started: float | None = None) -> int:
    """Delete temporary files that a killed build left behind: dvao's ``.NAME.part-PID-*`` whose
    process is gone, and safetensors' ``.tmpXXXXXX`` (and PID-less ``.part-`` names) older than
    this run's start; a concurrent build's temporaries are left alone
    (:func:`dvao.atomic.remove_stale_temporaries`)."""
    from dvao.atomic import remove_stale_temporaries

    return remove_stale_temporaries(out, started=started, safetensors=True)


def write_result(out: Path, result: Result) -> None:
    if result.item is not None:
        write_item(out / f"{result.name}{ITEM_SUFFIX}", result.item)
    else:
        record = {"name": result.name, "reason": result.skip_reason, "dvao_version": __version__}
        atomic_write_text(out / f"{result.name}{SKIP_SUFFIX}", json.dumps(record, indent=2) + "\n")


def resolve_sources(paths: Iterable[str | Path], window, log=print) -> list[VolumeSource]:
    """Checksum each volume path; one that is missing or unreadable is reported in one line and left out."""
    sources = []
    for p in paths:
        try:
            sources.append(
                VolumeSource(
                    str(Path(p).resolve()),
                    source_sha256(p),
                    tuple(window) if window is not None else None,
                )
            )
        except (DvaoError, OSError) as exc:
            log(f"dvao: skipping volume: {exc}")
    return sources


def build_dataset(
    paths: Iterable[str | Path],
    out: str | Path,
    config: BuildConfig,
    tfs_per_volume: int,
    *,
    window: tuple[float, float] | None = None,
    workers: int = 1,
    engine: str = "local",
    address: str | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Build (or resume) a dataset folder and rebuild its manifest; returns a summary."""
    if not (1 <= tfs_per_volume <= 10_000):
        raise DvaoError(f"tfs per volume must be between 1 and 10000, got {tfs_per_volume}")
    if workers < 1:
        raise DvaoError(f"workers must be at least 1, got {workers}")
    if engine not in ("local", "dask"):
        raise DvaoError(f"engine must be 'local' or 'dask', got {engine!r}")
    out = Path(out)
    started = time.time()

    def log(msg: str) -> None:
        print(msg, file=sys.stderr)

    paths = list(paths)
    sources = resolve_sources(paths, window, log)
    if not sources:  # a dataset of nothing is an error, not an empty success
        raise DvaoError(
            f"none of the {len(paths)} volume(s) could be read; nothing was built"
            if paths
            else "no volumes given; nothing was built"
        )
    out.mkdir(parents=True, exist_ok=True)
    check_build_file(out, config)
    remove_partial_files(out, started)
    tasks = plan(sources, out, config, tfs_per_volume)
    t0 = time.perf_counter()
    built = skipped = 0
    failed: set[str] = set()
    if tasks:
        if engine == "dask":
            from dvao.data.distributed import run_dask

            results = run_dask(tasks, address=address, workers=workers)
        else:
            results = run_local(tasks, workers=workers)
        from tqdm import tqdm

        for result in tqdm(
            results,
            total=len(tasks),
            disable=not progress,
            desc="items",
            unit="item",
            file=sys.stderr,
        ):
            if result.error is not None:
                if result.error not in failed:
                    failed.add(result.error)
                    log(f"dvao: skipping volume {result.error}")
                continue
            write_result(out, result)
            if result.item is not None:
                built += 1
            else:
                skipped += 1
    manifest = rebuild_manifest(out)
    if failed and len(failed) >= len(sources) and not manifest["items"]:
        raise DvaoError(f"none of the {len(sources)} volume(s) could be read; nothing was built")
    return {
        "out": str(out),
        "volumes": len(sources),
        "built": built,
        "skipped": skipped,
        "pending_before": len(tasks),
        "failed_volumes": len(failed),
        "items": len(manifest["items"]),
        "seconds": time.perf_counter() - t0,
        "manifest_hash": manifest["hash"],
    }


def run_local(tasks: list[Task], workers: int) -> Iterator[Result]:
    """Run tasks in this process (workers == 1) or in a pool of spawned processes."""
    if workers == 1:
        for task in tasks:
            yield run_task(task)
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    threads = max(1, (os.cpu_count() or 1) // workers)
    # spawn: forking a process that already runs numba/OpenMP threads can deadlock.
    with ProcessPoolExecutor(
        max_workers=workers,
        mp_context=mp.get_context("spawn"),
        initializer=set_worker_threads,
        initargs=(threads,),
    ) as pool:
        # Chunks by volume keep the one-volume cache warm in each worker.
        futures = [pool.submit(_run_chunk, chunk) for chunk in _chunks_by_volume(tasks)]
        for fut in as_completed(futures):
            yield from fut.result()


def _chunks_by_volume(tasks: list[Task], per_chunk: int = 2) -> list[list[Task]]:
    chunks: list[list[Task]] = []
    for task in tasks:
        if chunks and chunks[-1][0].source == task.source and len(chunks[-1]) < per_chunk:
            chunks[-1].append(task)
        else:
            chunks.append([task])
    return chunks


def _run_chunk(tasks: list[Task]) -> list[Result]:
    return [run_task(t) for t in tasks]


def rebuild_manifest(out: str | Path) -> dict[str, Any]:
    """Scan the item and skip files of ``out`` and write ``manifest.json`` from them alone."""
    out = Path(out)
    items, skipped = [], []
    for p in item_files(out):
        meta = read_item_meta(p)
        items.append(
            {
                "name": p.name[: -len(ITEM_SUFFIX)],
                "file": p.name,
                "bytes": p.stat().st_size,
                "source_path": meta["source"]["path"],
                "source_sha256": meta["source"]["sha256"],
                "tf_index": meta["tf_index"],
                "tf_seed": meta["seed"]["tf"],
                "size": meta["size"],
                "gt_seconds": meta["gt"]["seconds"],
            }
        )
    for p in item_files(out, SKIP_SUFFIX):
        try:
            rec = json.loads(p.read_text())
            skipped.append({"name": rec.get("name"), "reason": rec.get("reason")})
        except (OSError, json.JSONDecodeError):
            skipped.append(
                {"name": p.name[: -len(SKIP_SUFFIX)], "reason": "unreadable skip record"}
            )
    build = None
    if (out / BUILD_FILE).exists():
        build = json.loads((out / BUILD_FILE).read_text()).get("config")
    # Identity of the item set: names, sources, seeds and build settings (not timings).
    content = [{k: it[k] for k in ("name", "source_sha256", "tf_seed", "size")} for it in items]
    digest = hashlib.sha256(json.dumps([build, content], sort_keys=True).encode()).hexdigest()
    manifest = {
        "format": "dvao-dataset-manifest",
        "build": build,
        "hash": digest,
        "volumes": sorted({it["source_sha256"] for it in items}),
        "items": items,
        "skipped": skipped,
    }
    atomic_write_text(out / MANIFEST, json.dumps(manifest, indent=2) + "\n")
    return manifest


def read_manifest(data_dir: str | Path) -> dict[str, Any]:
    """The manifest of a dataset folder (rebuilt if missing)."""
    data_dir = Path(data_dir)
    if not data_dir.is_dir():
        raise DvaoError(f"{data_dir}: no such dataset folder")
    path = data_dir / MANIFEST
    if not path.exists():
        return rebuild_manifest(data_dir)
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise DvaoError(f"{path}: corrupt manifest ({exc}); delete it to rebuild") from None
