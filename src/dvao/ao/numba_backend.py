"""The CPU ray marcher (numba): the kernel behind Monte Carlo AO (:func:`dvao.ao.monte_carlo_ao`)
and LAO (:func:`dvao.ao.local_ambient_occlusion`) on ``device="cpu"``.

Why it is fast
--------------
Every voxel casts the same directions with the same steps, so the offset of sample ``m`` of
direction ``d`` from the voxel centre is the same for every voxel: in index space it is
``u = t_m · d / s`` (``t_m = offset + m·step``), whose integer part picks the eight neighbours and
whose fraction gives the eight trilinear weights. :func:`dvao.ao.rays.ray_tables` computes these
once per direction and step. The kernel runs ``prange`` (dynamic scheduling) over groups of
``ROWS = 4`` neighbouring rows ``(k, j … j+3)``; for each (direction, step) it advances tiles of
4 rows × 16 voxels with one call of :mod:`dvao.ao._simd`'s vector step: contiguous loads of
the zero-padded rows with constant weights (neighbouring output rows share them), one paired
gather for the two texels of each sample, a masked update and a live mask back.

The box is convex, so how many samples of a ray lie strictly inside it splits per axis: a ray
from voxel ``(k, j, i)`` keeps ``min(lim_z[d, k], lim_y[d, j], lim_x[d, i])`` samples, where each
``lim`` is computed with the very float64 expression the plain implementation uses. In the kernel
the ``z`` limit and the largest ``y`` limit of a group bound its step loop, each row's ``y`` limit
is a bit of the tile's row mask, and the ``x`` limit becomes a contiguous range of ``i`` per
(direction, step). Early termination at ``occ ≥ early_stop`` is a per-voxel mask; a tile whose
lanes have all stopped or left the box drops out, and a tile whose cells are all transparent
(:func:`opaque_bits`, :func:`tile_cells`) is skipped: both are exact.

Samples are accumulated as opacity increments ``δ_m = (1 − occ)·α_m`` with a per-step light
weight ``w_m``: the ground truth (light at the ray's end, ``w ≡ 1``) gives ``1 − occ``; LAO's
spread light (``w_m = (M − m)/M``) gives the mean transmittance over the M samples, with samples
after the ray's end counted at the last transmittance (:mod:`dvao.ao.lao`).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numba import njit, prange, set_parallel_chunksize

from dvao.ao._simd import (
    LANES,
    ROWS,
    TileSample,
    TileState,
    TileVolume,
    tile_step_occlusion,
    tile_step_spread,
)
from dvao.ao._slabs import Cancelled, Progress, ProgressMeter
from dvao.ao.directions import ray_directions
from dvao.ao.rays import ray_tables
from dvao.ao.settings import AOSettings, check_inputs, corrected_lut, ray_geometry
from dvao.errors import DvaoError

_CACHE = not os.environ.get("DVAO_NO_AVX512")
"""Numba's cache does not see the build choice of :mod:`dvao.ao._simd`; the override compiles afresh."""

SLAB_SAMPLES = 1e9
"""Nominal samples per chunk of row groups (a fraction of a second at the kernel's rate,
BENCHMARKS.md), so ``cancel`` is checked often."""
GROUPS_PER_CHUNK = 256
"""At most this many row groups per chunk: bounds the per-group work buffers (~48·X bytes each)."""


@njit(parallel=True, cache=True)
def _touch(x):
    for i in prange(x.shape[0]):
        x[i] = i


def start_thread_pool() -> None:
    """Start numba's parallel thread pool now (it starts on the first parallel kernel).

    Starting it changes state of the OpenMP runtime that torch's CPU kernels share, and with it
    the last bit of some float32 network outputs (measured: 1 ulp on ~5 % of the denoiser's
    voxels). A process that runs the learned AO starts it before the network's first pass, so the
    network gives the same bits whether or not that process marched the hint itself (a Dask
    worker does not).
    """
    _touch(np.zeros(2))


