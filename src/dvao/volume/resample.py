"""Cropping and trilinear resizing on the voxel-centre grid."""

from __future__ import annotations

import numpy as np

from dvao.errors import DvaoError

Box = tuple[tuple[int, int], tuple[int, int], tuple[int, int]]
"""A crop box ``((z0, z1), (y0, y1), (x0, x1))``: half-open index ranges per array axis."""


def crop(data: np.ndarray, box: Box) -> np.ndarray:
    """``data[z0:z1, y0:y1, x0:x1]`` as a contiguous copy."""
    (z0, z1), (y0, y1), (x0, x1) = box
    return np.ascontiguousarray(data[z0:z1, y0:y1, x0:x1])


def resize_trilinear(data: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """Resize a ``[z, y, x]`` array to ``shape`` with trilinear interpolation.

    Voxel centres are aligned as cell centres (``align_corners=False``): the resized array covers
    the same box as the input, which is what keeps an AO volume on its source's world box.
    """
    shape = tuple(int(s) for s in shape)
    if len(shape) != 3 or min(shape) < 1:
        raise DvaoError(f"target shape must be three positive sizes, got {shape}")
    if tuple(data.shape) == shape:
        return np.ascontiguousarray(data, dtype=np.float32)
    import torch
    import torch.nn.functional as F

    t = torch.from_numpy(np.ascontiguousarray(data, dtype=np.float32))[None, None]
    out = F.interpolate(t, size=shape, mode="trilinear", align_corners=False)
    return out[0, 0].numpy()


def box_spacing(box: Box, spacing: tuple[float, float, float], shape: tuple[int, int, int]):
    """Voxel size ``(dz, dy, dx)`` in mm after resizing the cropped ``box`` to ``shape``."""
    return tuple((hi - lo) * s / n for (lo, hi), s, n in zip(box, spacing, shape))
