"""The :class:`TransferFunction` type, its lookup table and classification.

A transfer function (TF) maps normalised intensity ``v ∈ [0, 1]`` to opacity and colour by
piecewise-linear interpolation between control points. The paper's two raw representations
(Sect. 3.1) are both here: the point set ``S`` (:attr:`TransferFunction.opacity_points`) and the
discretised texture ``T`` (:meth:`TransferFunction.lookup_table`, 4096 texels by default).

Lookup table convention (``docs/ao.md``, "Ground truth"): texel ``t`` holds the opacity at
intensity ``t / (R − 1)``, and reading it at intensity ``v`` interpolates linearly between the two
nearest texels, clamped at both ends.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dvao.errors import DvaoError

TEXELS = 4096
"""Default lookup-table resolution (the paper's TF texture size)."""


def _as_points(points: Any, width: int, what: str) -> np.ndarray:
    arr = np.asarray(points, dtype=np.float64)
    if arr.size == 0:
        return np.zeros((0, width), dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != width:
        raise DvaoError(f"{what} must be rows of {width} numbers, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise DvaoError(f"{what} contain NaN or infinite numbers")
    return arr


@dataclass
class TransferFunction:
    """A piecewise-linear transfer function over normalised intensity.

    Attributes:
        opacity_points: ``(n, 2)`` rows ``(x, opacity)``, ``x`` in ``[0, 1]`` strictly increasing
            (a repeated ``x`` is allowed once, for a step), opacity in ``[0, 1]``. At least 1 row.
            Outside the first and last ``x`` the end values hold.
        color_points: ``(m, 4)`` rows ``(x, r, g, b)`` in ``[0, 1]``; empty means white.
        data_range: ``(low, high)`` data values that ``x = 0`` and ``x = 1`` stand for, when the
            TF was made for a particular volume (kept for export in data space); else ``None``.
        name: free text.
        meta: provenance, e.g. the random generator's settings and seed.
    """

    opacity_points: np.ndarray
    color_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    data_range: tuple[float, float] | None = None
    name: str = ""
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        op = _as_points(self.opacity_points, 2, "opacity points")
        if len(op) == 0:
            raise DvaoError("a transfer function needs at least one opacity point")
        cp = _as_points(self.color_points, 4, "colour points")
        for arr, what in ((op, "opacity"), (cp, "colour")):
            if len(arr) == 0:
                continue
            x = arr[:, 0]
            if x.min() < 0 or x.max() > 1:
                raise DvaoError(
                    f"{what} point positions must lie in [0, 1] (normalised intensity), got "
                    f"{x.min():.6g} … {x.max():.6g}"
                )
            if np.any(np.diff(x) < 0):
                raise DvaoError(f"{what} point positions must be sorted in increasing order")
            if np.any(x[2:] == x[:-2]):
                raise DvaoError(f"{what} points repeat one position more than twice")
            vals = arr[:, 1:]
            if vals.min() < 0 or vals.max() > 1:
                raise DvaoError(
                    f"{what} values must lie in [0, 1], got {vals.min():.6g} … {vals.max():.6g}"
                )
        self.opacity_points = op
        self.color_points = cp
        if self.data_range is not None:
            lo, hi = (float(v) for v in self.data_range)
            if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
                raise DvaoError(
                    f"data range must be two finite numbers low < high, got {self.data_range}"
                )
            self.data_range = (lo, hi)

    def opacity(self, v: np.ndarray | float) -> np.ndarray:
        """Exact piecewise-linear opacity at normalised intensity ``v`` (no rasterisation)."""
        x, y = self.opacity_points[:, 0], self.opacity_points[:, 1]
        return _interp_steps(np.asarray(v, dtype=np.float64), x, y)

    def color(self, v: np.ndarray | float) -> np.ndarray:
        """RGB at normalised intensity ``v``, shape ``v.shape + (3,)``."""
        v = np.asarray(v, dtype=np.float64)
        if len(self.color_points) == 0:
            return np.ones(v.shape + (3,))
        x = self.color_points[:, 0]
        return np.stack([_interp_steps(v, x, self.color_points[:, c]) for c in (1, 2, 3)], -1)

    def lookup_table(self, texels: int = TEXELS) -> np.ndarray:
        """The opacity texture ``T``: float32 ``(texels,)``, texel ``t`` at intensity ``t/(texels−1)``."""
        if texels < 2:
            raise DvaoError(f"a lookup table needs at least 2 texels, got {texels}")
        return self.opacity(np.linspace(0.0, 1.0, texels)).astype(np.float32)

    def color_table(self, texels: int = TEXELS) -> np.ndarray:
        """The colour texture: float32 ``(texels, 3)``."""
        return self.color(np.linspace(0.0, 1.0, texels)).astype(np.float32)

    @property
    def is_transparent(self) -> bool:
        """True when every intensity maps to opacity 0."""
        return bool(self.opacity_points[:, 1].max() <= 0.0)

    def to_normalized(self, low: float, high: float) -> TransferFunction:
        """Re-express a TF whose ``x`` are data values in ``[low, high]`` → normalised ``[0, 1]``.

        Used for data-space TF files: a point at data value ``d`` moves to ``(d − low)/(high − low)``
        of the volume's normalisation. Points that fall outside ``[0, 1]`` are clipped there with
        the TF's value at the boundary, which is exact because normalised intensities are clipped.
        """
        if self.data_range is None:
            raise DvaoError("this transfer function carries no data range")
        d_lo, d_hi = self.data_range

        def remap(points: np.ndarray) -> np.ndarray:
            if len(points) == 0:
                return points
            data_x = d_lo + points[:, 0] * (d_hi - d_lo)
            new_x = (data_x - low) / (high - low)
            # Sample the TF at the new boundaries so clipping keeps it exact.
            xs = np.concatenate([[0.0], new_x[(new_x > 0) & (new_x < 1)], [1.0]])
            old = (low + xs * (high - low) - d_lo) / (d_hi - d_lo)
            vals = np.stack(
                [_interp_steps(old, points[:, 0], points[:, c]) for c in range(1, points.shape[1])],
                -1,
            )
            return np.column_stack([xs, vals])

        return TransferFunction(
            remap(self.opacity_points),
            remap(self.color_points),
            data_range=(low, high),
            name=self.name,
            meta=dict(self.meta),
        )


def _interp_steps(v: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Piecewise-linear interpolation through ``(x, y)``, clamped at both ends.

    ``x`` is non-decreasing; two points at one ``x`` make a step, which is right-continuous (at the
    step's position the value is the right-hand one).
    """
    v = np.asarray(v, dtype=np.float64)
    if len(x) == 1:
        return np.full(v.shape, y[0], dtype=np.float64)
    i1 = np.clip(np.searchsorted(x, v, side="right"), 1, len(x) - 1)
    i0 = i1 - 1
    dx = x[i1] - x[i0]
    t = np.where(dx > 0, (v - x[i0]) / np.where(dx > 0, dx, 1.0), 1.0)
    t = np.clip(t, 0.0, 1.0)
    return y[i0] + t * (y[i1] - y[i0])


FAST_LOOKUP = 1 << 16
"""Inputs of at least this many float32 values with a float32 table are read by a parallel
numba kernel (the same float32 operations in the same order, so the same bits; about 10× faster
than the NumPy passes on a 256³ volume); smaller ones by NumPy, without a compilation."""


def lookup(lut: np.ndarray, intensity: np.ndarray) -> np.ndarray:
    """Read a lookup table at normalised intensities with linear interpolation, clamped."""
    n = len(lut)
    if (
        n >= 2
        and isinstance(intensity, np.ndarray)
        and intensity.dtype == np.float32
        and intensity.size >= FAST_LOOKUP
        and lut.dtype == np.float32
    ):
        from dvao.tf._lookup import lookup_float32

        return lookup_float32(np.ascontiguousarray(lut), intensity)
    pos = np.clip(np.asarray(intensity, dtype=np.float32), 0.0, 1.0) * np.float32(n - 1)
    i0 = np.minimum(pos.astype(np.int64), n - 2)
    frac = pos - i0.astype(np.float32)
    return (lut[i0] * (1 - frac) + lut[i0 + 1] * frac).astype(np.float32)


def classify(intensity: np.ndarray, tf: TransferFunction, texels: int = TEXELS) -> np.ndarray:
    """The opacity volume (the paper's implicit, "preclassified" representation).

    Args:
        intensity: normalised intensities in ``[0, 1]``, any shape (usually ``[z, y, x]``).
        tf: the transfer function (normalised space).
        texels: lookup-table resolution.

    Returns:
        float32 opacities of the same shape, read from the TF's lookup table.
    """
    return lookup(tf.lookup_table(texels), intensity)


def opacity_bounding_box(opacity: np.ndarray, threshold: float = 0.0):
    """The smallest box holding every voxel with opacity above ``threshold``.

    Returns ``((z0, z1), (y0, y1), (x0, x1))`` (half-open), or ``None`` when nothing is above.
    """
    mask = opacity > threshold
    if not mask.any():
        return None
    box = []
    for axis in range(3):
        other = tuple(a for a in range(3) if a != axis)
        idx = np.flatnonzero(mask.any(axis=other))
        box.append((int(idx[0]), int(idx[-1]) + 1))
    return tuple(box)
