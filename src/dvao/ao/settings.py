"""Settings of the ambient occlusion ray marcher and the ray geometry they imply.

All lengths in :class:`AOSettings` are in *world units*. By default the world unit is the
grid's smallest voxel spacing (``docs/ao.md``, "World frame"); a caller that computes AO on
a resampled grid passes ``unit`` (mm per world unit) and ``diagonal`` (mm) of the original
volume instead, so that the ray length and step keep their meaning (see :func:`ray_geometry`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from dvao.errors import DvaoError
from dvao.volume.world import world_frame

MAX_RAYS = 1 << 16
"""Upper bound on rays per voxel (beyond it the estimate is converged and the tables get huge)."""


@dataclass(frozen=True)
class AOSettings:
    """How AO rays are cast and marched (defaults: the ground truth of the paper)."""

    rays: int = 512
    """Number of ray directions per voxel (one shared set for every voxel)."""
    step: float = 0.5
    """Distance Δ between samples along a ray, in world units."""
    offset: float = 1.5
    """Distance of the first sample from the voxel centre (3 Δ_ref), in world units."""
    ray_length_factor: float = 0.1
    """Rays take ``ceil(factor · diagonal / step)`` samples at most (10 % of the diagonal)."""
    directions: str = "fibonacci"
    """``"fibonacci"`` (spherical Fibonacci set), ``"rotated"`` (that set under a seeded random
    rotation) or ``"random"`` (uniform on the sphere, seeded)."""
    seed: int | None = None
    """Seed of the ``"rotated"`` and ``"random"`` sets (required for them; ignored for Fibonacci)."""
    early_stop: float = 0.99
    """A ray stops before a sample once its accumulated occlusion is at least this value."""
    reference_step: float = 0.5
    """Step the TF's opacities refer to; other steps use ``α' = 1 − (1 − α)^(step/reference_step)``."""

    def __post_init__(self) -> None:
        if isinstance(self.rays, bool) or not isinstance(self.rays, int | np.integer):
            raise DvaoError(f"rays must be a whole number, got {self.rays!r}")
        if not 1 <= self.rays <= MAX_RAYS:
            raise DvaoError(f"rays must be between 1 and {MAX_RAYS}, got {self.rays}")
        for name in ("step", "reference_step"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise DvaoError(f"{name} must be a positive number of world units, got {v!r}")
        if not (math.isfinite(self.offset) and self.offset >= 0):
            raise DvaoError(
                f"offset must be a non-negative number of world units, got {self.offset!r}"
            )
        if not (math.isfinite(self.ray_length_factor) and self.ray_length_factor > 0):
            raise DvaoError(f"ray_length_factor must be positive, got {self.ray_length_factor!r}")
        if self.directions not in ("fibonacci", "rotated", "random"):
            raise DvaoError(
                f"directions must be 'fibonacci', 'rotated' or 'random', got {self.directions!r}"
            )
        if self.directions != "fibonacci" and self.seed is None:
            raise DvaoError(
                f"directions={self.directions!r} needs an explicit seed (AOSettings(seed=...))"
            )
        if not (math.isfinite(self.early_stop) and 0 < self.early_stop <= 1):
            raise DvaoError(f"early_stop must lie in (0, 1], got {self.early_stop!r}")
        object.__setattr__(self, "rays", int(self.rays))

    def replace(self, **changes) -> AOSettings:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        """Plain-JSON form, recorded with every AO result."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> AOSettings:
        """Inverse of :meth:`to_dict` (unknown keys are refused)."""
        names = {f.name for f in dataclasses.fields(cls)}
        extra = set(d) - names
        if extra:
            raise DvaoError(f"unknown AO settings: {sorted(extra)}")
        return cls(**d)


@dataclass(frozen=True)
class RayGeometry:
    """The world-space frame that one AO computation marches in (all lengths in world units)."""

    world_spacing: tuple[float, float, float]
    """Voxel size ``(sz, sy, sx)`` = spacing / unit."""
    box: tuple[float, float, float]
    """The volume's box ``(Bz, By, Bx)``; samples must lie strictly inside ``(0, B)``."""
    diagonal: float
    """The diagonal the ray length refers to."""
    samples: int
    """``n = ceil(ray_length_factor · diagonal / step)``: most samples a ray takes."""
    offset: float
    step: float


