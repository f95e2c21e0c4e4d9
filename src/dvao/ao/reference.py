"""The plain ground truth: one ray at a time, straight from the definition (the oracle).

Every step of the ground truth (``docs/ao.md``) is written out literally, in float64: the world
point of each sample, the strict inside-the-box test, trilinear interpolation at ``p/s − 0.5``
with zero outside the grid, the linear lookup-table read, early termination and the
front-to-back accumulation. It shares nothing with the fast kernel except the inputs (the
direction set and the resolved geometry), so the two check each other.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from dvao.ao.directions import ray_directions
from dvao.ao.settings import GROUND_TRUTH, AOSettings, check_inputs, corrected_lut, ray_geometry
from dvao.errors import DvaoError


@njit(cache=True)
def _voxel(vol, k, j, i):
    Z, Y, X = vol.shape
    if 0 <= k < Z and 0 <= j < Y and 0 <= i < X:
        return np.float64(vol[k, j, i])
    return 0.0


@njit(cache=True)
def _trilinear(vol, qz, qy, qx):
    k0 = int(np.floor(qz))
    j0 = int(np.floor(qy))
    i0 = int(np.floor(qx))
    fz, fy, fx = qz - k0, qy - j0, qx - i0
    v = 0.0
    for dk in range(2):
        wz = fz if dk else 1.0 - fz
        for dj in range(2):
            wy = fy if dj else 1.0 - fy
            for di in range(2):
                wx = fx if di else 1.0 - fx
                v += wz * wy * wx * _voxel(vol, k0 + dk, j0 + dj, i0 + di)
    return v


@njit(cache=True)
def _lookup(lut, v):
    n = lut.shape[0]
    pos = min(max(v, 0.0), 1.0) * (n - 1)
    t = min(int(pos), n - 2)
    f = pos - t
    return np.float64(lut[t]) * (1.0 - f) + np.float64(lut[t + 1]) * f


@njit(cache=True)
def _plain_kernel(vol, lut, sets, which, s, box, offset, step, n_samples, early_stop, spread):
    """``sets`` float64 ``[K, D, 3]``: direction sets; voxel ``(k, j, i)`` casts
    ``sets[which[k, j, i]]``."""
    Z, Y, X = vol.shape
    sz, sy, sx = s
    bz, by, bx = box
    out = np.empty((Z, Y, X), np.float32)
    for k in range(Z):
        for j in range(Y):
            for i in range(X):
                cx = (i + 0.5) * sx
                cy = (j + 0.5) * sy
                cz = (k + 0.5) * sz
                dirs = sets[which[k, j, i]]
                total = 0.0
                for r in range(dirs.shape[0]):
                    dx, dy, dz = dirs[r, 0], dirs[r, 1], dirs[r, 2]
                    occ = 0.0
                    seen = 0.0  # spread light: sum of the transmittances after each sample
                    taken = 0
                    for m in range(n_samples):
                        if occ >= early_stop:
                            break
                        t = offset + m * step
                        px = cx + t * dx
                        py = cy + t * dy
                        pz = cz + t * dz
                        if not (0.0 < px < bx and 0.0 < py < by and 0.0 < pz < bz):
                            break
                        v = _trilinear(vol, pz / sz - 0.5, py / sy - 0.5, px / sx - 0.5)
                        alpha = _lookup(lut, v)
                        occ = occ + (1.0 - occ) * alpha
                        seen += 1.0 - occ
                        taken += 1
                    if spread:  # samples not taken count with the last transmittance
                        total += (seen + (n_samples - taken) * (1.0 - occ)) / n_samples
                    else:
                        total += 1.0 - occ
                out[k, j, i] = total / dirs.shape[0]
    return out


def plain_monte_carlo_ao(
    intensity: np.ndarray,
    lut: np.ndarray,
    spacing: tuple[float, float, float],
    settings: AOSettings = GROUND_TRUTH,
    *,
    unit: float | None = None,
    diagonal: float | None = None,
    direction_sets: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Ground-truth AO, one ray at a time (slow; for checking and for small volumes).

    Same arguments and result as :func:`dvao.ao.monte_carlo_ao`. ``direction_sets = (sets,
    which)``: instead of ``settings``' one set, voxel ``(k, j, i)`` casts the directions
    ``sets[which[k, j, i]]`` (``sets`` ``[K, settings.rays, 3]``, unit vectors; ``which`` integers
    in ``[0, K)`` of the volume's shape): Monte Carlo AO whose error neighbouring voxels do not
    share (``docs/learned-ao.md`` §5.2).
    """
    return _plain(intensity, lut, spacing, settings, False, unit, diagonal, direction_sets)


def plain_local_ambient_occlusion(
    intensity: np.ndarray,
    lut: np.ndarray,
    spacing: tuple[float, float, float],
    settings: AOSettings,
    *,
    light: str = "spread",
    unit: float | None = None,
    diagonal: float | None = None,
) -> np.ndarray:
    """LAO one ray at a time: ray value = mean of the M transmittances (spread) or the last one."""
    return _plain(intensity, lut, spacing, settings, light == "spread", unit, diagonal)


def _plain(intensity, lut, spacing, settings, spread, unit, diagonal, direction_sets=None):
    intensity, lut = check_inputs(intensity, lut)
    geo = ray_geometry(intensity.shape, spacing, settings, unit, diagonal)
    if direction_sets is None:
        sets = ray_directions(settings)[None]
        which = np.broadcast_to(np.zeros(1, np.int32), intensity.shape)  # every voxel: set 0
    else:
        sets, which = (np.asarray(a) for a in direction_sets)
        if sets.ndim != 3 or sets.shape[1:] != (settings.rays, 3):
            raise DvaoError(f"direction sets must be [K, {settings.rays}, 3], got {sets.shape}")
        if which.shape != intensity.shape or not np.issubdtype(which.dtype, np.integer):
            raise DvaoError(f"which must be integers of shape {intensity.shape}, got {which.shape}")
        if which.size and not 0 <= int(which.min()) <= int(which.max()) < len(sets):
            raise DvaoError(f"which must index the {len(sets)} direction sets")
        which = which.astype(np.int32)
    return _plain_kernel(
        intensity,
        corrected_lut(lut, settings),
        np.ascontiguousarray(sets, dtype=np.float64),
        which,
        np.array(geo.world_spacing),
        np.array(geo.box),
        geo.offset,
        geo.step,
        geo.samples,
        float(settings.early_stop),
        spread,
    )
