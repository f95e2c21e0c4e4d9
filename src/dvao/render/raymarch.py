"""Emission–absorption ray casting with the ambient-occlusion term (``docs/rendering.md``).

The renderer is assembled from parts, each a tensor function:

1. :func:`dvao.render.camera.generate_rays`: one ray per pixel centre (orbit camera);
2. :func:`ray_box`: entry and exit distances of the world box ``(0, B)``;
3. samples at ``t_k = t_entry + (k + j)·Δ`` for ``k = 0 … n − 1``, ``n = ⌈(t_exit − t_entry)/Δ − j⌉``
   (the samples strictly before the exit), ``j = start_offset`` (0.5) or, with jitter, a seeded
   uniform number in ``[0, 1)`` per ray;
4. :func:`sample_volume`: trilinear reads (``grid_sample``, ``align_corners=False``, border
   clamping, i.e. ``CLAMP_TO_EDGE``) of the intensity, its gradient and the occlusion ``1 − AO``;
5. :func:`classify_samples`: colour and opacity from the TF tables (classification after
   interpolation, linear read at ``t = v·(R − 1)``, clamped), then opacity correction
   ``α' = 1 − (1 − α)^(Δ/Δ_ref)`` with ``Δ_ref = 1`` world unit: a TF opacity is the opacity of
   one world unit (one smallest voxel) of material;
6. :mod:`dvao.render.shading`: ``c = TF_rgb·(k_a·AO_s + k_d·diffuse) + k_s·specular`` (shading on)
   or ``c = TF_rgb·AO_s`` (off), ``AO_s = 1 − strength·(1 − AO)``;
7. :func:`composite`: front to back, ``C ← C + T·α'·c``, ``T ← T·(1 − α')``, with early ray
   termination: a sample contributes only while ``T > 1 − early_stop``; finally
   ``pixel = C + T·background`` and ``alpha = 1 − T``. Linear RGB, no gamma.

Rays are processed in chunks, and each chunk in blocks of steps; rays that have left the box or
terminated are dropped between blocks (compaction), so no Python loop runs over single samples.
Device and dtype follow the intensity tensor.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import torch
import torch.nn.functional as F

from dvao.errors import DvaoError
from dvao.render.camera import Camera, generate_rays
from dvao.render.shading import ambient_factor, blinn_phong, unshaded
from dvao.tf.transfer_function import TEXELS, TransferFunction

MAX_PIXELS = 8192 * 8192
MAX_SAMPLES_PER_RAY = 100_000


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


def _as_volume_tensor(data, what: str) -> torch.Tensor:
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
    spacing = tuple(float(s) for s in spacing)
    if len(spacing) != 3 or not all(math.isfinite(s) and s > 0 for s in spacing):
        raise DvaoError(f"spacing must be three positive numbers (dz, dy, dx), got {spacing}")
    m = min(spacing)
    sz, sy, sx = (s / m for s in spacing)
    return (shape[2] * sx, shape[1] * sy, shape[0] * sz)


def prepare_textures(
    intensity: torch.Tensor,
    spacing,
    tf: TransferFunction,
    ao: torch.Tensor | None,
    settings: RenderSettings,
) -> VolumeTextures:
    """Build the textures (gradient by central differences, occlusion = 1 − AO) and TF tables."""
    device, dtype = intensity.device, intensity.dtype
    box = world_box(tuple(intensity.shape), spacing)
    m = min(float(s) for s in spacing)
    world_spacing = [float(s) / m for s in spacing]
    attributes = []
    if settings.shading:
        # Central differences inside, one-sided at the faces, per world unit.
        gz, gy, gx = torch.gradient(intensity, spacing=world_spacing, dim=(0, 1, 2), edge_order=1)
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


def _read(texture: torch.Tensor, coords: torch.Tensor) -> torch.Tensor:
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


def ray_box(
    origins: torch.Tensor, directions: torch.Tensor, box: tuple[float, float, float], low=None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Slab test against the box ``(low, box)`` (``low`` = 0 by default): ``(t_entry, t_exit)``
    per ray, ``t_entry ≥ 0``. A ray misses the box when ``t_exit ≤ t_entry``.
    """
    b = torch.tensor(box, device=origins.device, dtype=origins.dtype)
    a = torch.zeros_like(b) if low is None else torch.tensor(low, device=b.device, dtype=b.dtype)
    tiny = 1e-12
    d = torch.where(
        directions.abs() < tiny,
        torch.copysign(torch.full_like(directions, tiny), directions),
        directions,
    )
    t0 = (a - origins) / d
    t1 = (b - origins) / d
    t_near = torch.minimum(t0, t1).amax(dim=1)
    t_far = torch.maximum(t0, t1).amin(dim=1)
    return torch.clamp(t_near, min=0.0), t_far


