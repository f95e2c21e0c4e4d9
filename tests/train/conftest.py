"""A tiny synthetic dataset folder (16³ items from 3 'volumes'), written with the real item format."""

from __future__ import annotations

import numpy as np
import pytest

from dvao.data.item import Item, write_item
from dvao.data.manifest import rebuild_manifest


def make_synthetic_dataset(folder, volumes: int = 3, tfs: int = 2, n: int = 16, seed: int = 0):
    """Items whose AO is a smooth function of the opacity (learnable, deterministic)."""
    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True, exist_ok=True)
    for v in range(volumes):
        for k in range(tfs):
            z, y, x = np.meshgrid(*[np.linspace(-1, 1, n)] * 3, indexing="ij")
            c = rng.uniform(-0.4, 0.4, size=3)
            r = np.sqrt((z - c[0]) ** 2 + (y - c[1]) ** 2 + (x - c[2]) ** 2)
            intensity = np.clip(1.2 - r + 0.05 * rng.standard_normal(r.shape), 0, 1).astype(
                np.float32
            )
            opacity = (intensity > 0.5).astype(np.float32)
            ao = (1 - 0.6 * opacity).astype(np.float32)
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
            write_item(
                folder / f"{name}.safetensors",
                Item(
                    intensity,
                    opacity,
                    ao,
                    lut,
                    np.array([[0, 0], [0.5, 0], [0.5, 1], [1, 1]]),
                    meta,
                ),
            )
    return rebuild_manifest(folder)


@pytest.fixture
def synthetic_data(tmp_path):
    folder = tmp_path / "data"
    make_synthetic_dataset(folder)
    return folder
