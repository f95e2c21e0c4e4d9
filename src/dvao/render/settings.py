"""The settings of a rendered image, all but the camera (``docs/rendering.md``)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from dvao.errors import DvaoError
from dvao.tf.transfer_function import TEXELS

MAX_PIXELS = 8192 * 8192


@dataclass(frozen=True)
class RenderSettings:
    """Everything but the camera that fixes a rendered image."""

    width: int = 512
    """Image width in pixels."""
    height: int = 512
    """Image height in pixels."""
    step: float = 0.5
    """Sampling distance Δ along a ray, world units (smallest voxel spacing)."""
    shading: bool = True
    """Gradient-based Blinn–Phong shading on or off."""
    ambient: float = 0.4
    """k_a: weight of the ambient term (the one AO multiplies)."""
    diffuse: float = 0.6
    """k_d: weight of the diffuse term."""
    specular: float = 0.2
    """k_s: weight of the (white) specular term."""
    shininess: float = 20.0
    """Blinn–Phong exponent."""
    light: tuple[float, float, float] | None = None
    """Direction towards a fixed light, world (x, y, z); None for a headlight (light at the eye)."""
    ao_strength: float = 1.0
    """AO strength s in [0, 1]: AO_s = 1 − s·(1 − AO)."""
    background: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Background RGB in [0, 1], blended behind the volume."""
    early_stop: float = 0.99
    """Early ray termination once the accumulated opacity reaches this (1 disables it)."""
    reference_step: float = 1.0
    """Δ_ref of the opacity correction, world units."""
    start_offset: float = 0.5
    """j: the first sample lies j·Δ behind the box entry (ignored with jitter)."""
    jitter: bool = False
    """Draw j per ray uniformly from [0, 1) (seeded) instead of start_offset."""
    seed: int = 0
    """Seed of the jitter."""
    texels: int = TEXELS
    """Resolution of the TF lookup tables."""
    chunk_rays: int = 32768
    """Rays processed together (memory ≈ chunk_rays · block_steps · ~100 bytes)."""
    block_steps: int = 32
    """Steps per block between compactions of finished rays."""

    def __post_init__(self) -> None:
        for name in ("width", "height", "texels", "chunk_rays", "block_steps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
                raise DvaoError(f"render setting {name} must be a positive integer, got {value!r}")
        if self.width * self.height > MAX_PIXELS:
            raise DvaoError(f"image of {self.width} x {self.height} pixels is too large")
        if self.texels < 2:
            raise DvaoError(f"texels must be at least 2, got {self.texels}")
        for name in ("step", "reference_step", "shininess"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0):
                raise DvaoError(f"render setting {name} must be a positive number, got {value}")
        for name in ("ambient", "diffuse", "specular"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value >= 0):
                raise DvaoError(f"render setting {name} must be a number >= 0, got {value}")
        unit_range = ("ao_strength", "start_offset")
        for name in unit_range:
            value = float(getattr(self, name))
            if not 0 <= value <= 1:
                raise DvaoError(f"render setting {name} must lie in [0, 1], got {value}")
        if not 0 < float(self.early_stop) <= 1:
            raise DvaoError(f"early_stop must lie in (0, 1], got {self.early_stop}")
        bg = tuple(float(c) for c in self.background)
        if len(bg) != 3 or not all(0 <= c <= 1 for c in bg):
            raise DvaoError(f"background must be three numbers in [0, 1], got {self.background}")
        object.__setattr__(self, "background", bg)
        if self.light is not None:
            light = tuple(float(c) for c in self.light)
            if len(light) != 3 or not all(math.isfinite(c) for c in light) or not any(light):
                raise DvaoError(f"light must be a non-zero direction (x, y, z), got {self.light}")
            object.__setattr__(self, "light", light)

    def to_dict(self) -> dict:
        return asdict(self)
