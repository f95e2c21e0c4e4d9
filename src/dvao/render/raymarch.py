"""Emission–absorption ray casting with the ambient-occlusion term (``docs/rendering.md``): the
marcher and the render functions.

The renderer is assembled from parts, each a tensor function (settings:
:class:`dvao.render.settings.RenderSettings`):

1. :func:`dvao.render.camera.generate_rays`: one ray per pixel centre (orbit camera);
2. :func:`ray_box`: entry and exit distances of the world box ``(0, B)``;
3. samples at ``t_k = t_entry + (k + j)·Δ`` for ``k = 0 … n − 1``, ``n = ⌈(t_exit − t_entry)/Δ − j⌉``
   (the samples strictly before the exit), ``j = start_offset`` (0.5) or, with jitter, a seeded
   uniform number in ``[0, 1)`` per ray;
4. :func:`dvao.render.textures.sample_volume`: trilinear reads (``grid_sample``,
   ``align_corners=False``, border clamping, i.e. ``CLAMP_TO_EDGE``) of the intensity, its
   gradient and the occlusion ``1 − AO``;
5. :func:`dvao.render.textures.classify_samples`: colour and opacity from the TF tables
   (classification after interpolation, linear read at ``t = v·(R − 1)``, clamped), then opacity
   correction ``α' = 1 − (1 − α)^(Δ/Δ_ref)`` (:mod:`dvao.render.compositing`) with ``Δ_ref = 1``
   world unit: a TF opacity is the opacity of one world unit (one smallest voxel) of material;
6. :mod:`dvao.render.shading`: ``c = TF_rgb·(k_a·AO_s + k_d·diffuse) + k_s·specular`` (shading on)
   or ``c = TF_rgb·AO_s`` (off), ``AO_s = 1 − strength·(1 − AO)``;
7. :func:`dvao.render.compositing.composite`: front to back, ``C ← C + T·α'·c``,
   ``T ← T·(1 − α')``, with early ray termination: a sample contributes only while
   ``T > 1 − early_stop``; finally
   ``pixel = C + T·background`` and ``alpha = 1 − T``. Linear RGB, no gamma.

Rays are processed in chunks, and each chunk in blocks of steps; rays that have left the box or
terminated are dropped between blocks (compaction), so no Python loop runs over single samples.
Device and dtype follow the intensity tensor.
"""

from __future__ import annotations

import numpy as np
import torch

from dvao.errors import DvaoError
from dvao.render.camera import Camera, generate_rays
from dvao.render.compositing import correct_opacity, transmittance_weights
from dvao.render.settings import RenderSettings
from dvao.render.shading import ambient_factor, blinn_phong, unshaded
from dvao.render.textures import (
    VolumeTextures,
    as_volume_tensor,
    classify_samples,
    prepare_textures,
    read_attributes,
    read_texture,
    to_texture_coords,
)
from dvao.tf.transfer_function import TransferFunction

MAX_SAMPLES_PER_RAY = 100_000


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
            intensity = read_texture(textures.intensity, coords.reshape(-1, 3))[0]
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
    attributes = read_attributes(textures, coords)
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
    intensity = as_volume_tensor(volume_intensity, "volume")
    if min(intensity.shape) < 2:
        raise DvaoError(
            f"a volume needs at least 2 voxels along every axis, got {tuple(intensity.shape)}"
        )
    ao_t = None
    if ao is not None:
        ao_t = as_volume_tensor(ao, "AO volume").to(device=intensity.device, dtype=intensity.dtype)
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
