"""Helpers of the command-line tests: a 16³ sphere, a DICOM series writer, file snapshots and
the one-line-error check, and the kill-before-the-N-th-commit of the fault tests."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from dvao import atomic as atomic_module
from fault_injection import KillAtCommit, Killed

N = 16


def sphere(n: int = N) -> np.ndarray:
    z, y, x = np.mgrid[:n, :n, :n]
    r = np.sqrt((x - n / 2 + 0.5) ** 2 + (y - n / 2) ** 2 + (z - n / 2 + 1) ** 2)
    return (np.clip(1 - r / (n / 2.5), 0, 1) * 1000).astype(np.int16)


def write_dicom_series(folder: Path, data: np.ndarray) -> None:
    from pydicom.dataset import Dataset, FileMetaDataset
    from pydicom.uid import CTImageStorage, ExplicitVRLittleEndian, generate_uid

    series = generate_uid()
    for k in range(data.shape[0]):
        ds = Dataset()
        ds.SOPClassUID = CTImageStorage
        ds.SOPInstanceUID = generate_uid()
        ds.StudyInstanceUID = "1.2.3.4"
        ds.SeriesInstanceUID = series
        ds.Modality = "CT"
        ds.InstanceNumber = k + 1
        ds.ImagePositionPatient = [0.0, 0.0, 2.0 * k]
        ds.ImageOrientationPatient = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0]
        ds.PixelSpacing = [1.0, 1.0]
        ds.SliceThickness = 2.0
        ds.Rows, ds.Columns = data.shape[1:]
        ds.SamplesPerPixel = 1
        ds.PhotometricInterpretation = "MONOCHROME2"
        ds.BitsAllocated, ds.BitsStored, ds.HighBit, ds.PixelRepresentation = 16, 16, 15, 1
        ds.PixelData = data[k].astype(np.int16).tobytes()
        ds.file_meta = FileMetaDataset()
        ds.file_meta.TransferSyntaxUID = ExplicitVRLittleEndian
        ds.file_meta.MediaStorageSOPClassUID = ds.SOPClassUID
        ds.file_meta.MediaStorageSOPInstanceUID = ds.SOPInstanceUID
        ds.save_as(folder / f"IM{k:04d}", enforce_file_format=True)


def snapshot(root: Path) -> dict[str, str]:
    """SHA-256 of every file under ``root`` (links followed), by relative path."""
    out = {}
    for p in sorted(root.rglob("*")):
        if p.is_file():
            out[str(p.relative_to(root))] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def assert_one_line_error(rc: int, err: str, *words: str) -> None:
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("dvao: error: "), err
    assert "Traceback" not in err
    for w in words:
        assert w in lines[0], err


def make_dataset(folder: Path, volumes: int = 3, tfs: int = 2, n: int = 16) -> Path:
    """A tiny dataset folder in the real item format (as ``dvao dataset build`` writes it)."""
    from dvao.data.item import Item, write_item
    from dvao.data.manifest import rebuild_manifest

    rng = np.random.default_rng(0)
    folder.mkdir(parents=True, exist_ok=True)
    for v in range(volumes):
        for k in range(tfs):
            intensity = rng.random((n, n, n), dtype=np.float32)
            opacity = (intensity > 0.5).astype(np.float32)
            name = f"vol{v}-{v:010d}-tf{k:03d}"
            meta = {
                "name": name,
                "source": {"path": f"/synthetic/vol{v}", "sha256": f"{v:064x}"},
                "tf_index": k,
                "seed": {"tf": k},
                "size": n,
                "spacing": [1.0, 1.0, 1.0],
                "gt": {
                    "seconds": 0.0,
                    "unit_mm": 1.0,
                    "diagonal_mm": float(np.sqrt(3) * n),
                    "settings": {"rays": 16},
                },
            }
            lut = np.zeros(4096, np.float32)
            lut[2048:] = 1
            points = np.array([[0, 0], [0.5, 0], [0.5, 1], [1, 1]])
            item = Item(intensity, opacity, 1 - 0.6 * opacity, lut, points, meta)
            write_item(folder / f"{name}.safetensors", item)
    rebuild_manifest(folder)
    return folder


TRAIN = ["--filters", "4", "--max-filters", "8", "--threads", "1", "--no-progress"]
"""Options of a tiny, quick ``dvao train``."""


def readable(path: Path) -> None:
    """Raise unless ``path`` (a final name, not a temporary) reads back whole."""
    from dvao.render.image import read_png
    from dvao.volume import read_volume

    name = path.name
    if name.endswith((".json", ".jsonl")):
        text = path.read_text(encoding="utf-8")
        for line in text.splitlines() if name.endswith(".jsonl") else [text]:
            if line.strip():
                json.loads(line)
    elif name.endswith(".png"):
        read_png(path)
    elif name.endswith(".safetensors"):
        from safetensors import safe_open

        with safe_open(str(path), framework="numpy") as f:
            for key in f.keys():
                f.get_tensor(key)
    elif name.endswith((".nrrd", ".nii.gz", ".nii", ".mha", ".npy")):
        read_volume(path)


def final_files(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.is_file() and ".part-" not in str(p)]


def run_killed(dvao, monkeypatch, argv, n) -> KillAtCommit | None:
    """Run ``dvao ARGV`` dying before its n-th commit; ``None`` when it committed fewer files."""
    killer = KillAtCommit(n)
    monkeypatch.setattr(atomic_module, "os", killer)
    try:
        rc, _, err = dvao(*argv)
    except Killed:
        return killer
    finally:
        monkeypatch.setattr(atomic_module, "os", os)
    assert rc == 0, err
    assert killer.calls < n
    return None