@njit(parallel=True, cache=True)
def _opaque_bits(vp, nonzero, out):
    """``out[kz, jy, x] = 1`` where cell (kz, jy, x) of the padded grid can be non-transparent."""
    nz, ny, nx = out.shape
    top = nonzero.shape[0] - 2
    ftop = np.float32(top)
    for kz in prange(nz):
        for jy in range(ny):
            for x in range(nx):
                lo = vp[kz, jy, x]
                hi = lo
                for dz in range(2):
                    for dy in range(2):
                        for dx in range(2):
                            v = vp[kz + dz, jy + dy, x + dx]
                            lo = min(lo, v)
                            hi = max(hi, v)
                lo = min(max(lo, np.float32(0.0)), np.float32(1.0))
                hi = min(max(hi, np.float32(0.0)), np.float32(1.0))
                t0 = min(max(np.int64(np.floor(lo * ftop)) - 1, 0), top)
                t1 = min(max(np.int64(np.floor(hi * ftop)) + 2, 0), top)
                out[kz, jy, x] = 1 if nonzero[t1 + 1] - nonzero[t0] > 0 else 0


def opaque_bits(vp: np.ndarray, lut: np.ndarray) -> np.ndarray:
    """uint8 ``[Z + 1, Y + 1, X + 1]``: 1 where a cell of the padded grid can be non-transparent.

    Cell ``(kz, jy, x)`` is the 2×2×2 block of padded voxels starting there; any sample
    interpolated inside it has an intensity within the block's min…max (to rounding), so if the
    lookup table is zero on every texel that range can read (widened by a texel each side), the
    sample's opacity is exactly 0 and skipping it changes nothing.
    """
    nonzero = np.concatenate([[0], np.cumsum(np.asarray(lut) > 0)]).astype(
        np.int64
    )  # texels < t that are > 0
    out = np.empty(tuple(n - 1 for n in vp.shape), np.uint8)
    _opaque_bits(np.ascontiguousarray(vp, dtype=np.float32), nonzero, out)
    return out


@njit(parallel=True, cache=True)
def _tile_cells(bits, rows, out):
    nz, ny, nx = bits.shape
    ny_out = out.shape[1]
    for kz in prange(nz):
        for jp in range(ny_out):
            acc = 0
            out[kz, jp, 0] = 0
            for x in range(nx):
                for g in range(rows):
                    r = jp - rows + g
                    if 0 <= r < ny:
                        acc += bits[kz, r, x]
                out[kz, jp, x + 1] = acc


def tile_cells(bits: np.ndarray) -> np.ndarray:
    """Opaque-cell prefix counts summed over ``ROWS`` consecutive rows, flat, for the tile check.

    ``W[kz, jy + ROWS, x] = Σ_{g < ROWS} (cells with index < x in row jy + g)`` of
    :func:`opaque_bits` (rows outside the grid count 0, which is exact: their lanes are masked),
    for ``−ROWS ≤ jy ≤ Y``, so one pair of reads tells whether any cell of a tile's ROWS rows in
    ``[s, e)`` can be opaque. Returns the flat int32 array of shape ``[Z + 1, Y + 1 + 2·ROWS, X + 2]``.
    """
    nz, ny, nx = bits.shape
    out = np.empty((nz, ny + 2 * ROWS, nx + 1), np.int32)
    _tile_cells(bits, ROWS, out)
    return out.reshape(-1)


class Grid(NamedTuple):
    """The volume as the kernel reads it (one argument of :func:`_march_groups`)."""

    vp: np.ndarray
    """float32: the flat zero-padded volume ``[Z + 2, Y + 2, X + 2]`` after ``margin`` floats."""
    margin: int
    wcells: np.ndarray
    """int32: the flat opaque-cell windows of :func:`tile_cells`."""
    lut: np.ndarray
    """float32: the opacity table, corrected for the step."""
    Z: int
    Y: int
    X: int


@njit(inline="always")
def _tile_step(spread, volume, state, sample, b):
    """Advance one tile by one sample: the one call site of each :mod:`dvao.ao._simd` kernel."""
    if spread:
        return tile_step_spread(volume, state, sample, b)
    return tile_step_occlusion(volume, state, sample, b)


