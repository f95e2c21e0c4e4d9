"""The coarse grid's kernels in numba, parallel over slices: the block means of
:func:`dvao.ao.coarse.block_mean` (each block summed in z, y, x order in float32), and the
trilinear read-back of :func:`dvao.ao.coarse.upsample` (per fine voxel the float32 operations of
its NumPy passes in their order: along z, then y, then x, each ``a·(1 − w) + b·w``; the same
bits)."""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(parallel=True, cache=True, nogil=True)
def _upsample(coarse, zl, zh, wz, yl, yh, wy, xl, xh, wx, out):  # pragma: no cover (compiled)
    one = np.float32(1.0)
    nx_coarse = coarse.shape[2]
    for i in numba.prange(out.shape[0]):
        row = np.empty(nx_coarse, np.float32)
        a, b, w = zl[i], zh[i], wz[i]
        for j in range(out.shape[1]):
            r0, r1, v = yl[j], yh[j], wy[j]
            for c in range(nx_coarse):
                lower = coarse[a, r0, c] * (one - w) + coarse[b, r0, c] * w
                upper = coarse[a, r1, c] * (one - w) + coarse[b, r1, c] * w
                row[c] = lower * (one - v) + upper * v
            for k in range(out.shape[2]):
                out[i, j, k] = row[xl[k]] * (one - wx[k]) + row[xh[k]] * wx[k]


def upsample_float32(coarse: np.ndarray, weights) -> np.ndarray:
    """``coarse`` (float32, C order) read at the fine voxels whose per-axis lower and upper
    coarse indices and upper weights are ``weights`` (three ``(lo, hi, w)``)."""
    (zl, zh, wz), (yl, yh, wy), (xl, xh, wx) = weights
    out = np.empty((len(wz), len(wy), len(wx)), np.float32)
    _upsample(np.ascontiguousarray(coarse, np.float32), zl, zh, wz, yl, yh, wy, xl, xh, wx, out)
    return out


@numba.njit(parallel=True, cache=True, nogil=True)
def _block_mean(a, factor, out):  # pragma: no cover (compiled)
    nz, ny, nx = a.shape
    for i in numba.prange(out.shape[0]):
        z0, z1 = i * factor, min(nz, i * factor + factor)
        for j in range(out.shape[1]):
            y0, y1 = j * factor, min(ny, j * factor + factor)
            for k in range(out.shape[2]):
                x0, x1 = k * factor, min(nx, k * factor + factor)
                total = np.float32(0.0)
                for z in range(z0, z1):
                    for y in range(y0, y1):
                        for x in range(x0, x1):
                            total += a[z, y, x]
                out[i, j, k] = total / np.float32((z1 - z0) * (y1 - y0) * (x1 - x0))


def block_mean_float32(a: np.ndarray, factor: int, shape: tuple[int, int, int]) -> np.ndarray:
    """float32 mean of each ``factor³`` block of float32 ``a`` (blocks cut by the far faces: the
    mean of what they hold), summed in z, y, x order; ``shape``: the coarse grid."""
    out = np.empty(shape, np.float32)
    _block_mean(np.ascontiguousarray(a, np.float32), factor, out)
    return out
