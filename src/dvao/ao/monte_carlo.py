"""Fast ground-truth AO: the CPU ray-marching kernel shared by Monte Carlo AO and LAO.

Why it is fast
--------------
Every voxel casts the same directions with the same steps, so the offset of sample ``m`` of
direction ``d`` from the voxel centre is the same for every voxel: in index space it is
``u = t_m · d / s`` (``t_m = offset + m·step``), whose integer part picks the eight neighbours and
whose fraction gives the eight trilinear weights. :func:`ray_tables` computes these once per
direction and step. The kernel then walks the volume row by row (``prange`` over rows), and for
each (direction, step) reads eight *contiguous* rows of the zero-padded volume with constant
weights: a gather-free, SIMD-friendly inner loop over ``x``.

The box is convex, so how many samples of a ray lie strictly inside it splits per axis: a ray
from voxel ``(k, j, i)`` keeps ``min(lim_z[d, k], lim_y[d, j], lim_x[d, i])`` samples, where each
``lim`` is computed with the very float64 expression the plain implementation uses. In the kernel
the ``y``/``z`` limits bound the step loop of a row and the ``x`` limit becomes a contiguous range
of ``i`` per (direction, step). Early termination at ``occ ≥ early_stop`` is a per-voxel mask.

Samples are accumulated as opacity increments ``δ_m = (1 − occ)·α_m`` with a per-step light
weight ``w_m``: the ground truth (light at the ray's end, ``w ≡ 1``) gives ``1 − occ``; LAO's
spread light (``w_m = (M − m)/M``) gives the mean transmittance over the M samples, with samples
after the ray's end counted at the last transmittance (:mod:`dvao.ao.lao`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from dvao.ao.directions import ray_directions
from dvao.ao.settings import (
    GROUND_TRUTH,
    AOSettings,
    RayGeometry,
    check_inputs,
    corrected_lut,
    ray_geometry,
)


class Cancelled(Exception):  # noqa: N818 (the name the viewer codes against)
    """Raised when a ``cancel`` callback asked an AO computation to stop."""


SLAB_SAMPLES = 2.5e8
"""Nominal samples per slab: ~0.1–0.3 s on two cores, so ``cancel`` is checked often enough."""


@dataclass(frozen=True)
class RayTables:
    """Per (direction, step) neighbour offsets and weights, and per-axis box limits.

    ``o*`` int32 ``[D, M]``: floor of the sample's index offset per axis; ``w*`` float32 ``[D, M]``:
    its fraction (weight of the upper neighbour). ``lim_*`` int32 ``[D, N_axis]``: samples inside
    the box along that axis. ``x_lo``/``x_hi`` int32 ``[D, M]``: the voxels ``i`` whose ray still
    has sample ``m`` inside along ``x`` form ``range(x_lo, x_hi)``.
    """

    oz: np.ndarray
    oy: np.ndarray
    ox: np.ndarray
    wz: np.ndarray
    wy: np.ndarray
    wx: np.ndarray
    lim_z: np.ndarray
    lim_y: np.ndarray
    lim_x: np.ndarray
    x_lo: np.ndarray
    x_hi: np.ndarray

    @property
    def rays(self) -> int:
        return self.oz.shape[0]

    @property
    def samples(self) -> int:
        return self.oz.shape[1]


def _axis_limits(n_vox: int, s: float, b: float, d: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Samples inside ``(0, b)`` along one axis, per direction and voxel (leading run of passes)."""
    c = (np.arange(n_vox, dtype=np.float64) + 0.5) * s
    out = np.empty((len(d), n_vox), np.int32)
    chunk = max(1, int(2e7 // max(1, n_vox * len(t))))
    for a in range(0, len(d), chunk):
        p = c[None, :, None] + t[None, None, :] * d[a:a + chunk, None, None]
        inside = (p > 0.0) & (p < b)
        out[a:a + chunk] = np.where(inside.all(-1), len(t), np.argmin(inside, axis=-1))
    return out


def ray_tables(shape: tuple[int, int, int], geo: RayGeometry, dirs: np.ndarray) -> RayTables:
    """Precompute the voxel-independent part of every ray (see the module docstring)."""
    t = geo.offset + np.arange(geo.samples, dtype=np.float64) * geo.step
    sz, sy, sx = geo.world_spacing
    fl, fr, lims = [], [], []
    for axis, (n_vox, s, b) in enumerate(zip(shape, (sz, sy, sx), geo.box)):
        comp = dirs[:, 2 - axis]  # world (x, y, z) components; array axis 0 is z
        u = t[None, :] * comp[:, None] / s
        f = np.floor(u)
        fl.append(f.astype(np.int32))
        fr.append((u - f).astype(np.float32))
        lims.append(_axis_limits(n_vox, s, b, comp, t))
    lim_x = lims[2]
    m = np.arange(geo.samples)
    has = lim_x[:, None, :] > m[None, :, None]  # [D, M, X]
    count = has.sum(-1)
    x_lo = np.where(count > 0, np.argmax(has, axis=-1), 0).astype(np.int32)
    x_hi = (x_lo + count).astype(np.int32)
    return RayTables(*fl, *fr, *lims, x_lo, x_hi)


@njit(cache=True, inline="always")
def _alpha(r00, r01, r10, r11, xi, ax0, ax1, ay0, ay1, az0, az1, lut, top):
    """Opacity at one sample: trilinear over 8 padded-grid values, then the linear LUT read."""
    c00 = r00[xi] * ax0 + r00[xi + 1] * ax1
    c01 = r01[xi] * ax0 + r01[xi + 1] * ax1
    c10 = r10[xi] * ax0 + r10[xi + 1] * ax1
    c11 = r11[xi] * ax0 + r11[xi + 1] * ax1
    v = (c00 * ay0 + c01 * ay1) * az0 + (c10 * ay0 + c11 * ay1) * az1
    pos = min(max(v, np.float32(0.0)), np.float32(1.0)) * np.float32(top)
    t = min(np.int32(pos), np.int32(top - 1))
    f = pos - np.float32(t)
    return lut[t] * (np.float32(1.0) - f) + lut[t + 1] * f


@njit(parallel=True, cache=True)
def _march_slab(vp, lut, k0, k1, oz, oy, ox, wz, wy, wx, lim_z, lim_y, x_lo, x_hi,
                early_stop, spread, out):
    """AO of rows ``k0 ≤ k < k1`` into ``out[k - k0]``; ``vp`` is the volume padded by one zero voxel."""
    Y = vp.shape[1] - 2
    X = vp.shape[2] - 2
    D, M = oz.shape
    top = lut.shape[0] - 1
    es = np.float32(early_stop)
    one = np.float32(1.0)
    for r in prange((k1 - k0) * Y):
        kk = r // Y
        j = r - kk * Y
        k = k0 + kk
        occ = np.empty(X, np.float32)
        dark = np.empty(X, np.float32)
        light = np.zeros(X, np.float32)
        for d in range(D):
            occ[:] = 0.0
            dark[:] = 0.0
            steps = min(lim_y[d, j], lim_z[d, k])
            for m in range(steps):
                lo = x_lo[d, m]
                hi = x_hi[d, m]
                if lo >= hi:
                    break
                kz = k + oz[d, m] + 1
                jy = j + oy[d, m] + 1
                xo = ox[d, m] + 1
                r00 = vp[kz, jy]
                r01 = vp[kz, jy + 1]
                r10 = vp[kz + 1, jy]
                r11 = vp[kz + 1, jy + 1]
                ax1 = wx[d, m]
                ay1 = wy[d, m]
                az1 = wz[d, m]
                ax0 = one - ax1
                ay0 = one - ay1
                az0 = one - az1
                if spread:
                    wm = np.float32((M - m) / M)
                    for i in range(lo, hi):
                        o = occ[i]
                        a = _alpha(r00, r01, r10, r11, i + xo, ax0, ax1, ay0, ay1, az0, az1, lut, top)
                        delta = (one - o) * a if o < es else np.float32(0.0)
                        occ[i] = o + delta
                        dark[i] += wm * delta
                else:
                    for i in range(lo, hi):
                        o = occ[i]
                        a = _alpha(r00, r01, r10, r11, i + xo, ax0, ax1, ay0, ay1, az0, az1, lut, top)
                        occ[i] = o + (one - o) * a if o < es else o
            if spread:
                for i in range(X):
                    light[i] += one - dark[i]
            else:
                for i in range(X):
                    light[i] += one - occ[i]
        inv = np.float32(1.0 / D)
        for i in range(X):
            out[kk, j, i] = light[i] * inv


def estimate_bytes(shape: tuple[int, int, int], rays: int, samples: int) -> int:
    """Working-set estimate of one AO computation: padded copy, output, input and ray tables."""
    z, y, x = shape
    vol = (z + 2) * (y + 2) * (x + 2) * 4 + 2 * z * y * x * 4
    tables = rays * samples * (6 * 4 + 2 * 4) + rays * (z + y + x) * 4 + rays * samples * x
    return int(vol + tables)


def march(
    intensity: np.ndarray,
    lut: np.ndarray,
    spacing: tuple[float, float, float],
    settings: AOSettings,
    *,
    spread: bool,
    unit: float | None,
    diagonal: float | None,
    progress: bool,
    cancel: Callable[[], bool] | None,
    desc: str,
) -> np.ndarray:
    """Shared driver of the CPU kernel: validate, build tables, march slab by slab."""
    intensity, lut = check_inputs(intensity, lut)
    geo = ray_geometry(intensity.shape, spacing, settings, unit, diagonal)
    tables = ray_tables(intensity.shape, geo, ray_directions(settings))
    lut = corrected_lut(lut, settings)
    Z, Y, X = intensity.shape
    vp = np.zeros((Z + 2, Y + 2, X + 2), np.float32)
    vp[1:-1, 1:-1, 1:-1] = intensity
    per_slice = float(Y) * X * settings.rays * geo.samples
    slab = max(1, min(Z, int(SLAB_SAMPLES // max(per_slice, 1.0))))
    out = np.empty((Z, Y, X), np.float32)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=Z, desc=desc, unit="slice", leave=False)
    try:
        for k0 in range(0, Z, slab):
            if cancel is not None and cancel():
                raise Cancelled(f"{desc} cancelled")
            k1 = min(Z, k0 + slab)
            _march_slab(vp, lut, k0, k1, tables.oz, tables.oy, tables.ox, tables.wz, tables.wy,
                        tables.wx, tables.lim_z, tables.lim_y, tables.x_lo, tables.x_hi,
                        float(settings.early_stop), spread, out[k0:k1])
            if bar is not None:
                bar.update(k1 - k0)
    finally:
        if bar is not None:
            bar.close()
    if cancel is not None and cancel():
        raise Cancelled(f"{desc} cancelled")
    np.clip(out, 0.0, 1.0, out=out)
    return out


def monte_carlo_ao(
    intensity: np.ndarray,
    lut: np.ndarray,
    spacing: tuple[float, float, float],
    settings: AOSettings = GROUND_TRUTH,
    *,
    unit: float | None = None,
    diagonal: float | None = None,
    device: str = "cpu",
    progress: bool = False,
    cancel: Callable[[], bool] | None = None,
) -> np.ndarray:
    """Ground-truth ambient occlusion by ray marching (``shared/spec/ground-truth-ao.md``).

    Args:
        intensity: float32 ``[z, y, x]`` normalised to ``[0, 1]``.
        lut: float32 ``(R,)`` opacity lookup table (texel ``t`` at intensity ``t/(R−1)``).
        spacing: ``(dz, dy, dx)`` in mm.
        settings: rays, step, offset, ray length, directions, early stop (world units).
        unit: mm per world unit (default ``min(spacing)``).
        diagonal: mm; the diagonal the ray length refers to (default: this grid's box). A
            dataset builder that computes AO on a cropped, resampled grid passes the original
            volume's ``unit = min(original spacing)`` and ``diagonal = original full diagonal``
            (and may pass a larger ``settings.step``; opacities are then corrected).
        device: ``"cpu"`` (numba kernel), ``"cuda"`` or ``"torch-cpu"`` (PyTorch backend).
        progress: show a progress bar on stderr.
        cancel: called between slabs; when it returns True, :class:`Cancelled` is raised.

    Returns:
        float32 AO on the same grid, in ``[0, 1]``; 1 = unoccluded.
    """
    if device != "cpu":
        from dvao.ao.torch_backend import torch_march  # noqa: PLC0415 (torch only when asked)

        return torch_march(intensity, lut, spacing, settings, spread=False, unit=unit,
                           diagonal=diagonal, device=device, progress=progress, cancel=cancel)
    return march(intensity, lut, spacing, settings, spread=False, unit=unit, diagonal=diagonal,
                 progress=progress, cancel=cancel, desc="ground-truth AO")


def nominal_samples(shape: tuple[int, int, int], rays: int, samples: int) -> float:
    """Voxels × rays × samples per ray: the work measure of ``samples_per_second``."""
    return float(math.prod(shape)) * rays * samples

