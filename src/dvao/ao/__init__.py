"""Ambient occlusion: Monte Carlo ground truth, Local Ambient Occlusion, shared ray machinery."""

from dvao.ao.directions import fibonacci_directions, random_directions, ray_directions
from dvao.ao.monte_carlo import Cancelled, monte_carlo_ao
from dvao.ao.reference import plain_monte_carlo_ao
from dvao.ao.settings import AOSettings, RayGeometry, ray_geometry

__all__ = [
    "AOSettings",
    "Cancelled",
    "RayGeometry",
    "fibonacci_directions",
    "monte_carlo_ao",
    "plain_monte_carlo_ao",
    "random_directions",
    "ray_directions",
    "ray_geometry",
]
