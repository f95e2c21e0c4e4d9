"""The world frame of a grid (``docs/ao.md``, "World frame"): lengths in world units of ``unit``
mm (default the grid's smallest spacing), the volume filling the box ``(0, B)``.

The one rule behind the AO rays (:func:`dvao.ao.ray_geometry`) and the renderer's textures
(:func:`dvao.render.textures.world_box`); the viewer's front end (``volume.ts``, ``worldBox``) is
checked against the same cases
(``viewer/frontend/test/world_box_cases.json``, read by ``tests/volume/test_world_box.py``).
"""

from __future__ import annotations

import math

from dvao.errors import DvaoError


def world_frame(
    shape: tuple[int, int, int], spacing, unit: float | None = None
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """World voxel size ``(sz, sy, sx)`` = spacing / unit and box ``(Bz, By, Bx)`` = shape · that,
    for a ``[Z, Y, X]`` grid with spacing ``(dz, dy, dx)`` in mm; ``unit`` defaults to
    ``min(spacing)``."""
    spacing = tuple(float(s) for s in spacing)
    if len(spacing) != 3 or not all(math.isfinite(s) and s > 0 for s in spacing):
        raise DvaoError(f"spacing must be three positive numbers (dz, dy, dx) in mm, got {spacing}")
    unit = min(spacing) if unit is None else float(unit)
    if not (math.isfinite(unit) and unit > 0):
        raise DvaoError(f"unit must be a positive length in mm, got {unit}")
    s = tuple(sp / unit for sp in spacing)
    box = tuple(n * sa for n, sa in zip(shape, s))
    return s, box  # type: ignore[return-value]
