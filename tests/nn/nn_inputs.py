"""Inputs for the network tests: a random volume, a random trapezoid TF, all representations."""

from __future__ import annotations

import numpy as np
import torch

from dvao.tf.transfer_function import TransferFunction, classify


def sample_inputs(
    size: int, batch: int = 1, seed: int = 0, points: int = 8
) -> dict[str, torch.Tensor]:
    """A smooth random intensity volume and a one-trapezoid TF in every representation."""
    rng = np.random.default_rng(seed)
    out: dict[str, list[np.ndarray]] = {
        k: [] for k in ("intensity", "opacity", "tf_texture", "tf_points", "tf_points_mask")
    }
    zz, yy, xx = np.meshgrid(*(np.linspace(0, 1, size),) * 3, indexing="ij")
    for _ in range(batch):
        c = rng.uniform(0.3, 0.7, 3)
        r = np.sqrt((zz - c[0]) ** 2 + (yy - c[1]) ** 2 + (xx - c[2]) ** 2)
        vol = np.clip(1.0 - r + 0.05 * rng.standard_normal(r.shape), 0, 1).astype(np.float32)
        lo = rng.uniform(0.4, 0.6)
        pts = np.array(
            [[0.0, 0.0], [lo, 0.0], [lo + 0.05, 0.8], [lo + 0.15, 0.8], [lo + 0.2, 0.0], [1.0, 0.0]]
        )
        tf = TransferFunction(pts)
        padded = np.zeros((points, 2), np.float32)
        padded[: len(pts)] = pts
        mask = np.zeros(points, bool)
        mask[: len(pts)] = True
        out["intensity"].append(vol[None])
        out["opacity"].append(classify(vol, tf)[None])
        out["tf_texture"].append(tf.lookup_table())
        out["tf_points"].append(padded)
        out["tf_points_mask"].append(mask)
    return {k: torch.from_numpy(np.stack(v)) for k, v in out.items()}


def inputs_for(model, inputs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    return {k: inputs[k] for k in model.inputs}
