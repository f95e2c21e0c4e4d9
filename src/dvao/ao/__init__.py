"""Ambient occlusion: Monte Carlo ground truth, Local Ambient Occlusion, shared ray machinery."""

from dvao.ao._slabs import Cancelled
from dvao.ao.directions import (
    fibonacci_directions,
    random_directions,
    ray_directions,
    rotated_fibonacci_directions,
)
from dvao.ao.lao import LAO_PRESETS, local_ambient_occlusion
from dvao.ao.monte_carlo import monte_carlo_ao, monte_carlo_ao_in_slabs, ray_reach
from dvao.ao.reference import plain_monte_carlo_ao
from dvao.ao.settings import GROUND_TRUTH, AOSettings, RayGeometry, ray_geometry

__all__ = [
    "GROUND_TRUTH",
    "LAO_PRESETS",
    "AOSettings",
    "Cancelled",
    "RayGeometry",
    "fibonacci_directions",
    "local_ambient_occlusion",
    "monte_carlo_ao",
    "monte_carlo_ao_in_slabs",
    "ray_reach",
    "plain_monte_carlo_ao",
    "random_directions",
    "ray_directions",
    "ray_geometry",
    "rotated_fibonacci_directions",
]
