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
from numba import njit, prange, uintp

from dvao.ao._simd import LANES, gather16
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
"""Nominal samples per chunk of rows: ~0.1–0.3 s on two cores, so ``cancel`` is checked often."""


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


def opaque_cells(vp: np.ndarray, lut: np.ndarray) -> np.ndarray:
    """Prefix counts, along ``x``, of the padded grid's cells where a sample can be non-transparent.

    Cell ``(kz, jy, x)`` is the 2×2×2 block of padded voxels starting there; any sample
    interpolated inside it has an intensity within the block's min…max (to rounding), so if the
    lookup table is zero on every texel that range can read (widened by a texel each side), the
    sample's opacity is exactly 0 and skipping it changes nothing. Returns int32
    ``[Z + 1, Y + 1, X + 2]``: ``P[kz, jy, x]`` = such cells with index ``< x`` in that row.
    Computed in z-chunks so that temporaries stay small.
    """
    top = len(lut) - 1
    nonzero = np.concatenate([[0], np.cumsum(lut > 0)]).astype(np.int32)  # texels < t that are > 0
    nz, ny, nx = (n - 1 for n in vp.shape)
    out = np.zeros((nz, ny, nx + 1), np.int32)
    chunk = max(1, (1 << 22) // max(1, ny * nx))
    for z0 in range(0, nz, chunk):
        z1 = min(nz, z0 + chunk)
        lo = vp[z0:z1, :-1, :-1].copy()
        hi = lo.copy()
        for dz in (0, 1):
            for dy in (0, 1):
                for dx in (0, 1):
                    if dz or dy or dx:
                        v = vp[z0 + dz:z1 + dz, dy:dy + ny, dx:dx + nx]
                        np.minimum(lo, v, out=lo)
                        np.maximum(hi, v, out=hi)
        t0 = np.clip(np.floor(np.clip(lo, 0, 1) * top).astype(np.int32) - 1, 0, top)
        t1 = np.clip(np.floor(np.clip(hi, 0, 1) * top).astype(np.int32) + 2, 0, top)
        opaque = (nonzero[t1 + 1] - nonzero[t0]) > 0
        np.cumsum(opaque, axis=2, out=out[z0:z1, :, 1:])
    return out


@njit(cache=True, fastmath={"contract"})
def _march_run(r00, r01, r10, r11, xo, lo, hi, ax0, ax1, ay0, ay1, az0, az1, lut, es, wm, spread,
               occ, dark, tb, fb, a0, a1):
    """One step of the rays of voxels ``lo ≤ i < hi`` of a row; voxel ``i`` reads padded ``x = i + xo``.

    Indices are unsigned (``xo`` wraps, ``i + xo ≥ 0``) so that numba emits no negative-index
    fix-ups, which would turn the contiguous row loads into gathers.
    """
    uxo = uintp(xo)
    one_u = uintp(1)
    one = np.float32(1.0)
    zero = np.float32(0.0)
    top = lut.shape[0] - 1
    ftop = np.float32(top)
    # 1. trilinear intensity → texel index and fraction (contiguous loads, SIMD)
    for i in range(uintp(lo), uintp(hi)):
        x = i + uxo
        c00 = r00[x] * ax0 + r00[x + one_u] * ax1
        c01 = r01[x] * ax0 + r01[x + one_u] * ax1
        c10 = r10[x] * ax0 + r10[x + one_u] * ax1
        c11 = r11[x] * ax0 + r11[x + one_u] * ax1
        v = (c00 * ay0 + c01 * ay1) * az0 + (c10 * ay0 + c11 * ay1) * az1
        v = v if v > zero else zero
        v = v if v < one else one
        pos = v * ftop
        t = np.int32(pos)
        t = t if t < top - 1 else np.int32(top - 1)
        tb[i] = t
        fb[i] = pos - np.float32(t)
    # 2. the two texels of every sample (16-lane gathers; indices outside lo…hi are stale but valid)
    for b in range((lo // LANES) * LANES, hi, LANES):
        gather16(lut, tb, a0, b, 0)
        gather16(lut, tb, a1, b, 1)
    # 3. opacity and front-to-back accumulation, masked by early termination
    if spread:
        for i in range(uintp(lo), uintp(hi)):
            f = fb[i]
            a = a0[i] * (one - f) + a1[i] * f
            o = occ[i]
            delta = (one - o) * a if o < es else zero
            occ[i] = o + delta
            dark[i] += wm * delta
    else:
        for i in range(uintp(lo), uintp(hi)):
            f = fb[i]
            a = a0[i] * (one - f) + a1[i] * f
            o = occ[i]
            occ[i] = o + (one - o) * a if o < es else o


@njit(cache=True, inline="always")
def _skippable(crow, occ, b, e, xo, es):
    """True when voxels ``b ≤ i < e`` gain nothing this step: transparent cells or rays all stopped."""
    if crow[e + xo] == crow[b + xo]:
        return True
    for i in range(b, e):
        if occ[i] < es:
            return False
    return True


@njit(cache=True)
def _march_row(vp, cells, lut, k, j, oz, oy, ox, wz, wy, wx, lim_z, lim_y, x_lo, x_hi, es, spread,
               occ, dark, light, tb, fb, a0, a1):
    """Sum over directions of the ray values of row ``(k, j)`` into ``light``."""
    D, M = oz.shape
    one = np.float32(1.0)
    light[:] = 0.0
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
            crow = cells[kz, jy]  # crow[i + xo]: opaque cells before voxel i's cell
            if crow[hi + xo] == crow[lo + xo]:
                continue  # the whole step is transparent
            r00 = vp[kz, jy]
            r01 = vp[kz, jy + 1]
            r10 = vp[kz + 1, jy]
            r11 = vp[kz + 1, jy + 1]
            ax1 = wx[d, m]
            ay1 = wy[d, m]
            az1 = wz[d, m]
            wm = np.float32((M - m) / M)
            # Runs of 16-voxel blocks that can change; skipped blocks would add exactly 0.
            b = lo
            while b < hi:
                e = min(hi, (b // LANES + 1) * LANES)
                if _skippable(crow, occ, b, e, xo, es):
                    b = e
                    continue
                start = b
                while e < hi:
                    e2 = min(hi, e + LANES)
                    if _skippable(crow, occ, e, e2, xo, es):
                        break
                    e = e2
                _march_run(r00, r01, r10, r11, xo, start, e, one - ax1, ax1, one - ay1, ay1,
                           one - az1, az1, lut, es, wm, spread, occ, dark, tb, fb, a0, a1)
                b = e
        if spread:
            for i in range(light.shape[0]):
                light[i] += one - dark[i]
        else:
            for i in range(light.shape[0]):
                light[i] += one - occ[i]


@njit(parallel=True, cache=True)
def _march_rows(vp, cells, lut, r0, r1, oz, oy, ox, wz, wy, wx, lim_z, lim_y, x_lo, x_hi,
                early_stop, spread, scratch, itab, out):
    """AO of the flat rows ``r0 ≤ k·Y + j < r1`` into ``out[row − r0]``; ``vp`` is zero-padded by 1.

    ``scratch`` float32 ``[rows, 6, W]`` and ``itab`` int32 ``[rows, W]`` (``W`` = X rounded up to
    16) are per-row work buffers, allocated by the caller so that every row owns its own.
    """
    Y = vp.shape[1] - 2
    X = vp.shape[2] - 2
    es = np.float32(early_stop)
    inv = np.float32(1.0 / oz.shape[0])
    for r in prange(r1 - r0):
        k = (r0 + r) // Y
        j = r0 + r - k * Y
        s = scratch[r]
        light = s[2, :X]
        _march_row(vp, cells, lut, k, j, oz, oy, ox, wz, wy, wx, lim_z, lim_y, x_lo, x_hi,
                   es, spread, s[0, :X], s[1, :X], light, itab[r], s[3], s[4], s[5])
        for i in range(X):
            out[r, i] = light[i] * inv


def estimate_bytes(shape: tuple[int, int, int], rays: int, samples: int) -> int:
    """Working-set estimate of one AO computation: input, padded copy, cell table, output, tables."""
    z, y, x = shape
    vol = (z + 2) * (y + 2) * (x + 2) * 4 * 2 + 2 * z * y * x * 4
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
    """Shared driver of the CPU kernel: validate, build tables, march chunk by chunk of rows."""
    intensity, lut = check_inputs(intensity, lut)
    geo = ray_geometry(intensity.shape, spacing, settings, unit, diagonal)
    tables = ray_tables(intensity.shape, geo, ray_directions(settings))
    lut = corrected_lut(lut, settings)
    Z, Y, X = intensity.shape
    vp = np.zeros((Z + 2, Y + 2, X + 2), np.float32)
    vp[1:-1, 1:-1, 1:-1] = intensity
    per_row = float(X) * settings.rays * geo.samples
    chunk = max(2, min(Z * Y, int(SLAB_SAMPLES // max(per_row, 1.0))))
    out = np.empty((Z, Y, X), np.float32)
    rows = out.reshape(Z * Y, X)
    cells = opaque_cells(vp, lut)
    width = -(-X // LANES) * LANES
    scratch = np.zeros((chunk, 6, width), np.float32)
    itab = np.zeros((chunk, width), np.int32)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=Z * Y, desc=desc, unit="row", leave=False)
    try:
        for r0 in range(0, Z * Y, chunk):
            if cancel is not None and cancel():
                raise Cancelled(f"{desc} cancelled")
            r1 = min(Z * Y, r0 + chunk)
            _march_rows(vp, cells, lut, r0, r1, tables.oz, tables.oy, tables.ox, tables.wz,
                        tables.wy, tables.wx, tables.lim_z, tables.lim_y, tables.x_lo, tables.x_hi,
                        float(settings.early_stop), spread, scratch, itab, rows[r0:r1])
            if bar is not None:
                bar.update(r1 - r0)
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
        cancel: called between chunks of rows (~0.2 s); when it returns True, :class:`Cancelled` is raised.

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

