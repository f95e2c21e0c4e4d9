"""The orbit camera and its primary rays.

World space is the one of :mod:`dvao.volume.volume`: the volume fills the box ``(0, B)``,
``B = (X·sx, Y·sy, Z·sz)`` in world units (the smallest voxel spacing), vectors are ``(x, y, z)``.

The camera orbits the box centre ``c = B / 2``. With azimuth ``a`` and elevation ``e`` (degrees)
the unit vector from the centre to the eye is ``w = (sin a · cos e, −cos a · cos e, sin e)``, so
azimuth 0, elevation 0 looks along ``+y`` with ``+z`` up and ``+x`` to the right; azimuth 90
looks along ``−x`` from the ``+x`` side; elevation 90 looks down ``−z``. The image axes are

* ``right = (cos a, sin a, 0)`` (independent of the elevation, so no pole singularity),
* ``up = right × forward`` with ``forward = −w``.

``r = |B| / 2`` is the radius of the box's bounding sphere. With vertical field of view ``fov``,
the eye sits at ``c + D·w`` with ``D = zoom · r / sin(fov / 2)``: zoom 1 frames the bounding sphere,
larger values move the camera further away.

Pixel ``(row, col)`` of a ``W × H`` image (row 0 at the top) has its centre at
``u = (2·(col + 0.5)/W − 1)·W/H`` and ``v = 1 − 2·(row + 0.5)/H``.

* perspective: origin = eye, direction = normalise(forward + tan(fov/2)·(u·right + v·up));
* orthographic: direction = forward, origin = eye + zoom·r·(u·right + v·up) (at zoom 1 the
  view's half height is the bounding-sphere radius).

Rays are returned in row-major pixel order.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch

from dvao.errors import DvaoError

PROJECTIONS = ("perspective", "orthographic")


@dataclass(frozen=True)
class Camera:
    """An orbit camera around the centre of the volume's world box."""

    azimuth: float = 0.0
    """Degrees around the ``+z`` axis; 0 looks along ``+y``, 90 looks along ``−x``."""
    elevation: float = 0.0
    """Degrees above the ``xy`` plane; 90 looks straight down ``−z``."""
    zoom: float = 1.0
    """Distance factor: 1 frames the box's bounding sphere, 2 is twice as far (half as large)."""
    fov: float = 30.0
    """Vertical field of view in degrees (perspective); also fixes the eye distance."""
    projection: str = "perspective"
    """``"perspective"`` or ``"orthographic"``."""

    def __post_init__(self) -> None:
        for name in ("azimuth", "elevation", "zoom", "fov"):
            if not math.isfinite(float(getattr(self, name))):
                raise DvaoError(f"camera {name} must be a finite number, got {getattr(self, name)}")
        if not self.zoom > 0:
            raise DvaoError(f"camera zoom must be positive, got {self.zoom}")
        if not 0 < self.fov < 180:
            raise DvaoError(f"camera field of view must lie in (0, 180) degrees, got {self.fov}")
        if self.projection not in PROJECTIONS:
            raise DvaoError(
                f"camera projection must be one of {PROJECTIONS}, got {self.projection!r}"
            )

    def to_dict(self) -> dict:
        return asdict(self)


def camera_frame(camera: Camera) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    """``(w, right, up)``: eye direction from the target, image right and image up, world ``(x, y, z)``."""
    a, e = math.radians(camera.azimuth), math.radians(camera.elevation)
    w = (math.sin(a) * math.cos(e), -math.cos(a) * math.cos(e), math.sin(e))
    right = (math.cos(a), math.sin(a), 0.0)
    f = (-w[0], -w[1], -w[2])
    up = (
        right[1] * f[2] - right[2] * f[1],
        right[2] * f[0] - right[0] * f[2],
        right[0] * f[1] - right[1] * f[0],
    )
    return w, right, up


def eye_distance(camera: Camera, box: tuple[float, float, float]) -> float:
    """Distance ``D`` from the box centre to the eye, in world units."""
    radius = 0.5 * math.sqrt(sum(b * b for b in box))
    return camera.zoom * radius / math.sin(math.radians(camera.fov) / 2)


def generate_rays(
    camera: Camera,
    box: tuple[float, float, float],
    width: int,
    height: int,
    *,
    device: torch.device | str = "cpu",
    dtype: torch.dtype = torch.float32,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Primary rays of a ``width × height`` image.

    Args:
        camera: the orbit camera.
        box: world box size ``B = (Bx, By, Bz)``.
        width, height: image size in pixels.

    Returns:
        ``(origins, directions)``, each ``[height·width, 3]`` world ``(x, y, z)``; directions are
        unit vectors.
    """
    w, right, up = (torch.tensor(v, dtype=torch.float64) for v in camera_frame(camera))
    centre = 0.5 * torch.tensor(box, dtype=torch.float64)
    radius = 0.5 * math.sqrt(sum(b * b for b in box))
    dist = eye_distance(camera, box)
    cols = (torch.arange(width, dtype=torch.float64) + 0.5) * (2.0 / width) - 1.0
    rows = 1.0 - (torch.arange(height, dtype=torch.float64) + 0.5) * (2.0 / height)
    u = (cols * (width / height))[None, :].expand(height, width).reshape(-1, 1)
    v = rows[:, None].expand(height, width).reshape(-1, 1)
    eye = centre + dist * w
    forward = -w
    if camera.projection == "perspective":
        t = math.tan(math.radians(camera.fov) / 2)
        directions = forward + t * (u * right + v * up)
        directions = directions / directions.norm(dim=1, keepdim=True)
        origins = eye.expand_as(directions)
    else:
        origins = eye + camera.zoom * radius * (u * right + v * up)
        directions = forward.expand_as(origins)
    return (
        origins.to(device=device, dtype=dtype).contiguous(),
        directions.to(device=device, dtype=dtype).contiguous(),
    )
