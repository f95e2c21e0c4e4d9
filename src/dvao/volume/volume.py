"""The :class:`Volume` type and intensity normalisation.

Coordinate conventions (shared by the AO engine, the renderer and the viewer)
-----------------------------------------------------------------------------
*Array.* ``Volume.data`` is a C-ordered float32 array indexed ``[z, y, x]``: ``x`` is the last
(fastest) axis. ``spacing`` is ``(dz, dy, dx)`` in millimetres, in the same axis order.

*Physical (patient) space.* ``origin`` and ``direction`` follow ITK/DICOM (LPS) conventions, in
``(x, y, z)`` order as SimpleITK does: the centre of voxel ``[k, j, i]`` lies at
``origin + direction @ ((i, j, k) * (dx, dy, dz))``, where ``direction`` is a row-major 3×3 matrix
whose columns are the physical directions of the index axes ``i`` (x), ``j`` (y) and ``k`` (z).
Writers keep these so that an AO volume written by dvao overlays its source in 3D Slicer or
ParaView.

*World space of AO and rendering* (``docs/ao.md``, "World frame"). The world unit is the
smallest voxel spacing, so per-axis world spacing is ``s = spacing / min(spacing)``. Voxel
``[k, j, i]`` has its centre at world ``((i + 0.5)·sx, (j + 0.5)·sy, (k + 0.5)·sz)``; the volume
fills the box ``(0, B)`` with ``B = (X·sx, Y·sy, Z·sz)``. World vectors are written ``(x, y, z)``.
Origin and direction do not enter AO or rendering: both work in this box.

*Intensities.* Transfer functions act on intensities normalised to ``[0, 1]``
(:func:`normalize`); the rule that was used is recorded in ``meta["normalization"]``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dvao.errors import DvaoError

IDENTITY_DIRECTION = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


@dataclass
class Volume:
    """A scalar volume with its geometry.

    Attributes:
        data: float32 array ``[z, y, x]``.
        spacing: voxel size ``(dz, dy, dx)`` in mm.
        origin: physical position ``(x, y, z)`` (LPS, mm) of the centre of voxel ``[0, 0, 0]``.
        direction: row-major 3×3 direction cosines (columns = index axes i, j, k), 9 floats.
        meta: provenance: ``source`` (path), ``dtype`` (stored type), ``value_range``
            (stored min and max), ``modality`` when known, ``normalization`` once normalised.
    """

    data: np.ndarray
    spacing: tuple[float, float, float] = (1.0, 1.0, 1.0)
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    direction: tuple[float, ...] = IDENTITY_DIRECTION
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        data = np.asarray(self.data)
        if data.ndim != 3:
            raise DvaoError(f"a volume needs 3 dimensions, got shape {tuple(data.shape)}")
        if min(data.shape) < 2:
            raise DvaoError(
                f"a volume needs at least 2 voxels along every axis, got shape [z, y, x] = "
                f"{list(data.shape)}"
            )
        if not np.issubdtype(data.dtype, np.number) or np.issubdtype(
            data.dtype, np.complexfloating
        ):
            raise DvaoError(f"voxel type {data.dtype} is not a real number type")
        if not (data.dtype == np.float32 and data.flags.c_contiguous):  # a float32 copy is made
            from dvao.resources import available_memory

            need, have = data.size * 4, available_memory()
            if have is not None and need > have:
                raise DvaoError(
                    f"a {list(data.shape)} volume takes {need / 2**30:.1f} GiB as float32, but "
                    f"only {have / 2**30:.1f} GiB are available; crop or resample it"
                )
        self.data = np.ascontiguousarray(data, dtype=np.float32)
        spacing = tuple(float(s) for s in self.spacing)
        if len(spacing) != 3 or not all(np.isfinite(s) and s > 0 for s in spacing):
            shown = ", ".join(f"{s:g}" for s in spacing)
            raise DvaoError(f"spacing (dz, dy, dx) must be three positive numbers, got ({shown})")
        self.spacing = spacing  # type: ignore[assignment]
        self.origin = tuple(float(o) for o in self.origin)  # type: ignore[assignment]
        direction = tuple(float(d) for d in np.asarray(self.direction, dtype=float).ravel())
        if len(direction) != 9:
            raise DvaoError(f"direction must be a 3x3 matrix, got {len(direction)} values")
        self.direction = direction

    @property
    def shape(self) -> tuple[int, int, int]:
        """Array shape ``(Z, Y, X)``."""
        return tuple(self.data.shape)  # type: ignore[return-value]

    @property
    def world_spacing(self) -> tuple[float, float, float]:
        """Per-axis world spacing ``(sz, sy, sx) = spacing / min(spacing)``."""
        m = min(self.spacing)
        return tuple(s / m for s in self.spacing)  # type: ignore[return-value]

    @property
    def extent_mm(self) -> tuple[float, float, float]:
        """Physical size ``(Z·dz, Y·dy, X·dx)`` of the box the volume fills."""
        return tuple(n * s for n, s in zip(self.shape, self.spacing))  # type: ignore[return-value]

    def with_data(self, data: np.ndarray, **meta: Any) -> Volume:
        """A copy on the same grid with other voxel values (e.g. an AO volume)."""
        if tuple(np.shape(data)) != self.shape:
            raise DvaoError(f"data of shape {np.shape(data)} does not fit grid {self.shape}")
        return dataclasses.replace(self, data=data, meta={**self.meta, **meta})


def check_finite(data: np.ndarray, what: str = "volume") -> None:
    """Raise :class:`DvaoError` when ``data`` holds NaN or infinite values."""
    if not np.all(np.isfinite(data)):
        bad = int(np.count_nonzero(~np.isfinite(data)))
        raise DvaoError(
            f"{what} holds {bad} NaN or infinite voxel(s); replace them (e.g. with the background "
            "value) before using it"
        )


def normalize(volume: Volume, window: tuple[float, float] | None = None) -> Volume:
    """Map intensities to ``[0, 1]``.

    Args:
        volume: the volume; NaN or infinite voxels are refused.
        window: ``(low, high)`` in data values; values outside are clipped. ``None`` uses the
            min–max over the volume. ``(-1024, 3071)`` on HU data gives the authors'
            stored-value / 4095 rule (stored = HU + 1024).

    Returns:
        A new volume with float32 values in ``[0, 1]`` and ``meta["normalization"]`` set to
        ``{"rule": "minmax" | "window", "low": ..., "high": ...}``. A constant volume maps to 0.
    """
    check_finite(volume.data)
    if window is None:
        low, high, rule = float(volume.data.min()), float(volume.data.max()), "minmax"
    else:
        low, high, rule = float(window[0]), float(window[1]), "window"
        if not (np.isfinite(low) and np.isfinite(high) and high > low):
            raise DvaoError(f"window must be two finite numbers low < high, got {window}")
    out = normalized_values(volume.data, low, high)
    norm = {"rule": rule, "low": low, "high": high}
    return volume.with_data(out, normalization=norm)


def normalized_values(data: np.ndarray, low: float, high: float) -> np.ndarray:
    """float32 ``(data − low) / (high − low)`` clipped to ``[0, 1]`` (0 where ``high ≤ low``): the
    voxel rule of :func:`normalize`, also applied brick by brick to volumes read in chunks."""
    data = np.asarray(data, dtype=np.float32)
    scale = high - low
    if not scale > 0:
        return np.zeros(data.shape, np.float32)
    out = (data - np.float32(low)) * np.float32(1.0 / scale)
    np.clip(out, 0.0, 1.0, out=out)
    return out.astype(np.float32, copy=False)


def normalization_of(volume: Volume) -> dict[str, Any]:
    """The normalisation rule recorded on ``volume`` (raises if it was never normalised)."""
    try:
        return dict(volume.meta["normalization"])
    except KeyError:
        raise DvaoError("volume is not normalised; call dvao.volume.normalize first") from None
