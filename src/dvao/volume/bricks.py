"""Bricks with a halo: a volume split into cores that tile it and, around each, the halo of
voxels that a local operator (a convolutional network, a ray of bounded length) reads to compute
the core exactly.

A brick's ``outer`` box is its ``core`` grown by ``halo`` voxels on every side and clipped to the
volume. The cores start at multiples of ``align`` and every outer box starts at a multiple of
``align`` too (the low halo is rounded up to it), so an operator with strided layers sees each
voxel on the same lattice as in one piece; the high halo is exactly ``halo``. An operator whose
output at a voxel depends only on inputs within ``halo`` voxels along each axis (and on the
lattice) gives on the core of every brick what it gives on the whole volume.

>>> [(b.core, b.outer) for b in bricks((10, 4, 4), core=(4, 4, 4), halo=(2, 0, 0))][:2]
[(((0, 4), (0, 4), (0, 4)), ((0, 6), (0, 4), (0, 4))), (((4, 8), (0, 4), (0, 4)), ((2, 10), (0, 4), (0, 4)))]
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dvao.errors import DvaoError

Box3 = tuple[tuple[int, int], tuple[int, int], tuple[int, int]]
"""``((z0, z1), (y0, y1), (x0, x1))``, half-open voxel ranges."""


@dataclass(frozen=True)
class Brick:
    """One brick: ``core`` (the voxels it computes) inside ``outer`` (what it reads)."""

    core: Box3
    outer: Box3

    @property
    def inner(self) -> tuple[slice, slice, slice]:
        """The core as slices of an array holding the ``outer`` box."""
        return tuple(slice(c0 - o0, c1 - o0) for (c0, c1), (o0, _) in zip(self.core, self.outer))

    @property
    def core_slices(self) -> tuple[slice, slice, slice]:
        return tuple(slice(a, b) for a, b in self.core)

    @property
    def outer_slices(self) -> tuple[slice, slice, slice]:
        return tuple(slice(a, b) for a, b in self.outer)

    @property
    def outer_shape(self) -> tuple[int, int, int]:
        return tuple(b - a for a, b in self.outer)


def _three(value: int | tuple[int, ...], name: str) -> tuple[int, int, int]:
    t = (value,) * 3 if isinstance(value, int) else tuple(value)
    if len(t) != 3 or not all(isinstance(v, int) and not isinstance(v, bool) for v in t):
        raise DvaoError(f"{name} must be a whole number or three, got {value!r}")
    return t


def bricks(
    shape: tuple[int, int, int],
    core: int | tuple[int, int, int],
    halo: int | tuple[int, int, int],
    align: int = 1,
) -> list[Brick]:
    """The bricks of a volume of ``shape`` (z, y, x order, cores in C order).

    ``core``: brick core size per axis (rounded up to a multiple of ``align``; a core as large as
    the axis gives one brick along it). ``halo``: voxels each core reads beyond itself per axis.
    """
    shape = _three(shape, "shape")
    core = _three(core, "core")
    halo = _three(halo, "halo")
    if align < 1 or any(c < 1 for c in core) or any(h < 0 for h in halo) or min(shape) < 1:
        raise DvaoError(f"bricks need positive sizes, got core {core}, halo {halo}, align {align}")
    axes = []
    for n, c, h in zip(shape, core, halo):
        c = min(math.ceil(c / align) * align, math.ceil(n / align) * align)
        low = math.ceil(h / align) * align
        axes.append(
            [((a, min(a + c, n)), (max(0, a - low), min(n, a + c + h))) for a in range(0, n, c)]
        )
    return [
        Brick(tuple(p[0] for p in parts), tuple(p[1] for p in parts))
        for parts in itertools.product(*axes)
    ]


def brick_core_for(
    shape: tuple[int, int, int],
    halo: int | tuple[int, int, int],
    max_voxels: int,
    align: int = 1,
    max_splits: int = 64,
) -> tuple[int, int, int]:
    """The core size whose bricks (:func:`bricks`) each hold at most ``max_voxels`` voxels,
    halo included, with the fewest voxels computed in all (cores and halos); the whole volume
    when it fits. Refuses when no split of up to ``max_splits`` bricks per axis fits."""
    shape = _three(shape, "shape")
    halo = _three(halo, "halo")
    if math.prod(shape) <= max_voxels:
        return shape

    def options(n: int, h: int) -> list[tuple[int, int, int]]:
        """(core, outer, bricks) per number of splits along one axis."""
        out, seen = [], set()
        low = math.ceil(h / align) * align
        for k in range(1, max_splits + 1):
            c = math.ceil(math.ceil(n / k) / align) * align
            if c in seen:
                continue
            seen.add(c)
            out.append((c, min(n, c + low + h), math.ceil(n / c)))
            if c <= align:
                break
        return out

    best = None
    for cz, oz, kz in options(shape[0], halo[0]):
        for cy, oy, ky in options(shape[1], halo[1]):
            for cx, ox, kx in options(shape[2], halo[2]):
                if oz * oy * ox > max_voxels:
                    continue
                cost = kz * ky * kx * oz * oy * ox
                if best is None or cost < best[0]:
                    best = (cost, (cz, cy, cx))
    if best is None:
        raise DvaoError(
            f"no brick of at most {max_voxels} voxels holds the halo of {halo} voxels; "
            "use larger bricks"
        )
    return best[1]


def apply_in_bricks(
    fn: Callable[[Brick], np.ndarray],
    bricks_: list[Brick],
    out: np.ndarray,
    *,
    progress: Callable[[int, int], None] | None = None,
    stored: Callable[[Brick], None] | None = None,
) -> np.ndarray:
    """``out[core] = fn(brick)[inner]`` for every brick; ``fn`` returns its ``outer`` box.

    ``out`` may be any array that takes slice assignment (a ``numpy.memmap`` or a zarr array keeps
    memory to one brick's). ``progress(done, total)`` after each brick; ``stored(brick)`` once its
    core is in ``out`` (a journal of finished bricks).
    """
    total = len(bricks_)
    for done, brick in enumerate(bricks_):
        result = fn(brick)
        if result.shape != brick.outer_shape:
            raise DvaoError(f"a brick's result has shape {result.shape}, not {brick.outer_shape}")
        out[brick.core_slices] = result[brick.inner]
        if stored is not None:
            stored(brick)
        if progress is not None:
            progress(done + 1, total)
    return out


__all__ = ["Box3", "Brick", "apply_in_bricks", "brick_core_for", "bricks"]
