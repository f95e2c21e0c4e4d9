"""Building a training set: a dataset folder of (volume, random TF, ground-truth AO) items (paper
Sect. 3.1).

Per volume, ``tfs_per_volume`` random TFs (the paper's generator); each (volume, TF) item is built
by :func:`dvao.data.build_item.build_item` (its seed, crop, resizing and ground truth are described
there), in this process or a pool of processes (:mod:`dvao.data.workers`) or on a Dask cluster
(:mod:`dvao.data.distributed`); only this process writes files.

Each item is one file written atomically (:mod:`dvao.data.item`); a TF that cannot be used leaves a
small ``*.skip.json`` with the reason, so that re-running skips it too. ``manifest.json`` is always
rebuilt from the files (:mod:`dvao.data.manifest`), so it cannot disagree with them. Killing a
build (even with SIGKILL) loses only the items in flight; re-running resumes.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from dvao._version import __version__
from dvao.atomic import atomic_write_text
from dvao.data.build_item import BuildConfig, Result, Task, VolumeSource, source_sha256
from dvao.data.item import ITEM_SUFFIX, SKIP_SUFFIX, write_item
from dvao.data.manifest import BUILD_FILE, rebuild_manifest
from dvao.data.workers import run_local
from dvao.errors import DvaoError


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
            have = json.loads(path.read_text(encoding="utf-8"))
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
    for_training: bool = True,
) -> dict[str, Any]:
    """Build (or resume) a dataset folder and rebuild its manifest; returns a summary.

    A dataset ``for_training`` refuses the volumes of the pinned validation set
    (:mod:`dvao.data.pinned`); only a test set of ``dvao reproduce`` is built from them.
    """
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
    if for_training:
        from dvao.data.pinned import check_training_sources

        check_training_sources((s.path, s.sha256) for s in sources)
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