def ray_geometry(
    shape: tuple[int, int, int],
    spacing: tuple[float, float, float],
    settings: AOSettings,
    unit: float | None = None,
    diagonal: float | None = None,
) -> RayGeometry:
    """Resolve world spacing, box and sample count for a grid.

    Args:
        shape: ``(Z, Y, X)``.
        spacing: ``(dz, dy, dx)`` in mm.
        settings: the ray settings (lengths in world units).
        unit: mm per world unit; default ``min(spacing)``. A dataset builder working on a
            cropped, resampled grid passes ``min(original spacing)``.
        diagonal: mm; the diagonal that ``ray_length_factor`` multiplies; default this grid's box
            diagonal. A dataset builder passes the original full volume's diagonal.
    """
    s, box = world_frame(shape, spacing, unit)
    if diagonal is None:
        diag = math.sqrt(sum(b * b for b in box))
    else:
        if not (math.isfinite(float(diagonal)) and diagonal > 0):
            raise DvaoError(f"diagonal must be a positive length in mm, got {diagonal}")
        diag = float(diagonal) / (min(float(v) for v in spacing) if unit is None else unit)
    n = math.ceil(settings.ray_length_factor * diag / settings.step)
    if n < 1:
        n = 1
    if n > 1 << 16:
        raise DvaoError(
            f"rays would take {n} samples each (ray length {settings.ray_length_factor * diag:.4g} "
            f"world units, step {settings.step}); use a larger step or shorter rays"
        )
    return RayGeometry(s, box, diag, n, float(settings.offset), float(settings.step))


def corrected_lut(lut: np.ndarray, settings: AOSettings) -> np.ndarray:
    """The opacity table for the chosen step: ``α' = 1 − (1 − α)^(step/reference_step)``.

    The correction is applied to the texels, then read with linear interpolation like the
    uncorrected table; the difference from correcting each interpolated sample is below the
    table's own interpolation error (second order in the 1/4095 texel width).
    """
    lut = np.asarray(lut, dtype=np.float32)
    if settings.step == settings.reference_step:
        return np.ascontiguousarray(lut)
    e = settings.step / settings.reference_step
    out = 1.0 - np.power(1.0 - lut.astype(np.float64), e)
    return np.ascontiguousarray(np.clip(out, 0.0, 1.0), dtype=np.float32)


def check_inputs(intensity: np.ndarray, lut: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Validate the public inputs once; return contiguous float32 copies (or views)."""
    intensity = np.asarray(intensity)
    if intensity.ndim != 3 or min(intensity.shape) < 1:
        raise DvaoError(
            f"intensity must be a non-empty 3D array [z, y, x], got shape {intensity.shape}"
        )
    if not np.issubdtype(intensity.dtype, np.number) or np.issubdtype(
        intensity.dtype, np.complexfloating
    ):
        raise DvaoError(f"intensity must hold real numbers, got {intensity.dtype}")
    intensity = np.ascontiguousarray(intensity, dtype=np.float32)
    if not np.all(np.isfinite(intensity)):
        raise DvaoError("intensity holds NaN or infinite values")
    lo, hi = float(intensity.min()), float(intensity.max())
    if lo < -1e-6 or hi > 1 + 1e-6:
        raise DvaoError(
            f"intensity must be normalised to [0, 1] (dvao.volume.normalize), got {lo:.6g} … {hi:.6g}"
        )
    lut = np.asarray(lut)
    if lut.ndim != 1 or lut.shape[0] < 2:
        raise DvaoError(
            f"the opacity lookup table must be 1D with at least 2 texels, got shape {lut.shape}"
        )
    lut = np.ascontiguousarray(lut, dtype=np.float32)
    if not np.all(np.isfinite(lut)) or lut.min() < 0 or lut.max() > 1:
        raise DvaoError("the opacity lookup table must hold finite opacities in [0, 1]")
    return intensity, lut


GROUND_TRUTH = AOSettings()
"""The paper's ground-truth settings (512 Fibonacci rays, Δ = 0.5, offset 1.5, 10 % of the diagonal)."""
