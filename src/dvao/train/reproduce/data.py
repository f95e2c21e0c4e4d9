"""The reproduction's one dataset, built once in the paper's way (:func:`prepare_data`), and its
subsets."""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from dvao._version import __version__
from dvao.atomic import atomic_write_text
from dvao.data.pinned import check_training_sources
from dvao.errors import DvaoError
from dvao.train.reproduce.files import _log, _read_json, _write_json_if_changed
from dvao.train.reproduce.study import Study, VolumeSpec, pinned_test_volumes


def set_threads(threads: int | None) -> None:
    if threads:
        from dvao.data.workers import set_worker_threads

        set_worker_threads(threads)


def _resolve(specs: Iterable[VolumeSpec], root: str | Path) -> list[tuple[VolumeSpec, Path, str]]:
    from dvao.data.build_item import source_sha256

    out = []
    for spec in specs:
        p = spec.resolve(root)
        if not p.exists():
            raise DvaoError(f"{p}: volume of the study is missing (is --data-root right?)")
        out.append((spec, p.resolve(), source_sha256(p)))
    return out


def prepare_data(study: Study, progress: bool = False) -> dict[str, Any]:
    """Build (or finish) ``train`` and ``test`` once; returns and records ``dataset.json``."""
    from dvao.data.build import build_dataset
    from dvao.data.manifest import read_manifest

    record_path = study.work_dir / "dataset.json"
    test_specs = study.test_volumes or pinned_test_volumes(study.validation_file)
    train = _resolve(study.train_volumes, study.data_root)
    test = _resolve(test_specs, study.data_root)
    check_training_sources(
        [(s.path, sha) for s, _, sha in train], study.data_root, study.validation_file
    )
    overlap = {sha for *_, sha in train} & {sha for *_, sha in test}
    if overlap:
        raise DvaoError("a volume is both a training and a test volume")
    config = study.build_config()
    old = _read_json(record_path) or {}
    builds = dict(old.get("builds", {}))
    for role, entries, tfs, folder in (
        ("train", train, study.tfs_per_volume, study.train_dir),
        ("test", test, study.test_tfs, study.test_dir),
    ):
        windows = sorted({spec.window for spec, *_ in entries}, key=lambda w: (w is not None, w))
        for window in windows:
            group = [(p, sha) for spec, p, sha in entries if spec.window == window]
            paths = [str(p) for p, _ in group]
            key = f"{role}:{window}"
            if key in builds and _complete(folder, group, window, config, tfs):
                continue  # finished: not even the manifest is rewritten
            t0 = time.perf_counter()
            summary = build_dataset(
                paths,
                folder,
                config,
                tfs,
                window=window,
                workers=study.workers,
                progress=progress,
                for_training=role == "train",
            )
            summary["wall_seconds"] = time.perf_counter() - t0
            if summary["pending_before"] or key not in builds:
                builds[key] = summary
            _log(f"{role} items ({window or 'min-max'}): {summary['items']} in {folder}")
    volumes = [
        {"name": spec.name or Path(spec.path).name, "path": str(p), "sha256": sha, "role": role}
        | {"modality": spec.modality, "window": list(spec.window) if spec.window else None}
        for role, entries in (("train", train), ("test", test))
        for spec, p, sha in entries
    ]
    record = {
        "format": "dvao-reproduce-dataset",
        "build": config.to_dict(),
        "tfs_per_volume": study.tfs_per_volume,
        "test_tfs": study.test_tfs,
        "train_manifest": read_manifest(study.train_dir)["hash"],
        "test_manifest": read_manifest(study.test_dir)["hash"],
        "volumes": volumes,
        "builds": builds,
        "validation_file": str(study.validation_file),
        "dvao_version": __version__,
    }
    _write_json_if_changed(record_path, record)
    return record


def _complete(folder: Path, group, window, config, tfs: int) -> bool:
    """Whether every item (or skip record) of these volumes exists, built with ``config``."""
    from dvao.data.build import plan
    from dvao.data.build_item import VolumeSource
    from dvao.data.manifest import BUILD_FILE, MANIFEST

    build = _read_json(folder / BUILD_FILE)
    if build is None or build.get("config") != config.to_dict():
        return False  # build_dataset then refuses other settings, or builds afresh
    if not (folder / MANIFEST).exists():
        return False
    w = tuple(window) if window is not None else None
    sources = [VolumeSource(str(p), sha, w) for p, sha in group]
    return not plan(sources, folder, config, tfs)


def subset_folder(data_dir: Path, out: Path, keep: Callable[[dict[str, Any]], bool]) -> Path:
    """A dataset folder of some of ``data_dir``'s items (symbolic links, its own manifest)."""
    from dvao.data.manifest import BUILD_FILE, read_manifest, rebuild_manifest

    manifest = read_manifest(data_dir)
    out.mkdir(parents=True, exist_ok=True)
    wanted = {it["file"] for it in manifest["items"] if keep(it)}
    if not wanted:
        raise DvaoError(f"no item of {data_dir} is in the subset")
    have = {p.name for p in out.glob("*.safetensors")}
    for name in have - wanted:
        (out / name).unlink()
    for name in wanted - have:
        os.symlink(os.path.relpath(data_dir / name, out), out / name)
    build = (data_dir / BUILD_FILE).read_text(encoding="utf-8")
    if not (out / BUILD_FILE).exists() or (out / BUILD_FILE).read_text(encoding="utf-8") != build:
        atomic_write_text(out / BUILD_FILE, build)
    old = _read_json(out / "manifest.json")
    fresh = {it["file"] for it in (old or {}).get("items", [])} == wanted
    if not fresh:
        rebuild_manifest(out)
    return out


def ct_folder(study: Study, record: dict[str, Any]) -> Path:
    """The CT items of ``train`` (Sect. 4.4), as their own dataset folder."""
    ct = {v["sha256"] for v in record["volumes"] if v["role"] == "train" and v["modality"] == "CT"}
    if len(ct) < 2:
        raise DvaoError("training on CT only needs at least two CT training volumes")
    return subset_folder(
        study.train_dir,
        study.work_dir / "dataset" / "train-ct",
        lambda it: it["source_sha256"] in ct,
    )
