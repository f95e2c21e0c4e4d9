"""Direct volume rendering with the ambient-occlusion term (``docs/rendering.md``).

``render(intensity, spacing, tf, ao=..., camera=Camera(...), settings=RenderSettings(...))``
returns linear RGB ``(H, W, 3)``; ``save_png`` writes it.
"""

from dvao.render.camera import Camera, generate_rays
from dvao.render.image import read_png, save_png, to_uint8
from dvao.render.raymarch import render, render_tensors
from dvao.render.settings import RenderSettings

__all__ = [
    "Camera",
    "RenderSettings",
    "generate_rays",
    "read_png",
    "render",
    "render_tensors",
    "save_png",
    "to_uint8",
]
