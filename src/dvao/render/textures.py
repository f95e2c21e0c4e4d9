"""What the ray caster samples (``docs/rendering.md``): the volume, its gradient and occlusion as
textures over the world box, and the TF tables; trilinear reads of them (``grid_sample``,
``align_corners=False``, border clamping, i.e. ``CLAMP_TO_EDGE``) and the classification of
samples (after interpolation, linear read at ``t = v·(R − 1)``, clamped)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from dvao.errors import DvaoError
from dvao.render.settings import RenderSettings
from dvao.tf.transfer_function import TransferFunction
from dvao.volume.world import world_frame


@dataclass
class VolumeTextures:
    """What the ray caster samples: textures over the world box, and the TF tables.

    Attributes:
        intensity: ``[1, 1, Z, Y, X]`` normalised intensity.
        attributes: ``[1, C, Z, Y, X]`` on the intensity grid: gradient x, y, z (when shading),
            then occlusion ``1 − AO`` (when the AO is on this grid); None when empty.
        occlusion: ``[1, 1, Z', Y', X']`` occlusion on another grid over the same box, or None.
        lut: ``[4, R]`` TF colour (r, g, b) and opacity tables.
        box: world box size ``(Bx, By, Bz)``.
        has_gradient, has_occlusion: which attributes exist.
        visible: see :func:`visible_box`.
    """

    intensity: torch.Tensor
    attributes: torch.Tensor | None
    occlusion: torch.Tensor | None
    lut: torch.Tensor
    box: tuple[float, float, float]
    has_gradient: bool = False
    has_occlusion: bool = False
    visible: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    """World box ``(low, high)`` outside which every sample is transparent; None: nothing visible."""


def as_volume_tensor(data, what: str) -> torch.Tensor:
    if isinstance(data, torch.Tensor):
        t = data.detach()
    else:
        try:
            arr = np.asarray(data)
        except Exception as exc:
            raise DvaoError(f"{what} is not an array: {exc}") from None
        if not (np.issubdtype(arr.dtype, np.number) and not np.iscomplexobj(arr)):
            raise DvaoError(f"{what} must hold real numbers, got {arr.dtype}")
        t = torch.from_numpy(np.ascontiguousarray(arr))
    if t.ndim != 3:
        raise DvaoError(f"{what} must be a 3D array [z, y, x], got shape {tuple(t.shape)}")
    if min(t.shape) < 1:
        raise DvaoError(f"{what} is empty, shape {tuple(t.shape)}")
    if not t.is_floating_point():
        t = t.to(torch.float32)
    if not bool(torch.isfinite(t).all()):
        raise DvaoError(f"{what} holds NaN or infinite values")
    return t


def world_box(shape: tuple[int, int, int], spacing) -> tuple[float, float, float]:
    """``B = (X·sx, Y·sy, Z·sz)`` for a ``[Z, Y, X]`` grid with spacing ``(dz, dy, dx)`` in mm."""
    bz, by, bx = world_frame(shape, spacing)[1]
    return (bx, by, bz)


def prepare_textures(
    intensity: torch.Tensor,
    spacing,
    tf: TransferFunction,
    ao: torch.Tensor | None,
    settings: RenderSettings,
) -> VolumeTextures:
    """Build the textures (gradient by central differences, occlusion = 1 − AO) and TF tables."""
    device, dtype = intensity.device, intensity.dtype
    world_spacing, (bz, by, bx) = world_frame(tuple(intensity.shape), spacing)
    box = (bx, by, bz)
    attributes = []
    if settings.shading:
        # Central differences inside, one-sided at the faces, per world unit.
        gz, gy, gx = torch.gradient(
            intensity, spacing=list(world_spacing), dim=(0, 1, 2), edge_order=1
        )
        attributes += [gx, gy, gz]
    occlusion = None
    if ao is not None:
        occ = 1.0 - ao.to(device=device, dtype=dtype)
        if tuple(ao.shape) == tuple(intensity.shape):
            attributes.append(occ)
        else:
            occlusion = occ[None, None].contiguous()
    table = np.concatenate(
        [tf.color_table(settings.texels).T, tf.lookup_table(settings.texels)[None]], axis=0
    )
    lut = torch.from_numpy(np.ascontiguousarray(table)).to(device=device, dtype=dtype)
    return VolumeTextures(
        intensity=intensity[None, None].contiguous(),
        attributes=torch.stack(attributes)[None].contiguous() if attributes else None,
        occlusion=occlusion,
        lut=lut,
        box=box,
        has_gradient=settings.shading,
        has_occlusion=ao is not None,
        visible=visible_box(intensity, lut[3], box),
    )


def visible_box(intensity: torch.Tensor, opacity_table: torch.Tensor, box):
    """The world box outside which the TF makes every trilinear sample exactly transparent.

    Trilinear values lie between the min and max of their cell's 8 voxels (edges clamped), and the
    linear table read is 0 unless ``v`` is within one texel of a non-zero texel. Cells whose range
    misses that interval are skipped, so empty-space skipping changes no pixel.

    Returns ``((x0, y0, z0), (x1, y1, z1))`` in world units, or None when nothing is visible.
    """
    nonzero = torch.nonzero(opacity_table > 0).flatten()
    if not nonzero.numel():
        return None
    n = opacity_table.numel()
    first, last = int(nonzero[0]), int(nonzero[-1])
    lo = -math.inf if first <= 1 else (first - 1) / (n - 1)
    hi = math.inf if last >= n - 2 else (last + 1) / (n - 1)
    padded = F.pad(intensity[None, None], (1, 1, 1, 1, 1, 1), mode="replicate")[0, 0]
    cell_max, cell_min = padded, padded
    for axis in range(3):  # max and min over each 2 × 2 × 2 cell, one axis at a time
        n = cell_max.shape[axis]
        cell_max = torch.maximum(cell_max.narrow(axis, 0, n - 1), cell_max.narrow(axis, 1, n - 1))
        cell_min = torch.minimum(cell_min.narrow(axis, 0, n - 1), cell_min.narrow(axis, 1, n - 1))
    cells = (cell_max >= lo) & (cell_min <= hi)  # cell c spans voxel indices c − 1 … c
    if not bool(cells.any()):
        return None
    shape = tuple(intensity.shape)
    low, high = [], []
    for axis, world_axis in ((2, 0), (1, 1), (0, 2)):  # array z, y, x → world x, y, z
        other = tuple(a for a in range(3) if a != axis)
        idx = torch.nonzero(cells.any(dim=other[1]).any(dim=other[0])).flatten()
        s = box[world_axis] / shape[axis]
        low.append(max((int(idx[0]) - 0.5) * s, 0.0))
        high.append(min((int(idx[-1]) + 0.5) * s, box[world_axis]))
    return tuple(low), tuple(high)


def read_texture(texture: torch.Tensor, coords: torch.Tensor) -> torch.Tensor:
    """Trilinear reads ``[C, M]`` at normalised coordinates ``[M, 3]`` (box faces at ±1)."""
    out = F.grid_sample(
        texture,
        coords.reshape(1, 1, 1, -1, 3),
        mode="bilinear",
        padding_mode="border",
        align_corners=False,
    )
    return out.reshape(texture.shape[1], -1)


def to_texture_coords(points: torch.Tensor, box: tuple[float, float, float]) -> torch.Tensor:
    """World points ``[..., 3]`` → ``grid_sample`` coordinates: ``2·p/B − 1``.

    With ``align_corners=False`` the faces of the box are ``±1`` and voxel ``i`` of ``N`` sits at
    ``(2i + 1)/N − 1``, i.e. at world ``(i + 0.5)·s``: the Volume convention, at any resolution.
    """
    b = torch.tensor(box, device=points.device, dtype=points.dtype)
    return points * (2.0 / b) - 1.0


def sample_volume(textures: VolumeTextures, points: torch.Tensor) -> dict[str, torch.Tensor]:
    """Trilinear reads at world points ``[M, 3]``: ``intensity [M]``, ``gradient [3, M]``,
    ``occlusion [M]`` (those that exist)."""
    coords = to_texture_coords(points, textures.box)
    out = {"intensity": read_texture(textures.intensity, coords)[0]}
    out.update(read_attributes(textures, coords))
    return out


def read_attributes(textures: VolumeTextures, coords: torch.Tensor) -> dict[str, torch.Tensor]:
    """Trilinear reads of ``gradient [3, M]`` and ``occlusion [M]`` (those that exist) at
    normalised coordinates ``[M, 3]``."""
    out = {}
    if textures.attributes is not None:
        values = read_texture(textures.attributes, coords)
        if textures.has_gradient:
            out["gradient"] = values[:3]
        if values.shape[0] in (1, 4):
            out["occlusion"] = values[-1]
    if textures.occlusion is not None:
        out["occlusion"] = read_texture(textures.occlusion, coords)[0]
    return out


def classify_samples(table: torch.Tensor, intensity: torch.Tensor) -> torch.Tensor:
    """Linear read of TF tables ``[C, R]`` at ``v·(R − 1)``, clamped: ``[C, ...]``."""
    n = table.shape[-1]
    pos = torch.clamp(intensity, 0.0, 1.0).reshape(-1) * (n - 1)
    i0 = torch.clamp(pos.long(), max=n - 2)
    frac = pos - i0.to(pos.dtype)
    low = torch.index_select(table, 1, i0)  # index_select: far faster than table[:, i0] on CPU
    high = torch.index_select(table, 1, i0 + 1)
    return (low * (1 - frac) + high * frac).reshape(table.shape[0], *intensity.shape)