def sample_volume(textures: VolumeTextures, points: torch.Tensor) -> dict[str, torch.Tensor]:
    """Trilinear reads at world points ``[M, 3]``: ``intensity [M]``, ``gradient [3, M]``,
    ``occlusion [M]`` (those that exist)."""
    coords = to_texture_coords(points, textures.box)
    out = {"intensity": _read(textures.intensity, coords)[0]}
    out.update(_read_attributes(textures, coords))
    return out


def _read_attributes(textures: VolumeTextures, coords: torch.Tensor) -> dict[str, torch.Tensor]:
    out = {}
    if textures.attributes is not None:
        values = _read(textures.attributes, coords)
        if textures.has_gradient:
            out["gradient"] = values[:3]
        if values.shape[0] in (1, 4):
            out["occlusion"] = values[-1]
    if textures.occlusion is not None:
        out["occlusion"] = _read(textures.occlusion, coords)[0]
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


def correct_opacity(alpha: torch.Tensor, ratio: float) -> torch.Tensor:
    """``α' = 1 − (1 − α)^ratio`` with ``ratio = Δ/Δ_ref`` (``α`` itself when ratio is 1)."""
    if ratio == 1.0:
        return alpha
    return 1.0 - (1.0 - alpha) ** ratio


def transmittance_weights(
    alpha: torch.Tensor, transmittance: torch.Tensor, early_stop: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Front-to-back weights ``T_k·α'_k`` of a block of samples, with early termination.

    Args:
        alpha: ``[R, S]`` corrected opacities; transmittance: ``[R]`` ``T`` before the block.
        early_stop: a sample contributes only while ``T > 1 − early_stop``.

    Returns:
        ``(weights [R, S], transmittance after the block [R])``, identical to the sequential loop
        ``if T <= 1 − early_stop: stop; w_k = T·α_k; T *= 1 − α_k``.
    """
    trans = torch.cumprod(torch.cat([transmittance[:, None], 1.0 - alpha], dim=1), dim=1)
    before = trans[:, :-1]
    live = before > 1.0 - early_stop
    weight = torch.where(live, alpha * before, 0.0)
    after = torch.where(live, trans[:, 1:], math.inf).amin(dim=1)
    return weight, torch.minimum(after, transmittance)


def composite(
    color: torch.Tensor,
    alpha: torch.Tensor,
    transmittance: torch.Tensor,
    early_stop: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Emission–absorption of a block: ``(colour added [R, 3], transmittance after [R])``.

    ``color`` is ``[R, S, 3]``; see :func:`transmittance_weights`.
    """
    weight, after = transmittance_weights(alpha, transmittance, early_stop)
    return (weight.unsqueeze(-1) * color).sum(dim=1), after


def march(
    textures: VolumeTextures,
    origins: torch.Tensor,
    directions: torch.Tensor,
    settings: RenderSettings,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Cast the rays: ``(premultiplied colour [N, 3], transmittance [N])`` before the background.

    Per block of steps, only intensity and opacity are computed for every sample; colour, AO
    and shading only for the samples that contribute (non-zero weight before termination).
    """
    n_rays = origins.shape[0]
    device, dtype = origins.device, origins.dtype
    step = float(settings.step)
    ratio = step / float(settings.reference_step)
    t_entry, t_exit = ray_box(origins, directions, textures.box)
    if settings.jitter:
        gen = torch.Generator().manual_seed(int(settings.seed))
        offset = torch.rand(n_rays, generator=gen, dtype=torch.float64).to(
            device=device, dtype=dtype
        )
    else:
        offset = torch.full((n_rays,), float(settings.start_offset), device=device, dtype=dtype)
    n_samples = torch.ceil((t_exit - t_entry) / step - offset).clamp(min=0).long()
    n_samples = torch.where(t_exit > t_entry, n_samples, torch.zeros_like(n_samples))
    if n_rays and int(n_samples.max()) > MAX_SAMPLES_PER_RAY:
        raise DvaoError(
            f"step {step} gives more than {MAX_SAMPLES_PER_RAY} samples per ray; use a larger step"
        )
    # Empty-space skipping: march only the samples k_first ≤ k < n_samples that can be visible
    # (same sample positions, so the image does not change; one spare sample on each side).
    k_first = torch.zeros_like(n_samples)
    if textures.visible is None:
        n_samples = torch.zeros_like(n_samples)
    else:
        v_in, v_out = ray_box(origins, directions, textures.visible[1], textures.visible[0])
        k_first = (torch.floor((v_in - t_entry) / step - offset).long() - 1).clamp(min=0)
        k_last = torch.ceil((v_out - t_entry) / step - offset).long() + 1
        n_samples = torch.where(
            v_out > v_in, torch.minimum(n_samples, k_last), torch.zeros_like(n_samples)
        )
    # March in texture coordinates: c(t) = c0 + t·dc with c0 = 2·o/B − 1, dc = 2·d/B.
    coord0 = to_texture_coords(origins, textures.box)
    dcoord = directions * (2.0 / torch.tensor(textures.box, device=device, dtype=dtype))
    color_out = torch.zeros(n_rays, 3, device=device, dtype=dtype)
    trans_out = torch.ones(n_rays, device=device, dtype=dtype)
    light = None
    if settings.light is not None:
        light = torch.tensor(settings.light, device=device, dtype=dtype)
        light = (light / light.norm())[:, None]
    stop = 1.0 - float(settings.early_stop)
    ks = torch.arange(settings.block_steps, device=device, dtype=dtype)
    todo = torch.nonzero(n_samples > k_first).flatten()
    for start in range(0, todo.numel(), settings.chunk_rays):
        active = todo[start : start + settings.chunk_rays]
        color = torch.zeros(active.numel(), 3, device=device, dtype=dtype)
        trans = torch.ones(active.numel(), device=device, dtype=dtype)
        where = torch.arange(active.numel(), device=device)  # rays still marching, in this chunk
        k0 = 0
        while where.numel():
            rays = active[where]
            first, last = k_first[rays], n_samples[rays]
            k = (first + k0)[:, None].to(dtype) + ks[None, :]
            t = t_entry[rays, None] + (k + offset[rays, None]) * step
            valid = k < last[:, None]
            coords = coord0[rays, None, :] + t[..., None] * dcoord[rays, None, :]
            intensity = _read(textures.intensity, coords.reshape(-1, 3))[0]
            alpha = classify_samples(textures.lut[3:], intensity)[0].reshape(t.shape)
            alpha = torch.where(valid, correct_opacity(alpha, ratio), 0.0)
            weight, trans_new = transmittance_weights(alpha, trans[where], settings.early_stop)
            hits = torch.nonzero(weight.reshape(-1) > 0).flatten()
            if hits.numel():
                ray_of_hit = torch.div(hits, t.shape[1], rounding_mode="floor")
                view = -torch.index_select(directions, 0, rays[ray_of_hit]).T
                c = _sample_color(
                    textures,
                    settings,
                    torch.index_select(intensity, 0, hits),
                    torch.index_select(coords.reshape(-1, 3), 0, hits),
                    view,
                    light,
                )
                contrib = torch.zeros(t.numel(), 3, device=device, dtype=dtype)
                contrib[hits] = (torch.index_select(weight.reshape(-1), 0, hits) * c).T
                color[where] += contrib.reshape(*t.shape, 3).sum(dim=1)
            trans[where] = trans_new
            k0 += settings.block_steps
            where = where[(trans_new > stop) & (last > first + k0)]
        color_out[active] = color
        trans_out[active] = trans
    return color_out, trans_out


def _sample_color(textures, settings, intensity, coords, view, light) -> torch.Tensor:
    """Shaded colour ``[3, M]`` of contributing samples (TF colour, AO, Blinn–Phong)."""
    rgb = classify_samples(textures.lut[:3], intensity)
    attributes = _read_attributes(textures, coords)
    ao_s = 1.0
    if "occlusion" in attributes:
        ao_s = ambient_factor(
            torch.clamp(attributes["occlusion"], 0.0, 1.0), float(settings.ao_strength)
        )
    if settings.shading:
        return blinn_phong(
            rgb,
            attributes["gradient"],
            view,
            light,
            ao_s,
            ambient=settings.ambient,
            diffuse=settings.diffuse,
            specular=settings.specular,
            shininess=settings.shininess,
        )
    return unshaded(rgb, ao_s)


def render_tensors(
    volume_intensity: torch.Tensor | np.ndarray,
    spacing,
    tf: TransferFunction,
    *,
    ao: torch.Tensor | np.ndarray | None = None,
    camera: Camera | None = None,
    settings: RenderSettings | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Like :func:`render`, returning ``(rgb [H, W, 3], alpha [H, W])`` tensors on the input's device."""
    camera = camera or Camera()
    settings = settings or RenderSettings()
    if not isinstance(tf, TransferFunction):
        raise DvaoError(f"tf must be a TransferFunction, got {type(tf).__name__}")
    intensity = _as_volume_tensor(volume_intensity, "volume")
    if min(intensity.shape) < 2:
        raise DvaoError(
            f"a volume needs at least 2 voxels along every axis, got {tuple(intensity.shape)}"
        )
    ao_t = None
    if ao is not None:
        ao_t = _as_volume_tensor(ao, "AO volume").to(device=intensity.device, dtype=intensity.dtype)
        lo, hi = float(ao_t.min()), float(ao_t.max())
        if lo < -1e-3 or hi > 1 + 1e-3:
            raise DvaoError(
                f"AO values must lie in [0, 1] (1 = unoccluded), got {lo:.4g} … {hi:.4g}"
            )
        ao_t = torch.clamp(ao_t, 0.0, 1.0)
    textures = prepare_textures(intensity, spacing, tf, ao_t, settings)
    origins, directions = generate_rays(
        camera,
        textures.box,
        settings.width,
        settings.height,
        device=intensity.device,
        dtype=intensity.dtype,
    )
    color, trans = march(textures, origins, directions, settings)
    bg = torch.tensor(settings.background, device=color.device, dtype=color.dtype)
    rgb = torch.clamp(color + trans[:, None] * bg, 0.0, 1.0)
    alpha = 1.0 - trans
    return rgb.reshape(settings.height, settings.width, 3), alpha.reshape(
        settings.height, settings.width
    )


def render(
    volume_intensity: torch.Tensor | np.ndarray,
    spacing,
    tf: TransferFunction,
    *,
    ao: torch.Tensor | np.ndarray | None = None,
    camera: Camera | None = None,
    settings: RenderSettings | None = None,
    return_alpha: bool = False,
):
    """Render a normalised volume with its TF and, optionally, an AO volume.

    Args:
        volume_intensity: ``[Z, Y, X]`` intensities normalised to ``[0, 1]`` (numpy or torch; the
            device and floating dtype of a tensor are kept).
        spacing: voxel size ``(dz, dy, dx)`` in mm (only ratios matter).
        tf: the transfer function, on normalised intensities.
        ao: AO in ``[0, 1]`` (1 = unoccluded) on any ``[Z', Y', X']`` grid covering the same box.
        camera: the orbit camera (default :class:`Camera`).
        settings: :class:`RenderSettings` (default values when None).
        return_alpha: also return the accumulated opacity ``[H, W]``.

    Returns:
        float32 linear RGB ``(H, W, 3)`` in ``[0, 1]`` (and alpha when asked).
    """
    rgb, alpha = render_tensors(
        volume_intensity, spacing, tf, ao=ao, camera=camera, settings=settings
    )
    image = rgb.detach().to("cpu", torch.float32).numpy()
    if return_alpha:
        return image, alpha.detach().to("cpu", torch.float32).numpy()
    return image
