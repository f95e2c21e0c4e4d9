"""A volume resampled onto a grid of a given longest axis: a scan in its own right.

The resampled volume covers the same world box as the source (voxel centres as cell centres, as
:func:`dvao.volume.resize_trilinear`), so its spacing grows by the shrink factor along each axis.
Everything downstream treats it exactly as if the user had loaded that file: the AO world unit is
its smallest spacing and the AO reach 10 % of its diagonal (``docs/ao.md``).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from dvao.errors import DvaoError
from dvao.volume.resample import resize_trilinear
from dvao.volume.volume import Volume


def grid_shape(shape: tuple[int, int, int], longest: int) -> tuple[int, int, int]:
    """``shape`` scaled (up or down) so that its longest axis has ``longest`` voxels (≥ 2 each)."""
    if isinstance(longest, bool) or not isinstance(longest, int | np.integer) or longest < 2:
        raise DvaoError(f"a grid's longest axis must be a whole number ≥ 2, got {longest!r}")
    factor = longest / max(shape)
    return tuple(max(2, round(n * factor)) for n in shape)  # type: ignore[return-value]


def extent_grid_shape(
    shape: tuple[int, int, int], spacing: tuple[float, float, float], longest: int
) -> tuple[int, int, int]:
    """A grid of near-cubic voxels on the world box of ``shape`` × ``spacing``: the longest
    physical axis gets ``longest`` voxels, each other axis as many as its extent holds (≥ 2),
    never more than it has (the grid coarsens, never refines).

    >>> extent_grid_shape((46, 512, 512), (3.0, 0.84, 0.84), 64)  # a thick-slice CT
    (21, 64, 64)
    >>> extent_grid_shape((46, 512, 512), (3.0, 0.84, 0.84), 256)
    (46, 256, 256)
    """
    grid_shape(shape, longest)  # the same check of ``longest``
    extent = [n * float(s) for n, s in zip(shape, spacing)]
    edge = max(extent) / longest
    return tuple(min(n, max(2, round(e / edge))) for n, e in zip(shape, extent))  # type: ignore[return-value]


def resample_to_grid(volume: Volume, longest: int, *, by_extent: bool = False) -> Volume:
    """``volume`` resampled trilinearly so that its longest axis has ``longest`` voxels.

    The world box is kept: spacing ``s' = s · n / n'`` per axis. Returns the volume itself when
    it already has that shape. ``meta["grid"]`` records the longest axis.

    >>> import numpy as np
    >>> v = Volume(np.zeros((10, 20, 40), np.float32), spacing=(1.0, 1.0, 1.0))
    >>> resample_to_grid(v, 20).shape, resample_to_grid(v, 20).spacing
    ((5, 10, 20), (2.0, 2.0, 2.0))

    ``by_extent``: the grid of :func:`extent_grid_shape` (near-cubic voxels on an anisotropic
    scan, never finer than the scan) instead of the voxel counts scaled alike.
    """
    if by_extent:
        shape = extent_grid_shape(volume.shape, volume.spacing, longest)
    else:
        shape = grid_shape(volume.shape, longest)
    if shape == tuple(volume.shape):
        return volume.with_data(volume.data, grid=int(longest))
    spacing = tuple(float(s) * n / m for s, n, m in zip(volume.spacing, volume.shape, shape))
    data = resize_trilinear(volume.data, shape)
    # The first voxel centre moves by half the change of spacing along each index axis (i, j, k
    # = x, y, z; spacing is stored z, y, x), turned into world space by the direction cosines.
    shift = (np.asarray(spacing[::-1]) - np.asarray(volume.spacing[::-1])) / 2
    origin = tuple(np.asarray(volume.origin) + np.reshape(volume.direction, (3, 3)) @ shift)
    return dataclasses.replace(
        volume,
        data=data,
        spacing=spacing,
        origin=origin,
        meta={**volume.meta, "grid": int(longest)},
    )