@njit(cache=_CACHE)
def _march_group(grid, rays, k, j0, ng, es, spread, occ, dark, light, dead):
    """Sum over directions of the ray values of rows ``(k, j0 … j0+ng−1)`` into ``light[:ng]``.

    ``grid``: a :class:`Grid`; ``rays``: :class:`~dvao.ao.rays.RayTables`; ``es``: the early stop
    (float32). ``occ``, ``dark``, ``light``: float32 ``[ROWS, W]`` work rows; ``dead``: uint8
    ``[W / 16]``.
    """
    vp, margin, wcells, lut, Y, X = grid.vp, grid.margin, grid.wcells, grid.lut, grid.Y, grid.X
    oz, oy, ox, wz, wy, wx = rays.oz, rays.oy, rays.ox, rays.wz, rays.wy, rays.wx
    wm_tab, lim_z, lim_y, x_lo, x_hi = rays.wm, rays.lim_z, rays.lim_y, rays.x_lo, rays.x_hi
    D, M = oz.shape
    W = occ.shape[1]
    X2 = X + 2
    P = (Y + 2) * X2
    one = np.float32(1.0)
    volume = TileVolume(vp, lut, X2, P)
    state = TileState(occ.reshape(-1), dark.reshape(-1), W, es)
    light[:] = 0.0
    for d in range(D):
        occ[:] = 0.0
        if spread:
            dark[:] = 0.0
        dead[:] = 0
        reach = 0
        for g in range(ng):
            reach = max(reach, lim_y[d, j0 + g])
        steps = min(reach, lim_z[d, k])
        for m in range(steps):
            lo = x_lo[d, m]
            hi = x_hi[d, m]
            if lo >= hi:
                break
            rows = 0
            for g in range(ng):
                if m < lim_y[d, j0 + g]:
                    rows |= 1 << g
            kz = k + oz[d, m] + 1
            jy = j0 + oy[d, m] + 1
            xo = ox[d, m] + 1
            base = margin + (kz * (Y + 2) + jy) * X2 + xo
            cbase = (kz * (Y + 1 + 2 * ROWS) + jy + ROWS) * X2 + xo
            sample = TileSample(base, wx[d, m], wy[d, m], wz[d, m], wm_tab[m], lo, hi, rows)
            alive = False
            for blk in range(lo // LANES, (hi + LANES - 1) // LANES):
                if dead[blk]:
                    continue
                alive = True
                b = blk * LANES
                s = max(b, lo)
                e = min(b + LANES, hi)
                # Skip the tile when every cell its samples lie in is transparent (adds exactly 0).
                if wcells[cbase + e] == wcells[cbase + s]:
                    continue
                live = _tile_step(spread, volume, state, sample, b)
                if live == 0:
                    dead[blk] = 1  # every lane stopped or left the box: nothing more to add
            if not alive:
                break
        if spread:
            for g in range(ng):
                for i in range(X):
                    light[g, i] += one - dark[g, i]
        else:
            for g in range(ng):
                for i in range(X):
                    light[g, i] += one - occ[g, i]


@njit(parallel=True, cache=_CACHE)
def _march_groups(grid, rays, q0, q1, early_stop, spread, scratch, dead, out, k_out):
    """AO of the row groups ``q0 ≤ q < q1`` (group ``q``: slice ``q // G``, rows ``ROWS·(q % G) …``).

    ``grid``: a :class:`Grid`; ``rays``: :class:`~dvao.ao.rays.RayTables`; ``scratch`` float32
    ``[q1 − q0, 3, ROWS, W]`` and ``dead`` uint8 ``[q1 − q0, W / 16]`` are per-group buffers.
    Slice ``k`` is written to ``out[k − k_out]``.
    """
    Y, X = grid.Y, grid.X
    es = np.float32(early_stop)
    inv = np.float32(1.0 / rays.oz.shape[0])
    gy = (Y + ROWS - 1) // ROWS
    for r in prange(q1 - q0):
        q = q0 + r
        k = q // gy
        j0 = (q - k * gy) * ROWS
        ng = min(ROWS, Y - j0)
        s = scratch[r]
        _march_group(grid, rays, k, j0, ng, es, spread, s[0], s[1], s[2], dead[r])
        for g in range(ng):
            for i in range(X):
                out[k - k_out, j0 + g, i] = s[2, g, i] * inv


def check_slices(slices: tuple[int, int] | None, depth: int) -> tuple[int, int]:
    """``(k0, k1)`` of a slice range within ``depth`` slices (``None``: all of them)."""
    if slices is None:
        return 0, depth
    k0, k1 = (int(k) for k in slices)
    if not 0 <= k0 < k1 <= depth:
        raise DvaoError(f"slices must satisfy 0 <= k0 < k1 <= {depth}, got {tuple(slices)}")
    return k0, k1


def estimate_bytes(shape: tuple[int, int, int], rays: int, samples: int) -> int:
    """Working-set estimate of one AO computation: input, padded copy, skip tables, output, tables.

    Per voxel: float32 input 4 B, padded copy 4, opaque bits 1 and tile windows 4 (int32), output 4;
    plus the per-chunk work buffers and the ray tables with their float64 temporaries.
    """
    z, y, x = shape
    vol = (z + 2) * (y + 2 + 2 * ROWS) * (x + 2) * (4 + 1 + 4) + 2 * z * y * x * 4
    width = -(-x // LANES) * LANES
    buffers = GROUPS_PER_CHUNK * (3 * ROWS * width * 4 + width // LANES)
    tables = rays * samples * (6 * 4 + 2 * 4) + rays * (z + y + x) * 4 + rays * samples * x * 2
    temporaries = min(2e7, rays * max(shape) * samples) * 10  # _axis_limits' chunks
    return int(vol + buffers + tables + temporaries)


def march(
    intensity: np.ndarray,
    lut: np.ndarray,
    spacing: tuple[float, float, float],
    settings: AOSettings,
    *,
    spread: bool,
    unit: float | None,
    diagonal: float | None,
    progress: Progress,
    cancel: Callable[[], bool] | None,
    desc: str,
    slices: tuple[int, int] | None = None,
) -> np.ndarray:
    """Shared driver of the CPU kernel: validate, build tables, march chunk by chunk of rows.

    ``slices=(k0, k1)``: only the AO of the slices ``k0 ≤ k < k1`` of ``intensity`` (shape
    ``[k1 − k0, Y, X]``); each voxel's rays are the same as in the whole (see the module
    docstring), so these are the very values the whole grid gives there.
    """
    intensity, lut = check_inputs(intensity, lut)
    geo = ray_geometry(intensity.shape, spacing, settings, unit, diagonal)
    rays = ray_tables(intensity.shape, geo, ray_directions(settings))
    lut = corrected_lut(lut, settings)
    Z, Y, X = intensity.shape
    # Zero-padded volume, flat with a margin: masked lanes of edge tiles may read up to ROWS + 1
    # rows outside the padded grid. ``grid`` is a view of it.
    padded = (Z + 2) * (Y + 2) * (X + 2)
    margin = (ROWS + 2) * (X + 2) + 2 * LANES
    vp = np.zeros(padded + 2 * margin, np.float32)
    grid = vp[margin : margin + padded].reshape(Z + 2, Y + 2, X + 2)
    grid[1:-1, 1:-1, 1:-1] = intensity
    wcells = tile_cells(opaque_bits(grid, lut))
    k0, k1 = check_slices(slices, Z)
    gy = -(-Y // ROWS)
    groups = k1 * gy
    per_group = float(ROWS * X) * settings.rays * geo.samples
    chunk = max(2, min(groups, GROUPS_PER_CHUNK, int(SLAB_SAMPLES // max(per_group, 1.0))))
    out = np.empty((k1 - k0, Y, X), np.float32)
    width = -(-X // LANES) * LANES
    scratch = np.zeros((chunk, 3, ROWS, width), np.float32)
    dead = np.zeros((chunk, width // LANES), np.uint8)
    grid_args = Grid(vp, margin, wcells, lut, Z, Y, X)
    meter = ProgressMeter(progress, (k1 - k0) * Y, desc=desc, unit="row")
    previous_chunksize = set_parallel_chunksize(1)  # dynamic: groups differ widely in work
    try:
        for q0 in range(k0 * gy, groups, chunk):
            if cancel is not None and cancel():
                raise Cancelled(f"{desc} cancelled")
            q1 = min(groups, q0 + chunk)
            _march_groups(
                grid_args,
                rays,
                q0,
                q1,
                float(settings.early_stop),
                spread,
                scratch,
                dead,
                out,
                k0,
            )
            meter.update(sum(min(ROWS, Y - (q % -(-Y // ROWS)) * ROWS) for q in range(q0, q1)))
    finally:
        set_parallel_chunksize(previous_chunksize)
        meter.close()
    if cancel is not None and cancel():
        raise Cancelled(f"{desc} cancelled")
    np.clip(out, 0.0, 1.0, out=out)
    return out
